"""Identification experiments (mecanum_twin.logs.excite) and their open-loop playback (logs.playback):
determinism, band, supply limit, the floor bound, lifted vs floor, E's column space, and that the loop
applies the program's voltages."""
from __future__ import annotations

import math
import tomllib

import numpy as np
import pytest

from mecanum_twin.model.kinematics import robot_to_world
from mecanum_twin.logs import read_log
from mecanum_twin.logs.excite import (ExcitationError, direction_patterns, excitation, excursion, multisine,
    null_direction, prbs, volts_per_wheel_speed, write_experiment)
from mecanum_twin.blocks.playback import VoltageProgram
from mecanum_twin.model.params import E_matrix, Params
from mecanum_twin.sim.scenario import build_scenario
from mecanum_twin.sim.simulate import simulate

P = Params()
SHORT = dict(seconds=6.0, rest=0.5, band=(1.0, 200.0))     # 3 parts of 1.5 s (whole 1 s periods)


def part_rows(log, part):
    return slice(int(round(part["start"] / log.metadata["excitation"]["dt"])),
                 int(round(part["stop"] / log.metadata["excitation"]["dt"])))


def test_volts_per_wheel_speed_is_the_motor_models_ratio():
    p = Params(k_v=2e-3, R_a=2.5)
    # eq. (3): D = r_e^2 (k_a k_b / R_a + k_v) E^T E against the input gain r_e k_a / R_a
    assert volts_per_wheel_speed(p) == pytest.approx(64.0 * (0.0133 + 2e-3 * 2.5 / 0.013), rel=1e-14)


def test_deterministic_from_the_seed():
    for kind in ("multisine", "prbs"):
        a = excitation(kind=kind, seed=3, **SHORT)
        b = excitation(kind=kind, seed=3, **SHORT)
        c = excitation(kind=kind, seed=4, **SHORT)
        assert np.array_equal(a.U, b.U) and np.array_equal(a.t, b.t)
        assert a.metadata == b.metadata
        assert not np.array_equal(a.U, c.U)


def test_multisine_energy_lies_in_the_stated_band():
    log = excitation(**SHORT)
    ex = log.metadata["excitation"]
    assert ex["band"] == [1.0, 200.0]
    for part in ex["parts"]:
        u = log.U[part_rows(log, part), 0]
        S = np.abs(np.fft.rfft(u)) ** 2
        f = np.fft.rfftfreq(len(u), ex["dt"])
        inside = (f >= 1.0 - 1e-9) & (f <= 200.0 + 1e-9)
        assert S[~inside].sum() < 1e-20 * S.sum()
        lines = S[inside & (np.abs(f - np.round(f)) < 1e-9)]
        assert len(lines) == 200 and lines.min() > 0.5 * lines.max()     # flat: equal lines (to the ZOH)
    # the band's top reaches the motors' corner frequency on the floor, 1 / (2 pi M_11 / D_11)
    from mecanum_twin.model.params import D_matrix, M_matrix
    tau = M_matrix(P)[0, 0] / D_matrix(P)[0, 0]
    assert 1e-3 < tau < 2e-3 and ex["band"][1] > 1 / (2 * math.pi * tau)


def test_prbs_spectrum_is_the_clocked_sequences():
    s = prbs(16000, 1e-3, 0.002, np.random.default_rng(0))
    assert abs(s.mean()) < 1e-12 and np.abs(s).max() == pytest.approx(1.0)
    S = np.abs(np.fft.rfft(s)) ** 2
    f = np.fft.rfftfreq(len(s), 1e-3)
    frac = S[f <= 0.443 / 0.002].sum() / S.sum()
    # two samples per bit: the power density is cos^2(pi f dt) on [0, 1/(2 dt)]
    x = 0.443 / 0.002 * 1e-3
    theory = (x / 2 + math.sin(2 * math.pi * x) / (4 * math.pi)) / 0.25
    assert frac == pytest.approx(theory, abs=0.02)


def test_schroeder_multisine_has_a_low_crest_factor():
    s = multisine(2000, 1e-3, (0.5, 200.0))
    crest = np.abs(s).max() / np.sqrt(np.mean(s**2))
    assert np.abs(s).max() == pytest.approx(1.0) and crest < 2.0      # random phases give about 3-4


def test_supply_limit_is_respected_and_said():
    with pytest.warns(UserWarning, match="scaled down"):
        log = excitation(amplitude=(20.0, 6.0, 15.0), supply=12.0, mode="lifted", **{**SHORT, "seconds": 12.0})
    ex = log.metadata["excitation"]
    assert ex["amplitude"] == [12.0, 6.0, 12.0] and ex["requested_amplitude"] == [20.0, 6.0, 15.0]
    assert np.abs(log.U).max() <= 12.0 + 1e-12 and "supply" in log.metadata["notes"]
    for part, a in zip(ex["parts"][::2], ex["amplitude"]):
        assert np.abs(log.U[part_rows(log, part)]).max() == pytest.approx(a)


def test_floor_bound_and_refusal():
    log = excitation(**SHORT)
    ex = log.metadata["excitation"]["excursion"]
    assert 0 < ex["distance"] <= 0.25 and 0 < ex["speed"] <= 0.2 and 0 < ex["traction"] <= 1
    # the quasi-static estimate: wheel speeds U / volts_per_wheel_speed, body velocity through E^+, integrated
    w = log.U / volts_per_wheel_speed(P)
    v = w @ np.linalg.pinv(E_matrix(P)).T
    q = np.zeros(3)
    dist = 0.0
    for k in range(len(log.t) - 1):
        q = q + robot_to_world(q[2], v[k]) * 1e-3
        dist = max(dist, math.hypot(q[0], q[1]))
    assert ex["distance"] == pytest.approx(dist, rel=0.1)
    assert ex == excursion(log, P)
    with pytest.raises(ExcitationError) as err:
        excitation(amplitude=4.0, area=1.5 * ex["distance"], **SHORT)    # twice the amplitude
    msg = str(err.value)
    assert "\n" not in msg and "amplitude" in msg and "area = " in msg
    with pytest.raises(ExcitationError, match="max_speed"):
        excitation(max_speed=0.5 * ex["speed"], **SHORT)
    # traction: a linear model, so twice the amplitude needs twice the friction, refused above the floor's
    with pytest.raises(ExcitationError, match="friction") as err:
        excitation(amplitude=4.0, **SHORT)
    assert f"needs {2 * ex['traction']:.3g} times" in str(err.value)
    assert excitation(amplitude=4.0, friction=2.0 * ex["traction"] * 1.01, **SHORT).metadata["excitation"][
        "excursion"]["traction"] == pytest.approx(1 / 1.01, rel=1e-9)


def test_lifted_and_floor_differ_as_documented():
    floor = excitation(**SHORT)
    lifted = excitation(mode="lifted", seconds=12.0, rest=0.5, band=(1.0, 200.0))
    fe, le = floor.metadata["excitation"], lifted.metadata["excitation"]
    assert "excursion" in fe and "excursion" not in le
    assert [p["signal"] for p in fe["parts"]] == ["multisine"] * 3
    assert [p["signal"] for p in le["parts"]] == ["multisine", "steps"] * 3
    for part in fe["parts"]:                                           # floor: zero mean, so it stays put
        assert np.abs(floor.U[part_rows(floor, part)].mean(0)).max() < 1e-12
    steps = [p for p in le["parts"] if p["signal"] == "steps"]
    u = lifted.U[part_rows(lifted, steps[0]), 0]
    assert sorted(set(np.round(u / 2.0, 12))) == sorted({-1.0, -0.5, -0.25, -0.1, 0.1, 0.25, 0.5, 1.0})
    assert "air" in lifted.metadata["notes"]


@pytest.mark.parametrize("kind", ["multisine", "prbs"])
def test_program_lies_in_E_column_space(kind):
    n = null_direction(P)
    assert np.allclose(n @ E_matrix(P), 0.0, atol=1e-12) and np.allclose(np.abs(n), 0.5)
    log = excitation(kind=kind, **SHORT)
    assert np.abs(log.U @ n).max() < 1e-12 * np.abs(log.U).max()
    # each part is its direction's column of E: the other two directions' components vanish
    pat = direction_patterns(P)
    for j, part in enumerate(log.metadata["excitation"]["parts"]):
        u = log.U[part_rows(log, part)]
        for i in range(3):
            if i != j:
                assert np.abs(u @ pat[i]).max() < 1e-12
    # independent per-motor signals put a quarter of their power into the left null space (the wheels fight)
    rng = np.random.default_rng(0)
    indep = np.column_stack([prbs(20000, 1e-3, 0.002, rng) for _ in range(4)])
    assert np.mean((indep @ n) ** 2) / np.mean(np.sum(indep**2, 1)) == pytest.approx(0.25, abs=0.02)


def test_bad_arguments_one_line():
    for kw, key in [(dict(kind="sine"), "kind"), (dict(mode="air"), "mode"), (dict(seconds=1.0), "seconds"),
                    (dict(band=(0.3, 200.0)), "band"), (dict(band=(1.0, 900.0)), "band"),
                    (dict(kind="prbs", clock=0.0015), "clock"), (dict(amplitude=-1.0), "amplitude"),
                    (dict(amplitude="6 V"), "amplitude"), (dict(amplitude=(1.0, 2.0)), "amplitude"),
                    (dict(directions=("x", "z")), "directions")]:
        with pytest.raises(ExcitationError) as err:
            excitation(**{**SHORT, **kw})
        assert str(err.value).startswith(f"excite: {key} = ") and "\n" not in str(err.value)


def test_written_experiment_reads_back_and_plays_its_voltages(tmp_path):
    csv_path, toml_path = write_experiment(tmp_path, seconds=3.0, rest=0.2, band=(2.0, 200.0))
    log = read_log(csv_path)
    made = excitation(3.0, rest=0.2, band=(2.0, 200.0))
    assert np.array_equal(log.U, made.U) and log.metadata == made.metadata
    raw = tomllib.loads(toml_path.read_text())
    assert raw["controller"] == {"kind": "program", "file": "program.csv"}
    assert raw["observer"] == {"kind": "exact"} and raw["disturbance"] == {"kind": "none"}
    assert raw["duration"] == 3.0 and raw["control_period"] == 0.001
    # the rest of the scenario is valid as it stands; the program controller is passed in (its registration
    # as controller.kind = "program" belongs to controllers.py)
    sc = build_scenario({k: v for k, v in raw.items() if k != "controller"}, str(toml_path))
    ctrl = VoltageProgram(sc.params, file=csv_path)
    res = simulate(sc, controller=ctrl)
    assert res.complete and len(res.U) == len(log.t) + 1
    diff = np.abs(res.U[:-1] - log.U)
    # eq. (23) after its inverse: E (E^T E)^-1 E^T and a rotation there and back, exact to rounding only
    # (measured: two thirds of the nonzero voltages to the bit, the rest within 2 ulp)
    nz = log.U != 0
    assert (diff[nz] <= 4 * np.spacing(np.abs(log.U[nz]))).all() and (diff[~nz] < 1e-15).all()
    assert np.array_equal(res.U[-1], log.U[-1])            # held after the last row
    # the plant moved as the program says (open loop, ideal model): the excursion of the metadata
    q = res.q
    assert np.hypot(q[:, 0], q[:, 1]).max() == pytest.approx(log.metadata["excitation"]["excursion"]["distance"],
                                                             rel=1e-6)


def test_playback_cannot_play_a_null_space_program():
    # a program along E's left null space is removed by eq. (23): the loop applies (about) zero volts
    from mecanum_twin.logs import Log
    n = null_direction(P)
    t = np.arange(100) * 1e-3
    prog = Log(t, np.outer(np.ones(100), 5.0 * n))
    ctrl = VoltageProgram(P, prog)
    sc = build_scenario({"duration": 0.1, "observer": {"kind": "exact"}, "disturbance": {"kind": "none"}})
    res = simulate(sc, controller=ctrl)
    assert np.abs(res.U).max() < 1e-12


def test_lifted_experiment_scenario_says_it_plays_on_the_floor(tmp_path):
    csv_path, toml_path = write_experiment(tmp_path, seconds=12.0, mode="lifted", kind="prbs", rest=0.5, name="lift")
    text = toml_path.read_text()
    assert toml_path.name == "lift.toml" and "no lifted option" in text
    raw = tomllib.loads(text)
    assert raw["name"] == "lift" and raw["duration"] == 12.0
    assert read_log(csv_path).metadata["excitation"]["mode"] == "lifted"


def test_a_refused_program_writes_nothing(tmp_path):
    with pytest.raises(ExcitationError):
        write_experiment(tmp_path / "out", amplitude=6.0, **SHORT)
    assert not (tmp_path / "out").exists()


def test_excite_command_writes_a_program_the_twin_can_play(tmp_path, capsys):
    from mecanum_twin.cli.main import main
    from mecanum_twin.sim.scenario import load_scenario

    out = tmp_path / "exp"
    assert main(["excite", "--seconds", "10", "--seed", "3", "--out", str(out)]) == 0
    log = read_log(out / "program.csv")
    np.testing.assert_array_equal(log.U, excitation(10.0, seed=3).U)     # the command is the function
    sc = load_scenario(out / "excite.toml")
    assert sc.controller == "program" and sc.duration == 10.0
    # refused: more than the floor's traction; one line, exit 2, nothing written
    bad = tmp_path / "bad"
    capsys.readouterr()
    assert main(["excite", "--seconds", "10", "--amplitude", "8", "--out", str(bad)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "amplitude" in err[0] and not bad.exists()
