"""Plain files: the one atomic writer, JSON, CSV cells, number cells, TOML values, and the one name sanitizer.

Every file the package writes goes through :func:`atomic_write` (a temporary file in the same directory,
then ``os.replace``), so an interrupted or failed write leaves the previous file or the new one, never
half of one. Numbers keep full precision (Python's shortest round-trip ``repr``), so what is read back is
the run's own doubles.
"""
from __future__ import annotations

import json
import math
import io
import os
import re
import secrets
from pathlib import Path

import numpy as np

# A plain name (scenario names, run directories, labels): letters, digits and _ . + - , safe as a file name
# on every OS. Scenario names are validated against it.
NAME_CHARS = "A-Za-z0-9_.+-"
NAME_RE = re.compile(f"[{NAME_CHARS}]+")


def safe_name(text: str, default: str = "run") -> str:
    """``text`` as a plain name: each run of other characters becomes ``_``; leading and trailing ``.``/``_``
    are dropped (no hidden files, no ``..``); ``default`` if nothing is left."""
    return re.sub(f"[^{NAME_CHARS}]+", "_", text).strip("._") or default


def _temp_name(path: Path) -> Path:
    return path.with_name(f".{path.name}.{os.getpid()}.{secrets.token_hex(4)}.tmp")


def user_cache() -> Path:
    """The package's per-user cache: ``$XDG_CACHE_HOME`` (else ``~/.cache``) / ``mecanum-twin`` (compiled kernels,
    filter designs); nothing in it is needed, all of it can be made again."""
    return Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache") / "mecanum-twin"


def atomic_write(path: str | os.PathLike, data: str | bytes) -> None:
    """Write ``data`` (text as UTF-8, or bytes) to ``path`` via a temp file in the same directory and
    ``os.replace``. On any failure the temp file is removed and ``path`` is left as it was."""
    path = Path(path)
    if not isinstance(data, (str, bytes)):
        raise TypeError(f"atomic_write: expected str or bytes, got {type(data).__name__}")
    raw = data.encode("utf-8") if isinstance(data, str) else data
    tmp = _temp_name(path)
    # os.open with 0o666 honours the umask, unlike tempfile's 0o600
    fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o666)
    try:
        with os.fdopen(fd, "wb") as fh:
            fh.write(raw)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise



def write_png(path: str | os.PathLike, fig, dpi: int) -> Path:
    """A matplotlib ``Figure`` as a PNG at ``path``, written whole or not at all (:func:`atomic_write`)."""
    buf = io.BytesIO()
    fig.savefig(buf, dpi=dpi, format="png")
    atomic_write(path, buf.getvalue())
    return Path(path)

def check_writable(path: str | os.PathLike) -> None:
    """Raise ``OSError`` unless a file can be written at ``path`` the way :func:`atomic_write` does it
    (a temporary file created, then removed, in its directory). For checking an output before a long run."""
    path = Path(path)
    if path.is_dir():
        raise IsADirectoryError(21, "is a directory", str(path))
    parent = path.parent if str(path.parent) else Path(".")
    if not parent.is_dir():
        raise FileNotFoundError(2, "no such directory", str(parent))
    tmp = _temp_name(path)
    os.close(os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o666))
    tmp.unlink()


def json_safe(obj):
    """``obj`` with numpy arrays/scalars as lists/numbers and NaN/inf as ``None`` (JSON has no NaN:
    docs/outputs.md, "null = undefined", e.g. never settled)."""
    if isinstance(obj, float):
        return obj if math.isfinite(obj) else None
    if isinstance(obj, dict):
        return {str(k): json_safe(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [json_safe(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return json_safe(obj.tolist())
    if isinstance(obj, np.generic):
        return json_safe(obj.item())
    return obj


def dumps_json(obj) -> str:
    """Indented, strict JSON (no NaN), one trailing newline; unknown objects as their ``str``."""
    return json.dumps(json_safe(obj), indent=2, allow_nan=False, default=str) + "\n"


def write_json(path: str | os.PathLike, obj) -> None:
    atomic_write(path, dumps_json(obj))


def csv_cell(v) -> str:
    """One CSV field: floats at full precision (``repr``), booleans as true/false, None as nan, text quoted
    when it holds a comma, quote or newline."""
    if v is None:
        return "nan"
    if isinstance(v, (bool, np.bool_)):
        return "true" if v else "false"
    if isinstance(v, (float, np.floating)):
        return repr(float(v))
    s = str(v)
    return '"' + s.replace('"', '""') + '"' if any(ch in s for ch in ',"\n\r') else s


def csv_text(header, rows) -> str:
    """A CSV file's text: the header row, then one line per row (cells by :func:`csv_cell`)."""
    lines = [",".join(csv_cell(h) for h in header)]
    lines += [",".join(csv_cell(v) for v in row) for row in rows]
    return "\n".join(lines) + "\n"


# Where Arrow's float-to-text cast lays out its shortest round-trip digits as ``repr`` does: plain positional
# notation for 1e-4 <= |x| < 1e10 (repr's own range is 1e-4 <= |x| < 1e16), where the value is not a whole number
# (Arrow writes ``3``, repr ``3.0``). Every other value (whole numbers, zeros, smaller or larger ones, nan, inf)
# is written by repr itself. tests/test_outputs_csv.py holds Arrow to repr over every magnitude.
_ARROW_REPR_RANGE = 1e-4, 1e10


def float_table_csv(header, table) -> str:
    """A CSV file's text for an all-float 2-D table (the time series): as :func:`csv_text` gives for floats
    (``repr``, NaN as ``nan``), the cells formatted in bulk: Arrow's cast of doubles to text (the shortest
    round-trip digits, as ``repr``'s) and its CSV writer, ``repr`` for the values outside
    :data:`_ARROW_REPR_RANGE`."""
    table = np.asarray(table, float)
    head = ",".join(header) + "\n"
    if table.size == 0:
        return head + "\n" * len(table)       # rows of no cells
    import pyarrow as pa                     # noqa: PLC0415  (only where a table is written)
    import pyarrow.compute as pc             # noqa: PLC0415
    import pyarrow.csv as pa_csv             # noqa: PLC0415

    n_rows, n_cols = table.shape
    flat = np.ascontiguousarray(table.T).reshape(-1)      # column after column
    mag = np.abs(flat)
    lo, hi = _ARROW_REPR_RANGE
    with np.errstate(invalid="ignore"):                   # a signalling NaN: by repr
        by_repr = ~((mag >= lo) & (mag < hi) & (flat != np.trunc(flat)))
    text = pc.cast(pa.array(flat), pa.large_string())
    if by_repr.any():
        text = pc.replace_with_mask(text, pa.array(by_repr),
                                    pa.array(list(map(repr, flat[by_repr].tolist())), pa.large_string()))
    cols = pa.table([text.slice(j * n_rows, n_rows) for j in range(n_cols)], names=[str(j) for j in range(n_cols)])
    sink = pa.BufferOutputStream()
    pa_csv.write_csv(cols, sink, pa_csv.WriteOptions(include_header=False, quoting_style="none"))
    return head + sink.getvalue().to_pybytes().decode("ascii")


def number_cell(v, fmt: str = ".3g") -> str:
    """A number for a human table: ``format(v, fmt)``, or ``-`` when undefined (None/NaN, e.g. never settled)."""
    if v is None or (isinstance(v, (float, np.floating)) and math.isnan(v)):
        return "-"
    return format(v, fmt)


def toml_value(v) -> str:
    """``v`` as a one-line TOML value (floats at full precision: ``repr`` is valid TOML, inf and nan too)."""
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, (int, np.integer)):
        return str(int(v))
    if isinstance(v, (float, np.floating)):
        return repr(float(v))
    if isinstance(v, str):     # a TOML basic string: JSON's escapes, plus DEL, which TOML forbids raw
        return json.dumps(v, ensure_ascii=False).replace("\x7f", "\\u007f")
    if isinstance(v, dict):
        items = (f"{k if re.fullmatch(r'[A-Za-z0-9_-]+', str(k)) else toml_value(str(k))} = {toml_value(x)}"
                 for k, x in v.items())
        return "{" + ", ".join(items) + "}"
    if isinstance(v, (list, tuple, np.ndarray)):
        return "[" + ", ".join(toml_value(x) for x in v) + "]"
    raise TypeError(f"no TOML value for {type(v).__name__}")
