"""How well the data determine each parameter: 95 % intervals, correlations, and the flags (docs/calibration.md).

* :func:`intervals`: the covariance ``s^2 (J^T J)^-1`` and the 95 % half-widths, after
  ``mujoco/sysid/_src/optimize.py``'s ``calculate_intervals`` (mujoco 4.0.1): ``s^2 = SSR / (m - n)`` and the
  Student-t quantile with ``m - n`` degrees of freedom; ``(J^T J)^-1``'s diagonal through its eigenvectors, a
  numerically zero eigenvalue making a parameter's interval infinite only where that parameter has a
  numerically nonzero part in its eigenvector. Added here: ``sigma = "given"`` (the residual already divided
  by known noise levels: ``s^2 = 1`` and the normal quantile).
* :func:`analyze`: the intervals in the parameters' own units, the correlation matrix, the directions the
  data cannot see (SVD of the column-normalized Jacobian: singular values below ``collinear_tol`` times the
  largest), named in parameter names (``k_a/R_a is determined, k_a and R_a separately are not``), and which
  parameters to freeze.
* :func:`identify`: fit, analyze, freeze the flagged parameters at their nominal values, fit again, until no
  new flag (each round frozen is said in the result, with its reason).
"""
from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import numpy as np
from scipy import special

from mecanum_twin.studies.identify.solve import FitResult, Residual, fit
from mecanum_twin.studies.identify.spec import FitParam, FitSpec

ALPHA = 0.05            # 95 % intervals
LAMBDA_ZERO = 1e-15     # eigenvalue of J^T J treated as zero, relative to the largest (as mujoco.sysid)
V_ZERO = 1e-8           # eigenvector component treated as zero, relative to the eigenvector's largest
ZERO_COLUMN = 1e-12     # a Jacobian column this small (relative to the largest) is "no effect at all"
MEMBER = 0.1            # a parameter takes part in an undetermined direction where |dz_j| >= this x the largest


def intervals(r: np.ndarray, J: np.ndarray, sigma: str = "fit", alpha: float = ALPHA) -> tuple[np.ndarray, np.ndarray]:
    """``(cov, half)``: the covariance of the estimate (n, n) and the ``1 - alpha`` half-widths (n,), in the
    coordinates of ``J``'s columns. ``r``: the residual at the optimum (m,); ``sigma``: "fit" (s^2 from the
    residual, t quantile: noise level unknown or estimated) or "given" (the residual is in units of a known
    noise: s^2 = 1, normal quantile)."""
    m, n = J.shape
    if n == 0:
        return np.zeros((0, 0)), np.zeros(0)
    if sigma == "fit":
        dof = m - n
        if dof <= 0:
            return np.full((n, n), np.inf), np.full(n, np.inf)
        s2 = float(r @ r) / dof
        q = float(special.stdtrit(dof, 1 - alpha / 2))
    else:
        s2, q = 1.0, float(special.ndtri(1 - alpha / 2))
    lam, V = np.linalg.eigh(J.T @ J)
    lam_max = float(np.max(lam)) if np.max(lam) > 0 else 1.0
    zero = lam / lam_max < LAMBDA_ZERO
    vmax = np.max(np.abs(V), axis=0)                 # each eigenvector's largest component
    part = np.abs(V) / vmax >= V_ZERO                # part[j, i]: parameter j takes part in eigenvector i
    with np.errstate(divide="ignore"):
        terms = np.where(zero[None, :], np.where(part, np.inf, 0.0), V**2 / np.where(zero, 1.0, lam)[None, :])
    diag = terms.sum(axis=1)
    inv = (V[:, ~zero] / lam[~zero]) @ V[:, ~zero].T     # pseudo-inverse: finite correlations
    cov = s2 * inv
    cov[np.diag_indices(n)] = s2 * diag
    return cov, np.sqrt(s2 * diag) * q


def correlation(cov: np.ndarray) -> np.ndarray:
    """The correlation matrix of ``cov`` (NaN in the rows of a parameter whose variance is infinite)."""
    d = np.sqrt(np.diag(cov))
    with np.errstate(invalid="ignore", divide="ignore"):
        c = cov / np.outer(d, d)
    c[~np.isfinite(c)] = np.nan
    np.fill_diagonal(c, 1.0)
    return c


@dataclass(frozen=True)
class Direction:
    """A direction in the scaled space along which the residual (nearly) does not change."""

    dz: np.ndarray              # over the free parameters, largest |entry| 1
    members: tuple[int, ...]    # spec indices of the parameters taking part
    ratio: float                # its singular value / the largest (column-normalized Jacobian); 0 if structural
    text: str                   # "k_a/R_a is determined, k_a and R_a separately are not"
    why: str = ""               # a structural direction: the model's reason (Structure.why)


@dataclass(frozen=True)
class Structure:
    """What the model says of some fields: they enter the residual only through ``seen(values)`` (a closed form,
    so its null directions are exact, whatever the noise of the residual's finite-difference Jacobian)."""

    fields: frozenset           # the Params fields (FitParam.name) that enter only through ``seen``
    seen: Callable[[np.ndarray], np.ndarray]   # spec values (one per spec parameter) -> the combinations
    why: str                    # the reason, in words


@dataclass
class Analysis:
    free: tuple[int, ...]
    cov: np.ndarray             # scaled space, free parameters
    corr: np.ndarray
    half: np.ndarray            # scaled space
    ci: np.ndarray              # (n_free, 2) in the parameters' units
    rel: np.ndarray             # 95 % half-width / |value| (/ ref where the value is 0)
    singular: np.ndarray        # singular values of the column-normalized Jacobian, / the largest
    directions: list[Direction]
    no_effect: tuple[int, ...]  # spec indices of parameters the residual does not depend on

    def to_freeze(self, spec: FitSpec) -> dict[int, str]:
        """The parameters to freeze at their nominal values this round, with the reason: every parameter without
        effect, and one per undetermined direction (its largest member; on a tie the later one in the file, so
        the earlier keeps the determined combination); where neither exists, the one with the widest interval
        above ``options.max_ci_rel``."""
        ps, o = spec.params, spec.options
        out: dict[int, str] = {}
        for i in self.no_effect:
            out[i] = ("the residual does not depend on it (Jacobian column 0); frozen at its nominal value "
                      f"{ps[i].nominal:g}")
        for d in self.directions:
            cands = [i for i in d.members if i not in out]
            if not cands:
                continue
            size = {i: abs(d.dz[self.free.index(i)]) for i in cands}
            top = max(size.values())
            pick = [i for i in cands if size[i] >= top * (1 - TIE)][-1]
            how = d.why or f"singular value {d.ratio:.1e} of the largest"
            out[pick] = f"{d.text} ({how}); frozen at its nominal value {ps[pick].nominal:g}"
        if out:
            return out
        wide = [(self.rel[k], i) for k, i in enumerate(self.free) if self.rel[k] > o.max_ci_rel]
        if wide:
            rel, i = max(wide)
            out[i] = (f"its 95 % interval is +-{_pct(rel)} of its value (threshold +-{_pct(o.max_ci_rel)}): the data "
                      f"do not determine it; frozen at its nominal value {ps[i].nominal:g}")
        return out


# Members of an undetermined direction whose |dz| are within this share of the largest count as tied (the
# later one in the file is frozen): a ratio such as k_a/R_a has equal components, which the twin's contact
# jitter tilts (with a tolerance of 1e-6 test_twin_noise_free_recovery_with_a_validation_log froze k_a, not R_a,
# once the pose offsets were profiled out: the choice must not hang on rounding).
TIE = 0.05


def _pct(x: float) -> str:
    return "inf" if not math.isfinite(x) else f"{100 * x:.3g} %"


STRUCTURE_STEP = 1e-6   # central-difference step of Structure.seen, in the scaled space
STRUCTURE_RANK = 1e-8   # a singular value of seen's Jacobian below this x the largest is a null direction
STRUCTURE_MEMBER = 1e-6  # |dz_j| below this (the largest 1) is the difference quotient's rounding, not a member


def structural_directions(result: FitResult, spec: FitSpec, structure: Structure) -> list[Direction]:
    """The exact null directions of ``structure``: over the free parameters among ``structure.fields``, the
    directions that leave ``structure.seen`` unchanged (its Jacobian by central differences of the closed form)."""
    free = result.free
    ks = [k for k, i in enumerate(free) if spec.params[i].name in structure.fields]
    if len(ks) < 2:
        return []
    cols = []
    for k in ks:
        p, i = spec.params[free[k]], free[k]
        hi, lo = result.values.copy(), result.values.copy()
        hi[i] = p.to_x(result.z[k] + STRUCTURE_STEP, clip=False)
        lo[i] = p.to_x(result.z[k] - STRUCTURE_STEP, clip=False)
        cols.append((structure.seen(hi) - structure.seen(lo)) / (2 * STRUCTURE_STEP))
    C = np.column_stack(cols)
    _, S, Vt = np.linalg.svd(C, full_matrices=True)
    top = S[0] if S.size and S[0] > 0 else 1.0
    rank = int(np.sum(S > STRUCTURE_RANK * top))
    out = []
    for v in Vt[rank:]:
        dz = np.zeros(len(free))
        dz[ks] = v
        dz /= dz[np.argmax(np.abs(dz))]
        dz[np.abs(dz) < STRUCTURE_MEMBER] = 0.0      # exact: every part of the direction counts, however small
        members = tuple(free[k] for k in np.flatnonzero(dz))
        if len(members) >= 2:
            out.append(Direction(dz, members, 0.0, combination(spec, free, dz, members), structure.why))
    return out


def analyze(result: FitResult, spec: FitSpec, structure: Structure | None = None) -> Analysis:
    """Intervals, correlations and undetermined directions of a fit at its optimum (``result.J``): those of the
    Jacobian's SVD, and, given a ``structure``, its exact null directions (:func:`structural_directions`), which
    replace an SVD direction over the same parameters."""
    o = spec.options
    free = result.free
    J = result.J
    cov, half = intervals(result.residual, J, o.sigma)
    ci = np.empty((len(free), 2))
    rel = np.empty(len(free))
    for k, i in enumerate(free):
        p = spec.params[i]
        lo_hi = p.to_x(result.z[k] - half[k], clip=False), p.to_x(result.z[k] + half[k], clip=False)
        ci[k] = lo_hi
        x = result.values[i]
        rel[k] = (lo_hi[1] - lo_hi[0]) / (2 * (abs(x) if x != 0 else p.ref))
    norms = np.linalg.norm(J, axis=0)
    top = float(np.max(norms)) if norms.size and np.max(norms) > 0 else 1.0
    dead = norms <= ZERO_COLUMN * top
    no_effect = tuple(free[k] for k in np.flatnonzero(dead))
    live = np.flatnonzero(~dead)
    directions: list[Direction] = []
    singular = np.zeros(0)
    if live.size:
        Jn = J[:, live] / norms[live]
        _, S, Vt = np.linalg.svd(Jn, full_matrices=False)
        singular = S / S[0]
        for s, v in zip(singular, Vt):
            if s >= o.collinear_tol:
                continue
            dz = np.zeros(len(free))
            dz[live] = v / norms[live]
            dz /= dz[np.argmax(np.abs(dz))]
            members = tuple(free[k] for k in np.flatnonzero(np.abs(dz) >= MEMBER))
            if len(members) < 2:
                continue        # one parameter alone: a tiny column, the interval flag says it
            directions.append(Direction(dz, members, float(s), combination(spec, free, dz, members)))
    if structure is not None:
        exact = structural_directions(result, spec, structure)
        taken = {d.members for d in exact}
        directions = exact + [d for d in directions if d.members not in taken]
    return Analysis(free, cov, correlation(cov), half, ci, rel, singular, directions, no_effect)


def _power(label: str, e: float) -> str:
    return label if abs(e - 1) < 0.02 else f"{label}^{e:.2g}"


def combination(spec: FitSpec, free: Sequence[int], dz: np.ndarray, members: Sequence[int]) -> str:
    """The undetermined direction ``dz`` (over ``free``) in parameter names. Two members of the same scale: the
    combination that IS determined (``a/b`` for log parameters moving together, ``a - c b`` for linear ones);
    otherwise the direction itself."""
    ps: list[FitParam] = [spec.params[i] for i in members]
    d = [float(dz[list(free).index(i)]) for i in members]
    names = [p.label for p in ps]
    if len(ps) == 2 and ps[0].log == ps[1].log:
        a, b = names
        if ps[0].log:      # x_a^da x_b^db changes; x_a x_b^(-da/db) does not
            e = -d[0] / d[1]
            combo = f"{a}/{_power(b, -e)}" if e < 0 else f"{a}*{_power(b, e)}"
        else:              # x_a += t da ref_a, x_b += t db ref_b: x_a - c x_b is invariant
            c = d[0] * ps[0].ref / (d[1] * ps[1].ref)
            combo = f"{a} - {c:.3g} {b}" if c > 0 else f"{a} + {-c:.3g} {b}"
        return f"{combo} is determined, {a} and {b} separately are not"
    scale = lambda p: "ln" if p.log else "lin"    # noqa: E731
    parts = ", ".join(f"{n} {v:+.2f} ({scale(p)})" for n, v, p in zip(names, d, ps))
    return (f"{', '.join(names)} are not determined separately: moving them together as ({parts}) in the scaled "
            "space leaves the residual unchanged")


@dataclass
class Identification:
    """The outcome of :func:`identify`: the last fit, its analysis, and why each frozen parameter was frozen."""

    spec: FitSpec
    result: FitResult
    analysis: Analysis | None
    frozen: dict[int, str] = field(default_factory=dict)
    rounds: list[FitResult] = field(default_factory=list)
    notes: dict[int, str] = field(default_factory=dict)    # free parameters carrying a frozen one's combination
    profile: "Profile | None" = None                        # the profiled parameter's values and their costs

    @property
    def status(self) -> str:
        return self.result.status

    @property
    def evaluations(self) -> int:
        return sum(r.nfev for r in self.rounds)

    @property
    def batches(self) -> int:
        return sum(r.batches for r in self.rounds)

    def parameters(self) -> dict[str, dict]:
        """identify.json's ``parameters``: per key its nominal and identified value, the 95 % interval (None for
        a frozen one), whether the data determine it and why not."""
        out = {}
        an = self.analysis
        for i, p in enumerate(self.spec.params):
            entry = {"nominal": p.nominal, "value": float(self.result.values[i]), "unit": p.unit}
            if self.profile is not None and i == self.profile.index:
                entry.update(self.profile.entry())
            elif i in self.frozen:
                entry.update(ci95=None, identifiable=False, reason=self.frozen[i])
            elif an is not None:
                k = an.free.index(i)
                entry.update(ci95=[float(an.ci[k, 0]), float(an.ci[k, 1])], identifiable=True,
                             reason=self.notes.get(i, ""))
            else:
                entry.update(ci95=None, identifiable=None, reason="no interval: the fit was interrupted")
            out[p.key] = entry
        return out

    def correlation(self) -> dict:
        an = self.analysis
        if an is None:
            return {"labels": [], "matrix": []}
        labels = [self.spec.params[i].label for i in an.free]
        matrix = [[None if not np.isfinite(x) else float(x) for x in row] for row in an.corr]
        return {"labels": labels, "matrix": matrix}


CHI2_95 = float(special.chdtri(1, 0.05))   # 3.841: chi-square quantile, 1 degree of freedom, 95 %


@dataclass
class Profile:
    """A parameter fitted over a list of values (``{ values = [..] }``): at each value the others are fitted,
    ``ssr`` is the sum of squared residuals there. The estimate is the value of least SSR; the 95 % set the
    values whose ``(SSR - SSR_min) / s^2`` is within :data:`CHI2_95` (the likelihood-ratio test of one
    parameter; ``s^2 = SSR_min / (m - n)`` with ``sigma = "fit"``, 1 with ``"given"``). On a grid the set's
    ends are as fine as the grid: the true interval may reach halfway to the next value."""

    index: int
    values: tuple[float, ...]
    ssr: list[float]
    status: list[str]
    chosen: int
    s2: float

    @property
    def inside(self) -> list[bool]:
        best = self.ssr[self.chosen]
        return [bool((c - best) / self.s2 <= CHI2_95) if math.isfinite(c) else False for c in self.ssr]

    def entry(self) -> dict:
        inside = [v for v, ok in zip(self.values, self.inside) if ok]
        if not inside:
            return {"ci95": None, "identifiable": None, "reason": "no profile: the fit was interrupted"}
        every = len(inside) == len(self.values)
        tried = ", ".join(f"{v:g}: {(c - self.ssr[self.chosen]) / self.s2:.3g}" for v, c in zip(self.values, self.ssr))
        reason = (f"profiled over {len(self.values)} values (chi-square above the best, 95 % threshold "
                  f"{CHI2_95:.2f}: {tried})")
        if every:
            reason = "every value of the profile is within the 95 % threshold: the data do not determine it; " + reason
        return {"ci95": [min(inside), max(inside)], "identifiable": not every, "reason": reason,
                "profile": {"values": list(self.values), "ssr": list(self.ssr), "status": list(self.status),
                            "inside95": self.inside}}


def identify(residual: Residual, spec: FitSpec, *, max_rounds: int | None = None,
             structure: Structure | None = None, progress=None) -> Identification:
    """Fit, flag, freeze the flagged at nominal, refit (from the last estimate) until nothing new is flagged
    (at most ``max_rounds`` refits, default the number of parameters). An interrupted fit stops the rounds and
    is returned as it stands (no intervals). With a profiled parameter (``values``) that is done at each of its
    values (each from the fit file's ``init``: measured, starting a value from the previous value's estimate
    carried a friction frozen at 0 by a wrong delay into the right delay's fit), and the value of least SSR wins
    (:class:`Profile`). ``progress``: each fit's iterations (:func:`~mecanum_twin.studies.identify.solve.fit`)."""
    j = next((i for i, p in enumerate(spec.params) if p.values), None)
    if j is None:
        return _identify(residual, spec, max_rounds=max_rounds, structure=structure, progress=progress)
    tries: list[Identification] = []
    for v in spec.params[j].values:   # each from the fit file's init: a value's estimate is not another's start
        at = dataclasses.replace(spec, params=tuple(dataclasses.replace(p, nominal=v, init=v) if i == j else p
                                                    for i, p in enumerate(spec.params)))
        idf = _identify(residual, at, frozen={j: "profiled"}, max_rounds=max_rounds, structure=structure,
                        progress=progress)
        tries.append(idf)
        if idf.status == "interrupted":
            break
    ssr = [t.result.ssr if t.status != "interrupted" else math.nan for t in tries]
    ssr += [math.nan] * (len(spec.params[j].values) - len(tries))
    k = int(np.nanargmin(ssr)) if np.isfinite(ssr).any() else len(tries) - 1
    best = tries[k]
    m, n = best.result.residual.size, len(best.result.free) + 1
    s2 = 1.0 if spec.options.sigma == "given" else (ssr[k] / (m - n) if m > n else math.inf)
    status = [t.status for t in tries] + ["not run"] * (len(ssr) - len(tries))
    frozen = {i: r for i, r in best.frozen.items() if i != j}
    rounds = [r for t in tries for r in t.rounds]
    out = Identification(spec, best.result, best.analysis, frozen, rounds, best.notes,
                         Profile(j, spec.params[j].values, ssr, status, k, s2))
    if tries[-1].status == "interrupted":
        out.result = tries[-1].result if not np.isfinite(ssr).any() else best.result
        out.result.status = "interrupted"
    return out


def _identify(residual: Residual, spec: FitSpec, *, frozen: dict[int, str] | None = None,
              start: np.ndarray | None = None, max_rounds: int | None = None,
              structure: Structure | None = None, progress=None) -> Identification:
    frozen = dict(frozen or {})
    notes: dict[int, str] = {}
    res = fit(residual, spec, frozen=tuple(frozen), start=start, progress=progress)
    rounds = [res]
    limit = len(spec.params) if max_rounds is None else max_rounds
    an = None
    for _ in range(limit + 1):
        if res.status == "interrupted" or res.J is None:
            an = None
            break
        an = analyze(res, spec, structure)
        new = an.to_freeze(spec)
        if not new or len(rounds) > limit:
            break
        for d in an.directions:
            for i in d.members:
                if i not in new and i not in frozen:
                    partner = [spec.params[j].label for j in d.members if j in new]
                    if partner:
                        notes[i] = (f"{d.text}; with {', '.join(partner)} frozen at nominal, this value carries the "
                                    "determined combination")
        frozen.update(new)
        res = fit(residual, spec, frozen=tuple(frozen), start=res.values, progress=progress)
        rounds.append(res)
    return Identification(spec, res, an, frozen, rounds, notes)


def fit_counts(idf: Identification, **replay) -> dict:
    """identify.json's ``solver``: the fit itself, all rounds, apart from the validation, the profiles' choice
    and the figures: the solver (``method``, ``mu_factor`` for ``"lm"``), ``evaluations`` (trial points: the
    residual alone), ``jacobians``, ``runs`` (parameter sets replayed, the Jacobians' included), ``batches``
    (calls of the residual), ``wall_s`` and ``cpu_s`` (this process's CPU, MuJoCo's threads included, a
    ``--jobs`` pool's not); ``replay``: what the caller's replays add (``replays``, ``run_steps``: plant steps
    simulated over all runs, ``engine_s``)."""
    o = idf.spec.options
    out = {"method": o.solver, **({"mu_factor": o.mu_factor} if o.solver == "lm" else {}),
           "fd_scheme": idf.spec.fd_scheme, "fd_iterate": idf.spec.fd_iterate,
           "rounds": len(idf.rounds), "evaluations": sum(r.nfev for r in idf.rounds),
           "jacobians": sum(r.njev for r in idf.rounds), "runs": sum(r.runs for r in idf.rounds),
           "batches": idf.batches, "wall_s": sum(r.wall_s for r in idf.rounds),
           "cpu_s": sum(r.cpu_s for r in idf.rounds)}
    out.update(replay)
    return out


def fit_line(counts: dict) -> str:
    """The printed summary's line on the fit itself (:func:`fit_counts`)."""
    steps = f", {counts['run_steps']:,} run-steps" if "run_steps" in counts else ""
    engine = f", engine {counts['engine_s']:.3g} s" if counts.get("engine_s") else ""
    return (f"fit ({counts['method']}): {counts['evaluations']} evaluations, {counts['jacobians']} Jacobians, "
            f"{counts['runs']} runs{steps}; {counts['wall_s']:.3g} s wall, {counts['cpu_s']:.3g} s CPU{engine}")


def summary(idf: Identification, **replay) -> dict:
    """identify.json's ``parameters``, ``correlation``, the frozen parameters per round and the solver's counts
    (``solver``: :func:`fit_counts`, given the fit's ``replay`` counts)."""
    return {
        "solver": fit_counts(idf, **replay),
        "parameters": idf.parameters(),
        "correlation": idf.correlation(),
        "frozen": [idf.spec.params[i].key for i in idf.frozen],
        "iterations": sum(r.njev for r in idf.rounds),
        "evaluations": sum(r.nfev for r in idf.rounds),
        "batches": idf.batches,
        "runs": sum(r.runs for r in idf.rounds),
        "rounds": len(idf.rounds),
        "wall_s": sum(r.wall_s for r in idf.rounds),
        "status": idf.status,
        "message": idf.result.message,
    }
