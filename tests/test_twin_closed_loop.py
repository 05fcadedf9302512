"""The same closed loop on the MuJoCo twin: every method tracks, every shipped scenario runs."""
from pathlib import Path

import numpy as np
import pytest

from mecanum_twin.cli import main
from mecanum_twin.scenario import METHODS, load_scenario
from mecanum_twin.simulate import simulate

ROOT = Path(__file__).resolve().parent.parent
SCENARIOS = sorted((ROOT / "scenarios").glob("*.toml"))


def test_rstsm_hgo_tracks_the_circle_on_contact_physics():
    # issue target: under 5 mm over the last 10 s of the 40 s run; here a 12 s run, last 4 s
    res = simulate(load_scenario(ROOT / "scenarios/circle.toml", ['plant="mujoco"', "duration=12"]))
    assert res.complete and res.slip is not None
    late = res.t >= 8.0
    assert np.abs(res.error[late, :2]).max() < 5e-3
    assert np.abs(res.error[late, 2]).max() < 5e-3


@pytest.mark.parametrize("method", list(METHODS))
def test_every_method_runs_on_the_twin(method):
    res = simulate(load_scenario(ROOT / "scenarios/circle.toml", ['plant="mujoco"', f'method="{method}"', "duration=6"]))
    assert res.complete
    # the 5 cm initial offset is pulled in: PID (slow integral pole, settles in ~15 s) by half,
    # the sliding-mode methods by a factor of 10 or more
    bound = 0.025 if method == "pid" else 5e-3
    assert np.abs(res.error[res.t >= 5.0, :2]).max() < bound


@pytest.mark.parametrize("path", SCENARIOS, ids=[p.stem for p in SCENARIOS])
def test_every_scenario_runs_on_the_twin(path, tmp_path):
    sc = load_scenario(path)
    extra = ["--set", "events=[]"] if sc.events else []
    rc = main(["run", str(path), "--plant", "mujoco", "--quiet", "--set", "duration=0.3", *extra, "--out", str(tmp_path)])
    assert rc == 0
    assert (tmp_path / "metrics.json").is_file()


def test_compare_ideal_and_twin(tmp_path, capsys):
    rc = main(["compare", str(ROOT / "scenarios/circle.toml"), "--methods", "rstsm-hgo", "--plants", "ideal,mujoco",
               "--set", "duration=1", "--quiet", "--out", str(tmp_path)])
    assert rc == 0
    out = capsys.readouterr().out
    assert "ideal" in out and "mujoco" in out
