"""Scenario files through the CLI: malformed input fails with one line (file, key, what is allowed) and
exit 2; every shipped scenario loads and holds the paper's values."""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from mecanum_twin.model import disturbances as dist
from mecanum_twin.cli.main import main
from mecanum_twin.sim.scenario import ScenarioError, build_scenario, load_scenario

ROOT = Path(__file__).resolve().parents[1]
SCENARIOS = sorted((ROOT / "scenarios").glob("*.toml"))


def _fails_cleanly(capsys, argv, *needles):
    """Exit 2, exactly one stderr line containing each needle, no traceback, nothing on stdout."""
    rc = main(argv)
    out, err = capsys.readouterr()
    assert rc == 2, (rc, err)
    assert "Traceback" not in err
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    for n in needles:
        assert n in lines[0], (n, lines[0])
    assert out == ""
    return lines[0]


# (scenario file text, key the message must name, a word the message must contain)
MALFORMED = {
    "unknown top-level key": ('colour = "red"\n', "colour", "allowed"),
    "unknown nested key": ('[trajectory]\nkind = "circle"\nradiuss = 0.5\n', "trajectory.radiuss", "allowed"),
    "key of another trajectory kind": ('[trajectory]\nkind = "circle"\na = 0.5\n', "trajectory.a", "allowed"),
    "unknown params key": ("[params]\nmass = 3\n", "params.mass", "allowed"),
    "wrong type (string for number)": ('duration = "long"\n', "duration", "number"),
    "wrong type (bool for number)": ("control_period = true\n", "control_period", "number"),
    "wrong type (table expected)": ('trajectory = "circle"\n', "trajectory", "table"),
    "vector of wrong length": ("[params]\nc = [1.0, 2.0]\n", "params.c", "3"),
    "eps = 1": ("[params]\neps = 1.0\n", "params.eps", "(0, 1)"),
    "eps = 0": ("[params]\neps = 0.0\n", "params.eps", "(0, 1)"),
    "eps < 0": ("[plant_params]\neps = -0.1\n", "plant_params.eps", "(0, 1)"),
    "duration = 0": ("duration = 0\n", "duration", "allowed"),
    "duration < 0": ("duration = -5.0\n", "duration", "allowed"),
    "control_period = 0": ("control_period = 0.0\n", "control_period", "allowed"),
    "control_period < 0": ("control_period = -0.005\n", "control_period", "allowed"),
    "integration_step > control_period": ("control_period = 0.005\nintegration_step = 0.01\n",
                                          "integration_step", "allowed"),
    "non-finite number": ("duration = inf\n", "duration", "finite"),
    "unknown method": ('method = "lqr"\n', "method", "rstsm-hgo"),
    "unknown plant": ('plant = "moon"\n', "plant", "mujoco"),
    "unknown controller kind": ('[controller]\nkind = "lqr"\n', "controller.kind", "rstsm"),
    "controller option of another kind": ('[controller]\nkind = "pid"\nswitching = "sign"\n',
                                          "controller.switching", "allowed"),
    "unknown switching": ('[controller]\nkind = "stsm"\nswitching = "hard"\n', "controller.switching", "integral"),
    "unknown observer kind": ('[observer]\nkind = "kalman"\n', "observer.kind", "hgo"),
    "unknown observer option": ('[observer]\nkind = "hgo"\ngain = 3\n', "observer.gain", "allowed"),
    "unknown trajectory kind": ('[trajectory]\nkind = "spiral"\n', "trajectory.kind", "waypoints"),
    "waypoints: missing points": ('[trajectory]\nkind = "waypoints"\n', "trajectory.points", "required"),
    "waypoints: one row": ('[trajectory]\nkind = "waypoints"\npoints = [[0, 0, 0, 0]]\n',
                           "trajectory.points", "two"),
    "waypoints: short row": ('[trajectory]\nkind = "waypoints"\npoints = [[0, 0, 0, 0], [1, 1, 1]]\n',
                             "trajectory.points[1]", "4"),
    "waypoints: times not increasing": ('[trajectory]\nkind = "waypoints"\npoints = [[0, 0, 0, 0], [0, 1, 1, 0]]\n',
                                        "trajectory.points", "increase"),
    "waypoints: bad bc": ('[trajectory]\nkind = "waypoints"\nbc = "free"\npoints = [[0, 0, 0, 0], [1, 1, 1, 0]]\n',
                          "trajectory.bc", "clamped"),
    "circle radius <= 0": ('[trajectory]\nkind = "circle"\nradius = 0\n', "trajectory.radius", "allowed"),
    "unknown disturbance kind": ('[disturbance]\nkind = "gust"\n', "disturbance.kind", "sinusoidal"),
    "disturbance none with amplitude": ('[disturbance]\nkind = "none"\namplitude = [1, 1, 1]\n',
                                        "disturbance.amplitude", "none"),
    "event without mass": ('[[events]]\nkind = "payload"\ntime = 20.0\n', "events[0].mass", "required"),
    "event of unknown kind": ('[[events]]\nkind = "crash"\ntime = 1.0\nmass = 1.0\n', "events[0].kind", "payload"),
    "negative payload": ('[[events]]\nkind = "payload"\ntime = 1.0\nmass = -1.0\n', "events[0].mass", "allowed"),
    "pose and offset": ("[initial]\npose = [0, 0, 0]\noffset = [0, 0, 0]\n", "initial.pose", "either"),
    "negative seed": ("seed = -1\n", "seed", ">= 0"),
    "plant option of wrong type": ("[plant_options.ideal]\ninclude_C = 1\n", "plant_options.ideal.include_C",
                                   "true or false"),
    "plant option of another plant": ("[plant_options.ideal]\nimpratio = 10\n", "plant_options.ideal.impratio",
                                      "allowed"),
    "unknown plant options table": ("[plant_options.gazebo]\nx = 1\n", "plant_options.gazebo", "mujoco"),
    "U_max <= 0": ("[supply]\nU_max = 0\n", "supply.U_max", "allowed"),
    "negative noise": ("[sensing]\nnoise_std = [0.0, -1.0, 0.0]\n", "sensing.noise_std[1]", ">= 0"),
    "old [measurement] table": ("[measurement]\nnoise_std = [0.0, 0.0, 0.0]\n", "measurement", "allowed"),
    "delay_steps too large": ("[sensing]\ndelay_steps = 1001\n", "sensing.delay_steps", "[0, 1000]"),
    "too many control steps": ("duration = 1e9\n", "duration", "at most 4e+06"),
    "not TOML": ("duration = \n", "not valid TOML", ""),
}


@pytest.mark.parametrize("case", list(MALFORMED), ids=list(MALFORMED))
def test_malformed_scenario_fails_with_one_line(case, tmp_path, capsys):
    text, key, word = MALFORMED[case]
    path = tmp_path / "bad.toml"
    path.write_text(text)
    out_dir = tmp_path / "out"
    line = _fails_cleanly(capsys, ["run", str(path), "--quiet", "--out", str(out_dir)], str(path), key, word)
    assert line.startswith("mecanum-twin: error: ")
    assert not out_dir.exists() or not any(out_dir.iterdir())   # nothing written for a bad scenario


def test_unreadable_scenario_files(tmp_path, capsys):
    _fails_cleanly(capsys, ["run", str(tmp_path / "missing.toml")], "missing.toml", "not found")
    _fails_cleanly(capsys, ["run", str(tmp_path)], str(tmp_path), "cannot read")
    binary = tmp_path / "binary.toml"
    binary.write_bytes(b'name = "x"\n\xff\xfe = 1\n')
    _fails_cleanly(capsys, ["run", str(binary)], "binary.toml", "UTF-8")


@pytest.mark.parametrize("argv_tail, needles", [
    (["--set", "duration"], ["--set", "'duration'", "KEY=VALUE"]),                    # no '='
    (["--set", "duration=abc"], ["circle.toml", "duration", "number"]),              # bare string
    (["--set", "duration=-2"], ["circle.toml", "duration", "allowed"]),
    (["--set", "params.eps=2"], ["circle.toml", "params.eps", "(0, 1)"]),
    (["--set", "name.x=1"], ["--set", "name", "not a table"]),                      # into a non-table
    (["--set", "trajectory.kind=spiral"], ["circle.toml", "trajectory.kind", "allowed"]),
    (["--set", "params.c=[1, 2]"], ["circle.toml", "params.c", "3"]),
    (["--method", "lqr"], ["--method", "'lqr'", "rstsm-hgo"]),
    (["--plant", "moon"], ["--plant", "'moon'", "ideal, mujoco"]),
])
def test_bad_overrides_fail_with_one_line(argv_tail, needles, tmp_path, capsys):
    scen = str(ROOT / "scenarios" / "circle.toml")
    _fails_cleanly(capsys, ["run", scen, "--quiet", "--out", str(tmp_path / "o"), *argv_tail], *needles)


def test_set_values_are_toml_typed():
    sc = load_scenario(ROOT / "scenarios" / "circle.toml",
                       ["duration=2", "params.k_p=[1, 2, 3]", "trajectory.radius=0.25", "method=pid",
                        "disturbance={kind='none'}"])
    assert sc.duration == 2.0 and sc.params.k_p == (1.0, 2.0, 3.0) and sc.reference.R == 0.25
    assert sc.method == "pid" and isinstance(sc.disturbance, dist.NoDisturbance)


# ------------------------------------------------------------------ shipped scenarios
def test_scenarios_directory_is_not_empty():
    names = {p.stem for p in SCENARIOS}
    assert {"circle", "eight", "anti_c", "circle_load", "circle_nominal", "circle_mismatch", "waypoints"} <= names


@pytest.mark.parametrize("path", SCENARIOS, ids=[p.stem for p in SCENARIOS])
def test_every_scenario_loads_and_runs(path, tmp_path, capsys):
    sc = load_scenario(path)
    assert sc.name == path.stem          # output directories are named after it
    assert "description" in sc.raw
    # a shortened run must drop events it would never reach (a late event is an error, not ignored)
    extra = ["--set", "events=[]"] if sc.events else []
    rc = main(["run", str(path), "--quiet", "--set", "duration=0.5", *extra, "--out", str(tmp_path)])
    assert rc == 0, capsys.readouterr().err
    assert (tmp_path / "metrics.json").is_file()


def test_circle_holds_the_papers_values():
    sc = load_scenario(ROOT / "scenarios" / "circle.toml")
    assert (sc.method, sc.plant, sc.duration) == ("rstsm-hgo", "ideal", 40.0)
    assert sc.reference.R == 0.5 and sc.reference.w == math.pi / 10          # eq. (25)
    t = np.linspace(0, 40, 9)
    np.testing.assert_array_equal(sc.disturbance(t), dist.Sinusoidal()(t))  # eq. (26)
    d = sc.disturbance(t)
    np.testing.assert_allclose(d[:, 1], -5 * np.cos(np.pi * t / 10) + 0.1, atol=1e-12)
    np.testing.assert_allclose(d[:, 2], 5 * np.cos(np.pi * t / 10) + 0.1, atol=1e-12)
    np.testing.assert_allclose(sc.q0 - sc.reference(0.0).q, [0.05, -0.05, 0.05])


def test_variants_differ_from_circle_only_where_they_say():
    base = load_scenario(ROOT / "scenarios" / "circle.toml")
    nominal = load_scenario(ROOT / "scenarios" / "circle_nominal.toml")
    load = load_scenario(ROOT / "scenarios" / "circle_load.toml")
    mis = load_scenario(ROOT / "scenarios" / "circle_mismatch.toml")
    assert isinstance(nominal.disturbance, dist.NoDisturbance)
    assert [(e.time, e.mass) for e in load.events] == [(20.0, 50.0)] and not base.events
    assert mis.params == base.params                    # the controller keeps Table 1 ...
    assert mis.plant_params.m_1 == 9.0 and mis.plant_params.R_a == pytest.approx(1.1 * base.params.R_a)
    assert mis.plant_params.J_1 > base.params.J_1       # ... the plant's J_1 follows its mass
    for sc in (nominal, load, mis):
        np.testing.assert_array_equal(sc.q0, base.q0)
        assert sc.reference.R == base.reference.R and sc.reference.w == base.reference.w


def test_docs_name_every_key():
    """docs/scenarios.md must document every key the validator accepts (read from the declarations)."""
    from mecanum_twin.sim import scenario as S
    from mecanum_twin.blocks import CONTROLLERS
    from mecanum_twin.model.disturbances import DISTURBANCES, EVENTS
    from mecanum_twin.blocks import OBSERVERS
    from mecanum_twin.model.params import PARAM_NAMES
    from mecanum_twin.plants import PLANT_OPTIONS
    from mecanum_twin.model.references import REFERENCES
    from mecanum_twin.blocks.sensing import SENSING_OPTIONS

    doc = (ROOT / "docs" / "scenarios.md").read_text()
    keys = set(S._TOP) | set(PARAM_NAMES) | {"kind"} | set(S.INITIAL_OPTIONS) | set(S.SUPPLY_OPTIONS)
    keys |= set(SENSING_OPTIONS)
    for registry in (REFERENCES, DISTURBANCES, EVENTS, CONTROLLERS, OBSERVERS):
        for cls in registry.values():
            keys |= set(cls.OPTIONS)
    for opts in PLANT_OPTIONS.values():
        keys |= set(opts)
    for preset in S.METHODS:
        keys.add(preset)
    missing = sorted(k for k in keys if not any(f"`{w}`" in doc for w in (k, f"[{k}]", f"[[{k}]]")))
    assert not missing, f"not in docs/scenarios.md: {missing}"


def test_late_event_is_an_error(tmp_path):
    f = tmp_path / "late.toml"
    f.write_text('duration = 10.0\n[[events]]\nkind = "payload"\ntime = 20.0\nmass = 50.0\n')
    with pytest.raises(ScenarioError, match=r"late.toml: events\[0\].time: .*allowed: \[0, 10\]"):
        load_scenario(f)


@pytest.mark.parametrize("raw,key", [({"name": "../x"}, "name"), ({"duration": 0.0015}, "duration"),
                                     ({"duration": 0.0004}, "duration"),
                                     ({"trajectory": {"kind": "circle", "omega": 1e300}}, "trajectory.omega")])
def test_more_bad_values(raw, key):
    with pytest.raises(ScenarioError, match=f"f.toml: {key}: "):
        build_scenario(raw, "f.toml")
