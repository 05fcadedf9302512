"""Compiled per-step arithmetic of the built-in blocks (numba), written once: the block classes call these
functions on the Python loop, and the compiled chunk loop calls the same ones (issue 19).

:func:`jit` is the one decorator every kernel uses, so the compile options are declared in one place:

* ``fastmath=False``: keep IEEE order of operations, so a kernel gives the bits of numpy's element-wise
  arithmetic (numpy and numba both call the C library's sin, cos, exp and pow on this machine's CPU).
* ``error_model="numpy"``: a division by zero gives inf/nan as in numpy (a diverging run is detected by the
  loop and stopped) rather than raising ``ZeroDivisionError``.
* ``cache=True``: compiled once per machine and kept on disk, in :func:`cache_dir` (a user directory named
  by a hash of the package's sources) unless ``NUMBA_CACHE_DIR`` is set: numba by itself writes next to the
  sources and notices a change of a kernel's own file only, not of a function it calls from another file
  (``params.drift``): a stale kernel would run silently. A writable user directory also serves an installed
  wheel in a read-only site-packages, and every process of a pool or a Ray node on the machine shares it.
* ``nogil=True``: the twin's threads and a user's own threads may run kernels side by side.

:func:`jitable` marks an equation's function (numpy-generic, one per equation): numpy code calls it on arrays
as plain Python, and a kernel that calls it compiles it along, with the same arithmetic options. The built-in
blocks' kernels and their calling convention: :mod:`mecanum_twin.blocks.kernels`.
"""
from __future__ import annotations

import hashlib
import os
import sys
from pathlib import Path

import numpy as np

# Intel's SVML (numba uses it when the icc_rt package is installed) vectorizes sin/cos with other bits than the
# C library's that numpy calls: off, so the kernels give numpy's numbers (too late if numba is already imported).
os.environ.setdefault("NUMBA_DISABLE_INTEL_SVML", "1")

import numba  # noqa: E402
from numba.extending import register_jitable  # noqa: E402


def cache_dir() -> Path:
    """Where the compiled kernels are kept: ``$XDG_CACHE_HOME`` (else ``~/.cache``) /
    ``mecanum-twin/numba/<hash>``, the hash of every ``.py`` file of the package (names and bytes: about 7 ms here, once per process),
    so any edit of the sources compiles afresh. Older directories are not removed (delete them at will)."""
    root = Path(__file__).resolve().parent
    h = hashlib.sha256()
    for f in sorted(root.rglob("*.py")):
        h.update(f.relative_to(root).as_posix().encode())
        h.update(f.read_bytes())
    base = Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache")
    return base / "mecanum-twin" / "numba" / h.hexdigest()[:16]


if not os.environ.get("NUMBA_CACHE_DIR"):       # the user's choice wins; this sets numba's own config, which
    numba.config.CACHE_DIR = str(cache_dir())   # a user's own cached numba functions in this process share

_OPTIONS = dict(cache=True, fastmath=False, error_model="numpy", nogil=True)

COMPILED_ENV = "MECANUM_TWIN_COMPILED"   # "0": the loops (closed loop, replay) keep to their Python path


def enabled() -> bool:
    """Whether the loops may run their compiled paths (not where ``MECANUM_TWIN_COMPILED=0``; read per run, so
    a test or a benchmark may switch it)."""
    return os.environ.get(COMPILED_ENV, "1") != "0"


def jit(fn=None, **options):
    """``numba.njit`` with the project's options (above); ``@jit`` or ``@jit(inline="always")``."""
    if fn is None:
        return lambda f: numba.njit(f, **_OPTIONS, **options)
    return numba.njit(fn, **_OPTIONS, **options)


def jitable(fn):
    """An equation's function, kept plain Python for numpy callers and compiled (``fastmath`` off, numpy's
    error model: the options above) where a kernel calls it."""
    return register_jitable(fastmath=_OPTIONS["fastmath"], error_model=_OPTIONS["error_model"])(fn)


_F8 = np.dtype(float)


def rows(x, shape: tuple, _nd=np.ndarray, _f8=_F8) -> np.ndarray:
    """``x`` as a C-contiguous float64 array of ``shape``, the kernels' layout (no copy when it already is:
    the check runs on every call of a block, hence the bound names)."""
    if type(x) is _nd and x.shape == shape and x.dtype is _f8 and x.flags.c_contiguous:
        return x
    return np.ascontiguousarray(np.broadcast_to(np.asarray(x, dtype=float), shape))


_ANNOUNCED: set = set()


def announce_compile(fn, what: str) -> None:
    """One line on stderr before ``fn``'s first call in this process when the cache has nothing for it (the first
    run on a machine, or after an edit of the package): it compiles for a while. Nothing once it is compiled
    (or loaded) in this process."""
    if getattr(fn, "signatures", True) or fn in _ANNOUNCED:   # compiled in this process (or not a numba
        return                                                 # function: a test's wrapper), or said already
    _ANNOUNCED.add(fn)                                         # (the parts of a batch on several threads)
    try:
        cached = bool(fn._cache._cache_file._load_index())    # numba's index for this file's current stamp
    except Exception:  # noqa: BLE001 (numba internals moved: say nothing rather than fail a run)
        return
    if not cached and os.environ.get("NUMBA_DISABLE_JIT") != "1":
        print(f"mecanum-twin: compiling {what} (numba's cache is empty; once per machine)",
              file=sys.stderr, flush=True)
