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

numba is imported (and its cache directory set) by :func:`numba_module`, when the first kernel is declared
(:func:`jit`), not by this module: a module that only declares equations (:func:`jitable`, the parameters) or
a command that runs nothing compiled does not import numba nor hash the sources. The first call of a kernel in
a process compiles it, or loads it from the cache: :func:`compile_seconds` counts that time (a run leaves it out
of its speed), :func:`load` does it ahead of a call, and :func:`compile_notice` / :func:`announce_compile` say
on stderr, in one line, when numba compiles.
"""
from __future__ import annotations

import hashlib
import os
import sys
import threading
import time
from contextlib import contextmanager
from pathlib import Path

import numpy as np

from mecanum_twin.io.files import user_cache
from mecanum_twin.io.errors import PROG

# Intel's SVML (numba uses it when the icc_rt package is installed) vectorizes sin/cos with other bits than the
# C library's that numpy calls: off, so the kernels give numpy's numbers (too late if numba is already imported).
os.environ.setdefault("NUMBA_DISABLE_INTEL_SVML", "1")

# How long a first run compiles where numba's cache has nothing, as said before it starts [s]: a method's chunk
# loop with the metrics' kernel (COMPILE_S), the replay's steps (REPLAY_COMPILE_S). Measured by
# `python -m benchmarks startup --cold` (docs/performance.md); measure again after a change of the kernels.
COMPILE_S = 20
REPLAY_COMPILE_S = 11


def cache_dir() -> Path:
    """Where the compiled kernels are kept: ``$XDG_CACHE_HOME`` (else ``~/.cache``) /
    ``mecanum-twin/numba/<hash>``, the hash of every ``.py`` file of the package (names and bytes, read when
    numba is first needed in a process), so any edit of the sources compiles afresh. Older directories are not
    removed (delete them at will)."""
    root = Path(__file__).resolve().parent
    h = hashlib.sha256()
    for f in sorted(root.rglob("*.py")):
        h.update(f.relative_to(root).as_posix().encode())
        h.update(f.read_bytes())
    return user_cache() / "numba" / h.hexdigest()[:16]


_OPTIONS = dict(cache=True, fastmath=False, error_model="numpy", nogil=True)

COMPILED_ENV = "MECANUM_TWIN_COMPILED"   # "0": the loops (closed loop, replay) keep to their Python path

_numba = None                 # numba, once numba_module() has imported and configured it
_numba_lock = threading.RLock()
_JITABLE: list = []           # equations marked by jitable() before numba was imported: registered then


def numba_module():
    """numba, imported on first need and configured once: its cache directory :func:`cache_dir` (unless the
    user set ``NUMBA_CACHE_DIR``: the user's choice wins; this sets numba's own config, which a user's own cached
    numba functions in this process share), the equations :func:`jitable` marked so far registered, and the
    compile clock (:func:`compile_seconds`) listening."""
    global _numba
    if _numba is not None:
        return _numba
    with _numba_lock:
        if _numba is None:
            import numba  # noqa: PLC0415  (here, not at import: see the module's docstring)
            from numba.core import event  # noqa: PLC0415  (numba's documented event API)

            if not os.environ.get("NUMBA_CACHE_DIR"):
                numba.config.CACHE_DIR = str(cache_dir())
            for fn in _JITABLE:
                _register(numba, fn)
            event.register("numba:compile", _compile_listener(event.Listener))
            _numba = numba
    return _numba


def enabled() -> bool:
    """Whether the loops may run their compiled paths (not where ``MECANUM_TWIN_COMPILED=0``; read per run, so
    a test or a benchmark may switch it)."""
    return os.environ.get(COMPILED_ENV, "1") != "0"


def jit(fn=None, **options):
    """``numba.njit`` with the project's options (above); ``@jit`` or ``@jit(inline="always")``."""
    if fn is None:
        return lambda f: numba_module().njit(f, **_OPTIONS, **options)
    return numba_module().njit(fn, **_OPTIONS, **options)


def _register(numba, fn) -> None:
    from numba.extending import register_jitable  # noqa: PLC0415  (numba is imported by now)

    register_jitable(fastmath=_OPTIONS["fastmath"], error_model=_OPTIONS["error_model"])(fn)


def jitable(fn):
    """An equation's function, kept plain Python for numpy callers and compiled (``fastmath`` off, numpy's
    error model: the options above) where a kernel calls it (registered with numba once numba is imported)."""
    with _numba_lock:
        if _numba is None:
            _JITABLE.append(fn)
        else:
            _register(_numba, fn)
    return fn


_F8 = np.dtype(float)


def rows(x, shape: tuple, _nd=np.ndarray, _f8=_F8) -> np.ndarray:
    """``x`` as a C-contiguous float64 array of ``shape``, the kernels' layout (no copy when it already is:
    the check runs on every call of a block, hence the bound names)."""
    if type(x) is _nd and x.shape == shape and x.dtype is _f8 and x.flags.c_contiguous:
        return x
    return np.ascontiguousarray(np.broadcast_to(np.asarray(x, dtype=float), shape))


# ------------------------------------------------------------------ the first call's time: compiling, loading
class _Clock:
    """The seconds during which some thread of the process compiled a kernel or loaded one from the cache
    (numba compiles under one process-wide lock, so these spans do not overlap but for a load's wait)."""

    def __init__(self):
        self.lock = threading.Lock()
        self.busy, self.since, self.total = 0, 0.0, 0.0

    def enter(self) -> None:
        with self.lock:
            if self.busy == 0:
                self.since = time.perf_counter()
            self.busy += 1

    def leave(self) -> None:
        with self.lock:
            self.busy -= 1
            if self.busy == 0:
                self.total += time.perf_counter() - self.since

    def seconds(self) -> float:
        with self.lock:
            return self.total + (time.perf_counter() - self.since if self.busy else 0.0)


_CLOCK = _Clock()
_THREAD = threading.local()     # per thread: .depth (numba compiles nest), .notice (a _Notice listening)


def compile_seconds() -> float:
    """Seconds this process has spent so far compiling kernels, or loading them from numba's cache ahead of a
    call (:func:`load`): a run's share is the difference across it (:class:`mecanum_twin.sim.loop.ClosedLoop`
    leaves it out of its wall time and real-time factor)."""
    return _CLOCK.seconds()


@contextmanager
def _timed():
    _CLOCK.enter()
    try:
        yield
    finally:
        _CLOCK.leave()


def _compile_listener(base):
    """numba's ``numba:compile`` events (one per function compiled, nested as the compiles nest): the clock, and
    the notice of the thread that compiles."""

    class Compiles(base):
        def on_start(self, event):
            _CLOCK.enter()
            depth = getattr(_THREAD, "depth", 0)
            _THREAD.depth = depth + 1
            notice = getattr(_THREAD, "notice", None)
            if notice is not None and depth == 0:
                notice.started()

        def on_end(self, event):
            _CLOCK.leave()
            _THREAD.depth -= 1
            notice = getattr(_THREAD, "notice", None)
            if notice is not None and _THREAD.depth == 0 and notice.once:
                notice.finish()

    return Compiles()


class _Notice:
    """One line on stderr while this thread compiles: said when numba starts compiling (its cache had nothing:
    the first run on a machine, or after an edit of the package), ended with the time it took. Only the thread
    that compiles hears numba's events: the parts of a batch on several threads, waiting for it, say nothing."""

    def __init__(self, what: str, about_s: float | None, once: bool, fn=None):
        self.what, self.about_s, self.once, self.fn = what, about_s, once, fn
        self.t0 = None              # compile_seconds() when said; None: not said

    def started(self) -> None:
        if self.t0 is not None:
            return
        if self.fn is not None and getattr(self.fn, "signatures", None):   # its first call is over: stale
            _THREAD.notice = None
            return
        self.t0 = compile_seconds()
        about = f": about {self.about_s:g} s" if self.about_s else ""
        print(f"{PROG}: compiling {self.what} (numba's cache has none{about}, once per machine) ...", end="",
              file=sys.stderr, flush=True)

    def finish(self) -> None:
        if _THREAD.__dict__.get("notice") is self:
            _THREAD.notice = None
        if self.t0 is not None:
            print(f" compiled in {compile_seconds() - self.t0:.1f} s", file=sys.stderr, flush=True)
            self.t0 = None


@contextmanager
def compile_notice(what: str, about_s: float | None = COMPILE_S):
    """Within the block, a compile in this thread is said in one line, ``compiling <what> (... about <about_s>
    s ...) ... compiled in X s``, ended when the block ends (nothing when nothing compiles, as when every
    kernel comes from the cache)."""
    if _numba is None or os.environ.get("NUMBA_DISABLE_JIT") == "1":
        yield
        return
    outer = getattr(_THREAD, "notice", None)
    notice = _THREAD.notice = _Notice(what, about_s, once=False)
    try:
        yield
    finally:
        notice.finish()
        _THREAD.notice = outer


def announce_compile(fn, what: str, about_s: float | None = COMPILE_S) -> None:
    """Before ``fn``'s first call in this process: if that call compiles (numba's cache has nothing for it),
    the one line of :func:`compile_notice`, said as the compile starts and ended when it ends. Nothing once
    ``fn`` is compiled (or loaded) in this process, nor for a function that is not numba's (a test's wrapper)."""
    if not getattr(fn, "signatures", True) and os.environ.get("NUMBA_DISABLE_JIT") != "1":
        _THREAD.notice = _Notice(what, about_s, once=True, fn=fn)


def load(fn, args: tuple) -> None:
    """Compile ``fn`` (a numba function) for ``args``, or load it from numba's cache, ahead of its first call
    with them, on the compile clock (:func:`compile_seconds`); nothing where it is ready for them already."""
    if not hasattr(fn, "compile") or not hasattr(fn, "signatures"):
        return
    typeof = numba_module().typeof
    sig = tuple(typeof(a) for a in args)
    if sig in fn.signatures:
        return
    with _timed():
        fn.compile(sig)


if "numba" in sys.modules:     # imported already (by the user): configured now, for the user's functions too
    numba_module()
