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


def machine() -> str:
    """One line: CPU, cores, system, Python (beside every measured figure)."""
    return f"{cpu_name()}, {os.cpu_count()} cores, {platform.system()}, Python {platform.python_version()}"


def machine_info() -> dict:
    """The same as fields (for JSON records)."""
    return {"cpu": cpu_name(), "cores": os.cpu_count(), "system": platform.system(), "arch": platform.machine(),
            "python": platform.python_version()}


def versions(extra: tuple[str, ...] = ()) -> dict[str, str | None]:
    """The versions the numbers depend on (the twin's on MuJoCo's); None for a package not installed."""
    out: dict[str, str | None] = {"python": platform.python_version()}
    for dist in ("mecanum-twin", "numpy", "scipy", "mujoco", *extra):
        try:
            out[dist] = importlib.metadata.version(dist)
        except importlib.metadata.PackageNotFoundError:
            out[dist] = None
    return out
