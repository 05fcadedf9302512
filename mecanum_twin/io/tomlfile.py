"""Reading the project's TOML files (scenarios, sweeps, tunes) and the one set of checks their validators share.

Each kind of file has its own error class (``ScenarioError``, ``SweepError``, ``TuneError``), all
:class:`InputError`: one line for the user naming the file, the key and what is allowed (exit status 2). Every
check here takes that class first, then the file (``src``), the key and the value, and returns the value as
the program uses it (numbers as ``float``, vectors as tuples of floats).

:class:`Option` declares one key: its kind, default, meaning, unit and allowed range. The blocks (controllers,
observers, plants), the references, the disturbance, the sensor and :class:`~mecanum_twin.model.params.Params`
declare their keys with it; :func:`check_option` validates a value against a declaration.
"""
from __future__ import annotations

import math
import tomllib
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from mecanum_twin.io.errors import choice_problem
from mecanum_twin.io.files import NAME_RE

# The most runs a sweep or a tune may plan (``max_runs=`` of load_sweep / expand / load_tune raises it, e.g. for
# a cluster): a plan is counted before anything is built, so a typo (a grid of 10^9 runs, a population of 10^9)
# is a one-line error, not minutes of building scenarios in the main process and a MemoryError. The largest
# shipped study plans 640 runs (paper_conditions), a shipped tune 480 (budget 240 x 2 scenarios).
MAX_RUNS = 1_000_000


class InputError(ValueError):
    """Bad input in a file or an option; ``str()`` is the one-line message."""


@dataclass(frozen=True)
class Option:
    """One declared key. ``kind``: "bool", "number", "int", "choice", "vector" (``n`` numbers), "string",
    "name" (a plain name, :data:`mecanum_twin.io.files.NAME_RE`) or "rows" (a list of rows of ``n`` numbers).
    Numbers, ints and the entries of vectors and rows may have bounds (``lo_open``/``hi_open``: the bound
    itself excluded); a choice lists its allowed values. ``unit`` is the SI unit ("" for none); ``required``:
    no default, the key must be given."""

    kind: str
    default: Any
    doc: str
    lo: float | None = None
    hi: float | None = None
    lo_open: bool = False
    choices: tuple = ()
    hi_open: bool = False
    unit: str = ""
    n: int = 3
    required: bool = False

    @property
    def bounds(self) -> dict:
        return dict(lo=self.lo, hi=self.hi, lo_open=self.lo_open, hi_open=self.hi_open)

    @property
    def allowed(self) -> str:
        """What the key allows, in words (the docs' "allowed" column)."""
        if self.kind == "choice":
            return ", ".join(str(c) for c in self.choices)
        if self.kind == "int":
            return describe_range(0 if self.lo is None else self.lo, self.hi, False, False)
        if self.kind in ("number", "vector", "rows"):
            return describe_range(self.lo, self.hi, self.lo_open, self.hi_open) or "any"
        return "any" if self.kind == "string" else ""


def describe_range(lo, hi, lo_open=False, hi_open=False) -> str:
    """``(0, 1)``, ``[-10, 10]``, ``> 0``, ``>= 0``, ``<= 1`` ...; "" for no bound."""
    if lo is not None and hi is not None:
        return ("(" if lo_open else "[") + f"{lo:g}, {hi:g}" + (")" if hi_open else "]")
    if lo is not None:
        return f">{'' if lo_open else '='} {lo:g}"
    if hi is not None:
        return f"<{'' if hi_open else '='} {hi:g}"
    return ""


# ------------------------------------------------------------------ reading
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


# ------------------------------------------------------------------ the checks
def fail(error: type[InputError], src, key, msg) -> InputError:
    """The one-line error ``src: key: msg`` (``src: msg`` without a key), to raise."""
    return error(f"{src}: {key}: {msg}" if key else f"{src}: {msg}")


def check_number(error, src, key, v, *, lo=None, hi=None, lo_open=False, hi_open=False) -> float:
    """A finite number (an integer is one too; a bool is not) within the bounds, as a float."""
    if isinstance(v, bool) or not isinstance(v, (int, float)):
        raise fail(error, src, key, f"expected a number, got {type(v).__name__} {v!r}")
    v = float(v)
    if not math.isfinite(v):
        raise fail(error, src, key, f"expected a finite number, got {v}")
    if (lo is not None and (v <= lo if lo_open else v < lo)) or (hi is not None and (v >= hi if hi_open else v > hi)):
        raise fail(error, src, key, f"{v:g} is out of range; allowed: {describe_range(lo, hi, lo_open, hi_open)}")
    return v


def check_int(error, src, key, v, *, lo=0, hi=None) -> int:
    """An integer (not a bool, not a float) in ``[lo, hi]``."""
    if isinstance(v, bool) or not isinstance(v, int) or v < lo or (hi is not None and v > hi):
        want = f"an integer >= {lo:g}" if hi is None else f"an integer in [{lo:g}, {hi:g}]"
        raise fail(error, src, key, f"expected {want}, got {v!r}")
    return v


def check_vector(error, src, key, v, n=3, **bounds) -> tuple[float, ...]:
    """A list of ``n`` numbers, each within ``bounds`` (as :func:`check_number`), as a tuple of floats."""
    if not isinstance(v, list) or len(v) != n:
        raise fail(error, src, key, f"expected a list of {n} numbers, got {v!r}")
    return tuple(check_number(error, src, f"{key}[{i}]", x, **bounds) for i, x in enumerate(v))


def check_bool(error, src, key, v) -> bool:
    if not isinstance(v, bool):
        raise fail(error, src, key, f"expected true or false, got {v!r}")
    return v


def check_str(error, src, key, v) -> str:
    if not isinstance(v, str):
        raise fail(error, src, key, f"expected a string, got {type(v).__name__} {v!r}")
    return v


def check_name(error, src, key, v) -> str:
    """A plain name (run directories, labels): letters, digits and ``_ . + -``, not only dots."""
    if not isinstance(v, str) or not NAME_RE.fullmatch(v) or v.strip(".") == "":
        raise fail(error, src, key, f"{v!r} is not a plain name; allowed: letters, digits and _ . + -")
    return v


def check_choice(error: type[InputError], src, key, v, allowed):
    """``v`` if it is one of ``allowed``, else a one-line ``error``."""
    problem = choice_problem(v, allowed)
    if problem:
        raise error(f"{src}: {key}: {problem}")
    return v


def check_table(error: type[InputError], src, key, v, allowed):
    """``v`` if it is a table whose keys are all in ``allowed``, else a one-line ``error``."""
    if not isinstance(v, dict):
        raise error(f"{src}: {key}: expected a table, got {type(v).__name__}")
    for k in v:
        if k not in allowed:
            raise error(f"{src}: {f'{key}.{k}' if key else k}: unknown key; allowed: {', '.join(sorted(allowed))}")
    return v


def check_option(error, src, key, v, o: Option):
    """``v`` checked against its declaration ``o`` (:class:`Option`)."""
    if o.kind == "bool":
        return check_bool(error, src, key, v)
    if o.kind == "number":
        return check_number(error, src, key, v, **o.bounds)
    if o.kind == "int":
        return check_int(error, src, key, v, lo=0 if o.lo is None else int(o.lo),
                         hi=None if o.hi is None else int(o.hi))
    if o.kind == "choice":
        return check_choice(error, src, key, v, o.choices)
    if o.kind == "vector":
        return check_vector(error, src, key, v, o.n, **o.bounds)
    if o.kind == "string":
        return check_str(error, src, key, v)
    if o.kind == "name":
        return check_name(error, src, key, v)
    if o.kind == "path":     # a file named relative to the directory of the file that names it
        return str(Path(src).parent / check_str(error, src, key, v))
    if o.kind == "rows":
        if not isinstance(v, list) or len(v) < 2:
            raise fail(error, src, key, f"expected a list of at least two rows of {o.n} numbers")
        return [check_vector(error, src, f"{key}[{i}]", row, o.n, **o.bounds) for i, row in enumerate(v)]
    raise ValueError(f"{key}: unknown option kind {o.kind!r}")


def check_declared(error, src, key, table, declared: dict[str, Option], what: str = "") -> dict:
    """A table of options checked against their declarations: each key declared (else an error listing the
    declared ones, ``what`` naming whose they are), each value valid. Missing keys stay missing."""
    if not isinstance(table, dict):
        raise fail(error, src, key, f"expected a table, got {type(table).__name__}")
    out = {}
    for k, v in table.items():
        kk = f"{key}.{k}" if key else k
        if k not in declared:
            allowed = ", ".join(sorted(declared)) or "none"
            raise fail(error, src, kk, f"not a key of {what}; allowed: {allowed}" if what
                       else f"unknown key; allowed: {allowed}")
        out[k] = check_option(error, src, kk, v, declared[k])
    return out


def check_plan_size(error, src, key, n: int, max_runs: int, what: str = "runs") -> int:
    """``n`` if it is at most ``max_runs``, else the one-line refusal (counted before anything is built)."""
    if n > max_runs:
        raise fail(error, src, key, f"the plan has {n:,} {what}; allowed: at most {max_runs:,} "
                                    f"(max_runs; {MAX_RUNS:,} unless raised)")
    return n


def flatten(error, src, where: str, table: dict, is_leaf=lambda v: False, prefix: str = "",
            out: dict | None = None) -> dict[str, Any]:
    """Nested TOML tables as dotted keys (``[grid.params] eps = [...]`` is ``"params.eps"``); ``is_leaf(v)``
    says which tables are values (a range, a draw), not namespaces. A key written twice (``"params.eps"``
    quoted and ``[... .params] eps``) is an error: a key may appear once."""
    out = {} if out is None else out
    for k, v in table.items():
        key = f"{prefix}{k}"
        if isinstance(v, dict) and not is_leaf(v):
            flatten(error, src, where, v, is_leaf, key + ".", out)
        elif key in out:
            raise fail(error, src, f"{where}.{key}" if where else key,
                       f"given twice in {where or 'the file'} (a quoted dotted key and a nested table name the "
                       "same key); a key may appear once")
        else:
            out[key] = v
    return out
