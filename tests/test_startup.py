"""Start-up and first runs: what a command imports, and the compile kept out of a run's speed.

The list of commands imports neither numpy, numba nor MuJoCo; ``import mecanum_twin`` imports its public names
only when they are used; a run's first call of its compiled loop (a compile, or a load from numba's cache) is
timed apart from its steps and said in one line; the progress bar's time left starts after it.
"""
from __future__ import annotations

import io
import os
import re
import subprocess
import sys
import time

import pytest

from mecanum_twin.io.progress import ProgressBar

HEAVY = ("numpy", "numba", "mujoco", "scipy")


def _imported_after(code: str) -> list[str]:
    """The heavy packages in ``sys.modules`` after ``code`` ran in a fresh interpreter."""
    probe = f"import sys\n{code}\nprint(sorted(m for m in {HEAVY!r} if m in sys.modules))"
    out = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True, check=True).stdout
    return eval(out.strip().splitlines()[-1])     # noqa: S307  (our own print of a list of names)


def test_the_list_of_commands_imports_neither_numpy_numba_nor_mujoco():
    code = ("from mecanum_twin.cli.main import COMMANDS, main\n"
            "import contextlib, io\n"
            "buf = io.StringIO()\n"
            "with contextlib.redirect_stdout(buf):\n"
            "    assert main(['--help']) == 0\n"
            "assert all(name in buf.getvalue() for name in COMMANDS)")
    assert _imported_after(code) == []


def test_import_mecanum_twin_imports_no_numba_and_its_names_on_use():
    assert _imported_after("import mecanum_twin") == []
    assert "numba" not in _imported_after("from mecanum_twin.model.params import Params; Params()")
    import mecanum_twin
    from mecanum_twin.sim.simulate import simulate

    assert mecanum_twin.simulate is simulate
    for name in mecanum_twin.__all__:
        assert getattr(mecanum_twin, name) is not None, name
    with pytest.raises(AttributeError, match="no attribute 'nothing'"):
        mecanum_twin.nothing  # noqa: B018


def test_a_command_s_own_parser_is_built_when_it_is_asked_for(capsys):
    from mecanum_twin.cli.main import main

    assert main(["run", "--help"]) == 0
    assert "--method" in capsys.readouterr().out
    assert main(["nosuch"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "invalid choice: 'nosuch'" in err and "compare" in err


def test_the_real_time_factor_leaves_out_the_first_call_s_compile(monkeypatch, capsys):
    """A compile of a known length (numba's compile event around a sleep, as a real compile of the chunk loop
    sends it) in the run's first call: counted in ``compile_s``, said in one line, out of the run's speed."""
    from numba.core import event

    from mecanum_twin import compiled
    from mecanum_twin.sim.scenario import load_scenario
    from mecanum_twin.sim.simulate import simulate

    real_load, SLEEP = compiled.load, 0.5
    loaded = []

    def slow_load(fn, args):
        real_load(fn, args)
        loaded.append((fn, len(fn.signatures)))
        with event.trigger_event("numba:compile", data={"dispatcher": fn, "args": (), "return_type": None}):
            time.sleep(SLEEP)

    monkeypatch.setattr(compiled, "load", slow_load)
    sc = load_scenario("circle", ["duration=2"])
    t0 = time.perf_counter()
    res = simulate(sc)
    outside = time.perf_counter() - t0
    m = res.metrics
    assert loaded and res.compile_s >= SLEEP
    assert m["wall_time_s"] == res.wall_time_s <= outside - SLEEP
    assert m["realtime_factor"] == m["sim_time_s"] / m["wall_time_s"]
    lines = capsys.readouterr().err.splitlines()
    said = [line for line in lines if "compiling" in line]
    assert len(said) == 1 and "compiling the chunk loop for rstsm-hgo on the ideal plant" in said[0]
    assert re.search(r"\.\.\. compiled in \d+\.\d s$", said[0]) and float(said[0].split()[-2]) >= SLEEP - 0.05

    # the load ahead of the first call gave the call's own signature: the calls added none (the entry holds one
    # version per controller and observer, the other methods' from earlier runs in this process)
    fn, after_load = loaded[0]
    assert len(fn.signatures) == after_load
    monkeypatch.setattr(compiled, "load", real_load)
    again = simulate(sc)
    assert again.compile_s < SLEEP and "compiling" not in capsys.readouterr().err


NOTICE = """
import sys
sys.path.insert(0, sys.argv[1])
from mecanum_twin import compiled
import probe
with compiled.compile_notice("the probe's kernels", about_s=3):
    probe.f(1.0)
    probe.g(1.0)
"""


def test_a_cold_compile_is_said_in_one_line_with_its_estimate_and_its_time(tmp_path):
    """Two kernels compiled in one notice's block: one line, the estimate before, the time after; a later
    process that reads the cache says nothing."""
    (tmp_path / "probe.py").write_text("from mecanum_twin.compiled import jit\n\n\n@jit\ndef f(x):\n"
                                       "    return x + 1.0\n\n\n@jit\ndef g(x):\n    return x * 2.0\n")
    env = {**os.environ, "NUMBA_CACHE_DIR": str(tmp_path / "cache"), "PYTHONPATH": os.pathsep.join(
        [str(tmp_path), os.environ.get("PYTHONPATH", "")])}
    runs = [subprocess.run([sys.executable, "-c", NOTICE, str(tmp_path)], env=env, capture_output=True,
                           text=True, check=True).stderr for _ in range(2)]
    assert runs[0].count("\n") == 1
    assert re.fullmatch(r"mecanum-twin: compiling the probe's kernels \(numba's cache has none: about 3 s, once per "
                        r"machine\) \.\.\. compiled in \d+\.\d s\n", runs[0]), runs[0]
    assert runs[1] == ""


class _Clock:
    def __init__(self):
        self.t = 0.0

    def __call__(self):
        return self.t


def test_the_time_left_is_paced_from_the_first_report_not_from_the_compile_before_it():
    """A run whose first chunk compiled for 30 s, then 100 steps in 10 ms: 4 s of steps in all, so never more
    than 4 s left (counting the compile as progress would say 270 s left at 10 %)."""
    clock, buf = _Clock(), io.StringIO()
    bar = ProgressBar("run", stream=buf, clock=clock, tty=False)
    n = 40_000
    for k in range(100, n + 1, 100):
        clock.t = 30.0 + (k - 100) * 1e-4
        bar(k, n)
    lefts = re.findall(r"([\d.]+) s left", buf.getvalue())
    assert len(lefts) >= 9 and all(float(s) <= 4.0 for s in lefts)
