"""The live twin's prediction and detector, measured (docs/live.md, "The prediction" and "The detector"); the
figures go into docs/live.md between ``<!-- live_detect -->`` and ``<!-- /live_detect -->``.

The robot is the twin itself, run as a robot would be: the paper's circle (R = 0.5 m, pi/10 rad/s) without
disturbance under RSTSM-HGO, started on its path, with hidden parameters that differ from Table 1
(:data:`ROBOT`) and a real robot's sensing (:data:`SENSING`: pose at 100 Hz, wheel speeds at 500 Hz with
noise, voltages at 1 kHz; the stream carries each sample once, NaN between). The twin beside it has the
robot's parameters (a calibration that found them).

1. The prediction ahead (:class:`mecanum_twin.live.predict.Horizon`) from the measured state every second of
   a nominal run on the twin (``--seconds`` long, from 5 s on): its compute time on each plant, and its pose
   1 s ahead against the pose measured then, open and closed loop.
2. The detector (:class:`mecanum_twin.live.detect.Detector`, 0.1 s windows, one false alarm an hour) on the
   innovations of the tracker (:class:`mecanum_twin.live.predict.Tracker`, 1 s segments, its rollers restarted
   at the measured wheel angles) on the twin,
   calibrated on one nominal run (:func:`mecanum_twin.live.detect.calibrate`) and run on another and on the
   same run with a fault from ``ONSETS``, injected as the fake robot injects a faults file's
   (:data:`FAULT_ROWS`, :mod:`mecanum_twin.live.faults`): +20 kg on the chassis (``payload``), wheel 2's
   ``k_a`` -30 % (``k_a``: the plant rebuilt with its ``k_a_scale``, its state carried over), wheel 1 slipping
   (``grip``: its rollers' floor friction 0.05 against 1); and the payload while the robot accelerates from
   rest (the scenario's own start, 5 cm off its path), beside the same start without it.
3. The false-alarm rate over ``--hour-s`` seconds of nominal stream with the ideal plant as the robot and the
   twin (an hour of the MuJoCo twin is too long for a benchmark): the innovations by
   :func:`mecanum_twin.logs.replay.predict` (the tracker's numbers, checked on the first seconds), the
   detector at 1, 10 and 100 false alarms an hour, each rate with its exact Poisson 95 % interval.
"""
from __future__ import annotations

import math
import time
from pathlib import Path

import numpy as np
from scipy import stats

from benchmarks.report import ROOT, write_marked
from mecanum_twin.io.logfile import Log
from mecanum_twin.live.detect import Detector, calibrate, window_means
from mecanum_twin.live.faults import Fault
from mecanum_twin.live.predict import SIGNALS, Horizon, Tracker, wheel_null
from mecanum_twin.live.robot import faulted_log
from mecanum_twin.logs import replay
from mecanum_twin.logs.logout import result_log
from mecanum_twin.sim.scenario import load_scenario
from mecanum_twin.sim.simulate import simulate_batch

W = math.pi / 10
ROBOT = {"m_1": 7.6, "k_v": 0.0012, "R_a_scale": [1.03, 0.98, 1.0, 1.02], "roller_damping": 0.002}
SENSING = {"noise_std": [5e-4, 5e-4, 2e-3], "sample_period": 0.01, "wheel_speed_noise_std": 0.05}
POSE_EVERY, WHEEL_EVERY = 10, 2        # rows of the 1 kHz log: the pose at 100 Hz, the wheel speeds at 500 Hz
# the faults, as the rows of a fake robot's faults file (mecanum_twin.live.faults): kind, wheel, value
FAULT_ROWS = {"payload +20 kg": ("payload", 0, 20.0), "wheel 2 k_a -30 %": ("k_a", 2, 0.7),
              "wheel 1 slipping": ("grip", 1, 0.05)}
FAULTS = tuple(FAULT_ROWS)
ONSETS = (10.3, 10.8)                  # s: mid-segment, and just before the tracker's restart at 11 s
REST_ONSET, REST_SECONDS = 0.3, 3.0    # the payload while the robot accelerates from rest, and that run's length
RATES = (1.0, 10.0, 100.0)             # false alarms an hour configured for the false-alarm hour
BLOCK = "live_detect"
QUICK = {"hour_s": 600.0, "seconds": 12.0}


# ------------------------------------------------------------------ the robot
def robot_scenario(plant: str, duration: float, seed: int, from_rest=False):
    """The robot's scenario: on its path at its speed, or (``from_rest``) the scenario's own start, at rest
    5 cm off the path, which the controller makes up for with a hard acceleration in the first second."""
    over = {"plant": plant, "duration": duration, "seed": seed}
    if not from_rest:
        over.update({"initial.offset": [0.0, 0.0, 0.0], "initial.velocity": [0.5 * W, 0.0, -W]})
    over.update({f"plant_params.{k}": v for k, v in ROBOT.items()})
    over.update({f"sensing.{k}": v for k, v in SENSING.items()})
    return load_scenario("circle_nominal", over)


def stream(lg: Log, t_offset: float = 0.0):
    """A run's log as the robot's stream: t, U, pose (NaN between its samples), wheel speeds and wheel angles
    (likewise: the joints' velocities and positions)."""
    n = len(lg.t)
    pose, w, phi = lg.pose.copy(), lg.w.copy(), lg.phi.copy()
    pose[np.arange(n) % POSE_EVERY != 0] = np.nan
    w[np.arange(n) % WHEEL_EVERY != 0] = np.nan
    phi[np.arange(n) % WHEEL_EVERY != 0] = np.nan
    return lg.t + t_offset, lg.U, pose, w, phi


def robot_stream(duration: float, seed: int, fault: str | None = None, onset: float = ONSETS[0], from_rest=False):
    """The robot's stream, with ``fault`` (one of :data:`FAULT_ROWS`) at ``onset`` injected as the fake robot's
    faults file would (:func:`mecanum_twin.live.robot.faulted_log`)."""
    sc = robot_scenario("mujoco", duration, seed, from_rest=from_rest)
    faults = [] if fault is None else [Fault(FAULT_ROWS[fault][0], onset, *FAULT_ROWS[fault][1:])]
    return sc, stream(faulted_log(sc, faults))


def innovations(plant: str, params, t, U, pose, w, phi=None) -> tuple[np.ndarray, float]:
    """The tracker's innovations (N, 7), measured minus predicted where sampled, and its time per sample [s]."""
    tr = Tracker(plant, params, step=1e-3)
    E = np.full((len(t), 7), np.nan)
    t0 = time.perf_counter()
    for k in range(len(t)):
        E[k] = tr.update(t[k], U[k], pose[k], w[k], None if phi is None else phi[k]).innovation(pose[k], w[k])
    return E, (time.perf_counter() - t0) / len(t)


# ------------------------------------------------------------------ 1. the prediction
def prediction(rep, seconds: float) -> None:
    sc, (t, U, pose, w, _) = robot_stream(seconds + 1.0, 11)
    p = sc.plant_params
    nominal = load_scenario("circle_nominal")
    starts = [k for k in range(len(t)) if t[k] >= 5.0 - 1e-9 and abs(t[k] - round(t[k])) < 1e-9
              and t[k] + 1.0 <= t[-1] + 1e-9]
    rep.line(f"1. prediction 1 s ahead from the measured state at t = {t[starts[0]]:.0f} .. {t[starts[-1]]:.0f} s "
             f"({len(starts)} starts) of a nominal {seconds + 1:g} s run on the twin")
    rows = []
    for plant in ("ideal", "mujoco"):
        for mode, scenario in (("open loop", None), ("closed loop", nominal)):
            h = Horizon(plant, p, scenario=scenario)
            first = h.predict(t[starts[0]], pose[starts[0]], w[starts[0]], U[starts[0]]).wall_s
            walls, cpus, errs = [], [], []
            for k in starts:
                f = h.predict(t[k], pose[k], w[k], U[k])
                walls.append(f.wall_s)
                cpus.append(f.cpu_s)
                errs.append(float(np.hypot(*(f.pose[0, -1, :2] - pose[k + 1000, :2]))))
            key = f"{plant} {mode}"
            target = ("<=", 50.0 if plant == "ideal" else 250.0)
            rep.figure(f"wall {key}", f"{key}: compute time of 1 s ahead (median)", 1e3 * np.median(walls), "ms",
                       target, ".1f", note=f"max {1e3 * max(walls):.1f} ms; CPU time median "
                                           f"{1e3 * np.median(cpus):.1f} ms; first call {1e3 * first:.0f} ms")
            rep.figure(f"error {key}", f"{key}: pose error 1 s ahead (max over starts)", 100 * max(errs), "cm",
                       ("<=", 5.0) if (plant, mode) == ("mujoco", "closed loop") else None, ".2f",
                       note=f"median {100 * np.median(errs):.2f} cm")
            rows.append([plant, mode, f"{1e3 * np.median(walls):.1f}", f"{1e3 * max(walls):.1f}",
                         f"{1e3 * np.median(cpus):.1f}",
                         f"{100 * np.median(errs):.2f}", f"{100 * max(errs):.2f}"])
    rep.table("prediction", ["plant", "mode", "time median [ms]", "time max [ms]", "CPU time median [ms]",
                             "error median [cm]", "error max [cm]"], rows, "The prediction 1 s ahead")


# ------------------------------------------------------------------ 2. the faults
def faults(rep, seconds: float) -> None:
    sc, (t, U, pose, w, phi) = robot_stream(20.0, 12)
    E, per_sample = innovations("mujoco", sc.plant_params, t, U, pose, w, phi)
    cal = calibrate(SIGNALS, t, E)
    rep.data["calibration"] = cal.as_dict()
    without = calibrate(SIGNALS, t, innovations("mujoco", sc.plant_params, t, U, pose, w)[0])
    rep.table("calibration", ["signal", "sample sd", "window-mean sd", "without wheel angles", "white noise's",
                              "inflation (measured)", "without wheel angles"],
              [[s, f"{cal.sigma[i]:.3g}", f"{cal.sd[i]:.3g}", f"{without.sd[i]:.3g}",
                f"{cal.sigma[i] / math.sqrt(cal.samples[i]):.3g}",
                f"{cal.inflation[i]:.2f} ({cal.measured_inflation[i]:.2f})",
                f"{without.inflation[i]:.2f} ({without.measured_inflation[i]:.2f})"] for i, s in enumerate(SIGNALS)],
              "The nominal innovations on the twin (m, rad, rad/s; the twin restarted at the measured wheel angles, "
              "and without them)")
    rep.line(f"2. detector calibrated on a nominal 20 s run on the twin (seed 12): chi-square scale "
             f"{cal.chi2_scale:.2f}, inflation " + ", ".join(f"{s} {v:.2f}" for s, v in zip(SIGNALS, cal.inflation)))
    rep.figure("tracker per sample", "the tracker on the twin, per received sample", 1e6 * per_sample, "us",
               ("<=", 1000.0), ".0f", note="1 kHz needs at most 1000 us")
    rows = []
    nominal = {}                        # from_rest -> the nominal run's window means (the same seed as the faults)
    cases = [(None, None, False)] + [(fault, onset, False) for fault in FAULTS for onset in ONSETS]
    cases += [(None, None, True), (FAULTS[0], REST_ONSET, True)]
    for fault, onset, from_rest in cases:
        length = REST_SECONDS if from_rest else seconds
        sc, (t, U, pose, w, phi) = robot_stream(length, 13, fault, onset if onset is not None else ONSETS[0],
                                                from_rest)
        E, _ = innovations("mujoco", sc.plant_params, t, U, pose, w, phi)
        dets = Detector(SIGNALS, dt=1e-3, calibration=cal, wheel_null=wheel_null(sc.plant_params)).run(t, E)
        means = window_means(t, E, 0.1)[0]
        name = (fault or "none (nominal)") + (", from rest" if from_rest else "")
        if fault is None:
            nominal[from_rest] = means
            rep.figure(f"nominal detections{' from rest' if from_rest else ''}",
                       f"{name} (seed 13): detections in {length:g} s", len(dets), "", None, ".0f")
            rows.append([name, "-", f"{len(dets)} in {length:g} s", "-", "-", "-"])
            continue
        # the fault's own effect: the window means against the nominal run's of the same seed (the same noise),
        # over the windows of the 0.5 s after the onset, in nominal standard deviations
        j0 = int(round(onset / 0.1))
        effect = float(np.nanmax(np.abs(means[j0:j0 + 5] - nominal[from_rest][j0:j0 + 5]) / cal.sd))
        before = [x for x in dets if x.t <= onset]
        after = [x for x in dets if x.t > onset]
        delay = after[0].t - onset if after else math.inf
        rep.figure(f"delay {name} {onset}", f"{name} at {onset:g} s: delay", delay, "s", ("<=", 0.5), ".2f",
                   note=(f"{after[0].guess}; signals {', '.join(after[0].signals)}" if after
                         else f"none in the {length - onset:.1f} s after the onset") +
                   f"; its effect in 0.5 s: {effect:.2g} sd" + (f"; {len(before)} before the onset" if before else ""))
        rows.append([name, f"{onset:g}", f"{delay:.2f}" if after else f"none in {length - onset:.1f} s",
                     after[0].kind if after else "-", ", ".join(after[0].signals) if after else "-", f"{effect:.2g}"])
    rep.table("faults", ["fault", "onset [s]", "delay [s]", "first guess", "signals crossed",
                         "largest effect in 0.5 s [sd]"], rows,
              "Detection of each fault (twin as robot and as twin)")


# ------------------------------------------------------------------ 3. the false-alarm hour
def poisson_interval(count: int, exposure_h: float) -> tuple[float, float]:
    """The exact (Garwood) 95 % interval of a Poisson rate from ``count`` events over ``exposure_h`` hours."""
    lo = 0.0 if count == 0 else stats.chi2.ppf(0.025, 2 * count) / 2
    hi = stats.chi2.ppf(0.975, 2 * count + 2) / 2
    return lo / exposure_h, hi / exposure_h


def hour_stream(hour_s: float, seed0: int, minute_s: float = 60.0):
    """``hour_s`` seconds of nominal stream on the ideal plant: runs of ``minute_s`` s (seeds from ``seed0``),
    end to end (each run's last row left out), as one log."""
    n = int(round(hour_s / minute_s))
    parts = []
    for lo in range(0, n, 10):
        scs = [robot_scenario("ideal", minute_s, seed0 + i) for i in range(lo, min(n, lo + 10))]
        for i, res in zip(range(lo, n), simulate_batch(scs)):
            t, U, pose, w, _ = stream(result_log(res), i * minute_s)
            parts.append((t[:-1], U[:-1], pose[:-1], w[:-1]))
    t, U, pose, w = (np.concatenate(c) for c in zip(*parts))
    return robot_scenario("ideal", minute_s, seed0).plant_params, Log(t, U, w=w, pose=pose)


def replay_innovations(log: Log, p) -> np.ndarray:
    pred = replay.predict(log, "ideal", p, segment_s=1.0, integration_step=1e-3)
    return np.column_stack([log.pose - pred.pose[0], log.w - pred.w[0]])


def false_alarm_hour(rep, hour_s: float) -> None:
    t0 = time.perf_counter()
    p, cal_log = hour_stream(300.0, 900)
    cal = calibrate(SIGNALS, cal_log.t, replay_innovations(cal_log, p))
    p, log = hour_stream(hour_s, 1000)
    E = replay_innovations(log, p)
    check = int(5.0 / 1e-3)
    tr, _ = innovations("ideal", p, log.t[:check], log.U[:check], log.pose[:check], log.w[:check])
    same = bool(np.allclose(tr, E[:check], rtol=0, atol=1e-12, equal_nan=True))
    rep.line(f"3. false alarms over {hour_s:g} s of nominal stream, the ideal plant as robot and twin (calibrated "
             f"on 300 s of other seeds; the tracker = replay on the first 5 s: {same}; "
             f"{time.perf_counter() - t0:.0f} s to make)")
    rows = []
    for rate in RATES:
        dets = Detector(SIGNALS, dt=1e-3, calibration=cal, false_alarms_per_hour=rate).run(log.t, E)
        lo, hi = poisson_interval(len(dets), hour_s / 3600.0)
        got = len(dets) / (hour_s / 3600.0)
        rep.figure(f"false alarms {rate:g}", f"configured {rate:g}/h: measured", got, "/h", None, ".3g",
                   note=f"{len(dets)} in {hour_s:g} s; 95 % interval {lo:.3g} .. {hi:.3g} /h")
        rows.append([f"{rate:g}", str(len(dets)), f"{got:.3g}", f"{lo:.3g} .. {hi:.3g}",
                     "yes" if lo <= rate else "no"])
    rep.table("false alarms", ["configured [/h]", "detections", "measured [/h]", "95 % interval [/h]",
                               "configured rate within or above"], rows,
              f"False alarms over {hour_s:g} s of nominal stream (ideal plant)")


# ------------------------------------------------------------------ the docs block
def docs_block(rep) -> list[str]:
    out = [f"Made by `{rep.command}`" + (f" ({rep.settings})" if rep.settings else "") + ":", ""]
    for t in rep.tables.values():
        out += [f"**{t.title}**", "", *t.markdown(), ""]
    return out[:-1]


def run(rep, hour_s: float = 3600.0, seconds: float = 14.0, docs: str = str(ROOT / "docs" / "live.md")) -> int:
    """``hour_s``: the false-alarm stream's length; ``seconds``: each fault run's; ``docs``: the file whose
    block is rewritten (``""``: none)."""
    rep.setting(f"twin as robot: circle at the paper's speed, faults at {', '.join(f'{o:g}' for o in ONSETS)} s "
                f"of {seconds:g} s runs; false alarms over {hour_s:g} s on the ideal plant")
    prediction(rep, seconds)
    faults(rep, seconds)
    false_alarm_hour(rep, hour_s)
    if docs:
        rep.line(f"{docs}: block {BLOCK} " + ("rewritten" if write_marked(Path(docs), BLOCK, docs_block(rep)) else
                                              "markers not found: left alone"))
    return 0
