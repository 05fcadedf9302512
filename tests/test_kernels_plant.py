"""The compiled kernels of the ideal plant, the disturbances and the pose sensor (mecanum_twin/plants/ideal_kernels.py,
kernels/sensing.py) against the numpy code they replaced, copied below as the reference: the same bits
(``np.array_equal``), step by step, for both schemes, sub-steps, the C term on and off, the effects (per-wheel
motors, dry friction, the motor delay), disturbances per run, a payload event, a stopped run, B = 1 and 5;
and the kernels called from inside a compiled loop, as the chunk loop will."""
import math
from collections.abc import Sequence

import numba
import numpy as np
import pytest

from mecanum_twin.blocks.base import check_options
from mecanum_twin.model.disturbances import DisturbanceTable, NoDisturbance, Sinusoidal, _same
from mecanum_twin.plants import ideal_kernels as kideal
from mecanum_twin.blocks import sensing_kernels as ksensing
from mecanum_twin.model.params import E_matrix, M_matrix, ModelCoeffs, Params, as_batch, coriolis_xy
from mecanum_twin.plants.base import PlantInfo, payload_rows, per_run
from mecanum_twin.plants.ideal import IdealPlant, _etd2_coefficients, _etd_coefficients
from mecanum_twin.blocks.sensing import BLOCK, PoseSensor, SensorSpec


# ================================================================== the reference: the numpy code before the kernels
def _old_delta(d, t):
    """Sinusoidal.__call__ before the kernels (eq. (26)); any other disturbance as it is."""
    if type(d) is Sinusoidal:
        t = np.asarray(t, float)[..., None]
        return d._amplitude * np.sin(d.omega * t + d._phase) + d._bias
    return d(t)


def _rows_times(v, cols):
    prod = cols * v[:, None, :]
    out = prod[0] + prod[1]
    for j in range(2, len(cols)):
        out += prod[j]
    return out


class _OldVoltageMap:
    """kinematics.VoltageMap.robot_force_rows before the kernels."""

    def __init__(self, ps):
        Eg = np.array([E_matrix(p).T * p.motor_gain for p in ps])
        self.Eg_cols = np.ascontiguousarray(Eg.transpose(2, 1, 0))

    def robot_force_rows(self, U):
        return _rows_times(np.ascontiguousarray(np.asarray(U, float).T), self.Eg_cols)


class OldDisturbanceTable:
    """delta(t) of B runs, evaluated ahead for :data:`BLOCK` control steps at a time: one vectorized call per
    distinct disturbance per block instead of one per run per step (the plants call it every control step).

    ``table(t, dt, offsets)`` is delta at the times ``t + offsets`` (the plant's stage times within the
    control step starting at ``t``), axis-major as the ideal plant keeps its state: shape (len(offsets), 3, B),
    or (..., 1) when every run has the same disturbance. Step times are ``k dt`` exactly as the loop computes
    them, so a run's values do not depend on the block or the batch it falls in.
    """

    BLOCK = 500

    def __init__(self, disturbances):
        self.disturbances = list(disturbances)
        uniq: list = []
        index = []
        for d in self.disturbances:
            for g, u in enumerate(uniq):
                if u is d or (type(u) is type(d) and _same(u, d)):
                    break
            else:
                g = len(uniq)
                uniq.append(d)
            index.append(g)
        self.groups, self.index = uniq, np.array(index)
        self._key = None

    @property
    def batch_size(self) -> int:
        return len(self.disturbances)

    def __call__(self, t: float, dt: float, offsets: np.ndarray) -> np.ndarray:
        k = round(t / dt)
        if k * dt != t:                      # off the control grid: evaluate this step alone
            vals = np.stack([_old_delta(g, t + offsets) for g in self.groups], -1)[None]
            j = 0
        else:
            key = (dt, offsets.tobytes())
            if self._key != key or not 0 <= k - self._k0 < self.BLOCK:
                times = (np.arange(k, k + self.BLOCK) * dt)[:, None] + offsets
                self._vals = np.stack([_old_delta(g, times) for g in self.groups], -1)   # (BLOCK, S, 3, G)
                self._key, self._k0 = key, k
            vals, j = self._vals, k - self._k0
        if len(self.groups) == 1:
            return vals[j]
        return vals[j][..., self.index]



_Z = np.array([0.0, 0.0, 1.0])[:, None]


class OldIdealPlant:
    """Eq. (2) with ``tau`` from the voltages, for B runs; ``include_C`` keeps the paper's C term (default on).

    The state and every coefficient are kept axis-major, (3, B): each hot-loop operation is then one
    contiguous row op over the batch (numpy runs (B, 3) column ops and (B, 1) broadcasts several times slower).
    The interface stays batch-major, (B, 3)."""

    def __init__(self, params: Params | Sequence[Params], disturbances, *, max_step: float = 5e-3, **options):
        """``max_step`` [s]: the longest sub-step; each control period ``dt`` is cut into the fewest equal
        sub-steps no longer than it (``ceil(dt / max_step)``, within 1e-9). ``options``: :attr:`OPTIONS`."""
        opts = check_options(IdealPlant, options)
        self.scheme, self.include_C = opts["scheme"], opts["include_C"]
        self._advance = {"etd2": self._step_etd2, "etdrk4": self._step_etdrk4}[self.scheme]
        self.params = as_batch(params)
        self.delta = OldDisturbanceTable(per_run(disturbances, len(self.params)))
        self.max_step = float(max_step)
        self._history: list[tuple[float, np.ndarray]] = []   # motor_delay: the commands still to come out
        self._build()
        self._p = self._v = np.zeros((3, len(self.params)))

    def _build(self) -> None:
        self.model = ModelCoeffs.of(self.params)
        self.vmap = _OldVoltageMap(self.params)
        self._effects = _OldEffects.of(self.params, self.model)   # None: the paper's model (every default)
        if self._effects is not None:
            self.model = self._effects.model
        self._g = np.ascontiguousarray(self.model.g.T)       # (3, B)
        self._kc = self.model.kc[:, 0].copy()                # (B,)
        self._cache: dict[float, tuple] = {}
        self._delays = np.array([p.motor_delay for p in self.params])
        self._delayed = bool(np.any(self._delays > 0.0))

    @property
    def x(self) -> np.ndarray:
        """The state ``[q_p, q_v]`` of each run, (B, 6)."""
        return np.concatenate([self._p, self._v]).T.copy()

    def _substeps(self, dt: float):
        """Substeps of a control period ``dt``: their number, length, the ETD coefficients (a tuple of (3, B)
        arrays, in closed form: element-wise, so a run's do not depend on the batch) and the stage offsets
        where delta is needed (ETD2RK t + i h, ETDRK4 also the midpoints)."""
        f = self._cache.get(dt)
        if f is None:
            n = max(1, math.ceil(dt / self.max_step - 1e-9))
            h = dt / n
            lam = np.ascontiguousarray(self.model.lam.T)
            if self.scheme == "etd2":
                coef, offsets = _etd2_coefficients(lam, h), h * np.arange(n + 1)
            else:
                coef, offsets = _etd_coefficients(lam, h), h * np.arange(2 * n + 1) / 2
            f = self._cache[dt] = (n, h, coef, offsets)
        return f

    def reset(self, q, q_v) -> None:
        B = len(self.params)
        self._p = np.array(np.broadcast_to(np.asarray(q, float), (B, 3)).T, order="C")
        self._v = np.array(np.broadcast_to(np.asarray(q_v, float), (B, 3)).T, order="C")
        self._history = []

    def _accel(self, theta, q_v, Fa, Fb, W):
        """The non-stiff part of q_v': ``G (R(theta) F + delta) - G C(q_v) q_v`` (``-lam q_v`` is exact), (3, B).

        ``R(theta) F = (s fx + c fy, s fy - c fx, f_theta)`` (eq. 1) is ``s Fa + c Fb`` in x, y with
        ``Fa = (fx, fy)``, ``Fb = (fy, -fx)`` (2, B); ``W`` (3, B) holds f_theta plus delta(t) at the stage time;
        ``theta`` is (B,)."""
        s, c = np.sin(theta), np.cos(theta)
        n = np.empty_like(W)
        xy = n[:2]
        np.multiply(s, Fa, out=xy)
        xy += c * Fb
        xy += W[:2]
        n[2] = W[2]
        if self.include_C:
            cx, cy = coriolis_xy(self._kc, q_v[0], q_v[1], q_v[2])
            n[0] -= cx
            n[1] -= cy                 # (C q_v)_theta = 0
        if self._effects is not None:
            self._effects.add_forces(n, s, c, q_v)
        n *= self._g
        return n

    def step(self, U, t: float, dt: float, active=None) -> None:
        if self._delayed:
            U = self._delay_line(np.asarray(U, float), t)
        if self._effects is not None:
            U = self._effects.drive(np.asarray(U, float))
        F = self.vmap.robot_force_rows(U)      # motor force in robot frame, (3, B), constant over the step (ZOH)
        n, h, coef, offsets = self._substeps(dt)
        W = self.delta(t, dt, offsets) + F * _Z   # delta + (0, 0, f_theta) at every stage time, (stages, 3, B)
        Fb = np.empty_like(F[:2])
        Fb[0] = F[1]
        np.negative(F[0], out=Fb[1])
        self._advance(F[:2], Fb, W, coef, n)

    def _step_etd2(self, Fa, Fb, W, coef, n):
        """Cox-Matthews ETD2RK: exact for the linear part, second order in the slow remainder."""
        Ep, Ev, f1p, f1v, f2p, f2v = coef
        p, v = self._p, self._v
        for i in range(n):
            nu = self._accel(p[2], v, Fa, Fb, W[i])
            pa, va = p + Ep * v + f1p * nu, Ev * v + f1v * nu
            d = self._accel(pa[2], va, Fa, Fb, W[i + 1]) - nu
            p, v = pa + f2p * d, va + f2v * d
        self._p, self._v = p, v

    def _step_etdrk4(self, Fa, Fb, W, coef, n):
        """Cox-Matthews ETDRK4: exact for the linear part, fourth order in the slow remainder."""
        (E2p, E2v, Ep, Ev, q2p, q2v, f1p, f1v, f2p, f2v, f3p, f3v) = coef
        p, v = self._p, self._v

        def acc(p, v, W):
            return self._accel(p[2], v, Fa, Fb, W)
        for i in range(n):   # delta at t_i, t_i + h/2 and t_i + h for every substep
            W0, Wm, W1 = W[2 * i], W[2 * i + 1], W[2 * i + 2]
            # e^{A s} (p, v) = (p + Ep v, Ev v); the q*, f* columns are phi-functions acting on (0, n)
            pu, vu = p + E2p * v, E2v * v
            nu = acc(p, v, W0)
            pa, va = pu + q2p * nu, vu + q2v * nu
            na = acc(pa, va, Wm)
            pb, vb = pu + q2p * na, vu + q2v * na
            nb = acc(pb, vb, Wm)
            m = 2 * nb - nu
            pc, vc = pa + E2p * va + q2p * m, E2v * va + q2v * m
            nc = acc(pc, vc, W1)
            s2 = na + nb
            p = p + Ep * v + f1p * nu + f2p * s2 + f3p * nc
            v = Ev * v + f1v * nu + f2v * s2 + f3v * nc
        self._p, self._v = p, v

    def _delay_line(self, U: np.ndarray, t: float) -> np.ndarray:
        """``motor_delay``: the voltage each run's motors get over ``[t, t + dt)``, the command of the latest step
        that started at or before ``t - delay`` (zero before the first): the delay on the step grid, exact for a
        whole number of control periods (docs/twin.md, "Effects")."""
        hist = self._history
        hist.append((t, np.array(U, float)))
        out = np.zeros_like(hist[-1][1])
        times = np.array([h[0] for h in hist])
        for i, d in enumerate(self._delays):
            k = int(np.searchsorted(times, t - d + 1e-9 * max(1.0, abs(t)), side="right")) - 1
            if k >= 0:
                out[i] = hist[k][1][i]
        keep = int(np.searchsorted(times, t - float(np.max(self._delays)) + 1e-9 * max(1.0, abs(t)), side="right")) - 1
        if keep > 0:
            del hist[:keep]
        return out

    def measure(self) -> np.ndarray:
        return self._p.T.copy()

    def info(self) -> PlantInfo:
        # wheel speeds are pure kinematics here (no slip): the loop derives them for kept runs, per chunk
        return PlantInfo(q_v=self._v.T.copy(), wheel_speed=None)

    def set_payload(self, mass, which) -> None:
        mass, which = payload_rows(mass, which, len(self.params))
        self.params = tuple(p.replace(payload_mass=float(m)) if w else p for p, m, w in zip(self.params, mass, which))
        self._build()


class _OldEffects:
    """The ideal plant's share of the effects the paper leaves out (docs/twin.md, "Effects"; docs/equations.md):

    * per-wheel motors (``R_a_scale`` .. ``k_v_scale``): eq. (3)'s ``D`` becomes ``r_e^2 E^T diag(d_i) E`` with
      ``d_i = k_a,i k_b,i / R_a,i + k_v,i``, and the input gain per wheel ``r_e k_a,i / R_a,i``. Its x, y diagonal
      is still isotropic (``sum d_i / r^2``), so the diagonal stays in the exactly integrated linear part (``lam``)
      and the off-diagonal rest (``D - diag D``, a few percent of it for a few-percent spread) joins the forcing
      in the robot frame;
    * Coulomb friction ``F_c`` at each wheel (Karnopp's stick-slip model): ``-F_c sign(omega_i)`` while the wheel
      turns faster than ``F_c / (r_e^2 d_i)`` (the speed at which the motor's own damping equals F_c); below that,
      the wheel sticks: friction cancels the motor torque up to F_c. A forcing term, evaluated at every stage.

    Built only for a batch with some effect (else the plant's arithmetic is the paper's, untouched)."""

    def __init__(self, model, gain_ratio, rest, E, F_c, tau_gain, w_stick):
        self.model, self.gain_ratio, self.rest, self.E = model, gain_ratio, rest, E
        self.F_c, self.tau_gain, self.w_stick = F_c, tau_gain, w_stick
        self.friction = bool(np.any(F_c > 0.0))
        self.coupled = bool(np.any(rest != 0.0))
        self.tau_m = None

    @staticmethod
    def of(ps: tuple[Params, ...], model: ModelCoeffs) -> "_OldEffects | None":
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
        return _OldEffects(coeffs, gain_ratio, rest, E, np.array([p.F_c for p in ps]), tau_gain, w_stick)

    def drive(self, U: np.ndarray) -> np.ndarray:
        """The voltages scaled to the nominal gain per wheel (the voltage map's ``r_e k_a/R_a``), (B, 4); keeps
        each wheel's motor torque ``r_e k_a,i U_i / R_a,i`` for the friction's sticking test."""
        self.tau_m = self.tau_gain * U.T
        return U * self.gain_ratio.T

    def add_forces(self, n, s, c, q_v) -> None:
        """Add the damping's off-diagonal rest and the wheels' friction, world frame, to ``n`` (3, B)."""
        vr = np.stack([s * q_v[0] - c * q_v[1], c * q_v[0] + s * q_v[1], q_v[2]])   # robot-frame velocity
        f = np.zeros_like(vr)
        if self.coupled:
            f -= np.einsum("ijb,jb->ib", self.rest, vr)
        if self.friction:
            w = np.einsum("ijb,jb->ib", self.E, vr)                                # wheel speeds (4, B)
            stick = np.abs(w) <= self.w_stick
            tau_f = np.where(stick, -np.clip(self.tau_m, -self.F_c, self.F_c), -self.F_c * np.sign(w))
            f += np.einsum("ijb,ib->jb", self.E, tau_f)                            # E^T tau_f
        n[0] += s * f[0] + c * f[1]
        n[1] += s * f[1] - c * f[0]
        n[2] += f[2]



class OldPoseSensor:
    """B pose sensors. ``measure(q, k)`` maps the true poses (B, 3) at control step ``k`` to measurements."""

    def __init__(self, specs, seeds):
        self.specs = list(specs)
        self.noise = np.array([s.noise_std for s in self.specs], float)
        self.quant = np.array([s.quantization for s in self.specs], float)
        self.every = np.array([s.sample_every for s in self.specs])
        self.delay = np.array([s.delay_steps for s in self.specs])
        self.rngs = [np.random.default_rng(seed) for seed in seeds]
        self.noisy = bool(np.any(self.noise > 0))
        self.quantized = bool(np.any(self.quant > 0))
        self.ideal = all(s.ideal for s in self.specs)
        B = len(self.specs)
        self._z = np.zeros((B, BLOCK, 3))
        self._j = BLOCK                      # samples drawn from the current block
        self._held = None
        self._hist = np.zeros((int(self.delay.max()) + 1, B, 3)) if B else np.zeros((1, 0, 3))
        self._rows = np.arange(B)

    def measure(self, q: np.ndarray, k: int) -> np.ndarray:
        if self.ideal:
            return q
        take = (k % self.every) == 0                      # (B,) runs sampling at this step
        if self.noisy or self.quantized or self._held is None or not take.all():
            y = q
            if self.noisy:
                y = q + self.noise * self._draw()
            if self.quantized:
                step = np.where(self.quant > 0, self.quant, 1.0)
                y = np.where(self.quant > 0, np.round(y / step) * step, y)
            held = y if self._held is None else np.where(take[:, None], y, self._held)
        else:
            held = q
        self._held = held
        if not self.delay.any():
            return held
        depth = len(self._hist)
        self._hist[k % depth] = held
        back = np.minimum(self.delay, k)                 # before d samples exist, the first one
        return self._hist[(k - back) % depth, self._rows]

    def _draw(self) -> np.ndarray:
        """One standard-normal 3-vector per run (a new block from each run's generator when one runs out)."""
        if self._j == BLOCK:
            for i, rng in enumerate(self.rngs):
                if self.noise[i].any():
                    self._z[i] = rng.standard_normal((BLOCK, 3))
            self._j = 0
        z = self._z[:, self._j]
        self._j += 1
        return z


# ================================================================== the tests
P = Params()
D1 = Sinusoidal(amplitude=(1.5, -2.5, 0.7), omega=1.7, phase=(0.3, -0.9, 2.1), bias=(0.2, -0.4, 0.05))
CONFIGS = {   # five runs each: the paper's model, and a batch with every effect (and one run without any)
    "paper": [P, P.replace(m_1=9.0), P.replace(k_a=0.011), P.replace(R_a=2.1), P],
    "effects": [P.replace(F_c=0.05), P.replace(k_a_scale=(1.0, 1.05, 1.0, 0.97), k_v_scale=(1.2, 1, 1, 0.8)),
                P.replace(F_c=0.2, motor_delay=0.004, R_a_scale=(1.03, 1, 1, 0.98)), P,
                P.replace(F_c=0.1, motor_delay=0.0015)],
}
DISTS = [Sinusoidal(), D1, NoDisturbance(), Sinusoidal(), D1]


def _voltages(n, B, seed=3):
    """Random voltages, with rows of zeros (a robot at rest: sticking wheels, signed zeros)."""
    U = np.random.default_rng(seed).normal(0.0, 8.0, (n, B, 4))
    U[:20] = 0.0
    U[n // 2:n // 2 + 10] = 0.0
    return U


def _pair(config, B, **opts):
    ps, ds = CONFIGS[config][:B], DISTS[:B]
    new, old = IdealPlant(ps, ds, **opts), OldIdealPlant(ps, ds, **opts)
    q0 = np.random.default_rng(1).normal(0.0, 0.3, (B, 3))
    for pl in (new, old):
        pl.reset(q0, np.zeros(3))
    return new, old


def _same_state(new, old, rows=slice(None)):
    assert np.array_equal(new.x[rows], old.x[rows])
    assert np.array_equal(new.measure()[rows], old.measure()[rows])
    assert np.array_equal(new.info().q_v[rows], old.info().q_v[rows])


@pytest.mark.parametrize("B", [1, 5])
@pytest.mark.parametrize("config", sorted(CONFIGS))
@pytest.mark.parametrize("scheme,include_C", [("etd2", True), ("etd2", False), ("etdrk4", True), ("etdrk4", False)])
def test_plant_bits_equal_the_numpy_plant(scheme, include_C, config, B):
    # 2 ms periods in 4 sub-steps; a payload on runs 0 and 2 at step 150; run 1 stops at step 250 (the plant
    # leaves a stopped run's state as it was; the numpy plant stepped it on, and nothing read it)
    T, n = 2e-3, 300
    new, old = _pair(config, B, scheme=scheme, include_C=include_C, max_step=5e-4)
    U = _voltages(n, B)
    live = np.ones(B, bool)
    speed = 0.0
    for k in range(n):
        if k == 150:
            for pl in (new, old):
                pl.set_payload(np.array([40.0, 0, 12.0, 0, 0])[:B], np.array([True, False, True, False, False])[:B])
        if k == 250 and B > 1:
            live[1] = False
            frozen = new.x[1]
        new.step(U[k], k * T, T, active=None if live.all() else live)
        old.step(U[k], k * T, T)
        _same_state(new, old, live)
        speed = max(speed, np.abs(new.x[:, 3:]).max())
    if B > 1:
        assert np.array_equal(new.x[1], frozen)
    assert np.all(np.isfinite(new.x)) and speed > 0.01     # it moved


@pytest.mark.parametrize("scheme", ["etd2", "etdrk4"])
def test_batch_rows_equal_the_runs_alone(scheme):
    T, n = 1e-3, 200
    U = _voltages(n, 5, seed=4)
    batch, _ = _pair("effects", 5, scheme=scheme)
    q0 = batch.x[:, :3]
    for k in range(n):
        batch.step(U[k], k * T, T)
    for i, (p, d) in enumerate(zip(CONFIGS["effects"], DISTS)):
        alone = IdealPlant(p, d, scheme=scheme)
        alone.reset(q0[i:i + 1], np.zeros(3))
        for k in range(n):
            alone.step(U[k, i:i + 1], k * T, T)
        assert np.array_equal(alone.x[0], batch.x[i])


def test_user_disturbance_and_irregular_periods():
    # a user's own (numpy) disturbance is evaluated ahead of the kernel; periods of varying length (a replay's
    # grid) off the control grid, with a motor delay longer than several of them (the delay line grows)
    def user(t):
        t = np.asarray(t, float)[..., None]
        return np.array([0.3, -0.2, 0.1]) * np.cos(2.0 * t) + np.array([0.0, 0.1, 0.0])
    ps = [P.replace(motor_delay=0.013, F_c=0.05), P]
    new, old = IdealPlant(ps, [user, Sinusoidal()]), OldIdealPlant(ps, [user, Sinusoidal()])
    assert not new.compiled
    for pl in (new, old):
        pl.reset(np.zeros(3), np.zeros(3))
    dts = np.random.default_rng(5).choice([1e-3, 2e-3, 0.5e-3, 3e-3], 300)
    U = _voltages(300, 2)
    t = 0.0
    for k, dt in enumerate(dts):
        new.step(U[k], t, float(dt))
        old.step(U[k], t, float(dt))
        _same_state(new, old)
        t += float(dt)


def test_disturbance_table_bits():
    offs = [np.array([0.0, 5e-4, 1e-3]), np.array([0.0, 2.5e-4, 5e-4, 7.5e-4, 1e-3])]
    for ds in ([Sinusoidal()] * 3, [Sinusoidal(), D1, NoDisturbance(), D1]):
        new, old = DisturbanceTable(ds), OldDisturbanceTable(ds)
        assert new.builtin
        for off in offs:
            for k in list(range(0, 1200, 7)) + [123456]:
                t = k * 1e-3
                assert np.array_equal(new(t, 1e-3, off), old(t, 1e-3, off))
            for t in (0.1375, 2.6001, 17.3):           # off the grid
                assert np.array_equal(new(t, 1e-3, off), old(t, 1e-3, off))
    t = np.linspace(-3.0, 50.0, 1001).reshape(7, 143)
    for d in (Sinusoidal(), D1):
        assert np.array_equal(d(t), _old_delta(d, t)) and np.array_equal(d(2.6), _old_delta(d, 2.6))


SENSORS = {
    "noise": [SensorSpec(noise_std=(0.01, 0.01, 0.02))],
    "mixed": [SensorSpec(noise_std=(0.01, 0.0, 0.02), quantization=(0.005, 0.0, 0.01), sample_every=3,
                         delay_steps=4),
              SensorSpec(),
              SensorSpec(quantization=(0.001, 0.002, 0.0), delay_steps=1),
              SensorSpec(sample_every=2, noise_std=(0.0, 0.003, 0.0))],
    "hold_delay": [SensorSpec(sample_every=4, delay_steps=2), SensorSpec(delay_steps=7)],
    "quantized": [SensorSpec(quantization=(0.004, 0.004, 0.01))],
}


@pytest.mark.parametrize("k0", [0, 1])
@pytest.mark.parametrize("name", sorted(SENSORS))
def test_pose_sensor_bits_equal_the_numpy_sensor(name, k0):
    specs = SENSORS[name]
    seeds = [7 + i for i in range(len(specs))]
    new, old = PoseSensor(specs, seeds), OldPoseSensor(specs, seeds)
    q = np.cumsum(np.random.default_rng(2).normal(0.0, 0.004, (2 * BLOCK + 50, len(specs), 3)), axis=0)
    q[:5] = 0.0                                       # exact zeros, and -0.0 from a quantized negative
    q[5] = -1e-9
    for k in range(k0, len(q)):                      # past two noise blocks; k0 1: the first sample is held
        assert np.array_equal(new.measure(q[k], k), old.measure(q[k], k))


def test_kernels_run_inside_a_compiled_loop():
    # the chunk loop's use: plant and sensor kernels called from a jitted loop, with the args taken once (before
    # a payload event, which updates them in place) and the noise drawn ahead for the chunk
    @numba.njit
    def chunk(pargs, sargs, U, times, k0, q, y, active):
        for j in range(U.shape[0]):
            ksensing.pose_measure(sargs, q, k0 + j, y[j])
            kideal.ideal_step(pargs, U[j], times[j], active)

    T, K = 1e-3, 100
    specs = SENSORS["mixed"][:2] + [SensorSpec(noise_std=(0.02, 0.0, 0.0))] * 3
    new, old = _pair("effects", 5, scheme="etdrk4")
    sens, ref = PoseSensor(specs, range(5)), OldPoseSensor(specs, range(5))
    U = _voltages(3 * K, 5)
    times = np.arange(3 * K + 1) * T
    pargs, sargs = new.kernel_args(T), sens.kernel_args()
    for c in range(3):
        if c == 2:
            for pl in (new, old):
                pl.set_payload(25.0, np.array([True, True, False, False, True]))
        sens.ready(K)
        y = np.empty((K, 5, 3))
        chunk(pargs, sargs, U[c * K:(c + 1) * K], times[c * K:(c + 1) * K], c * K, np.zeros((5, 3)), y,
              np.ones(5, bool))
        for j in range(K):
            k = c * K + j
            assert np.array_equal(y[j], ref.measure(np.zeros((5, 3)), k))
            old.step(U[k], times[k], T)
        _same_state(new, old)
