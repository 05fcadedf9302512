"""Fit files (TOML): which plant parameters to identify, within which bounds, on which signals (docs/calibration.md).

:func:`load_fit` reads a file, :func:`parse_fit` a parsed table, into a :class:`FitSpec`; every error is a
:class:`FitError` (an :class:`~mecanum_twin.io.tomlfile.InputError`) whose ``str()`` is one line naming the file,
the key and what is allowed. Values are checked against the fields' own declarations
(:data:`~mecanum_twin.model.params.PARAM_OPTIONS`): a bound outside a field's declared range is refused.

A fitted key is ``plant_params.NAME`` for a scalar field and ``plant_params.NAME[i]`` (i = 0..3, the wheel of
eq. (4)'s row i) for one entry of a per-wheel 4-vector (``k_a_scale[2]``): the sweep files' index syntax.

:class:`FitParam` also holds the scaled coordinate the solver works in: ``z = 1`` at ``init``;
``z = 1 + ln(x / init)`` for a ``log`` parameter, ``z = 1 + (x - init) / ref`` otherwise with ``ref = |init|``
(``hi - lo`` when ``init`` is 0). A step ``dz`` is then a relative change of about ``dz`` for every parameter
whatever its unit (the finite-difference step is one number, :data:`FD_STEP`).
"""
from __future__ import annotations

import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from mecanum_twin.blocks.drivers import GAINS as DRIVER_GAINS
from mecanum_twin.model.params import PARAM_OPTIONS, VECTOR_PARAMS, Params
from mecanum_twin.plants import PLANTS
from mecanum_twin.io.tomlfile import (InputError, check_bool, check_choice, check_int, check_number, check_table, fail,
    flatten, read_toml)
from mecanum_twin.studies.tune.spec import TUNABLE

# What a fit may change: the robot's model, i.e. every Params field that no controller or observer declares
# as a gain (those do not act on the plant: their Jacobian column would be zero). The motor drivers' gains are
# tunable (a speed-driven method's) and the robot's too: a command log's replay runs them on the plant side.
FITTABLE = tuple(n for n in PARAM_OPTIONS if n not in TUNABLE or n in DRIVER_GAINS)

# Forward-difference step in the scaled space, per plant (docs/calibration.md, "The step"). The twin's residual
# is piecewise smooth (roller contact hand-offs): a step near 1e-3 measures the slope the data see, where the
# default sqrt(eps) = 1.5e-8 measured the jitter and gave intervals 40x too narrow (issue 18's trial). The ideal
# model is smooth (exact exponential integrator, no contacts): 1e-6 keeps the truncation error (~h) and the
# rounding error (~1e-16 / h relative) both near 1e-6 of the slope.
FD_STEP = {"mujoco": 1e-3, "ideal": 1e-6}
# The difference scheme per plant. At the twin's large step a forward difference errs by about h/2 of a column
# (its second-order term), with opposite signs for two parameters the model sees only as a ratio: k_a and R_a
# (log scale) then come out 1e-2 apart in the singular values (measured: 9.5e-3 of the largest, above the
# collinearity threshold, so not flagged), where central differences cancel that term (2.2e-9: flagged) and
# average the contact jitter. They cost 2n runs a Jacobian instead of n: still one batch.
FD_SCHEME = {"mujoco": "central", "ideal": "forward"}

# Residual signals a [signals] table may weight: the log's columns (logs/format.py) and the groups w, i, pose.
SIGNALS = ("w1", "w2", "w3", "w4", "x", "y", "theta", "i1", "i2", "i3", "i4")
SIGNAL_GROUPS = {"w": ("w1", "w2", "w3", "w4"), "i": ("i1", "i2", "i3", "i4"), "pose": ("x", "y", "theta")}

_TOP = {"plant", "description", "fit", "signals", "options"}
_PARAM_KEYS = {"lo", "hi", "log", "init", "values"}
_SIGNAL_KEYS = {"noise", "weight"}
_OPTION_KEYS = {"segment", "max_evaluations", "tolerance", "fd_step", "fd_scheme", "sigma", "max_ci_rel",
                "collinear_tol", "speculative", "pose_offsets", "solver", "mu_factor", "fd_iterate"}
_KEY_RE = re.compile(r"plant_params\.([A-Za-z_][A-Za-z0-9_]*)(?:\[(\d+)\])?")


class FitError(InputError):
    """Bad fit input; ``str()`` is the one-line message for the user."""


@dataclass(frozen=True)
class FitParam:
    """One fitted coordinate: field ``name`` (entry ``index`` of a vector field), its bounds, scale and start."""

    key: str           # as written: "plant_params.k_a" or "plant_params.k_a_scale[2]"
    name: str
    index: int | None
    lo: float
    hi: float
    log: bool
    init: float
    nominal: float     # the base parameters' value: where a parameter the data cannot determine is frozen
    unit: str
    values: tuple[float, ...] = ()   # a profiled parameter: fitted by trying each value (identifiability.identify)

    @property
    def label(self) -> str:
        return self.key.removeprefix("plant_params.")

    @property
    def ref(self) -> float:
        return abs(self.init) if self.init != 0.0 else self.hi - self.lo

    def to_z(self, x) -> np.ndarray:
        x = np.asarray(x, float)
        return 1.0 + (np.log(x / self.init) if self.log else (x - self.init) / self.ref)

    def to_x(self, z, clip: bool = True) -> np.ndarray:
        """The value at scaled ``z``; clipped to the bounds (rounding must not step past a bound the plant
        checks) unless ``clip`` is False (an interval's ends are reported where they are)."""
        z = np.asarray(z, float)
        x = self.init * np.exp(z - 1.0) if self.log else self.init + (z - 1.0) * self.ref
        return np.clip(x, self.lo, self.hi) if clip else x

    @property
    def z_bounds(self) -> tuple[float, float]:
        return float(self.to_z(self.lo)), float(self.to_z(self.hi))

    def value_of(self, p: Params) -> float:
        v = getattr(p, self.name)
        return float(v if self.index is None else v[self.index])


@dataclass(frozen=True)
class FitOptions:
    segment: float | None = None        # s: multiple-shooting segment length (None: the whole log)
    max_evaluations: int = 100          # residual batches (least_squares' max_nfev)
    tolerance: float = 1e-8             # least_squares' ftol, xtol and gtol
    fd_step: float | None = None        # None: FD_STEP of the plant
    fd_scheme: str | None = None        # "forward" or "central" (2n runs per Jacobian); None: FD_SCHEME of the plant
    sigma: str = "fit"                  # "fit": s^2 = SSR/(m-n), Student t; "given": residuals in noise units
    max_ci_rel: float = 0.5             # flag a parameter whose 95 % half-width exceeds this share of its value
    collinear_tol: float = 1e-3         # flag a direction whose singular value is below this x the largest
    speculative: bool = False           # each residual batch also runs the Jacobian's points (one batch/iteration)
    pose_offsets: bool = True           # profile out each piece's initial pose offset (run.py: POSE_OFFSET_SIGNALS)
    solver: str = "trf"                 # "trf" (scipy's trust region) or "lm" (mujoco.minimize's damping schedule)
    fd_iterate: str | None = None       # the iterations' scheme (None: fd_scheme's); the optimum's is fd_scheme's
    mu_factor: float = 10.0             # "lm": the factor the damping rises (and falls) by (solve.py: LM_MU_FACTOR)


@dataclass(frozen=True)
class FitSpec:
    plant: str
    params: tuple[FitParam, ...]
    signals: dict[str, dict[str, float]] = field(default_factory=dict)   # signal -> {"noise": .., "weight": ..}
    options: FitOptions = FitOptions()
    source: str = "<fit>"
    description: str = ""

    @property
    def labels(self) -> list[str]:
        return [p.label for p in self.params]

    @property
    def fd_step(self) -> float:
        return self.options.fd_step if self.options.fd_step is not None else FD_STEP[self.plant]

    @property
    def fd_scheme(self) -> str:
        return self.options.fd_scheme if self.options.fd_scheme is not None else FD_SCHEME[self.plant]

    @property
    def fd_iterate(self) -> str:
        """The iterations' difference scheme: ``options.fd_iterate``, else :attr:`fd_scheme`."""
        return self.options.fd_iterate or self.fd_scheme

    def init_values(self) -> np.ndarray:
        return np.array([p.init for p in self.params])

    def to_params(self, values, base: Params = Params()) -> Params:
        """``base`` with the fitted coordinates set to ``values`` (one per :attr:`params`); a derived ``J_1``
        (``J_2``) moves with ``m_1`` (``m_2``) unless it is fitted too (:meth:`Params.replace`)."""
        changes: dict[str, Any] = {}
        for p, v in zip(self.params, values):
            if p.index is None:
                changes[p.name] = float(v)
            else:
                vec = list(changes.get(p.name, getattr(base, p.name)))
                vec[p.index] = float(v)
                changes[p.name] = tuple(vec)
        return base.replace(**changes)


def load_fit(path, base: Params = Params(), *, plant: str | None = None) -> FitSpec:
    """Read and validate the fit file at ``path``; ``base``: the nominal parameters (init defaults to them, a
    parameter the data cannot determine is frozen at them); ``plant`` overrides the file's (``--plant``)."""
    raw, _ = read_toml(Path(path), FitError, "fit file")
    return parse_fit(raw, str(path), base, plant=plant)


def parse_fit(raw: dict, src: str = "<fit>", base: Params = Params(), *, plant: str | None = None) -> FitSpec:
    check_table(FitError, src, "", raw, _TOP)
    kind = plant if plant is not None else raw.get("plant", "ideal")
    check_choice(FitError, src, "plant", kind, PLANTS)
    desc = raw.get("description", "")
    if not isinstance(desc, str):
        raise fail(FitError, src, "description", f"expected a string, got {desc!r}")
    if "fit" not in raw:
        raise fail(FitError, src, "fit", "missing: the table of parameters to fit, e.g. "
                                         '"plant_params.k_v" = { lo = 1e-4, hi = 1e-2, log = true }')
    table = raw["fit"]
    if not isinstance(table, dict):
        raise fail(FitError, src, "fit", f"expected a table, got {type(table).__name__}")
    flat = flatten(FitError, src, "fit", table, is_leaf=lambda v: bool(_PARAM_KEYS & set(v)))
    if not flat:
        raise fail(FitError, src, "fit", "empty: name at least one plant_params key to fit")
    params = tuple(_param(src, f"fit.{k}", k, v, base) for k, v in flat.items())
    profiled = [p.key for p in params if p.values]
    if len(profiled) > 1:
        raise fail(FitError, src, f"fit.{profiled[1]}", f"a second profiled parameter (after {profiled[0]}); "
                                                        "allowed: one parameter with values")
    return FitSpec(plant=kind, params=params, signals=_signals(src, raw.get("signals", {})),
                   options=_options(src, raw.get("options", {})), source=src, description=desc)


def _param(src: str, where: str, key: str, v, base: Params) -> FitParam:
    m = _KEY_RE.fullmatch(key)
    if m is None:
        raise fail(FitError, src, where, "not a fittable key; allowed: plant_params.NAME, or plant_params.NAME[i] "
                                         "(i = 0..3) for a per-wheel vector")
    name, idx = m.group(1), m.group(2)
    if name not in FITTABLE:
        why = "a controller or observer gain (tune it, do not fit it)" if name in PARAM_OPTIONS else "unknown"
        raise fail(FitError, src, where, f"{why}; allowed: {', '.join(FITTABLE)}")
    opt = PARAM_OPTIONS[name]
    if name in VECTOR_PARAMS and idx is None:
        raise fail(FitError, src, where, f"a {opt.n}-vector: fit its entries, plant_params.{name}[0] .. [{opt.n - 1}]")
    if name not in VECTOR_PARAMS and idx is not None:
        raise fail(FitError, src, where, "a scalar: no [index]")
    index = None if idx is None else int(idx)
    if index is not None and index >= opt.n:
        raise fail(FitError, src, where, f"index {index} is out of range; allowed: 0 .. {opt.n - 1}")
    if not isinstance(v, dict):
        raise fail(FitError, src, where, "expected a table { lo = .., hi = .. [, log = true] [, init = ..] }")
    check_table(FitError, src, where, v, _PARAM_KEYS)
    if "values" in v:
        return _profiled(src, where, key, name, index, v, base, opt)
    for k in ("lo", "hi"):
        if k not in v:
            raise fail(FitError, src, f"{where}.{k}", "missing: a fitted parameter needs both lo and hi")
    lo = check_number(FitError, src, f"{where}.lo", v["lo"], **opt.bounds)
    hi = check_number(FitError, src, f"{where}.hi", v["hi"], **opt.bounds)
    if lo >= hi:
        raise fail(FitError, src, where, f"lo = {lo:g} is not below hi = {hi:g}; allowed: lo < hi")
    log = check_bool(FitError, src, f"{where}.log", v.get("log", False))
    if log and lo <= 0.0:
        raise fail(FitError, src, f"{where}.lo", f"{lo:g} with log = true; allowed: > 0 (a log scale needs lo > 0)")
    nominal = float(getattr(base, name) if index is None else getattr(base, name)[index])
    if "init" in v:
        init = check_number(FitError, src, f"{where}.init", v["init"])
        if not lo <= init <= hi:
            raise fail(FitError, src, f"{where}.init", f"{init:g} is outside the bounds; allowed: [{lo:g}, {hi:g}]")
    else:
        init = nominal
        if not lo <= init <= hi:
            raise fail(FitError, src, where, f"the nominal value {init:g} (the default init) is outside the bounds "
                                             f"[{lo:g}, {hi:g}]; widen them or give init")
    return FitParam(key=key, name=name, index=index, lo=lo, hi=hi, log=log, init=init, nominal=nominal,
                    unit=opt.unit)


def _profiled(src: str, where: str, key: str, name: str, index, v: dict, base: Params, opt) -> FitParam:
    """``{ values = [..] }``: a parameter the residual is not smooth in (a delay on the step grid, a count),
    fitted by a profile over the listed values (:func:`~.identifiability.identify`); no lo/hi/log/init."""
    other = sorted(set(v) - {"values"})
    if other:
        raise fail(FitError, src, f"{where}.{other[0]}", "not with values (a profiled parameter takes its values "
                                                          "only); allowed: values, or lo/hi/log/init")
    vals = v["values"]
    if not isinstance(vals, list) or len(vals) < 2:
        raise fail(FitError, src, f"{where}.values", f"{vals!r}; allowed: a list of at least 2 numbers")
    xs = [check_number(FitError, src, f"{where}.values", x, **opt.bounds) for x in vals]
    if sorted(set(xs)) != xs:
        raise fail(FitError, src, f"{where}.values", f"{vals!r} is not strictly increasing; allowed: distinct "
                                                     "values in increasing order")
    nominal = float(getattr(base, name) if index is None else getattr(base, name)[index])
    return FitParam(key=key, name=name, index=index, lo=xs[0], hi=xs[-1], log=False, init=xs[0],
                    nominal=nominal, unit=opt.unit, values=tuple(xs))


def _signals(src: str, table) -> dict[str, dict[str, float]]:
    """``[signals]``: per signal (or group: w, i, pose) a noise level (1 sigma, in the signal's unit: the
    residual is divided by it) and/or a weight (a factor on top; 0 drops the signal)."""
    check_table(FitError, src, "signals", table, (*SIGNALS, *SIGNAL_GROUPS))
    out: dict[str, dict[str, float]] = {}
    for k, v in table.items():
        where = f"signals.{k}"
        if not isinstance(v, dict):
            raise fail(FitError, src, where, "expected a table { noise = .. } and/or { weight = .. }")
        check_table(FitError, src, where, v, _SIGNAL_KEYS)
        entry = {}
        if "noise" in v:
            entry["noise"] = check_number(FitError, src, f"{where}.noise", v["noise"], lo=0.0, lo_open=True)
        if "weight" in v:
            entry["weight"] = check_number(FitError, src, f"{where}.weight", v["weight"], lo=0.0)
        for s in SIGNAL_GROUPS.get(k, (k,)):
            if s in out:
                raise fail(FitError, src, where, f"{s} is given twice (as itself and in a group); a signal may "
                                                 "appear once")
            out[s] = entry
    return out


def _options(src: str, table) -> FitOptions:
    check_table(FitError, src, "options", table, _OPTION_KEYS)
    o: dict[str, Any] = {}
    w = "options."
    if "segment" in table:
        o["segment"] = check_number(FitError, src, w + "segment", table["segment"], lo=0.0, lo_open=True)
    if "max_evaluations" in table:
        o["max_evaluations"] = check_int(FitError, src, w + "max_evaluations", table["max_evaluations"], lo=1)
    for k, lo_open in (("tolerance", True), ("fd_step", True), ("max_ci_rel", True), ("collinear_tol", True)):
        if k in table:
            o[k] = check_number(FitError, src, w + k, table[k], lo=0.0, lo_open=lo_open,
                                hi=1.0 if k in ("tolerance", "fd_step", "collinear_tol") else None, hi_open=True)
    for k in ("fd_scheme", "fd_iterate"):
        if k in table:
            o[k] = check_choice(FitError, src, w + k, table[k], ("forward", "central"))
    if "solver" in table:
        o["solver"] = check_choice(FitError, src, w + "solver", table["solver"], ("trf", "lm"))
    if "mu_factor" in table:
        o["mu_factor"] = check_number(FitError, src, w + "mu_factor", table["mu_factor"], lo=1.0, lo_open=True)
    if "sigma" in table:
        o["sigma"] = check_choice(FitError, src, w + "sigma", table["sigma"], ("fit", "given"))
    for k in ("speculative", "pose_offsets"):
        if k in table:
            o[k] = check_bool(FitError, src, w + k, table[k])
    return FitOptions(**o)


def signal_weights(spec: FitSpec, signals, default_noise: dict[str, float] | None = None) -> dict[str, float]:
    """The factor each residual signal is multiplied by: ``weight / noise``; ``noise`` from the fit file, else
    from ``default_noise`` (the log's own noise floor, estimated by the caller), else 1 (the signal's unit)."""
    out = {}
    for s in signals:
        entry = spec.signals.get(s, {})
        noise = entry.get("noise", (default_noise or {}).get(s, 1.0))
        out[s] = entry.get("weight", 1.0) / noise
    return out


def weighted_residual(pred: dict[str, np.ndarray], logged: dict[str, np.ndarray],
                      weights: dict[str, float]) -> np.ndarray:
    """One parameter set's residual vector: ``weight_s (pred_s - logged_s)`` for each signal ``s`` with a
    nonzero weight, in the order of ``weights``, concatenated (NaN samples, where a signal was not logged, are
    dropped; their positions are the same for every parameter set, so the vector's length is too)."""
    parts = []
    for s, w in weights.items():
        if w == 0.0:
            continue
        d = np.asarray(pred[s], float) - np.asarray(logged[s], float)
        parts.append(w * d[np.isfinite(np.asarray(logged[s], float))])
    return np.concatenate(parts) if parts else np.zeros(0)


__all__ = ["FITTABLE", "FD_STEP", "FD_SCHEME", "SIGNALS", "FitError", "FitParam", "FitOptions", "FitSpec", "load_fit",
           "parse_fit", "signal_weights", "weighted_residual"]
