"""Exit statuses and user-error reporting, shared by every command (docs/outputs.md, "Exit statuses").

A user error is one line on stderr, ``mecanum-twin: error: <file or option>: <what is wrong; what is
allowed>``, no traceback, exit status 2.
"""
from __future__ import annotations

import sys

PROG = "mecanum-twin"
EXIT_OK = 0             # done
EXIT_INCOMPLETE = 1     # a run diverged (its files are written, "complete": false)
EXIT_USAGE = 2          # bad input, or an output that cannot be written
EXIT_INTERRUPTED = 130  # SIGINT (128 + 2, the shell's convention): the interrupted run's files are written too


class UsageError(ValueError):
    """A user error; ``str()`` is the one line printed before exiting with :data:`EXIT_USAGE`."""


def report_error(message: str) -> int:
    """Print the one-line error and return :data:`EXIT_USAGE` (for ``return report_error(...)``)."""
    print(f"{PROG}: error: {message}", file=sys.stderr)
    return EXIT_USAGE


def warn(message: str) -> None:
    """One line on stderr that is not an error (e.g. why a run is incomplete)."""
    print(f"{PROG}: {message}", file=sys.stderr)


def check_choice(option: str, value: str, allowed) -> str:
    if value not in allowed:
        raise UsageError(f"{option}: unknown value {value!r}; allowed: {', '.join(allowed)}")
    return value


def parse_list(option: str, text: str, allowed) -> list[str]:
    """A comma-separated option value: each item one of ``allowed``; repeats dropped, the user's order kept."""
    items = [s.strip() for s in text.split(",") if s.strip()]
    if not items:
        raise UsageError(f"{option}: empty list; allowed: a comma-separated subset of {', '.join(allowed)}")
    for it in items:
        if it not in allowed:
            raise UsageError(f"{option}: unknown value {it!r}; allowed: a comma-separated subset of "
                             f"{', '.join(allowed)}")
    return list(dict.fromkeys(items))
