"""What machine a figure was measured on (benchmarks and reports print it beside their numbers)."""
from __future__ import annotations

import importlib.metadata
import os
import platform


def cpu_name() -> str:
    """The CPU's model name from /proc/cpuinfo, else what ``platform`` knows."""
    try:
        with open("/proc/cpuinfo") as f:
            return next(line.split(":", 1)[1].strip() for line in f if line.startswith("model name"))
    except (OSError, StopIteration):
        return platform.processor() or platform.machine() or "unknown CPU"


def usable_cpus() -> int:
    """The CPUs this process may run on (its affinity mask where the OS has one): the default thread count of a
    batch (:mod:`mecanum_twin.sim.threads`) and of the twin's MuJoCo pool."""
    return len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else (os.cpu_count() or 1)


def numpy_simd() -> str:
    """The highest of numpy's dispatch targets this CPU runs (``X86_V3``, ``X86_V4``, ...): on an AVX-512 CPU
    numpy evaluates some float64 functions with its own kernels, so results differ between CPU families in the
    last bits (docs/outputs.md, "The same numbers on another machine")."""
    try:
        from numpy._core import _multiarray_umath as um    # noqa: PLC0415  (private, but what show_runtime reads)
    except ImportError:
        return "unknown"
    found = [t for t in getattr(um, "__cpu_dispatch__", ()) if um.__cpu_features__.get(t)]
    return found[-1] if found else ",".join(getattr(um, "__cpu_baseline__", ())) or "baseline"


def libc() -> str:
    name, version = platform.libc_ver()
    return f"{name} {version}".strip() or "unknown"


def mujoco_c() -> str | None:
    """The MuJoCo C library's version (``mj_versionString``; the twin's numbers depend on it), None where the
    ``mujoco`` package is not installed (imported only here, and only if installed)."""
    import importlib.util

    if importlib.util.find_spec("mujoco") is None:
        return None
    import mujoco

    return mujoco.mj_versionString()


def machine_info() -> dict:
    """The machine record (JSON records carry it beside measured figures): the CPU family, numpy's SIMD level,
    the C library and MuJoCo's C library are what make two machines' results comparable bit for bit."""
    return {"cpu": cpu_name(), "cores": os.cpu_count(), "numpy_simd": numpy_simd(), "libc": libc(),
            "mujoco_c": mujoco_c(), "system": platform.system(), "arch": platform.machine(),
            "python": platform.python_version()}


def machine() -> str:
    """:func:`machine_info` on one line (reports print it beside their measured figures)."""
    m = machine_info()
    mujoco = f"MuJoCo {m['mujoco_c']}, " if m["mujoco_c"] else ""
    return (f"{m['cpu']}, {m['cores']} cores, numpy SIMD {m['numpy_simd']}, {m['libc']}, {mujoco}{m['system']}, "
            f"Python {m['python']}")


def versions(extra: tuple[str, ...] = ()) -> dict[str, str | None]:
    """The versions the numbers depend on (the twin's on MuJoCo's); None for a package not installed."""
    out: dict[str, str | None] = {"python": platform.python_version()}
    for dist in ("mecanum-twin", "numpy", "scipy", "mujoco", *extra):
        try:
            out[dist] = importlib.metadata.version(dist)
        except importlib.metadata.PackageNotFoundError:
            out[dist] = None
    return out
