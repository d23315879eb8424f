"""``python -m navfilter``: the same command line as the ``navfilter`` script."""

import sys

from navfilter.cli import main

sys.exit(main())
