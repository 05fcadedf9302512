"""Exit statuses and user-error reporting, shared by every command (docs/outputs.md, "Exit statuses").

A user error is one line on stderr, ``mecanum-twin: error: <file or option>: <what is wrong; what is
allowed>``, no traceback, exit status 2.
"""
from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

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


def choice_problem(v, allowed) -> str | None:
    """What is wrong with ``v`` as one of ``allowed`` (the one wording of a file's keys and the command line's
    options), or None."""
    return None if v in allowed else f"unknown value {v!r}; allowed: {', '.join(str(a) for a in allowed)}"


def check_choice(option: str, value: str, allowed) -> str:
    """``value`` of the command-line ``option`` if it is one of ``allowed``, else a :class:`UsageError`."""
    problem = choice_problem(value, allowed)
    if problem:
        raise UsageError(f"{option}: {problem}")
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


# ------------------------------------------------------------------ option checks shared by every command
def _count_problem(value: int) -> str | None:
    return None if value >= 1 else f"must be at least 1, got {value}"


def check_count(option: str, value: int) -> int:
    """A count (``--jobs``, ``--budget``, ``--batch-size``) given to the library: at least 1."""
    problem = _count_problem(value)
    if problem:
        raise UsageError(f"{option}: {problem}")
    return value


def count_arg(text: str) -> int:
    """argparse ``type`` of a count option: a whole number, at least 1 (argparse names the option)."""
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a whole number, got {text!r}") from None
    problem = _count_problem(value)
    if problem:
        raise argparse.ArgumentTypeError(problem)
    return value


def positive_arg(what: str):
    """An argparse ``type``: a positive, finite number; ``what`` completes "must be ..." in the error."""
    def parse(text: str) -> float:
        try:
            value = float(text)
        except ValueError:
            value = math.nan
        if not (value > 0 and math.isfinite(value)):
            raise argparse.ArgumentTypeError(f"must be {what}, got {text}")
        return value
    return parse


seconds_arg = positive_arg("a positive number of seconds")   # a duration option (``--duration``)


def choice_arg(allowed):
    """argparse ``type`` of an option with a fixed set of values (the one-line error lists them)."""
    def parse(text: str) -> str:
        problem = choice_problem(text, allowed)
        if problem:
            raise argparse.ArgumentTypeError(problem)
        return text
    parse.__name__ = "choice"
    return parse


def make_out_dir(path, option: str = "--out") -> Path:
    """Create the output directory (and its parents) before anything runs; a one-line error if it cannot be."""
    path = Path(path)
    if path.exists() and not path.is_dir():
        raise UsageError(f"{option} {path}: exists and is not a directory")
    try:
        path.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise UsageError(f"{option} {path}: cannot create the directory: {exc.strerror or exc}") from None
    return path
