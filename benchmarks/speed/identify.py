"""``mecanum-twin identify``'s library call: 6 parameters from 60 s of 1 kHz data, on the ideal model and the twin.

The data: ``excite``'s default floor program (multisines 0.5-200 Hz in (v_x, v_y, omega) through E) played on
the plant with hidden parameters (:data:`TRUTH`: k_a +8 %, R_a -5 %, k_v +30 %, m_1 +10 %, k_b -4 %, wheel 2's
k_a_scale +5 %), logged noise-free with wheel speeds, pose and currents; fitted over 2 s pieces with
:func:`mecanum_twin.studies.identify.run.identify_logs`, the noise levels given in ``[signals]`` (noise-free logs
need them, docs/calibration.md). Figures: the ideal model's wall time (target: under 60 s), and on the twin
(``twin``) a program ``twin_seconds`` long (x, y and omega parts, so translation and rotation are both excited),
pieces of 1 s (2 s from 30 s on): wall time, its floor (the engine time of its rollouts over the ``jobs``
processes) and their ratio (target <= 2x). Then (``anchor``, :mod:`benchmarks.speed.identify_anchor`) the
fit itself on a 3-parameter twin fit of a 20 s log without currents, per solver, beside the anchor's time.

Beside them (``speed``), a speed-commanded log on the ideal model (:mod:`benchmarks.speed.identify_speed`: 60 s
of ``excite --drive speed``'s program through the drivers, drive_kp, drive_ki and m_1 fitted over 2 s pieces)
and, per step, one residual batch of each log (its 2 s pieces, the fit's n + 1 parameter sets): microseconds
per run and grid step, the voltage log's (the compiled drive) beside the command log's (the Python loop of a
driver tick and a plant step per period).
"""
from __future__ import annotations

from mecanum_twin.io.logfile import Log
from mecanum_twin.logs.excite import excitation
from mecanum_twin.logs.replay import motor_current, predict
from mecanum_twin.model.params import Params
from mecanum_twin.studies.identify import parse_fit
from mecanum_twin.studies.identify.run import identify_logs

P = Params()
TRUTH = P.replace(k_a=P.k_a * 1.08, R_a=P.R_a * 0.95, k_v=P.k_v * 1.3, m_1=P.m_1 * 1.1, k_b=P.k_b * 0.96,
                  k_a_scale=(1.0, 1.05, 1.0, 1.0))
FIT = {"plant_params.k_a": {"lo": 0.005, "hi": 0.03, "log": True},
       "plant_params.R_a": {"lo": 1.0, "hi": 4.0, "log": True},
       "plant_params.k_v": {"lo": 1e-4, "hi": 1e-2, "log": True},
       "plant_params.m_1": {"lo": 4.0, "hi": 12.0},
       "plant_params.k_b": {"lo": 0.005, "hi": 0.03, "log": True},
       "plant_params.k_a_scale[1]": {"lo": 0.8, "hi": 1.2}}
NOISE = {"w": 0.05, "pose": 1e-4, "i": 0.01}      # the levels given in [signals]: rad/s, m and rad, A
TARGET_IDEAL_S, TARGET_TWIN_RATIO = 60.0, 2.0
QUICK = {"seconds": 10.0, "twin": False, "anchor": False}


def truth_of(key: str) -> float:
    """The hidden value of a fit key (``plant_params.k_a_scale[1]`` -> 1.05)."""
    label = key.removeprefix("plant_params.")
    v = getattr(TRUTH, label.split("[")[0])
    return float(v[int(label[-2])] if "[" in label else v)


def data(plant: str, seconds: float = 60.0):
    """The program, and what the plant with the hidden parameters does with it: (excitation log, w, pose, i)."""
    ex = excitation(seconds)
    pr = predict(ex, plant, TRUTH)
    return ex, pr.w[0], pr.pose[0], motor_current(TRUTH, ex.U, pr.w[0])


def spec(plant: str, **options):
    return parse_fit({"plant": plant, "fit": FIT, "signals": {k: {"noise": v} for k, v in NOISE.items()},
                      **({"options": options} if options else {})})


def _fit(rep, key: str, plant: str, seconds: float, jobs: int):
    ex, w, pose, i = data(plant, seconds)
    log = Log(ex.t, ex.U, w=w, pose=pose, i=i, metadata={"control_period": 0.001})
    res = identify_logs([log], spec(plant), segment_s=2.0 if seconds >= 30 or plant == "ideal" else 1.0, jobs=jobs)
    rows = []
    for k, e in res.idf.parameters().items():
        t = truth_of(k)
        rows.append([k.removeprefix("plant_params."), f"{t:.6g}", f"{e['value']:.6g}",
                     f"{100 * (e['value'] / t - 1):+.3f} %",
                     "n/a" if not e["ci95"] else f"[{e['ci95'][0]:.6g}, {e['ci95'][1]:.6g}]"])
    rep.line(f"{key}: {res.status}, {res.replays} replays, {len(res.idf.rounds)} round(s), frozen "
             f"{list(res.idf.frozen)}; engine {res.engine_s:.1f} s")
    rep.table(f"{key} parameters", ["parameter", "truth", "identified", "error", "ci95"], rows)
    return res


def _per_step(log, params, segment: float = 2.0) -> float:
    """Microseconds per run and grid step of one residual batch: ``predict`` of ``log``'s pieces for ``params``."""
    import time

    t0 = time.perf_counter()
    pr = predict(log, "ideal", params, segment)
    return 1e6 * (time.perf_counter() - t0) / (pr.steps * pr.batch_size)


def _speed(rep, seconds: float, volt_log) -> None:
    from benchmarks.speed import identify_speed as sp

    ex, w, pose = sp.data(seconds)
    log = sp.noisy(ex, w, pose, 0)
    res = identify_logs([log], sp.spec(), segment_s=2.0)
    rows = []
    for k, e in res.idf.parameters().items():
        t = sp.truth_of(k)
        rows.append([k.removeprefix("plant_params."), f"{t:.6g}", f"{e['value']:.6g}",
                     f"{100 * (e['value'] / t - 1):+.3f} %",
                     "n/a" if not e["ci95"] else f"[{e['ci95'][0]:.6g}, {e['ci95'][1]:.6g}]"])
    rep.line(f"speed: {res.status}, {res.replays} replays, wall {res.wall_s:.1f} s")
    rep.table("speed parameters", ["parameter", "truth", "identified", "error", "ci95"], rows)
    rep.figure("speed wall", f"speed log (ideal), {seconds:g} s at 1 kHz, 3 parameters: wall time", res.wall_s, "s",
               None, ".1f")
    v_us = _per_step(volt_log, [TRUTH] * 7)
    s_us = _per_step(log, [sp.TRUTH] * 4)
    rep.table("per step", ["log", "us per run and step"], [["voltages (compiled drive)", f"{v_us:.2f}"],
                                                           ["commands (through the drivers)", f"{s_us:.2f}"]],
              "one residual batch, ideal model, 2 s pieces")
    rep.figure("speed per step", "command log / voltage log, per run and step", s_us / v_us, "x", None, ".2f")


def run(rep, seconds: float = 60.0, twin: bool = True, twin_seconds: float = 10.0, jobs: int = 1,
        speed: bool = True, anchor: bool = True, solvers: list = ["trf", "lm", "lm-forward", "sysid"]) -> int:
    rep.setting(f"ideal: {seconds:g} s at 1 kHz, 6 parameters" + (f"; twin: {twin_seconds:g} s, {jobs} process(es)"
                                                                   if twin else ""))
    res = _fit(rep, "ideal", "ideal", seconds, 1)
    if speed:
        ex, w, pose, i = data("ideal", seconds)
        _speed(rep, seconds, Log(ex.t, ex.U, w=w, pose=pose, i=i, metadata={"control_period": 0.001}))
    rep.figure("ideal wall", f"ideal, {seconds:g} s at 1 kHz, 6 parameters: wall time", res.wall_s, "s",
               ("<", TARGET_IDEAL_S) if seconds == 60 else None, ".1f")
    if twin:
        res = _fit(rep, "twin", "mujoco", twin_seconds, jobs)
        floor = res.engine_s / jobs
        rep.figure("twin wall", f"twin, {twin_seconds:g} s at 1 kHz: wall time", res.wall_s, "s", None, ".1f",
                   f"floor (engine time / {jobs} process(es)) {floor:.1f} s")
        rep.figure("twin ratio", "twin, wall time / floor", res.wall_s / floor, "x", ("<=", TARGET_TWIN_RATIO), ".2f")
    if anchor:
        from benchmarks.speed.identify_anchor import anchor as fit_anchor   # noqa: PLC0415

        fit_anchor(rep, jobs=jobs, configs=solvers)
    return 0
