"""Issue 18, the rest: ``--params identified.toml`` on ``sweep`` and ``tune`` (the two-command route of
docs/calibration.md), the coverage of the 95 % intervals through the replay, and lifted data, which carry no
chassis mass."""
from __future__ import annotations

import csv
import io
import textwrap
from pathlib import Path

import numpy as np
import pytest
from scipy.stats import binom

from mecanum_twin.cli.main import main
from mecanum_twin.studies.identify import parse_fit
from mecanum_twin.studies.identify.run import identify_logs
from mecanum_twin.logs.excite import excitation
from mecanum_twin.io.logfile import Log
from mecanum_twin.logs.replay import predict
from mecanum_twin.model.params import Params

P = Params()

IDENTIFIED = "[plant_params]\nm_1 = 11.5\nk_v = 0.004\n"      # as identify writes it (plus a commented [params])
BASE = """
name = "short_circle"
duration = 0.3
method = "rstsm-hgo"
[trajectory]
kind = "circle"
radius = 0.5
omega = 0.3141592653589793
[disturbance]
kind = "sinusoidal"
[initial]
offset = [0.0, 0.0, 0.0]
"""


def _rows(path: Path) -> list[list[str]]:
    """A CSV without the columns that time things (they differ between any two runs)."""
    rows = list(csv.reader(io.StringIO(path.read_text())))
    keep = [i for i, h in enumerate(rows[0]) if not (h.endswith("_s") or "time" in h or h == "wall")]
    return [[r[i] for i in keep] for r in rows]


def _files(tmp_path: Path) -> tuple[Path, Path, Path]:
    """identified.toml, the base scenario without plant_params, the same with the file's values in it."""
    (tmp_path / "identified.toml").write_text(IDENTIFIED)
    (tmp_path / "bad.toml").write_text("[params]\nm_1 = 11.5\n")
    (tmp_path / "base.toml").write_text(BASE)
    (tmp_path / "with.toml").write_text(BASE + "[plant_params]\nm_1 = 11.5\nk_v = 0.004\n")
    return tmp_path / "identified.toml", tmp_path / "base.toml", tmp_path / "with.toml"


SWEEP = """
name = "s"
base = "{base}"
methods = ["pid"]
seed = 7
[grid]
"params.eps" = [0.05, 0.02]
{extra}
"""


def test_sweep_params_file_is_the_base_scenario_s_plant_params(tmp_path):
    """``sweep --params identified.toml``: the same runs.csv as a base scenario with the file's values in its
    [plant_params]; the sweep's own keys win (a grid over m_1 keeps its values); a bad file: exit 2."""
    from mecanum_twin.cli.sweep import _apply_params
    from mecanum_twin.studies.sweep.expand import expand
    from mecanum_twin.studies.sweep.spec import load_sweep

    ident, base, with_ = _files(tmp_path)
    for name, b in (("a", base), ("b", with_), ("c", base)):
        (tmp_path / f"{name}.toml").write_text(SWEEP.format(base=b, extra=""))
    argv = ["--jobs", "1", "--quiet"]
    assert main(["sweep", str(tmp_path / "a.toml"), "--params", str(ident), "--out", str(tmp_path / "oa"), *argv]) == 0
    assert main(["sweep", str(tmp_path / "b.toml"), "--out", str(tmp_path / "ob"), *argv]) == 0
    assert main(["sweep", str(tmp_path / "c.toml"), "--out", str(tmp_path / "oc"), *argv]) == 0
    a, b, c = (_rows(tmp_path / o / "runs.csv") for o in ("oa", "ob", "oc"))
    assert a == b and a != c
    (tmp_path / "g.toml").write_text(SWEEP.format(base=base, extra='"plant_params.m_1" = [9.0, 10.0]'))
    sw = load_sweep(tmp_path / "g.toml")
    _apply_params(sw, str(ident))
    runs = expand(sw).runs
    assert sorted(r.raw["plant_params"]["m_1"] for r in runs) == [9.0, 9.0, 10.0, 10.0]
    assert all(r.raw["plant_params"]["k_v"] == 0.004 for r in runs)
    assert main(["sweep", str(tmp_path / "a.toml"), "--params", str(tmp_path / "bad.toml"), "--out",
                 str(tmp_path / "od"), *argv]) == 2


TUNE = """
method = "rstsm-hgo"
scenarios = ["{scenario}"]
seed = 0
budget = 5
[search]
population = 5
[[parameters]]
name = "c"
axes = "shared"
bounds = [0.5, 10000.0]
scale = "log"
[validation]
held_out = []
twin_duration = 0.3
"""


def test_tune_params_file_is_every_run_s_plant_params(tmp_path, capsys):
    """``tune --params identified.toml``: the same history.csv as a tune on a scenario with the file's values in
    its [plant_params], not the one without; a bad file: exit 2, one line."""
    ident, base, with_ = _files(tmp_path)
    for name, s in (("a", base), ("b", with_)):
        (tmp_path / f"t{name}.toml").write_text(TUNE.format(scenario=s))

    def tune(f, out, *extra):
        return main(["tune", str(tmp_path / f), "--out", str(tmp_path / out), "--quiet", "--no-figures", *extra])

    assert tune("ta.toml", "oa", "--params", str(ident)) == 0
    assert tune("tb.toml", "ob") == 0
    assert tune("ta.toml", "oc") == 0
    a, b, c = (_rows(tmp_path / o / "history.csv")[1:] for o in ("oa", "ob", "oc"))   # header: scenario names
    assert a == b and a != c
    capsys.readouterr()
    assert tune("ta.toml", "od", "--params", str(tmp_path / "bad.toml")) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "bad.toml" in err and "[plant_params]" in err


# ------------------------------------------------------------------ coverage through the replay
COVERAGE_SEEDS = 30
COVERAGE_BAND = (24, 30)          # of 30: a true 95 % lands in it with p >= 0.999, a true 50 % with p <= 0.001
W_NOISE = 0.02                    # rad/s, white, on each wheel speed (the program's wheel speeds: 0.077 RMS)


def _short_program(a: int = 200, b: int = 700) -> Log:
    """0.5 s (the x part) of a 3 s excite program: multisines 2-200 Hz in (v_x, v_y, omega) through E."""
    return excitation(seconds=3.0, dt=0.001, band=(2.0, 200.0), rest=0.2, seed=0).slice(a, b)


def coverage(n: int, sigma: str = "fit") -> dict[str, int]:
    """How many of ``n`` noisy logs of one truth (k_a +8 %, k_v +30 %; the ideal plant's wheel speeds from
    logs.replay.predict plus white noise of W_NOISE, seeds 0..n-1, the level given in [signals]) give 95 %
    intervals that cover the truth, per parameter, each log through identify_logs."""
    truth = P.replace(k_a=P.k_a * 1.08, k_v=P.k_v * 1.3)
    ex = _short_program()
    w0 = predict(ex, "ideal", truth).w[0]
    clean = Log(ex.t, ex.U, w=w0, metadata={"control_period": 0.001})
    spec = parse_fit({"plant": "ideal", "signals": {"w": {"noise": W_NOISE}}, "options": {"sigma": sigma},
                      "fit": {"plant_params.k_a": {"lo": 0.005, "hi": 0.03, "log": True},
                              "plant_params.k_v": {"lo": 1e-4, "hi": 1e-2, "log": True}}})
    hits = {"plant_params.k_a": 0, "plant_params.k_v": 0}
    for seed in range(n):
        w = w0 + np.random.default_rng(seed).normal(0.0, W_NOISE, w0.shape)
        res = identify_logs([Log(ex.t, ex.U, w=w, metadata={"control_period": 0.001})], spec, validate=[clean],
                            segment_s=10.0)
        assert res.status == "converged"
        par = res.idf.parameters()
        for key in hits:
            a, b = par[key]["ci95"]
            hits[key] += a <= getattr(truth, key.removeprefix("plant_params.")) <= b
    return hits


def test_interval_coverage_through_the_replay():
    """Issue 18's coverage test on the real chain (:func:`coverage`, 30 logs, about 11 s): each parameter's
    95 % interval covers the truth in 24 to 30 of the 30 (the band is checked here to tell 95 % from 50 % with
    probability 0.999 both ways; measured 30 and 28). Over 200 seeds: docs/calibration.md, "Intervals"."""
    n, (lo, hi) = COVERAGE_SEEDS, COVERAGE_BAND
    assert binom.cdf(hi, n, 0.95) - binom.cdf(lo - 1, n, 0.95) >= 0.999       # a true 95 % passes
    assert binom.cdf(hi, n, 0.50) - binom.cdf(lo - 1, n, 0.50) <= 0.001       # a true 50 % fails
    hits = coverage(n)
    assert all(lo <= h <= hi for h in hits.values()), hits


# ------------------------------------------------------------------ lifted data
def test_lifted_data_do_not_determine_the_chassis_mass():
    """On the twin on its stand (plant_options.mujoco.lifted: contacts and gravity off, the chassis welded):
    0.3 s of the program, truth k_v +30 %, m_1 +10 %, wheel speeds only, white noise 0.02 rad/s given.
    Fitting k_v with m_1: m_1 is flagged (its interval far past +-50 %: the data do not determine it) and
    frozen at its nominal value; k_v comes back inside its interval, to 1 %. The mass is not quite absent
    from lifted twin data: the soft weld lets the chassis pitch against the wheels' reaction torque, so
    noise-free data would fix it (docs/calibration.md, "Lifted data")."""
    pytest.importorskip("mujoco")
    opt = {"lifted": True}
    truth = P.replace(k_v=P.k_v * 1.3, m_1=P.m_1 * 1.1)
    ex = _short_program(200, 500)
    w0 = predict(ex, "mujoco", truth, plant_options=opt).w[0]
    w = w0 + np.random.default_rng(0).normal(0.0, 0.02, w0.shape)
    spec = parse_fit({"plant": "mujoco", "signals": {"w": {"noise": 0.02}},
                      "fit": {"plant_params.k_v": {"lo": 1e-4, "hi": 1e-2, "log": True},
                              "plant_params.m_1": {"lo": 4.0, "hi": 12.0}}})
    res = identify_logs([Log(ex.t, ex.U, w=w, metadata={"control_period": 0.001})], spec,
                        validate=[Log(ex.t, ex.U, w=w0, metadata={"control_period": 0.001})], segment_s=10.0,
                        plant_options=opt)
    par = res.idf.parameters()
    m = par["plant_params.m_1"]
    assert m["identifiable"] is False and m["value"] == P.m_1 and m["ci95"] is None
    assert "the data do not determine it" in m["reason"] or "does not depend on it" in m["reason"]
    kv = par["plant_params.k_v"]
    assert kv["identifiable"] is True and kv["ci95"][0] <= truth.k_v <= kv["ci95"][1]
    assert abs(res.identified.k_v / truth.k_v - 1) < 0.01


def _offset_start_log(truth: Params, offset: float) -> tuple[Log, tuple]:
    """The 3 s program of test_identify_command played on the ideal plant with ``truth``, noise-free, except
    that the pose at the first row of every 0.5 s piece is off by ``offset`` (m, and rad on theta): the worst
    case of pose noise at a piece's start, which the replay takes as the piece's initial pose."""
    ex = excitation(seconds=3.0, dt=0.001, band=(2.0, 200.0), rest=0.2, seed=0)
    pr = predict(ex, "ideal", truth)
    pose = pr.pose[0].copy()
    starts = np.arange(0, len(ex.t), 500)
    pose[starts] += offset * np.array([1.0, -1.0, 1.0])
    return Log(ex.t, ex.U, w=pr.w[0], pose=pose, metadata={"control_period": 0.001}), starts


@pytest.mark.parametrize("profiled", [True, False])
def test_pose_offsets_at_the_pieces_starts_are_profiled_out(profiled):
    """A piece restarted from a noisy logged pose carries that noise as a constant error over all its rows:
    without profiling it out (``options.pose_offsets = false``) the fit explains it with the parameters (offsets
    of 1 mm and 1 mrad: the damping 2.8 % off); profiled out (the default) both come back to 0.01 % (the
    heading offset's turn of the path is left, first order) from the same data."""
    truth = P.replace(k_v=P.k_v * 1.3, m_1=P.m_1 * 1.1)
    log, _ = _offset_start_log(truth, 1e-3)
    fit = {"plant_params.k_v": {"lo": 1e-4, "hi": 1e-2, "log": True}, "plant_params.m_1": {"lo": 4.0, "hi": 12.0}}
    spec = parse_fit({"plant": "ideal", "fit": fit, "signals": {"w": {"noise": 0.01}, "pose": {"noise": 1e-4}},
                      "options": {"pose_offsets": profiled}})
    res = identify_logs([log], spec, segment_s=0.5)
    err = max(abs(res.identified.k_v / truth.k_v - 1), abs(res.identified.m_1 / truth.m_1 - 1))
    assert (err < 1e-3) if profiled else (err > 1e-2), err


def _delay_log(truth: Params, noise: float = 0.01) -> Log:
    ex = excitation(seconds=3.0, dt=0.001, band=(2.0, 200.0), rest=0.2, seed=0)
    pr = predict(ex, "ideal", truth)
    rng = np.random.default_rng(0)
    return Log(ex.t, ex.U, w=pr.w[0] + rng.normal(0, noise, pr.w[0].shape),
               pose=pr.pose[0] + rng.normal(0, 1e-4, pr.pose[0].shape), metadata={"control_period": 0.001})


def test_a_delay_is_profiled_over_its_values():
    """A motor delay on the control grid is piecewise constant in the residual (no derivative): fitted as a
    profile over listed values, the others fitted at each. Truth 2 ms, k_a +8 %, k_v +30 %, wheel noise 0.01
    rad/s: the delay comes back as 2 ms with a 95 % set of that value alone (the next values' chi-square is
    1e4 and more above it), and k_a, k_v inside their intervals."""
    truth = P.replace(k_a=P.k_a * 1.08, k_v=P.k_v * 1.3, motor_delay=0.002)
    fit = {"plant_params.k_a": {"lo": 0.005, "hi": 0.03, "log": True},
           "plant_params.k_v": {"lo": 1e-4, "hi": 1e-2, "log": True},
           "plant_params.motor_delay": {"values": [0.0, 0.001, 0.002, 0.003]}}
    spec = parse_fit({"plant": "ideal", "fit": fit, "signals": {"w": {"noise": 0.01}, "pose": {"noise": 1e-4}}})
    res = identify_logs([_delay_log(truth)], spec, segment_s=0.5)
    par = res.idf.parameters()
    d = par["plant_params.motor_delay"]
    assert res.status == "converged" and d["value"] == 0.002 and d["ci95"] == [0.002, 0.002]
    assert d["identifiable"] is True and d["profile"]["inside95"] == [False, False, True, False]
    assert res.identified.motor_delay == 0.002
    for n in ("k_a", "k_v"):
        lo, hi = par[f"plant_params.{n}"]["ci95"]
        assert lo <= getattr(truth, n) <= hi, n


def test_a_profile_the_data_cannot_tell_is_flagged():
    """Two delays between the same control steps drive the ideal plant alike (its delay line takes the latest
    command at or before t - delay: 1.1 and 1.2 ms both mean two periods): both within the threshold, flagged."""
    fit = {"plant_params.k_v": {"lo": 1e-4, "hi": 1e-2, "log": True},
           "plant_params.motor_delay": {"values": [0.0011, 0.0012]}}
    spec = parse_fit({"plant": "ideal", "fit": fit, "signals": {"w": {"noise": 0.01}, "pose": {"noise": 1e-4}}})
    res = identify_logs([_delay_log(P.replace(k_v=P.k_v * 1.3)).slice(0, 1000)], spec, segment_s=0.5)
    d = res.idf.parameters()["plant_params.motor_delay"]
    assert d["identifiable"] is False and d["ci95"] == [0.0011, 0.0012]
    assert d["reason"].startswith("every value of the profile is within the 95 % threshold")


def test_profile_threshold_is_the_chi_square_quantile():
    from mecanum_twin.studies.identify.identifiability import CHI2_95, Profile

    assert abs(CHI2_95 - 3.841458820694124) < 1e-12
    p = Profile(0, (1.0, 2.0, 3.0, 4.0), [10.0 + 3.84, 10.0, 10.0 + 3.85, float("nan")], ["converged"] * 3 + ["not run"],
                1, 1.0)
    assert p.inside == [True, True, False, False]
    assert Profile(0, (1.0, 2.0), [12.0, 10.0], ["converged"] * 2, 1, 0.5).inside == [False, True]   # 4 > 3.84


@pytest.mark.parametrize("entry, says", [
    ({"values": [0.0, 0.001], "lo": 0.0}, "fit.plant_params.motor_delay.lo: not with values"),
    ({"values": [0.001]}, "allowed: a list of at least 2 numbers"),
    ({"values": [0.002, 0.001]}, "not strictly increasing"),
    ({"values": [0.0, -0.001]}, "fit.plant_params.motor_delay.values"),
])
def test_bad_profiles_are_one_line(entry, says):
    from mecanum_twin.studies.identify.spec import FitError

    with pytest.raises(FitError) as e:
        parse_fit({"plant": "ideal", "fit": {"plant_params.motor_delay": entry}})
    assert says in str(e.value) and "\n" not in str(e.value)


def test_a_second_profiled_parameter_is_refused():
    from mecanum_twin.studies.identify.spec import FitError

    with pytest.raises(FitError, match="a second profiled parameter"):
        parse_fit({"plant": "ideal", "fit": {"plant_params.motor_delay": {"values": [0.0, 0.001]},
                                             "plant_params.F_c": {"values": [0.0, 0.01]}}})


@pytest.mark.parametrize("directions", [("x", "y"), ("x", "y", "omega")])
def test_chassis_inertias_need_translation_and_rotation(directions):
    """m_1 and J_1 from an excite program: translation alone leaves J_1 without effect (flagged, frozen);
    with rotation too both come back to 0.5 % (noise-free, the noise levels given). With J_m fitted as well one
    combination stays undetermined either way (docs/calibration.md, "Identifiability flags")."""
    truth = P.replace(m_1=P.m_1 * 1.1, J_1=P.J_1 * 0.9)
    ex = excitation(3.0, dt=0.001, band=(2.0, 200.0), rest=0.2, seed=0, directions=directions)
    pr = predict(ex, "ideal", truth)
    log = Log(ex.t, ex.U, w=pr.w[0], pose=pr.pose[0], metadata={"control_period": 0.001})
    fit = {"plant_params.m_1": {"lo": 4.0, "hi": 12.0}, "plant_params.J_1": {"lo": 0.1, "hi": 1.0, "log": True}}
    spec = parse_fit({"plant": "ideal", "fit": fit, "signals": {"w": {"noise": 0.01}, "pose": {"noise": 1e-4}}})
    res = identify_logs([log], spec, segment_s=0.5)
    par = res.idf.parameters()
    assert abs(res.identified.m_1 / truth.m_1 - 1) < 5e-3
    if "omega" in directions:
        assert not res.idf.frozen and abs(res.identified.J_1 / truth.J_1 - 1) < 5e-3
    else:
        assert par["plant_params.J_1"]["identifiable"] is False
        assert "the residual does not depend on it" in par["plant_params.J_1"]["reason"]
