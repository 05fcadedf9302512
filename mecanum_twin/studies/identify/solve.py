"""Least squares over a given residual, with the Jacobian's columns as the runs of one batch (docs/calibration.md).

The residual is a function of a LIST of parameter vectors (values in the fit file's units, one entry per
:attr:`FitSpec.params <mecanum_twin.studies.identify.spec.FitSpec.params>`), returning a list of residual vectors (each
signal's error already weighted by its noise, :func:`~mecanum_twin.studies.identify.spec.weighted_residual`): one call
is one batch of the plant, so a forward-difference Jacobian of n parameters is one call of n vectors.
:func:`params_residual` builds it from a function of a list of :class:`~mecanum_twin.model.params.Params` (the form
``logs.replay.predict`` takes).

The solver (:func:`fit`) is ``scipy.optimize.least_squares`` (trust-region reflective, for the bounds) in the
scaled space of :class:`~mecanum_twin.studies.identify.spec.FitParam` (z = 1 at init), with ``jac=`` the batched
difference (:func:`jacobian`); with ``options.solver = "lm"`` it is ``mujoco.minimize.least_squares`` instead
(Levenberg-Marquardt with box bounds, the damping raised and lowered by ``options.mu_factor``: the optimizer
``mujoco.sysid`` runs), with the same batched Jacobian. A KeyboardInterrupt during a fit returns the best point evaluated so far,
with status ``"interrupted"``. ``progress`` sees each iteration as it is accepted (:class:`Iteration`;
:class:`IterationLines` prints them).
"""
from __future__ import annotations

import sys
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import numpy as np
from scipy.optimize import least_squares

from mecanum_twin.io.progress import is_terminal
from mecanum_twin.model.params import Params
from mecanum_twin.studies.identify.spec import FitSpec

Residual = Callable[[list[np.ndarray]], list[np.ndarray]]


def params_residual(spec: FitSpec, fn: Callable[[list[Params]], list[np.ndarray]], base: Params = Params()) -> Residual:
    """A :data:`Residual` from ``fn``, a function of a list of parameter sets (one batch) returning one residual
    vector per set: each value vector becomes ``spec.to_params(values, base)``."""
    def residual(values: list[np.ndarray]) -> list[np.ndarray]:
        return fn([spec.to_params(v, base) for v in values])
    return residual


def jacobian(fz: Callable[[list[np.ndarray]], list[np.ndarray]], z: np.ndarray, r0: np.ndarray | None, h: float,
             lo: np.ndarray, hi: np.ndarray, scheme: str = "forward") -> tuple[np.ndarray, np.ndarray]:
    """The finite-difference Jacobian of ``fz`` at ``z`` (m, n), and ``r0 = fz([z])[0]``, in ONE call of ``fz``.

    Forward: column j from ``z + h e_j``, stepped backwards where that passes the upper bound (as
    ``mujoco.minimize.jacobian_fd``), divided by the step actually taken after clipping to the bounds. The
    call holds the n perturbed points, plus ``z`` itself first when ``r0`` is None. Central: ``z +- h e_j``
    (2n points), one-sided where a side is clipped."""
    z = np.asarray(z, float)
    n = z.size
    up = np.minimum(z + h, hi)
    down = np.maximum(z - h, lo)
    # forward unless the forward point would pass the upper bound; then the side with more room
    use_up = (z + h <= hi) | ((up - z) >= (z - down))
    if scheme == "forward":
        ends = [np.where(use_up, up, down)]
    else:
        ends = [up, down]
    points = []
    for e in ends:
        for j in range(n):
            zj = z.copy()
            zj[j] = e[j]
            points.append(zj)
    rs = fz(([z] if r0 is None else []) + points)
    if r0 is None:
        r0, rs = np.asarray(rs[0], float), rs[1:]
    R = np.array([np.asarray(r, float) for r in rs]).T        # (m, n) or (m, 2n)
    if scheme == "forward":
        step = ends[0] - z
        J = (R - r0[:, None]) / step
    else:
        a, b = R[:, :n], R[:, n:]
        s_up, s_dn = up - z, down - z
        J = np.empty_like(a)
        both = (s_up > 0) & (s_dn < 0)
        J[:, both] = (a[:, both] - b[:, both]) / (s_up[both] - s_dn[both])
        one = ~both
        # one side clipped away: the other side's one-sided difference
        for j in np.flatnonzero(one):
            J[:, j] = (a[:, j] - r0) / s_up[j] if s_up[j] > 0 else (b[:, j] - r0) / s_dn[j]
    return J, r0


class ResidualError(RuntimeError):
    """The residual function broke its contract: a vector not finite (a run diverged), of another length than
    the others, or not one per parameter set."""


@dataclass
class FitResult:
    """A fit: ``values`` has one entry per spec parameter (a frozen one at its nominal value); ``z``, ``J`` and
    ``residual`` are at the returned point, over the free parameters only (``free``: their indices)."""

    values: np.ndarray
    z: np.ndarray
    free: tuple[int, ...]
    residual: np.ndarray
    J: np.ndarray | None
    cost: float                      # 0.5 * SSR, least_squares' convention
    status: str                      # "converged", "max_evaluations", "interrupted", "failed"
    message: str
    nfev: int = 0                    # trial points (the residual alone: least_squares' fun)
    njev: int = 0                    # Jacobians
    batches: int = 0                 # calls of the residual
    runs: int = 0                    # parameter vectors evaluated in all
    wall_s: float = 0.0              # this fit alone
    cpu_s: float = 0.0               # this process's CPU time over it (MuJoCo's threads in; a --jobs pool's not)
    solver: str = "trf"
    history: list[float] = field(default_factory=list)   # 0.5 SSR of every point evaluated, in order
    trials: list[int] = field(default_factory=list)      # indices in history of the trial points (least_squares' fun)
    accepted: list[int] = field(default_factory=list)    # indices in history of the points it accepted (jac called)

    @property
    def ssr(self) -> float:
        return float(self.residual @ self.residual)


@dataclass(frozen=True)
class Iteration:
    """One accepted point of a fit, as :func:`fit` gives it to its ``progress``: ``iteration`` 0 is the start;
    ``step`` the length of the step to it in the scaled space (z = 1 at init; 0 at the start); ``values`` the
    free parameters' values by label; ``runs`` the parameter vectors evaluated so far in this fit."""

    iteration: int
    cost: float                      # 0.5 * SSR
    step: float
    values: dict[str, float]
    runs: int
    elapsed_s: float

    def text(self) -> str:
        values = ", ".join(f"{k} {v:.6g}" for k, v in self.values.items())
        return (f"identify: iteration {self.iteration}, cost {self.cost:.6g}, step {self.step:.3g}; {values} "
                f"({self.runs} run{'s' * (self.runs != 1)}, {self.elapsed_s:.0f} s)")


class IterationLines:
    """A fit's ``progress`` on ``stream`` (default stderr): on a terminal one line redrawn per iteration, else
    a plain line per iteration; :meth:`close` erases a drawn line (as :class:`~mecanum_twin.io.progress.ProgressBar`)."""

    def __init__(self, stream=None, *, tty: bool | None = None):
        self.stream = stream if stream is not None else sys.stderr
        self.tty = is_terminal(self.stream) if tty is None else tty
        self._last_len = 0

    def __call__(self, it: Iteration) -> None:
        line = it.text()
        if self.tty:
            self.stream.write("\r" + line + " " * max(0, self._last_len - len(line)))
            self._last_len = len(line)
        else:
            self.stream.write(line + "\n")
        self.stream.flush()

    def close(self) -> None:
        if self._last_len:
            self.stream.write("\r" + " " * self._last_len + "\r")
            self.stream.flush()
            self._last_len = 0


class _Evaluator:
    """The residual in the scaled space, counted, with the best point seen and a cache of the last points."""

    def __init__(self, residual: Residual, spec: FitSpec, free: Sequence[int], fixed: np.ndarray):
        self.residual, self.spec, self.free, self.fixed = residual, spec, tuple(free), fixed
        self.batches = self.runs = 0
        self.best: tuple[float, np.ndarray, np.ndarray] | None = None
        self.history: list[float] = []
        self.cache: dict[bytes, np.ndarray] = {}
        self.size: int | None = None

    def values(self, z: np.ndarray) -> np.ndarray:
        v = self.fixed.copy()
        for k, i in enumerate(self.free):
            v[i] = float(self.spec.params[i].to_x(z[k]))
        return v

    def __call__(self, zs: list[np.ndarray]) -> list[np.ndarray]:
        self.batches += 1
        self.runs += len(zs)
        rs = [np.asarray(r, float) for r in self.residual([self.values(z) for z in zs])]
        if len(rs) != len(zs):
            raise ResidualError(f"the residual returned {len(rs)} vectors for {len(zs)} parameter sets")
        for z, r in zip(zs, rs):
            if self.size is None:
                self.size = r.size
            if r.size != self.size or not np.all(np.isfinite(r)):
                at = ", ".join(f"{p.label} = {v:.6g}" for p, v in zip(self.spec.params, self.values(z)))
                why = (f"has {r.size} entries, not {self.size}" if r.size != self.size
                       else "is not finite (a run diverged?)")
                raise ResidualError(f"the residual {why} at {at}")
            c = 0.5 * float(r @ r)
            self.history.append(c)
            if self.best is None or c < self.best[0]:
                self.best = (c, np.array(z, float), r)
        if len(self.cache) > 64:
            self.cache.clear()
        self.cache.update((np.asarray(z, float).tobytes(), r) for z, r in zip(zs, rs))
        return rs


def fit(residual: Residual, spec: FitSpec, *, frozen: Sequence[int] = (), start: np.ndarray | None = None,
        progress: Callable[[Iteration], None] | None = None) -> FitResult:
    """Minimize ``|residual(values)|^2`` over the spec's parameters not in ``frozen`` (spec indices; those stay
    at their nominal value), from ``start`` (values, default the spec's ``init``), within the bounds.

    An iteration costs one batch for the trial point and one for the Jacobian (n runs forward, 2n central);
    with ``options.speculative`` the trial point's batch carries the Jacobian's points too, so an accepted step
    costs one batch and a rejected one wastes n runs (worth it where a batch of n + 1 costs about one run, as
    on the vectorized ideal plant). ``options.max_evaluations`` bounds the trial points (least_squares'
    ``max_nfev``); ``options.tolerance`` is its ftol, xtol and gtol. ``progress``: called with each
    :class:`Iteration` (the start, then every accepted step) when least_squares asks its Jacobian there."""
    t0, c0 = time.perf_counter(), time.process_time()
    o = spec.options
    frozen = set(frozen)
    free = tuple(i for i in range(len(spec.params)) if i not in frozen)
    start = spec.init_values() if start is None else np.asarray(start, float)
    fixed = np.array([p.nominal if i in frozen else start[i] for i, p in enumerate(spec.params)])
    ev = _Evaluator(residual, spec, free, fixed)
    if not free:
        r = ev([np.zeros(0)])[0]
        return FitResult(fixed, np.zeros(0), (), r, np.zeros((r.size, 0)), 0.5 * float(r @ r), "converged",
                         "nothing to fit: every parameter is frozen", batches=1, runs=1,
                         wall_s=time.perf_counter() - t0, cpu_s=time.process_time() - c0, solver=o.solver,
                         history=ev.history, trials=[0], accepted=[0])
    ps = [spec.params[i] for i in free]
    lo = np.array([p.z_bounds[0] for p in ps])
    hi = np.array([p.z_bounds[1] for p in ps])
    z0 = np.clip(np.array([float(p.to_z(start[i])) for p, i in zip(ps, free)]), lo, hi)
    h = spec.fd_step
    steps = spec.fd_iterate          # the iterations' scheme; the optimum's Jacobian (the analysis') is fd_scheme's
    jac_cache: dict[bytes, np.ndarray] = {}
    trial_at: dict[bytes, int] = {}      # a trial point's index in ev.history (the convergence figure's marks)
    trials: list[int] = []
    accepted: list[int] = []

    def fun(z):
        key = np.asarray(z, float).tobytes()
        if key in ev.cache:
            return ev.cache[key]
        at = len(ev.history)                 # the batch's first point is z itself (speculative or not)
        if o.speculative:
            J, r = jacobian(ev, z, None, h, lo, hi, steps)
            jac_cache.clear()
            jac_cache[key] = J
        else:
            r = ev([np.array(z, float)])[0]
        trial_at[key] = at
        trials.append(at)
        return r

    def jac(z):
        key = np.asarray(z, float).tobytes()
        if key in trial_at and trial_at[key] not in accepted:
            accepted.append(trial_at[key])   # least_squares asks the Jacobian at x0 and at every accepted step
            if progress is not None:
                report(np.asarray(z, float))
        if key in jac_cache:
            return jac_cache[key]
        J, _ = jacobian(ev, z, ev.cache.get(key), h, lo, hi, steps)
        jac_cache.clear()
        jac_cache[key] = J
        return J

    def analysis_jac(z):
        """The Jacobian at the returned point in ``fd_scheme``'s differences (the iterations' where they agree)."""
        if steps == spec.fd_scheme:
            return jac(z)
        key = np.asarray(z, float).tobytes()
        return jacobian(ev, z, ev.cache.get(key), h, lo, hi, spec.fd_scheme)[0]

    labels = [p.label for p in ps]
    last: list[np.ndarray] = []

    def report(z):
        step = float(np.linalg.norm(z - last[0])) if last else 0.0
        last[:] = [z]
        v = ev.values(z)
        progress(Iteration(len(accepted) - 1, ev.history[accepted[-1]], step,
                           {lab: float(v[i]) for lab, i in zip(labels, free)}, ev.runs, time.perf_counter() - t0))

    if o.solver == "lm":
        return _fit_lm(ev, spec, z0, lo, hi, free, fun, jac, analysis_jac, trials, accepted, t0, c0)
    try:
        sol = least_squares(fun, z0, jac=jac, bounds=(lo, hi), method="trf", x_scale=1.0, max_nfev=o.max_evaluations,
                            ftol=o.tolerance, xtol=o.tolerance, gtol=o.tolerance)
    except KeyboardInterrupt:
        c, z, r = ev.best if ev.best is not None else (np.nan, z0, np.zeros(0))
        return FitResult(ev.values(z), z, free, r, None, c, "interrupted",
                         "interrupted (Ctrl-C): the best point evaluated so far", batches=ev.batches, runs=ev.runs,
                         wall_s=time.perf_counter() - t0, cpu_s=time.process_time() - c0, history=ev.history,
                         trials=trials, accepted=accepted)
    z = np.asarray(sol.x, float)
    key = z.tobytes()
    J = jac_cache.get(key) if steps == spec.fd_scheme else None
    if J is None:
        J = analysis_jac(z)
    r = fun(z)
    status = "converged" if sol.status > 0 else ("max_evaluations" if sol.status == 0 else "failed")
    return FitResult(ev.values(z), z, free, np.asarray(r, float), J, 0.5 * float(r @ r), status, str(sol.message),
                     nfev=int(sol.nfev), njev=int(sol.njev or 0), batches=ev.batches, runs=ev.runs,
                     wall_s=time.perf_counter() - t0, cpu_s=time.process_time() - c0, history=ev.history,
                     trials=trials, accepted=accepted)


class _Budget(Exception):
    """options.max_evaluations trial points were spent (the "lm" solver has no such bound of its own)."""


class _Resolved(Exception):
    """The "lm" solver's next trial point lies within the difference step of the current point in every
    coordinate: a change the finite-difference Jacobian does not resolve (on the twin, the contacts' jitter the
    step was chosen above), so it is not run and the current point is the estimate."""


def _fit_lm(ev: _Evaluator, spec: FitSpec, z0, lo, hi, free, fun, jac, analysis_jac, trials, accepted, t0,
            c0) -> FitResult:
    """:func:`fit` with ``mujoco.minimize.least_squares``: its residual is vectorized over columns (one column
    here: the trial point; ``fun``), its Jacobian ``jac`` (the batched difference). It stops where the step is
    below ``xtol (xtol + |z|)``, the projected gradient below ``gtol`` (both ``options.tolerance``), or no
    damping up to its ``mu_max`` gives the Armijo reduction; ``options.max_evaluations`` bounds the trial
    points; a trial point within the difference step of the current point in every coordinate (:class:`_Resolved`)
    ends it there, unrun. Returns its current point (every accepted step lowers the cost)."""
    from mujoco import minimize

    o = spec.options
    calls = {"jac": 0}
    at: list[np.ndarray] = [np.asarray(z0, float)]      # the current point (the last one its Jacobian was asked at)

    def residual(x):
        z = np.asarray(x, float)[:, 0]
        if calls["jac"] and np.max(np.abs(z - at[0])) < spec.fd_step:
            raise _Resolved
        if len(trials) >= o.max_evaluations:
            raise _Budget
        return np.asarray(fun(z), float)[:, None]

    def jacobian(x, r):
        calls["jac"] += 1
        at[0] = np.asarray(x, float)[:, 0].copy()
        return jac(at[0])

    status, message = "converged", ""
    try:
        x, trace = minimize.least_squares(z0, residual, bounds=(lo, hi), jacobian=jacobian, mu_factor=o.mu_factor,
                                          xtol=o.tolerance, gtol=o.tolerance, max_iter=o.max_evaluations,
                                          verbose=minimize.Verbosity.SILENT)
        z = np.asarray(x, float).reshape(-1)
        if len(trace) > o.max_evaluations:
            status, message = "max_evaluations", f"{o.max_evaluations} iterations"
        else:
            message = (f"mujoco.minimize.least_squares (mu_factor {o.mu_factor:g}) stopped after "
                       f"{len(trace) - 1} iterations: step or gradient below {o.tolerance:g}, or no reduction")
    except _Resolved:
        z = at[0]
        message = (f"mujoco.minimize.least_squares (mu_factor {o.mu_factor:g}): the next step is shorter than the "
                   f"difference step {spec.fd_step:g}, below what the Jacobian resolves")
    except _Budget:
        z = at[0]
        status, message = "max_evaluations", f"{o.max_evaluations} trial points"
    except KeyboardInterrupt:
        c, zb, r = ev.best if ev.best is not None else (np.nan, z0, np.zeros(0))
        return FitResult(ev.values(zb), zb, free, r, None, c, "interrupted",
                         "interrupted (Ctrl-C): the best point evaluated so far", nfev=len(trials),
                         njev=calls["jac"], batches=ev.batches, runs=ev.runs, wall_s=time.perf_counter() - t0,
                         cpu_s=time.process_time() - c0, solver="lm", history=ev.history, trials=trials,
                         accepted=accepted)
    r = np.asarray(fun(z), float)
    J = analysis_jac(z)     # cached where it was asked there in the same scheme; else one more batch
    return FitResult(ev.values(z), z, free, r, J, 0.5 * float(r @ r), status, message, nfev=len(trials),
                     njev=calls["jac"], batches=ev.batches, runs=ev.runs, wall_s=time.perf_counter() - t0,
                     cpu_s=time.process_time() - c0, solver="lm", history=ev.history, trials=trials,
                     accepted=accepted)
