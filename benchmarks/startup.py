"""Start-up as whole processes: ``mecanum-twin --help``, ``import mecanum_twin.cli.main``, a warm ``run circle``
and a warm ``compare circle``; with ``cold``, a cold ``run circle`` and ``compare circle`` (numba's and every
other cache empty: a fresh ``NUMBA_CACHE_DIR`` and ``XDG_CACHE_HOME``), as after ``pip install .``.

Each is a new Python process started from this one (the installed ``mecanum-twin`` script beside this Python
where there is one, else ``python -m mecanum_twin.cli.main``), its wall time from start to exit, best of
``repeats`` (the warm ones after one untimed run that fills the caches; a cold one runs once: its first run is
the figure). The processes run in a temporary directory, writing their outputs there.
"""
from __future__ import annotations

import os
import subprocess
import sys
import tempfile
from pathlib import Path

from benchmarks.report import ROOT
from benchmarks.timer import best_of

TARGETS = {"help": 0.3, "import": None, "run": 1.0, "compare": 3.0, "cold run": 15.0, "cold compare": 30.0}
QUICK = {"repeats": 1}


def _cli() -> list[str]:
    script = Path(sys.executable).with_name("mecanum-twin")
    return [str(script)] if script.exists() else [sys.executable, "-m", "mecanum_twin.cli.main"]


def _env(**extra) -> dict:
    env = {**os.environ, **extra}
    env["PYTHONPATH"] = os.pathsep.join(p for p in (str(ROOT), os.environ.get("PYTHONPATH", "")) if p)
    return env


def _process(argv: list[str], cwd: str, env: dict) -> None:
    done = subprocess.run(argv, cwd=cwd, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    if done.returncode != 0:
        raise SystemExit(f"{' '.join(argv)}: exit {done.returncode}: {done.stderr.strip()[-300:]}")


def run(rep, repeats: int = 3, cold: bool = False) -> int:
    cli = _cli()
    rep.setting(f"whole processes ({' '.join(Path(a).name for a in cli)}), best of {repeats}"
                + ("; cold runs with empty caches" if cold else ""))
    with tempfile.TemporaryDirectory(prefix="startup-") as tmp:
        env = _env()
        cases = {"help": (cli + ["--help"], "mecanum-twin --help"),
                 "import": ([sys.executable, "-c", "import mecanum_twin.cli.main"], "import mecanum_twin.cli.main"),
                 "run": (cli + ["run", "circle", "--quiet", "--out", f"{tmp}/run"], "warm run circle"),
                 "compare": (cli + ["compare", "circle", "--quiet", "--out", f"{tmp}/compare"], "warm compare circle")}
        for key, (argv, label) in cases.items():
            if key in ("run", "compare"):
                _process(argv, tmp, env)              # fills numba's cache for this command's methods
            s = best_of(lambda argv=argv: _process(argv, tmp, env), repeats).s
            t = TARGETS[key]
            rep.figure(key, label, s, "s", ("<=", t) if t else None, ".2f")
        if cold:
            for key, argv in (("cold run", cli + ["run", "circle", "--quiet", "--out", f"{tmp}/cold-run"]),
                              ("cold compare", cli + ["compare", "circle", "--quiet", "--out", f"{tmp}/cold-cmp"])):
                with tempfile.TemporaryDirectory(prefix="cold-cache-") as cache:
                    cold_env = _env(NUMBA_CACHE_DIR=f"{cache}/numba", XDG_CACHE_HOME=f"{cache}/xdg")
                    s = best_of(lambda argv=argv, e=cold_env: _process(argv, tmp, e), 1).s
                rep.figure(key, f"{key} circle (empty caches)", s, "s", ("<=", TARGETS[key]), ".1f")
    return 0
