"""The same closed loop on the MuJoCo twin: every method tracks, every shipped scenario runs."""
import csv
import json
from pathlib import Path

import numpy as np
import pytest

from mecanum_twin.cli.main import main
from mecanum_twin.model.params import M_matrix, Params
from mecanum_twin.sim.scenario import METHODS, load_scenario
from mecanum_twin.sim.simulate import simulate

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


def _same(csv_value: float, json_value) -> bool:
    """A CSV figure and its metrics.json value: equal, or both undefined (nan in CSV, null in JSON)."""
    return csv_value == json_value or (json_value is None and np.isnan(csv_value))


# docs/fidelity.md: where the twin departs from eq. (2) in open loop, at the default settings
LATERAL_GAIN = 0.9829          # section 1: the worst main-axis transmission (v_y, roller tilt; E assumes 1)
MOTOR_LAG_GAP = 0.018          # section 2: the default twin's time constants within 1.8 % of eq. (2)'s at 1 ms
TRACTION_N = 84.0              # section 2: what Coulomb friction (mu = 1) lets the floor push on the robot


def test_compare_ideal_and_twin(tmp_path, capsys):
    rc = main(["compare", str(ROOT / "scenarios/circle.toml"), "--methods", "rstsm-hgo", "--plants", "ideal,mujoco",
               "--set", "duration=1", "--quiet", "--out", str(tmp_path)])
    assert rc == 0
    out = capsys.readouterr().out
    rows = list(csv.DictReader((tmp_path / "compare.csv").open()))
    record = json.loads((tmp_path / "compare.json").read_text())
    assert [(r["method"], r["plant"]) for r in rows] == [("rstsm-hgo", "ideal"), ("rstsm-hgo", "mujoco")]
    assert [run["dir"] for run in record["runs"]] == ["rstsm-hgo-ideal", "rstsm-hgo-mujoco"]
    runs = {}
    for row, run in zip(rows, record["runs"]):
        m = json.loads((tmp_path / run["dir"] / "metrics.json").read_text())
        assert m["complete"] and m["plant"] == row["plant"] and row["complete"] == "true"
        # compare.csv and compare.json carry the figures of the runs they list, exactly (floats written by repr)
        assert run["metrics"] == {k: m[k] for k in run["metrics"]}
        for i, ax in enumerate(("x", "y", "theta")):
            assert float(row[f"rms_{ax}"]) == m["rms_error"][i]
            assert float(row[f"max_last10_{ax}"]) == m["max_error_last_10s"][i]
        for key in ("settling_time_s", "response_time_s", "peak_voltage_V", "control_effort_Vs", "chattering_index_V"):
            assert _same(float(row[key]), m[key]), key
        # ... which are the run's own time series: RMS and max of q_d - q (heading wrapped; a 1 s run is all inside
        # the last-10 s window), peak |U|
        ts = np.genfromtxt(tmp_path / run["dir"] / "timeseries.csv", delimiter=",", names=True)
        e = np.stack([ts["x_d"] - ts["x"], ts["y_d"] - ts["y"],
                      (ts["theta_d"] - ts["theta"] + np.pi) % (2 * np.pi) - np.pi], 1)
        assert len(ts) == 1001 and ts["t"][-1] == 1.0
        np.testing.assert_allclose(np.sqrt((e ** 2).mean(0)), m["rms_error"], rtol=1e-9)
        np.testing.assert_allclose(np.abs(e).max(0), m["max_error_last_10s"], rtol=1e-12)
        U = np.stack([ts[f"U{j}"] for j in range(1, 5)], 1)
        assert np.abs(U).max() == pytest.approx(m["peak_voltage_V"], rel=1e-12)
        assert ("slip1" in ts.dtype.names) == (row["plant"] == "mujoco")       # the twin is the contact model
        # the printed table shows the same figures (3 significant digits)
        line = next(ln.split() for ln in out.splitlines() if ln.split()[:2] == ["rstsm-hgo", row["plant"]])
        np.testing.assert_allclose([float(c) for c in line[2:8]], m["rms_error"] + m["max_error_last_10s"], rtol=5e-3)
        runs[row["plant"]] = (m, ts)

    # The twin against the ideal model. In 1 s both runs are the pull-in of the same 5 cm / 0.05 rad offset by
    # the same controller and observer (RMS ~2 cm, a hundred times the twin's steady error floor, fidelity.md
    # section 4). That pull-in asks the floor for little: the ideal run's net force M_ii qddot_i stays far under
    # what friction allows, checked here, so the twin's traction limit is not reached and what separates the two
    # plants is their open-loop gap, docs/fidelity.md sections 1-2: a transmission gain down to 0.9829 (rollers)
    # and motor time constants within 1.8 %. Feedback on the sliding surface does not amplify a plant mismatch
    # (the pull-in's rate is set by the surface, c, not by the plant), so each axis's RMS error may differ by at
    # most that gap: |rms_twin / rms_ideal - 1| <= (1 - 0.9829) + 0.018.
    m_i, ts_i = runs["ideal"]
    M = np.diag(M_matrix(Params()))
    qdd = np.diff(np.stack([ts_i["vx"], ts_i["vy"]], 1), axis=0) / np.diff(ts_i["t"])[:, None]
    assert np.abs(M[:2] * qdd).max() < TRACTION_N
    band = (1 - LATERAL_GAIN) + MOTOR_LAG_GAP
    ratio = np.array(runs["mujoco"][0]["rms_error"]) / np.array(m_i["rms_error"])
    assert np.all(np.abs(ratio - 1) <= band), ratio
