"""What the command line tells a person when a command fails: one line saying what went wrong, where (file,
option, key) and how to fix it, and the exit code (navfilter.cli.main; ``--debug`` shows the traceback).

Exit codes: 2 for usage errors (argparse's own, and a configuration file that is refused: the daemon's TOML
documents this), 1 for a failure at run time (a file that cannot be read, no zenoh router, ...).
Exception types of other modules are recognised only when their module is loaded (``sys.modules``): an
error of a module that was never imported cannot have been raised, and this module imports nothing heavy.
"""

from __future__ import annotations

import re
import sys

USAGE = 2
FAILURE = 1
INTERRUPTED = 130  # the shell's code for a command ended by SIGINT


class UserError(Exception):
    """A problem of the input that the user can fix; the message says what, where and how (exit code 1)."""


def one_line(text: str) -> str:
    """The message's lines joined with '; ' (a message is printed as one line)."""
    return "; ".join(line.strip() for line in str(text).splitlines() if line.strip()) or "(no message)"


def _loaded(module: str, name: str) -> type | None:
    return getattr(sys.modules.get(module), name, None)


def _is(exc: BaseException, module: str, name: str) -> bool:
    cls = _loaded(module, name)
    return cls is not None and isinstance(exc, cls)


def _zenoh_message(exc: BaseException, zenoh_config) -> str:
    """A ZError without the location in zenoh's Rust source; a failed connect names the endpoints."""
    text = re.sub(r"\s+at \S+\.rs:\d+\.?", "", one_line(exc)).strip()
    where = f"--zenoh {zenoh_config}" if zenoh_config is not None else "the [zenoh] config of --config"
    if "Unable to connect" in text:
        endpoints = ", ".join(re.findall(r"(?:tcp|tls|udp|quic|ws|unixsock-stream)/[^)\]\s,]+", text)) or "?"
        return f"no zenoh router at {endpoints} — start `navfilter run` or check {where}"
    if "Address already in use" in text or "Can not create a new" in text:
        return f"zenoh: {text} — another router or daemon holds that port: stop it or change the endpoint in {where}"
    return f"zenoh: {text} (check {where})"


def _os_message(exc: OSError, option: str | None) -> str:
    name = exc.filename if exc.filename is not None else "?"
    where = f"{name} ({option})" if option else f"{name}"
    if isinstance(exc, FileNotFoundError):
        return f"{where}: no such file or folder — check the path"
    if isinstance(exc, IsADirectoryError):
        return f"{where} is a folder — give a file"
    if isinstance(exc, PermissionError):
        return f"{where}: permission denied — check the file's owner and mode"
    return f"{where}: {exc.strerror or one_line(exc)}"


def describe(exc: BaseException, zenoh_config=None, option_of=lambda filename: None) -> tuple[str, int]:
    """(one-line message, exit code) of an exception that ended a command.

    ``zenoh_config``: the command's ``--zenoh`` (None: the command has none); ``option_of(filename)``: the
    option that named a file (None if no option did), so a missing file is reported with its option."""
    if isinstance(exc, KeyboardInterrupt):
        return "interrupted", INTERRUPTED
    if isinstance(exc, UserError):
        return one_line(exc), FAILURE
    if _is(exc, "zenoh", "ZError"):
        return _zenoh_message(exc, zenoh_config), FAILURE
    if _is(exc, "navfilter.adapters.mcap.trial_log", "CorruptTrialLogError"):
        return (f"{one_line(exc)} — `navfilter record --recover DAMAGED.mcap --out FIXED.mcap` rewrites what "
                "can be read"), FAILURE
    if _is(exc, "navfilter.adapters.mcap.trial_log", "TrialLogError"):
        return (f"{one_line(exc)} — give an MCAP written by navfilter (simulate, replay or record --out)",
                FAILURE)
    if any(cls.__name__.endswith("ConfigError") for cls in type(exc).__mro__):
        return one_line(exc), USAGE  # names its file, section and key
    if isinstance(exc, OSError) and exc.filename is not None:
        return _os_message(exc, option_of(exc.filename)), FAILURE
    if isinstance(exc, KeyError):
        return (f"missing key {exc.args[0] if exc.args else '?'!r} in the input — is it the kind of file this "
                "command reads? (--debug shows where)"), FAILURE
    if isinstance(exc, (ValueError, OSError)):
        return one_line(exc), FAILURE
    return (f"internal error {type(exc).__name__}: {one_line(exc)} — rerun with --debug for the traceback "
            "and report it"), FAILURE
