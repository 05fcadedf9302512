"""The ideal model, eq. (2)/(5), driven by motor voltages through the inverse of eq. (23).

Integration: the model is stiff (``M/D`` about 2 ms) but its stiff part, ``-D q_v``, is linear with
constant diagonal coefficients. Exponential time differencing (Cox-Matthews ETD2RK by default, ETDRK4 as an
option) integrates that part exactly (the phi-functions come from ``scipy.linalg.expm`` of an augmented
matrix) and treats the slow remainder (rotation of the motor forces with theta, the C term, delta(t)) to
second (fourth) order. Fixed steps
keep the loop cheap; a test checks the result against ``scipy.integrate.solve_ivp`` (DOP853, rtol 1e-12).
A ``solve_ivp`` call per control period would cost more than the whole loop budget.

The effects beyond the paper that ``Params`` may switch on (per-wheel motors, dry friction ``F_c``, a motor
delay: docs/twin.md, "Effects"; docs/equations.md) are set up by :class:`_Effects` and the delay line; at
their defaults neither exists and the arithmetic is the paper's model's.

The per-step arithmetic is compiled (mecanum_twin/plants/ideal_kernels.py); the ETD coefficients are computed here in
numpy, once per control period and payload.
"""
from __future__ import annotations

import math

import numpy as np

from collections.abc import Sequence

from mecanum_twin.blocks.base import Option, check_options
from mecanum_twin.model.disturbances import DisturbanceTable
from mecanum_twin.model import expint
from mecanum_twin.plants import ideal_kernels as _k
from mecanum_twin.model.kinematics import VoltageMap
from mecanum_twin.model.params import E_matrix, M_matrix, ModelCoeffs, Params, as_batch
from mecanum_twin.plants.base import Plant, PlantInfo, payload_rows, per_run


def ideal_rhs(model: ModelCoeffs, vmap: VoltageMap, U, delta_fn, t: float, x: np.ndarray) -> np.ndarray:
    """Eq. (5) for one run: ``d/dt [q_p, q_v] = [q_v, f(q_v) + G (tau(U, theta) + delta(t))]`` (reference form;
    ``model`` and ``vmap`` of a batch of one, ``x`` (6,))."""
    q_v = x[None, 3:]
    tau = vmap.tau(x[None, 2], np.asarray(U, float)[None])
    return np.concatenate([x[3:], (model.f(q_v) + model.g * (tau + delta_fn(t)))[0]])


class IdealPlant(Plant):
    """Eq. (2) with ``tau`` from the voltages, for B runs; ``include_C`` keeps the paper's C term (default on).

    The per-step arithmetic is the compiled kernel :func:`~mecanum_twin.plants.ideal_kernels.ideal_step` (its module
    docstring: the contract), the one copy: :meth:`step` calls it, and a compiled chunk loop calls
    :attr:`kernel` with :meth:`kernel_args` itself. The state and every coefficient are kept axis-major, (3, B)
    rows over the batch; the interface stays batch-major, (B, 3)."""

    OPTIONS = {
        "include_C": Option("bool", True, "keep the C term of eq. (3)"),
        "scheme": Option("choice", "etd2", "exponential integrator: ETD2RK or ETDRK4", choices=_k.SCHEMES),
    }
    kernel = staticmethod(_k.ideal_step)
    # a part's per-chunk Python work holds the GIL: parts of 4 runs were slower than one thread, of 16 a little
    # faster (python -m benchmarks speed loop --threads); 32 keeps a margin
    RUNS_PER_THREAD = 32

    def __init__(self, params: Params | Sequence[Params], disturbances, *, max_step: float = 5e-3, **options):
        """``max_step`` [s]: the longest sub-step; each control period ``dt`` is cut into the fewest equal
        sub-steps no longer than it (``ceil(dt / max_step)``, within 1e-9). ``options``: :attr:`OPTIONS`."""
        opts = check_options(type(self), options)
        self.scheme, self.include_C = opts["scheme"], opts["include_C"]
        self.params = as_batch(params)
        B = len(self.params)
        self.delta = DisturbanceTable(per_run(disturbances, B))
        self.max_step = float(max_step)
        self._cache: dict[float, _Coefficients] = {}
        self._model = None
        self._build()
        X = np.zeros((6, B))                     # rows q_p, q_v
        self._p, self._v = X[:3], X[3:]
        # the motor delay line: a ring of the commands still to come out (grown by _reserve)
        self._ring, self._hist_t, self._hist_U = np.zeros(2, np.int64), np.zeros(8), np.zeros((8, B, 4))
        self._state = _k.IdealState(X=X, tau_m=np.zeros((4, B)), ring=self._ring, hist_t=self._hist_t,
                                    hist_U=self._hist_U, Ud=np.zeros((B, 4)))
        self._all = np.ones(B, bool)

    def _build(self) -> None:
        """The kernel's model arrays from ``params`` (again on a payload change: written into the same arrays,
        and the cached ETD coefficients recomputed in place, so :meth:`kernel_args` stays valid)."""
        self.model = ModelCoeffs.of(self.params)
        self.vmap = VoltageMap(self.params)
        eff = self._effects = _Effects.of(self.params, self.model)   # None: the paper's model (every default)
        if eff is not None:
            self.model = eff.model
        B = len(self.params)
        self._delays = np.array([p.motor_delay for p in self.params])
        self._delayed = bool(np.any(self._delays > 0.0))
        flags = np.zeros(_k.N_FLAGS, np.int64)
        flags[_k.F_INCLUDE_C] = self.include_C
        flags[_k.F_EFFECTS] = eff is not None
        flags[_k.F_COUPLED] = eff is not None and eff.coupled
        flags[_k.F_FRICTION] = eff is not None and eff.friction
        flags[_k.F_DELAYED] = self._delayed
        flags[_k.F_SCHEME] = _k.SCHEMES.index(self.scheme)
        flags[_k.F_DIST] = self.delta.builtin
        run = np.stack([self.model.kc[:, 0], np.zeros(B) if eff is None else eff.F_c, self._delays])
        wheel = (np.zeros((3, 4, B)) if eff is None else np.stack([eff.gain_ratio, eff.tau_gain, eff.w_stick]))
        rest = np.zeros((3, 3, B)) if eff is None else eff.rest
        E = np.zeros((4, 3, B)) if eff is None else eff.E
        arrays = _k.IdealModel(flags=flags, g=np.ascontiguousarray(self.model.g.T), run=run, Eg=self.vmap.Eg_cols,
                               wheel=wheel, rest=rest, E=E)
        if self._model is None:
            self._model = _k.IdealModel(*(np.ascontiguousarray(a) for a in arrays))
        else:
            for old, new in zip(self._model, arrays):
                old[...] = new
            for c in self._cache.values():
                c.C[...] = self._coefficients(c.h)

    @property
    def compiled(self) -> bool:
        """Whether the whole step runs compiled (every disturbance a built-in one): a compiled chunk loop may
        call :attr:`kernel`; otherwise :meth:`step` evaluates the disturbances in numpy ahead of it."""
        return self.delta.builtin

    KERNEL_SERIES = ()   # the compiled loop logs no series of the plant's own (it derives the wheel speeds)

    def kernel_span(self, t_grid, ka: int, kb: int, dt: float) -> int:
        """The compiled chunk loop's hook before a call of steps ``ka .. kb-1``: where the call must end (the
        twin's disturbance blocks may end it earlier); here nothing to prepare, ``kb``."""
        return kb

    def kernel_args(self, dt: float, logged: tuple = ()) -> tuple:
        """The arguments ``args`` of ``kernel(args, U, t, active)`` for control period ``dt``: the plant's own
        arrays (updated in place by :meth:`reset` and :meth:`set_payload`), with room in the motor delay line
        for any number of steps of ``dt`` (a :meth:`step` of a shorter period may grow it: then take them
        again). ``logged``: the chunk buffers of :data:`KERNEL_SERIES` (none)."""
        c = self._substeps(dt)
        if self._delayed:
            self._reserve(math.ceil(float(np.max(self._delays)) / dt) + 4)
        return _k.IdealArgs(model=self._model, coef=c.args, state=self._state, dist=self.delta.kernel_args())

    def kernel_done(self) -> None:
        """The compiled chunk loop's hook after a call: the kernels wrote the plant's own arrays, nothing to put
        back."""

    @property
    def x(self) -> np.ndarray:
        """The state ``[q_p, q_v]`` of each run, (B, 6)."""
        return self._state.X.T.copy()

    def _coefficients(self, h: float) -> np.ndarray:
        """The ETD coefficients of sub-step ``h``, stacked (K, 3, B) (closed form, element-wise: a run's do not
        depend on the batch)."""
        lam = np.ascontiguousarray(self.model.lam.T)
        coef = _etd2_coefficients(lam, h) if self.scheme == "etd2" else _etd_coefficients(lam, h)
        return np.ascontiguousarray(np.stack(coef))

    def _substeps(self, dt: float) -> "_Coefficients":
        """Substeps of a control period ``dt`` (cached): their number, length, the ETD coefficients and the
        stage offsets where delta is needed (ETD2RK t + i h, ETDRK4 also the midpoints)."""
        c = self._cache.get(dt)
        if c is None:
            n = max(1, math.ceil(dt / self.max_step - 1e-9))
            h = dt / n
            offsets = h * np.arange(n + 1) if self.scheme == "etd2" else h * np.arange(2 * n + 1) / 2
            c = self._cache[dt] = _Coefficients(n, h, self._coefficients(h), offsets, len(self.delta.groups))
        return c

    def reset(self, q, q_v) -> None:
        B = len(self.params)
        self._p[...] = np.broadcast_to(np.asarray(q, float), (B, 3)).T
        self._v[...] = np.broadcast_to(np.asarray(q_v, float), (B, 3)).T
        self._ring[:] = 0

    def step(self, U, t: float, dt: float, active=None) -> None:
        B = len(self.params)
        U = np.asarray(U, float)
        if U.shape != (B, 4) or not U.flags.c_contiguous:     # (np.broadcast_to costs 10 us: only if needed)
            U = np.ascontiguousarray(np.broadcast_to(U, (B, 4)))
        c = self._substeps(dt)
        if not self.delta.builtin:               # a user's own disturbance: numpy, ahead of the kernel
            c.dvals[...] = self.delta.group_values(t, dt, c.offsets)
        if self._delayed:
            self._reserve(int(self._ring[1]) + 1)
        act = self._all if active is None else np.ascontiguousarray(active, bool)
        _k.ideal_step(_k.IdealArgs(model=self._model, coef=c.args, state=self._state, dist=self.delta.kernel_args()),
                      U, float(t), act)

    def _reserve(self, n: int) -> None:
        """Room for ``n`` entries in the motor delay line (grown by doubling, the entries kept in order)."""
        cap = len(self._hist_t)
        if n <= cap:
            return
        new = max(n, 2 * cap)
        start, count = int(self._ring[0]), int(self._ring[1])
        order = (start + np.arange(count)) % cap
        hist_t, hist_U = np.zeros(new), np.zeros((new,) + self._hist_U.shape[1:])
        hist_t[:count], hist_U[:count] = self._hist_t[order], self._hist_U[order]
        self._hist_t, self._hist_U = hist_t, hist_U
        self._ring[:] = (0, count)
        self._state = self._state._replace(hist_t=hist_t, hist_U=hist_U)

    def measure(self) -> np.ndarray:
        return self._p.T.copy()

    def read_wheels(self, dargs, t: float) -> None:
        """A speed drive's wheel reading at ``t`` into the driver's arrays
        (:func:`~mecanum_twin.plants.ideal_kernels.wheels_of_state`: eq. (4) and the trapezoid for the angle)."""
        _k.wheels_of_state(self._state.X, dargs, float(t))

    def info(self) -> PlantInfo:
        # wheel speeds are pure kinematics here (no slip): the loop derives them for kept runs, per chunk
        return PlantInfo(q_v=self._v.T.copy(), wheel_speed=None)

    def set_payload(self, mass, which) -> None:
        mass, which = payload_rows(mass, which, len(self.params))
        self.params = tuple(p.replace(payload_mass=float(m)) if w else p for p, m, w in zip(self.params, mass, which))
        self._build()


class _Coefficients:
    """One control period's sub-steps: ``n`` of length ``h``, the ETD coefficients ``C`` (K, 3, B), the stage
    offsets (S,), and ``dvals`` (S, 3, G), delta at the stages per disturbance group; ``args`` is the kernel's
    ``coef``."""

    def __init__(self, n: int, h: float, C: np.ndarray, offsets: np.ndarray, groups: int):
        self.n, self.h, self.C, self.offsets = n, h, C, np.ascontiguousarray(offsets, float)
        self.dvals = np.zeros((len(self.offsets), 3, groups))
        self.args = _k.IdealCoef(C=self.C, offsets=self.offsets, dvals=self.dvals)


class _Effects:
    """The ideal plant's share of the effects the paper leaves out (docs/twin.md, "Effects"; docs/equations.md):

    * per-wheel motors (``R_a_scale`` .. ``k_v_scale``): eq. (3)'s ``D`` becomes ``r_e^2 E^T diag(d_i) E`` with
      ``d_i = k_a,i k_b,i / R_a,i + k_v,i``, and the input gain per wheel ``r_e k_a,i / R_a,i``. Its x, y diagonal
      is still isotropic (``sum d_i / r^2``), so the diagonal stays in the exactly integrated linear part (``lam``)
      and the off-diagonal rest (``D - diag D``, a few percent of it for a few-percent spread) joins the forcing
      in the robot frame;
    * Coulomb friction ``F_c`` at each wheel (Karnopp's stick-slip model): ``-F_c sign(omega_i)`` while the wheel
      turns faster than ``F_c / (r_e^2 d_i)`` (the speed at which the motor's own damping equals F_c); below that,
      the wheel sticks: friction cancels the motor torque up to F_c. A forcing term, evaluated at every stage.

    Built only for a batch with some effect (else the plant's arithmetic is the paper's, untouched); the kernel's
    ``effect_forces`` and the voltage scaling of ``ideal_step`` apply them."""

    def __init__(self, model, gain_ratio, rest, E, F_c, tau_gain, w_stick):
        self.model, self.gain_ratio, self.rest, self.E = model, gain_ratio, rest, E
        self.F_c, self.tau_gain, self.w_stick = F_c, tau_gain, w_stick
        self.friction = bool(np.any(F_c > 0.0))
        self.coupled = bool(np.any(rest != 0.0))

    @staticmethod
    def of(ps: tuple[Params, ...], model: ModelCoeffs) -> "_Effects | None":
        if not any(p.per_wheel or p.F_c > 0.0 for p in ps):
            return None
        B = len(ps)
        lam = model.lam.copy()
        gain_ratio = np.ones((4, B))
        rest = np.zeros((3, 3, B))
        E = np.ascontiguousarray(np.array([E_matrix(p) for p in ps]).transpose(1, 2, 0))   # (4, 3, B)
        tau_gain = np.empty((4, B))     # wheel torque per volt r_e k_a,i / R_a,i
        w_stick = np.empty((4, B))
        for i, p in enumerate(ps):
            g, d = p.wheel_motor()
            tau_gain[:, i] = p.r_e * g
            w_stick[:, i] = p.F_c / (p.r_e**2 * d)
            if p.per_wheel:
                gain_ratio[:, i] = g / (p.k_a / p.R_a)
                Ei = E[:, :, i]
                D = p.r_e**2 * (Ei.T * d) @ Ei
                lam[i] = np.diag(D) / np.diag(M_matrix(p))
                rest[:, :, i] = D - np.diag(np.diag(D))
        coeffs = ModelCoeffs(g=model.g, lam=lam, kc=model.kc)
        return _Effects(coeffs, gain_ratio, rest, E, np.array([p.F_c for p in ps]), tau_gain, w_stick)


def _phi_columns(lam: np.ndarray, h: float, kmax: int) -> tuple[list, list]:
    """Phi-functions of the per-axis linear part ``A = [[0, 1], [0, -lam]]`` (p' = v, v' = -lam v), for
    every run and axis at once: ``phi_k(hA)`` acting on a velocity is ``(h phi_{k+1}(-z), phi_k(-z))`` with
    ``z = lam h`` (A's powers are ``[[0, (-lam)^(j-1)], [0, (-lam)^j]]``). Returns the p and v entries for
    k = 0..kmax, each like ``lam``."""
    phi = expint.phi_scalar(-np.asarray(lam, float) * h, kmax + 1)
    return [h * phi[k + 1] for k in range(kmax + 1)], [phi[k] for k in range(kmax + 1)]


def _etd2_coefficients(lam: np.ndarray, h: float) -> tuple:
    """ETD2RK coefficients: e^{Ah} (p<-v, v<-v entries), h phi_1(Ah) and h phi_2(Ah) as (p, v) columns."""
    P, V = _phi_columns(lam, h, 2)
    return (P[0], V[0], h * P[1], h * V[1], h * P[2], h * V[2])


def _etd_coefficients(lam: np.ndarray, h: float) -> tuple:
    """Cox-Matthews ETDRK4 coefficients: e^{A h/2}, e^{A h} (their p<-v and v<-v entries),
    (h/2) phi_1(A h/2) and the three weights h(phi1 - 3phi2 + 4phi3), h(2phi2 - 4phi3) [shared by a and b],
    h(4phi3 - phi2), each as its (p, v) column acting on a velocity-only forcing."""
    Ph, Vh = _phi_columns(lam, h / 2, 1)
    P, V = _phi_columns(lam, h, 3)
    out = [Ph[0], Vh[0], P[0], V[0], (h / 2) * Ph[1], (h / 2) * Vh[1]]
    f1 = [h * (X[1] - 3 * X[2] + 4 * X[3]) for X in (P, V)]
    f2 = [h * 2 * (X[2] - 2 * X[3]) for X in (P, V)]
    f3 = [h * (4 * X[3] - X[2]) for X in (P, V)]
    return (*out, f1[0], f1[1], f2[0], f2[1], f3[0], f3[1])
