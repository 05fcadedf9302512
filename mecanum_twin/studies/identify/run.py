"""Identification from logs (issue 18; docs/calibration.md, "The command"): the replay-based residual over all
logs' pieces, the checks of what the logs can tell, the held-out validation, and what the command writes.

:func:`identify_logs` is the library call behind ``mecanum-twin identify``:

* every fit log is cut into pieces (:func:`mecanum_twin.logs.replay.pieces`: its gaps, and every ``segment``
  seconds: multiple shooting), each restarted from the logged state;
* without ``--validate`` logs, every 4th piece (pieces 3, 7, 11, ... counted over all fit logs in order; with
  fewer than 4 pieces the last one, when there are 2 or more) is held out for the validation and never fitted;
* one call of the residual is ONE ``predict`` per log with the whole list of candidate parameter sets (so a
  Jacobian is one batch per log); per signal ``s`` logged, ``(predicted_s - logged_s) / noise_s`` over the
  fitted rows where the log has a sample (the NaN cells are dropped by the log's own mask, the same for every
  parameter set), ``noise_s`` from the fit file's ``[signals]`` or else estimated from each log with
  :func:`~mecanum_twin.logs.replay.noise_level` (never the signal's norm);
* a log of wheel-speed or twist commands (no voltages) is replayed through the motor drivers
  (:func:`~mecanum_twin.logs.replay.replay_inputs`: the voltages where a log has them, else its commands), so
  the drivers' gains (``drive_kp``, ``drive_ki``, ``drive_kff``, their per-wheel scales) are fitted beside the
  motors' and the chassis' parameters;
* refused, in one line (:class:`~.spec.FitError`, exit 2): a log whose inputs never change (no excitation),
  a fitted parameter whose signals (:data:`NEEDS`) no fit log has, ``--validate`` logs with other signal
  columns than the fit logs.
"""
from __future__ import annotations

import dataclasses
import math
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import numpy as np

from mecanum_twin.model.params import MOTOR_FIELDS, Params, motor_terms
from mecanum_twin.studies.identify.identifiability import Identification, Structure, identify, summary
from mecanum_twin.studies.identify.solve import params_residual
from mecanum_twin.studies.identify.spec import SIGNAL_GROUPS, FitError, FitSpec

DEFAULT_SEGMENT_S = 2.0     # s: pieces when neither --segment nor the fit file's options.segment says
HOLD_OUT_EVERY = 4          # without --validate, every 4th piece is held out
MUCH_WORSE = 2.0            # validation RMS (noise units) above this x the fit's: "validation much worse than fit"

# Which logged signals a fitted parameter needs (any one group of the tuple suffices), from the physics:
# the wheel-side quantities (motor constants, rotor inertia, per-wheel factors, gearbox friction, delay) act
# on each wheel's torque: only the wheel speeds (or the currents) see a wheel by itself; through the chassis
# pose the four wheels' effects are summed and mixed with the chassis inertia, and dry friction F_c shows as
# the dead band of each wheel's speed. The chassis quantities (masses, inertias, geometry, payload, the
# rollers' floor contact) move the chassis: wheel speeds or pose.
_WHEEL = ("w", "i")
_CHASSIS = ("w", "pose")
NEEDS: dict[str, tuple[str, ...]] = {
    **{n: _WHEEL for n in ("R_a", "k_a", "k_b", "k_v", "J_m", "r_e", "motor_delay", "R_a_scale", "k_a_scale",
                           "k_b_scale", "k_v_scale")},
    "F_c": ("w",),
    "roller_damping": ("w",),
    **{n: _CHASSIS for n in ("m_1", "m_2", "J_1", "J_2", "J_3", "r", "l_1", "l_2", "payload_mass",
                             "floor_friction")},
    # the drivers' gains set each wheel's voltage from its speed error: seen per wheel, and summed by the chassis
    **{n: _CHASSIS for n in ("drive_kp", "drive_ki", "drive_kff", "drive_kp_scale", "drive_ki_scale",
                             "drive_kff_scale")},
}
DRIVER_FIELDS = ("drive_kp", "drive_ki", "drive_kff", "drive_kp_scale", "drive_ki_scale", "drive_kff_scale")
NOMINAL, IDENTIFIED = 0, 1     # the parameter sets of the errors' and the report's predictions, in this order
POSE_OFFSET_SIGNALS = ("x", "y", "theta")   # a shift of these leaves the model unchanged (piece_error)
GROUP_NAMES = {"w": "wheel speeds (w1..w4)", "i": "currents (i1..i4)", "pose": "pose (x, y, theta)"}


def _group_of(signal: str) -> str:
    return next(g for g, members in SIGNAL_GROUPS.items() if signal in members)


def log_signals(log) -> tuple[str, ...]:
    """The signals a log carries (at least one sample), in replay's order."""
    from mecanum_twin.logs.replay import SIGNALS, logged

    have = logged(log)
    return tuple(s for s in SIGNALS if s in have and np.isfinite(have[s]).any())


# ------------------------------------------------------------------ checks

def motor_structure(spec: FitSpec, logs: Sequence, base: Params) -> Structure | None:
    """Without currents in any fit log the motors' fields enter only through ``motor_terms`` (model/params.py):
    the directions that keep those are flagged exactly, not from the noisy Jacobian. None where a log has
    currents (they see ``R_a`` and ``k_b`` by themselves)."""
    if any(_group_of(s) == "i" for log in logs for s in log_signals(log)):
        return None
    return Structure(frozenset(MOTOR_FIELDS), lambda values: motor_terms(spec.to_params(values, base)),
                     "without currents the motors enter only through k_a/R_a and k_a k_b/R_a + k_v per wheel")

def check_logs(logs: Sequence, names: Sequence[str], spec: FitSpec, validate: Sequence = (),
               validate_names: Sequence[str] = (), *, plant: str | None = None, base: Params | None = None) -> None:
    """Refuse (FitError, one line) what the fit cannot use; see the module's docstring. With ``base`` (the
    nominal parameters), also the replay's timing on ``plant`` (default the spec's): :func:`_check_timing`."""
    from mecanum_twin.io.logfile import LogError
    from mecanum_twin.logs.commands import wheel_setpoints
    from mecanum_twin.logs.replay import replay_inputs

    kinds = []
    for log, name in zip([*logs, *validate], [*names, *validate_names]):
        try:
            kinds.append(replay_inputs(log))
        except LogError as exc:
            raise FitError(f"{name}: {str(exc).removeprefix('log: ')}") from None
    for log, name, kind in zip(logs, names, kinds):
        if not log_signals(log):
            raise FitError(f"{name}: no logged signal (wheel speeds, pose or currents); allowed: a log with at "
                           "least one of them to compare the prediction with")
        held, what = (log.U, "voltages U1..U4") if kind == "voltage" else (wheel_setpoints(log), "wheel-speed commands")
        if len(log.t) < 3 or not np.any(np.ptp(held, axis=0) > 0):
            raise FitError(f"{name}: no excitation: the {what} are constant over the log, so its data "
                           "cannot tell the parameters apart; allowed: a log of a varying program "
                           "(mecanum-twin excite writes one)")
    if base is not None:
        _check_timing([*logs, *validate], [*names, *validate_names], plant or spec.plant,
                      spec.to_params(spec.init_values(), base))
    if "command" not in kinds[:len(logs)]:
        driven = [p.key for p in spec.params if p.name in DRIVER_FIELDS]
        if driven:
            raise FitError(f"{spec.source}: {driven[0]}: a motor driver's gain, and the fit logs are replayed by "
                           "their voltages (the drivers are not in that replay); allowed: a log of wheel-speed or "
                           "twist commands")
    groups = {_group_of(s) for log in logs for s in log_signals(log)}
    for p in spec.params:
        need = NEEDS.get(p.name, _CHASSIS)
        if not groups & set(need):
            raise FitError(f"{spec.source}: {p.key}: the fit logs have no {' or '.join(GROUP_NAMES[g] for g in need)}, "
                           f"which it needs (docs/calibration.md, 'Which signals a parameter needs'); they have: "
                           f"{', '.join(GROUP_NAMES[g] for g in sorted(groups)) or 'none'}")
    fit_cols = sorted({s for log in logs for s in log_signals(log)})
    for log, name in zip(validate, validate_names):
        cols = sorted(log_signals(log))
        if cols != fit_cols:
            raise FitError(f"--validate {name}: its signal columns ({', '.join(cols)}) differ from the fit logs' "
                           f"({', '.join(fit_cols)}); allowed: validation logs with the same columns")


def _check_timing(logs: Sequence, names: Sequence[str], plant: str, p: Params) -> None:
    """The replay's timing checked up front (:func:`~mecanum_twin.logs.replay.check_replay`: a command log's
    drivers' period against its sample interval and the plant's step), one line naming the log."""
    from mecanum_twin.io.logfile import LogError
    from mecanum_twin.logs.replay import check_replay, replay_inputs
    from mecanum_twin.logs.setup import log_setup

    for log, name in zip(logs, names):
        if replay_inputs(log) != "command":      # a voltage log's grid is its samples: nothing to check
            continue
        try:
            check_replay(log, plant, p, setup=log_setup(log))
        except LogError as exc:
            raise FitError(f"{name}: {str(exc).removeprefix('log: ')}") from None


# ------------------------------------------------------------------ pieces, weights, residual
def split_pieces(logs: Sequence, segment_s: float | None, hold_out: bool) -> tuple[list[tuple], list[tuple]]:
    """Per log, the pieces fitted and the pieces held out: ``(fit, held)``, each a list (per log) of tuples of
    row ranges. ``hold_out``: every :data:`HOLD_OUT_EVERY`-th piece over all logs in order (the last piece
    when there are fewer; none with a single piece)."""
    from mecanum_twin.logs.replay import pieces

    per = [pieces(log, segment_s) for log in logs]
    flat = [(k, pc) for k, ps in enumerate(per) for pc in ps]
    held_idx: set[int] = set()
    if hold_out:
        held_idx = {j for j in range(len(flat)) if j % HOLD_OUT_EVERY == HOLD_OUT_EVERY - 1}
        if not held_idx and len(flat) >= 2:
            held_idx = {len(flat) - 1}
    fit = [tuple(pc for j, (k2, pc) in enumerate(flat) if k2 == k and j not in held_idx) for k in range(len(logs))]
    held = [tuple(pc for j, (k2, pc) in enumerate(flat) if k2 == k and j in held_idx) for k in range(len(logs))]
    return fit, held


def with_pieces(log, cut: tuple):
    """``log`` whose segments are exactly the row ranges ``cut``: ``predict(..., segment_s=None)`` replays those
    pieces only (the other rows stay NaN)."""
    return dataclasses.replace(log, segments=tuple(cut))


def noise_floor(spec: FitSpec, log) -> dict[str, float]:
    """Per signal of ``log``: the noise (1 sigma) its residual is divided by: the fit file's ``[signals]``
    noise, else the log's own estimate (:func:`~mecanum_twin.logs.replay.noise_level`); an estimate of 0 (a
    signal constant to the bit) takes the smallest positive one of its group, else 1 (the signal's unit)."""
    from mecanum_twin.logs.replay import noise_level

    est = noise_level(log)
    out = {}
    for s in log_signals(log):
        given = spec.signals.get(s, {}).get("noise")
        if given is not None:
            out[s] = float(given)
            continue
        v = est.get(s)
        if not v or not v > 0:
            group = [est.get(t) for t in SIGNAL_GROUPS[_group_of(s)] if est.get(t)]
            v = min(group) if group else 1.0
        out[s] = float(v)
    return out


def _mask(log, cut: tuple) -> dict[str, np.ndarray]:
    from mecanum_twin.logs.replay import logged

    rows = np.zeros(len(log.t), bool)
    for a, b in cut:
        rows[a:b] = True
    have = logged(log)
    return {s: rows & np.isfinite(have[s]) for s in log_signals(log)}


@dataclass
class _Part:
    """One log's share of the residual: its pieces, the rows compared per signal, the factors."""

    log: object
    cut: tuple
    mask: dict[str, np.ndarray]
    factor: dict[str, float]       # weight / noise per signal (0: dropped)
    offsets: frozenset = frozenset()   # the signals whose per-piece mean error is profiled out (piece_error)
    setup: object = None           # the log's metadata, read once (mecanum_twin.logs.setup.LogSetup)


def _parts(spec: FitSpec, logs: Sequence, cuts: Sequence[tuple], noises: Sequence[dict]) -> list[_Part]:
    from mecanum_twin.logs.setup import log_setup

    out = []
    for log, cut, noise in zip(logs, cuts, noises):
        if not cut:
            continue
        f = {s: spec.signals.get(s, {}).get("weight", 1.0) / noise[s] for s in noise}
        offsets = frozenset(POSE_OFFSET_SIGNALS) if spec.options.pose_offsets else frozenset()
        out.append(_Part(with_pieces(log, cut), tuple(cut), _mask(log, cut), f, offsets, log_setup(log)))
    return out


def piece_error(got: np.ndarray, have: np.ndarray, m: np.ndarray, offset: bool) -> np.ndarray:
    """Predicted - logged over one piece's compared rows ``m``; with ``offset``, less its mean: the piece's
    initial pose offset, profiled out.

    Why: a piece starts from the logged pose, whose noise is then a constant error over the whole piece (every
    row of it, not one), which least squares would explain with the parameters: measured on the ideal model
    (10 s excite program, 6 parameters, pose noise 1e-4 m only) it biased ``k_b`` by +3.7 % against a 95 %
    interval of +-0.6 %. The plant on a flat floor is invariant under a shift of the pose, so the best initial
    offset is the mean error (variable projection, exact for x and y; for theta to first order, a heading
    offset also turning the piece's path by it: a 1e-4 rad offset over a 5 cm path moves it 5e-6 m).
    ``options.pose_offsets = false`` keeps the logged start as it is."""
    e = got[m] - have[m]
    if offset and e.size:
        e = e - e.mean()
    return e


def _pieces_residuals(pt: _Part, cut: tuple, plant: str, options, ps: list[Params]):
    """The task of the residual: one replay of the pieces ``cut`` of part ``pt`` for every parameter set: per
    set, the weighted residual in piece-major order (:func:`part_residual`), and the engine time. The order
    depends on the pieces only, so splitting the pieces over workers gives the same vector, bit for bit."""
    from mecanum_twin.logs.replay import predict

    pt = dataclasses.replace(pt, cut=tuple(cut))
    pred = predict(with_pieces(pt.log, cut), plant, ps, None, options, setup=pt.setup)
    if pred.interrupted:
        raise KeyboardInterrupt
    return ([part_residual(pt, pred, k, cells_only=True)[2] for k in range(len(ps))], pred.engine_time_s,
            run_steps(pt.log, cut, pred.h, len(ps)))


def run_steps(log, cut, h: float, sets: int) -> int:
    """The plant steps a replay of the pieces ``cut`` simulates for ``sets`` parameter sets: per piece its
    step grid's length (``(t_last - t_first) / h``, rounded as the replay's grid is), times ``sets``."""
    return sets * sum(int(round((float(log.t[b - 1]) - float(log.t[a])) / h)) for a, b in cut)


class _Replays:
    """The residual's replays through the runner (:class:`mecanum_twin.sim.runner.Runner`: here, or with
    ``jobs > 1`` on a pool of processes): one task per contiguous group of a log's pieces, ``jobs`` groups per
    log (same vector: piece-major order). Counts replays and engine time."""

    def __init__(self, plant: str, plant_options: dict | None, jobs: int = 1):
        self.plant, self.options, self.jobs = plant, plant_options, max(1, int(jobs))
        self.engine_s = 0.0
        self.calls = 0
        self.steps = 0          # plant steps simulated (run_steps), over all runs
        self.runner = None

    def close(self) -> None:
        if self.runner is not None:
            self.runner.close()
            self.runner = None

    def residuals(self, parts: list["_Part"], ps: list[Params]) -> list[np.ndarray]:
        """Per parameter set, the weighted residual over ``parts`` (logs in order, pieces in order)."""
        from mecanum_twin.sim.runner import Runner, contiguous

        if self.runner is None:
            self.runner = Runner(self.jobs)
        groups = [(pt, cut) for pt in parts for cut in contiguous(pt.cut, self.jobs)]
        per_group = []
        for r, e, n in self.runner.run_all(_pieces_residuals, [(j, (pt, cut, self.plant, self.options, ps))
                                                               for j, (pt, cut) in enumerate(groups)]):
            self.calls += 1
            self.engine_s += e
            self.steps += n
            per_group.append(r)
        return [np.concatenate([g[k] for g in per_group]) if per_group else np.zeros(0) for k in range(len(ps))]


def _residual_fn(parts: list[_Part], replay: _Replays) -> Callable[[list[Params]], list[np.ndarray]]:
    def fn(ps: list[Params]) -> list[np.ndarray]:
        return replay.residuals(parts, ps)
    return fn


def signal_rms(parts: list[_Part], preds: list) -> list[dict[str, float]]:
    """Per parameter set of the parts' predictions ``preds`` (:func:`part_predictions`): the RMS of predicted -
    logged per signal over the parts' compared rows (in the signal's unit), pooled over the logs; ``"weighted"``:
    the RMS of all weighted cells (noise units)."""
    from mecanum_twin.logs.replay import logged, predicted

    sums = [dict() for _ in preds[0].params] if preds else []
    for pt, pred in zip(parts, preds):
        have = logged(pt.log)
        for k in range(len(sums)):
            got = predicted(pred, k)
            for s, f in pt.factor.items():
                for a0, b0 in pt.cut:
                    e = piece_error(got[s][a0:b0], have[s][a0:b0], pt.mask[s][a0:b0], s in pt.offsets)
                    a, n, wa, wn = sums[k].get(s, (0.0, 0, 0.0, 0))
                    sums[k][s] = (a + float(e @ e), n + e.size, wa + float((f * e) @ (f * e)), wn + e.size)
    out = []
    for acc in sums:
        d = {s: math.sqrt(a / n) if n else float("nan") for s, (a, n, _, _) in acc.items()}
        wa = sum(v[2] for v in acc.values())
        wn = sum(v[3] for v in acc.values())
        d["weighted"] = math.sqrt(wa / wn) if wn else float("nan")
        out.append(d)
    return out


# ------------------------------------------------------------------ what report.md's figures replay
@dataclass
class ReportPieces:
    """The parts :func:`identify_logs` fitted and validated on: ``fit``, ``validation`` (:class:`_Part`, the
    latter empty where nothing was validated), each part's source (an index into ``sources``: the fit logs'
    names, then the ``--validate`` logs'), and the replay (its plant and options)."""

    fit: list[_Part]
    validation: list[_Part]
    fit_source: list[int]
    validation_source: list[int]
    sources: list[str]
    replay: _Replays
    # per part its prediction for (nominal, identified) (NOMINAL, IDENTIFIED), as the errors were computed from;
    # None where a Ctrl-C stopped them
    fit_predictions: list | None = None
    validation_predictions: list | None = None


def part_predictions(parts: Sequence[_Part], replay: _Replays, ps: list[Params]) -> list:
    """Per part, the :class:`~mecanum_twin.logs.replay.Prediction` of its pieces for every parameter set of ``ps``
    (one ``predict`` as the residual's: the part's log cut to its pieces, the replay's plant and options; rows
    outside the pieces NaN), counted in the replay's calls and engine time. A Ctrl-C in a replay raises
    KeyboardInterrupt."""
    from mecanum_twin.logs.replay import predict

    out = []
    for pt in parts:
        pred = predict(pt.log, replay.plant, ps, None, replay.options, setup=pt.setup)
        replay.calls += 1
        replay.engine_s += pred.engine_time_s
        replay.steps += run_steps(pt.log, pt.cut, pred.h, len(ps))
        if pred.interrupted:
            raise KeyboardInterrupt
        out.append(pred)
    return out


def _cells(pt: _Part):
    """The fit residual's cells in their order: per piece ``(a, b)``, per signal ``s`` with a factor ``f`` != 0
    (the one place that order is written: the residual, the report's residual figure)."""
    for a, b in pt.cut:
        for s, f in pt.factor.items():
            if f != 0.0:
                yield a, b, s, f


def part_residual(pt: _Part, pred, k: int = 0, *, cells_only: bool = False
                  ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Parameter set ``k``'s weighted residual over part ``pt`` from its prediction ``pred``: ``(rows, signals,
    r)``, the cells of the fit's residual vector in its order (:func:`_cells`):
    ``r = weight piece_error(predicted, logged) / noise`` (the pose less its piece's mean where
    ``options.pose_offsets`` profiles it out). ``cells_only``: ``rows`` and ``signals`` left empty (the fit's
    residual needs ``r`` only)."""
    from mecanum_twin.logs.replay import logged, predicted

    have, got = logged(pt.log), predicted(pred, k)
    rows, sig, r = [], [], []
    for a, b, s, f in _cells(pt):
        m = pt.mask[s][a:b]
        if not cells_only:
            idx = a + np.flatnonzero(m)
            rows.append(idx)
            sig.append(np.full(idx.size, s, dtype=object))
        r.append(f * piece_error(got[s][a:b], have[s][a:b], m, s in pt.offsets))
    if not r:
        return np.zeros(0, np.int64), np.zeros(0, object), np.zeros(0)
    if cells_only:
        return np.zeros(0, np.int64), np.zeros(0, object), np.concatenate(r)
    return np.concatenate(rows), np.concatenate(sig), np.concatenate(r)


def part_series(pt: _Part, pred, k: int = 0) -> dict[str, np.ndarray]:
    """Parameter set ``k``'s predicted signals over part ``pt`` as the fit compares them:
    :func:`~mecanum_twin.logs.replay.predicted`, each piece of a signal in ``pt.offsets`` shifted by the
    initial offset :func:`piece_error` profiles out (so predicted - logged is its error, row for row)."""
    from mecanum_twin.logs.replay import logged, predicted

    have, got = logged(pt.log), predicted(pred, k)
    out = {}
    for s, v in got.items():
        if s not in pt.offsets or s not in pt.mask:
            out[s] = v
            continue
        v = v.copy()
        for a, b in pt.cut:
            m = pt.mask[s][a:b]
            raw = v[a:b][m] - have[s][a:b][m]
            if raw.size:
                v[a:b] -= (raw - piece_error(v[a:b], have[s][a:b], m, True))[0]
        out[s] = v
    return out


# ------------------------------------------------------------------ the Fisher information at a known truth
def fisher_errors(logs: Sequence, spec: FitSpec, truth: Params, *, segment_s: float | None = None,
                  plant: str | None = None, plant_options: dict | None = None) -> dict[str, float]:
    """Per fitted parameter (label), its relative standard error (1 sigma, a share of its value) from the
    Fisher information at ``truth``: ``F = J^T J`` of the residual in noise units (the fit's own residual over
    all of the logs' pieces, every ``segment_s``, noise as :func:`noise_floor`; ``J`` by the fit's finite
    differences, :func:`~mecanum_twin.studies.identify.solve.jacobian`), the covariance of
    :func:`~mecanum_twin.studies.identify.identifiability.intervals` (``sigma = "given"``: an exactly null
    direction gives its members an infinite error). Where a direction of ``F`` is near null the errors along
    it are large: what the logs cannot tell apart, before any fit (the experiment's design: how the errors
    shrink with the program's amplitude, band and length, and grow with a stiffer speed loop). A truth
    outside a parameter's bounds is a :class:`~.spec.FitError`."""
    from mecanum_twin.studies.identify.identifiability import intervals
    from mecanum_twin.studies.identify.solve import jacobian

    for p in spec.params:
        if not p.lo <= p.value_of(truth) <= p.hi:
            raise FitError(f"{spec.source}: {p.key}: the truth {p.value_of(truth):g} is outside the bounds "
                           f"[{p.lo:g}, {p.hi:g}]; allowed: bounds around it")

    plant = plant or spec.plant
    seg = segment_s if segment_s is not None else (spec.options.segment or DEFAULT_SEGMENT_S)
    cuts, _ = split_pieces(logs, seg, hold_out=False)
    replay = _Replays(plant, plant_options)
    try:
        residual = params_residual(spec, _residual_fn(_parts(spec, logs, cuts, [noise_floor(spec, g) for g in logs]),
                                                      replay), truth)
        z0 = np.array([float(p.to_z(p.value_of(truth))) for p in spec.params])
        lo, hi = (np.array(b) for b in zip(*(p.z_bounds for p in spec.params)))

        def fz(zs):
            return residual([np.array([float(p.to_x(z[j])) for j, p in enumerate(spec.params)]) for z in zs])
        J, r0 = jacobian(fz, z0, None, spec.fd_step, lo, hi, spec.fd_scheme)
    finally:
        replay.close()
    se_z = np.sqrt(np.diag(intervals(r0, J, "given")[0]))
    out = {}
    for p, s_z in zip(spec.params, se_z):
        x = p.value_of(truth)
        out[p.label] = float(s_z if p.log else s_z * p.ref / abs(x))
    return out


# ------------------------------------------------------------------ the whole
@dataclass
class IdentifyResult:
    idf: Identification
    base: Params
    identified: Params
    fit: dict[str, float]                       # per signal RMS over the fitted pieces, identified parameters
    validation: dict[str, dict[str, float]] | None   # {"nominal": {...}, "identified": {...}} or None
    validation_source: str                      # "--validate logs" / "held-out pieces (every 4th)" / "none"
    noise: dict[str, float]                     # per signal noise floor (mean over the fit logs)
    pieces_fit: int
    pieces_held: int
    wall_s: float
    engine_s: float
    replays: int
    warnings: list[str] = field(default_factory=list)
    pieces: "ReportPieces | None" = field(default=None, repr=False)   # what report.md's figures replay
    fit_replay: dict = field(default_factory=dict)   # the fit's own replays: replays, run_steps, engine_s

    @property
    def status(self) -> str:
        return self.idf.status

    def to_json(self) -> dict:
        out = summary(self.idf, **self.fit_replay)
        out.update(fit=self.fit, validation=self.validation, validation_source=self.validation_source,
                   noise_floor=self.noise, pieces={"fit": self.pieces_fit, "held_out": self.pieces_held},
                   wall_s=self.wall_s, engine_s=self.engine_s, replays=self.replays, warnings=self.warnings)
        return out


def identify_logs(logs: Sequence, spec: FitSpec, plant: str | None = None, *, validate: Sequence = (),
                  segment_s: float | None = None, base: Params = Params(), names: Sequence[str] | None = None,
                  validate_names: Sequence[str] | None = None, plant_options: dict | None = None,
                  jobs: int = 1, progress=None) -> IdentifyResult:
    """Identify ``spec``'s parameters from ``logs`` (:class:`~mecanum_twin.io.logfile.Log`) on ``plant``
    (default the spec's), nominal ``base``; validated on ``validate`` logs, else on held-out pieces. ``jobs``:
    processes the fit's replays are split over (each log's pieces in contiguous groups, the residual in
    piece-major order: the same result, bit for bit, for any number; the validation runs here). A
    KeyboardInterrupt during the fit gives the best estimate so far (status ``"interrupted"``); one during the
    validation leaves it None. ``progress``: each Gauss-Newton iteration of the fit
    (:class:`~mecanum_twin.studies.identify.solve.Iteration`; :class:`~mecanum_twin.studies.identify.solve.IterationLines`
    prints them)."""
    t0 = time.perf_counter()
    plant = plant or spec.plant
    names = list(names or [f"log {k + 1}" for k in range(len(logs))])
    validate_names = list(validate_names or [f"validation log {k + 1}" for k in range(len(validate))])
    if not logs:
        raise FitError("identify: no log given; allowed: one or more logs")
    check_logs(logs, names, spec, validate, validate_names, plant=plant, base=base)
    seg = segment_s if segment_s is not None else (spec.options.segment or DEFAULT_SEGMENT_S)
    fit_cuts, held_cuts = split_pieces(logs, seg, hold_out=not validate)
    if not any(fit_cuts):
        raise FitError("identify: nothing left to fit after holding out the validation pieces; allowed: a longer "
                       "log, a shorter --segment, or --validate logs")
    noises = [noise_floor(spec, log) for log in logs]
    replay = _Replays(plant, plant_options, jobs)
    fit_parts = _parts(spec, logs, fit_cuts, noises)
    residual = params_residual(spec, _residual_fn(fit_parts, replay), base)
    try:
        idf = identify(residual, spec, structure=motor_structure(spec, logs, base), progress=progress)
    finally:
        replay.close()
    fit_replay = {"replays": replay.calls, "run_steps": replay.steps, "engine_s": replay.engine_s}
    identified = spec.to_params(idf.result.values, base)
    warnings: list[str] = []
    fit_rms: dict[str, float] = {}
    validation = None
    source = "none"
    vparts: list[_Part] = []
    fit_preds = val_preds = None
    try:
        fit_preds = part_predictions(fit_parts, replay, [base, identified])
        fit_rms = signal_rms(fit_parts, fit_preds)[IDENTIFIED]
        if validate:
            from mecanum_twin.logs.replay import pieces

            vnoise = [noise_floor(spec, log) for log in validate]
            vparts = _parts(spec, validate, [pieces(log, seg) for log in validate], vnoise)
            source = "--validate logs"
        else:
            vparts = _parts(spec, logs, held_cuts, noises)
            source = (f"held-out pieces (every {HOLD_OUT_EVERY}th of the fit logs' {seg:g} s pieces)" if vparts
                      else "none")
        if vparts:
            val_preds = part_predictions(vparts, replay, [base, identified])
            nom, ide = signal_rms(vparts, val_preds)
            validation = {"nominal": nom, "identified": ide}
            if ide["weighted"] > MUCH_WORSE * fit_rms["weighted"]:
                warnings.append(f"validation much worse than fit: {ide['weighted']:.3g} against "
                                f"{fit_rms['weighted']:.3g} (RMS in noise units): an unmodelled effect, or overfitting")
    except KeyboardInterrupt:
        warnings.append("interrupted during the validation: no validation errors")
        if idf.status != "interrupted":
            idf.result.status = "interrupted"
    pooled: dict[str, list[float]] = {}
    for nz in noises:
        for s, v in nz.items():
            pooled.setdefault(s, []).append(v)
    noise = {s: float(np.mean(v)) for s, v in pooled.items()}
    # the parts' sources, as _parts keeps them (a log without pieces gives no part)
    vsource = ([len(logs) + k for k in range(len(validate))] if validate
               else [k for k, c in enumerate(held_cuts) if c])[:len(vparts)]
    rp = ReportPieces(fit_parts, vparts, [k for k, c in enumerate(fit_cuts) if c], vsource,
                      names + validate_names, replay, fit_preds, val_preds if vparts else [])
    return IdentifyResult(idf, base, identified, fit_rms, validation, source, noise,
                          sum(len(c) for c in fit_cuts), sum(len(c) for c in held_cuts) if not validate else 0,
                          time.perf_counter() - t0, replay.engine_s, replay.calls, warnings, rp, fit_replay)


__all__ = ["fisher_errors", "NEEDS", "DEFAULT_SEGMENT_S", "HOLD_OUT_EVERY", "IdentifyResult", "identify_logs", "check_logs",
           "split_pieces", "noise_floor", "log_signals", "ReportPieces", "part_predictions", "part_residual",
           "part_series", "run_steps"]
