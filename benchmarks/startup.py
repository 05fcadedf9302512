"""Start-up as whole processes: ``mecanum-twin --help``, ``import mecanum_twin.cli.main``, a warm ``run circle``
and a warm ``compare circle``; with ``cold``, a cold ``run circle`` and ``compare circle`` (numba's and every
other cache empty: a fresh ``NUMBA_CACHE_DIR`` and ``XDG_CACHE_HOME``), as after ``pip install .``.

Each is a new Python process started from this one (the installed ``mecanum-twin`` script beside this Python
where there is one, else ``python -m mecanum_twin.cli.main``), its wall time from start to exit, best of
``repeats`` (the warm ones after one untimed run that fills the caches; a cold one runs once: its first run is
the figure). The processes run in a temporary directory, writing their outputs there.

``before COMMIT``: the same commands of that commit of this repository too (its tree exported by ``git archive``
into a temporary directory), each pair alternated round by round (:func:`benchmarks.timer.compare`), both as
``python -m`` of the commit's own CLI module, so the two figures of a row come from one run on one machine.
"""
from __future__ import annotations

import os
import subprocess
import sys
import tempfile
from contextlib import ExitStack
from pathlib import Path

from benchmarks.report import ROOT
from benchmarks.timer import best_of, compare

TARGETS = {"help": 0.3, "import": None, "run": 1.0, "compare": 3.0, "cold run": 15.0, "cold compare": 30.0}
QUICK = {"repeats": 1}


def _cli(root: Path, module: bool) -> list[str]:
    """The command line of ``root``'s CLI: the installed script (this checkout only) or ``python -m``."""
    script = Path(sys.executable).with_name("mecanum-twin")
    if script.exists() and not module:
        return [str(script)]
    new = (root / "mecanum_twin" / "cli" / "main.py").exists()
    return [sys.executable, "-m", "mecanum_twin.cli.main" if new else "mecanum_twin.cli"]


def _env(root: Path, **extra) -> dict:
    env = {**os.environ, **extra}
    env["PYTHONPATH"] = os.pathsep.join(p for p in (str(root), os.environ.get("PYTHONPATH", "")) if p)
    return env


def _process(argv: list[str], cwd: str, env: dict) -> None:
    done = subprocess.run(argv, cwd=cwd, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    if done.returncode != 0:
        raise SystemExit(f"{' '.join(argv)}: exit {done.returncode}: {done.stderr.strip()[-300:]}")


def _export(commit: str, into: str) -> Path:
    """``commit``'s tree (this repository's) under ``into``."""
    archive = subprocess.run(["git", "-C", str(ROOT), "archive", commit], capture_output=True)
    if archive.returncode != 0:
        raise SystemExit(f"--before {commit}: not a commit of {ROOT}: {archive.stderr.decode().strip()}")
    subprocess.run(["tar", "-x", "-C", into], input=archive.stdout, check=True)
    return Path(into)


def _cases(cli: list[str], cli_module: str, out: str) -> dict[str, list[str]]:
    return {"help": cli + ["--help"],
            "import": [sys.executable, "-c", f"import {cli_module}"],
            "run": cli + ["run", "circle", "--quiet", "--out", f"{out}/run"],
            "compare": cli + ["compare", "circle", "--quiet", "--out", f"{out}/compare"]}


def run(rep, repeats: int = 3, cold: bool = False, before: str = "") -> int:
    with ExitStack() as stack:
        tmp = stack.enter_context(tempfile.TemporaryDirectory(prefix="startup-"))
        trees = {"": ROOT}
        if before:
            trees["before"] = _export(before, stack.enter_context(tempfile.TemporaryDirectory(prefix="before-")))
        clis = {k: _cli(root, module=bool(before)) for k, root in trees.items()}
        rep.setting(f"whole processes ({' '.join(Path(a).name for a in clis[''])}), best of {repeats}"
                    + (f"; beside commit {before}, alternated" if before else "")
                    + ("; cold runs with empty caches" if cold else ""))
        cases = {k: _cases(cli, cli[-1] if cli[1:2] == ["-m"] else "mecanum_twin.cli.main", f"{tmp}/{k or 'now'}")
                 for k, cli in clis.items()}
        labels = {"help": "mecanum-twin --help", "import": "import of the CLI module", "run": "warm run circle",
                  "compare": "warm compare circle"}
        for key, label in labels.items():
            calls = {k: (lambda argv=cases[k][key], e=_env(trees[k]): _process(argv, tmp, e)) for k in trees}
            if key in ("run", "compare"):
                for fn in calls.values():
                    fn()                              # fills numba's cache for this command's methods
            t = TARGETS[key]
            if before:
                now, old, ratio = compare(calls[""], calls["before"], repeats)
                rep.figure(f"{key} before", f"{label} at {before}", old.s, "s", None, ".2f")
                rep.figure(key, label, now.s, "s", ("<=", t) if t else None, ".2f", note=f"{ratio:.2f}x {before}'s")
            else:
                rep.figure(key, label, best_of(calls[""], repeats).s, "s", ("<=", t) if t else None, ".2f")
        if cold:
            for key in ("run", "compare"):
                for k, root in trees.items():
                    with tempfile.TemporaryDirectory(prefix="cold-cache-") as cache:
                        env = _env(root, NUMBA_CACHE_DIR=f"{cache}/numba", XDG_CACHE_HOME=f"{cache}/xdg")
                        argv = cases[k][key][:-1] + [f"{tmp}/cold-{k or 'now'}-{key}"]
                        s = best_of(lambda argv=argv, e=env: _process(argv, tmp, e), 1).s
                    name = f"cold {key}"
                    if k:
                        rep.figure(f"{name} before", f"{name} circle (empty caches) at {before}", s, "s", None, ".1f")
                    else:
                        rep.figure(name, f"{name} circle (empty caches)", s, "s", ("<=", TARGETS[name]), ".1f")
    return 0
