"""The one machine record beside every figure: CPU, cores, Python, numpy and its SIMD level, numba, MuJoCo and
its C library, the C library of the system, the date."""
from __future__ import annotations

import datetime
import os

from mecanum_twin.io.machine import machine_info, usable_cpus, versions


def record() -> dict:
    """The fields of :func:`mecanum_twin.io.machine.machine_info`, the usable cores, the versions the figures
    depend on, MuJoCo's C library version and the date (UTC)."""
    import mujoco   # noqa: PLC0415  (the record names the engine the twin's figures ran on)

    v = versions(("numba",))
    out = {**machine_info(), "cores_usable": usable_cpus(), "numpy": v["numpy"], "numba": v["numba"],
           "scipy": v["scipy"], "mujoco": v["mujoco"], "mujoco_c": mujoco.mj_versionString(),
           "date": datetime.datetime.now(datetime.timezone.utc).date().isoformat()}
    return out


def load() -> float:
    """The 1-minute load average (NaN where the OS has none): printed, never written to the docs."""
    return os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")


def line(rec: dict) -> str:
    return (f"{rec['cpu']}, {rec['cores']} cores ({rec['cores_usable']} usable), {rec['system']} {rec['arch']}, "
            f"{rec['libc']}; Python {rec['python']}, numpy {rec['numpy']} (SIMD {rec['numpy_simd']}), numba "
            f"{rec['numba']}, MuJoCo {rec['mujoco']} (C library {rec['mujoco_c']}); {rec['date']}")
