"""Reading the project's TOML files (scenarios, sweeps, tunes) and the checks every one of their validators
shares. Each kind of file has its own error class (``ScenarioError``, ``SweepError``, ``TuneError``), all
:class:`InputError`: one line for the user naming the file, the key and what is allowed (exit status 2)."""
from __future__ import annotations

import tomllib
from pathlib import Path


class InputError(ValueError):
    """Bad input in a file or an option; ``str()`` is the one-line message."""


def read_toml(path: Path, error: type[InputError] = InputError, what: str = "file") -> tuple[dict, str]:
    """The parsed table and the text of ``path``. A UTF-8 byte-order mark, as Windows editors write, is
    dropped (TOML itself has none); every failure is one ``error`` line naming the file."""
    try:
        data = Path(path).read_bytes()
    except FileNotFoundError:
        raise error(f"{path}: {what} not found") from None
    except OSError as exc:   # a directory, no permission, ...
        raise error(f"{path}: cannot read: {exc.strerror or exc}") from None
    try:
        text = data.decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        raise error(f"{path}: not valid TOML: not UTF-8 text ({exc.reason} at byte {exc.start})") from None
    try:
        return tomllib.loads(text), text
    except tomllib.TOMLDecodeError as exc:
        raise error(f"{path}: not valid TOML: {exc}") from None


def check_choice(error: type[InputError], src, key, v, allowed):
    """``v`` if it is one of ``allowed``, else a one-line ``error``."""
    if v not in allowed:
        raise error(f"{src}: {key}: unknown value {v!r}; allowed: {', '.join(allowed)}")
    return v


def check_table(error: type[InputError], src, key, v, allowed):
    """``v`` if it is a table whose keys are all in ``allowed``, else a one-line ``error``."""
    if not isinstance(v, dict):
        raise error(f"{src}: {key}: expected a table, got {type(v).__name__}")
    for k in v:
        if k not in allowed:
            raise error(f"{src}: {f'{key}.{k}' if key else k}: unknown key; allowed: {', '.join(sorted(allowed))}")
    return v
