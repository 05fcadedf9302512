"""The fit itself against the anchor: ``identify`` on the twin, 3 parameters, a 20 s log without currents.

The data: ``excite``'s 20 s floor program played open loop on the twin with hidden parameters (:data:`TRUTH`:
k_a 0.01404, k_v 0.0013, m_1 7.7, as docs/calibration.md's worked example), white noise added (seeded) to the
wheel speeds (0.02 rad/s) and the pose (1e-4 m, 1e-4 m, 2e-4 rad), the levels given in ``[signals]``; no
currents. Fitted: ``k_a`` (the free one of ``k_a/R_a``: without currents ``R_a`` is not separable and is left
at nominal), ``k_v`` and ``m_1``, 2 s pieces, every 4th held out, ``jobs`` processes. Per solver
configuration (:data:`CONFIGS`) the fit's own counts (identify.json's ``solver``: trial points, Jacobians, runs,
run-steps, wall and CPU time of the fit alone, without the validation, the figures or the data's making) and
the estimates, beside :data:`ANCHOR_S`.

The anchor: ``mujoco.sysid``'s fit of the same kind of log (its default optimizer ``mujoco.minimize.
least_squares`` with ``mu_factor = 10``) took :data:`ANCHOR_S` seconds on the machine where it was measured (a
figure given, not measured here). The ``lm-forward`` configuration is that optimizer with that damping schedule
and sysid's difference scheme (forward, one batch of n runs) on identify's own residual, run here: its counts
are what sysid's optimizer spends on this residual.
"""
from __future__ import annotations

import numpy as np

from mecanum_twin.io.logfile import Log
from mecanum_twin.logs.excite import excitation
from mecanum_twin.logs.replay import predict
from mecanum_twin.model.params import Params
from mecanum_twin.studies.identify import parse_fit
from mecanum_twin.studies.identify.run import identify_logs

P = Params()
TRUTH = P.replace(k_a=0.01404, k_v=0.0013, m_1=7.7)
FIT = {"plant_params.k_a": {"lo": 0.005, "hi": 0.03, "log": True},
       "plant_params.k_v": {"lo": 1e-4, "hi": 1e-2, "log": True},
       "plant_params.m_1": {"lo": 4.0, "hi": 12.0}}
NOISE = {"w": 0.02, "x": 1e-4, "y": 1e-4, "theta": 2e-4}
ANCHOR_S = 29.0          # s: mujoco.sysid with mu_factor = 10 on this fit (given; measured elsewhere)
# name -> [options]: today's default, the "lm" solver with the twin's central differences, and with forward
# differences in the iterations (the central Jacobian only at the optimum, for the intervals and flags)
CONFIGS = {"trf": {}, "lm": {"solver": "lm"}, "lm-forward": {"solver": "lm", "fd_iterate": "forward"}}
# and "sysid": mujoco.sysid.optimize itself (optimizer "mujoco", mu_factor 10, its forward differences at the
# twin's step 1e-3) on identify's residual of the same pieces (the mujoco[sysid] extra installed; else skipped)
SYSID_EPS = 1e-3


def data(seconds: float = 20.0, seed: int = 0) -> Log:
    """The 20 s twin log: the program's voltages, the hidden twin's wheel speeds and pose plus noise."""
    ex = excitation(seconds)
    pr = predict(ex, "mujoco", TRUTH)
    rng = np.random.default_rng(seed)
    w = pr.w[0] + rng.normal(0.0, NOISE["w"], pr.w[0].shape)
    pose = pr.pose[0] + rng.normal(0.0, 1.0, pr.pose[0].shape) * np.array([NOISE["x"], NOISE["y"], NOISE["theta"]])
    return Log(ex.t, ex.U, w=w, pose=pose, metadata={"control_period": 0.001})


def _half(entry: dict) -> str:
    """The 95 % interval's half-width relative to the value (the mean of its two sides), or "-" for none."""
    if not entry.get("ci95"):
        return "-"
    lo, hi = entry["ci95"]
    return f"{50 * (hi - lo) / abs(entry['value']):.2g} %"


def spec(**options):
    return parse_fit({"plant": "mujoco", "fit": FIT, "signals": {k: {"noise": v} for k, v in NOISE.items()},
                      **({"options": options} if options else {})})


def sysid_fit(log: Log, jobs: int = 1) -> dict | None:
    """``mujoco.sysid.optimize`` on identify's residual (the fit's pieces, weights and scaled space, reached
    through run.py's own parts: the same residual vector, bit for bit): its counts, time and estimates; None
    where mujoco.sysid's extra is not installed."""
    import contextlib
    import io
    import time

    import mujoco.sysid as sysid

    from mecanum_twin.studies.identify import run as R
    from mecanum_twin.studies.identify.solve import params_residual

    if not hasattr(sysid, "optimize"):
        return None
    sp = spec()
    fit_cuts, _ = R.split_pieces([log], 2.0, hold_out=True)
    replay = R._Replays("mujoco", None, jobs)
    parts = R._parts(sp, [log], fit_cuts, [R.noise_floor(sp, log)])
    residual = params_residual(sp, R._residual_fn(parts, replay), P)
    ps, count = sp.params, {"batches": 0, "runs": 0}

    def residual_fn(x, params):
        X = np.asarray(x, float)
        cols = X.reshape(len(ps), -1)
        vals = [np.array([float(p.to_x(z)) for p, z in zip(ps, cols[:, k])]) for k in range(cols.shape[1])]
        count["batches"] += 1
        count["runs"] += len(vals)
        out = np.stack(residual(vals), 1)
        return [out if X.ndim > 1 else out[:, 0]], None, None

    pd = sysid.ParameterDict({p.label: sysid.Parameter(p.label, 1.0, *p.z_bounds) for p in ps})
    t0, c0 = time.perf_counter(), time.process_time()
    try:
        with contextlib.redirect_stdout(io.StringIO()) as said:
            opt, _ = sysid.optimize(pd, residual_fn, optimizer="mujoco", verbose=False, mu_factor=10.0,
                                    eps=SYSID_EPS)
    finally:
        replay.close()
    wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    last = [ln for ln in said.getvalue().splitlines() if ln.startswith("Terminated")]
    return {"iterations": sum(ln.startswith("iter:") for ln in said.getvalue().splitlines()),
            "runs": count["runs"], "batches": count["batches"], "run_steps": replay.steps, "wall_s": wall,
            "cpu_s": cpu, "values": [float(p.to_x(z)) for p, z in zip(ps, opt.as_vector())],
            "stop": last[0] if last else ""}


def anchor(rep, seconds: float = 20.0, jobs: int = 1, configs=tuple(CONFIGS)) -> None:
    """``python -m benchmarks speed identify``'s part on the anchor (``--anchor=false`` leaves it out)."""
    rep.line(f"anchor fit: twin, {seconds:g} s at 1 kHz, no currents, 3 parameters (k_a, k_v, m_1), 2 s pieces, "
                f"{jobs} process(es); anchor {ANCHOR_S:g} s (mujoco.sysid, mu_factor 10, given)")
    log = data(seconds)
    rows = []
    for name in configs:
        if name == "sysid":
            c = sysid_fit(log, jobs)
            if c is None:
                rep.line("sysid: not run (mujoco.sysid's extra is not installed: pip install 'mujoco[sysid]')")
                continue
            rows.append(["mujoco.sysid", c["stop"], "-", c["iterations"], c["runs"], f"{c['run_steps']:,}",
                         f"{c['wall_s']:.1f}", f"{c['cpu_s']:.1f}", "-", *(f"{v:.5g}" for v in c["values"])])
            rep.figure("sysid fit wall", "mujoco.sysid: the fit's wall time", c["wall_s"], "s", None, ".1f",
                       f"{c['runs']} runs, {c['cpu_s']:.1f} s CPU")
            continue
        res = identify_logs([log], spec(**CONFIGS[name]), segment_s=2.0, jobs=jobs)
        c = res.to_json()["solver"]
        est = res.idf.parameters()
        rows.append([name, res.status, c["evaluations"], c["jacobians"], c["runs"], f"{c['run_steps']:,}",
                     f"{c['wall_s']:.1f}", f"{c['cpu_s']:.1f}", f"{res.wall_s:.1f}",
                     *(f"{est[k]['value']:.5g} +-{_half(est[k])}" for k in FIT)])
        rep.figure(f"{name} fit wall", f"{name}: the fit's wall time", c["wall_s"], "s", ("<=", ANCHOR_S), ".1f",
                   f"{c['runs']} runs, {c['cpu_s']:.1f} s CPU")
    rep.table("anchor", ["solver", "status", "evaluations", "Jacobians", "runs", "run-steps", "fit wall [s]",
                         "fit CPU [s]", "identify_logs wall [s]", *(k.removeprefix("plant_params.") for k in FIT)],
              rows, f"truth: k_a {TRUTH.k_a:g}, k_v {TRUTH.k_v:g}, m_1 {TRUTH.m_1:g}")
