"""``python -m navfilter``: the command line (navfilter.cli)."""

import sys

from navfilter.cli import main

if __name__ == "__main__":
    sys.exit(main())
