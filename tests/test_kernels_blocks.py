"""The compiled blocks (issue 19) against the numpy formulas they replaced, bit for bit.

The reference implementations below are the numpy code the controllers, observers and the voltage map ran
before their kernels (copied here as they were), so every operation and its order is checked: a kernel that
reorders a sum or a product, or takes a power by another route, differs in the last bit somewhere among these
inputs. Each check runs B = 7 runs whose gains differ, on inputs that mix ordinary values with exact zeros,
negative zeros, tiny (subnormal) values and large ones, for several steps.
"""
from __future__ import annotations

import math

import numpy as np
import pytest

from mecanum_twin.blocks.controllers import PID, Controller, RobustSuperTwisting, SuperTwisting
from mecanum_twin.blocks.kernels import kernel_of
from mecanum_twin.model.vmap import supply_limit
from mecanum_twin.model.kinematics import VoltageMap
from mecanum_twin.blocks.observers import HOSMO, Estimate, ExactObserver, HighGainObserver
from mecanum_twin.model.params import ModelCoeffs, Params
from mecanum_twin.model.references import RefSample

B, STEPS, DT = 7, 6, 1e-3
GAIN_FIELDS = ("c", "k_1", "k_2", "beta_1", "beta_2", "gamma", "Delta", "eta_delta", "alpha_1", "alpha_2", "eps",
               "k_p", "k_d", "k_I", "hosmo_lambda", "hosmo_L", "m_1", "payload_mass", "r", "R_a", "k_a", "l_1")


def _runs(seed=1):
    """B parameter sets, each field scaled by its own factor per run (runs 5 and 6 share run 4's, so the
    HGO's shared-expm path is taken too); gamma large enough that (21)'s leakage term shows."""
    rng = np.random.default_rng(seed)
    base = Params(gamma=0.2)
    out = []
    for i in range(B):
        if i >= 5:
            out.append(out[4])
            continue
        ch = {}
        for name in GAIN_FIELDS:
            v = getattr(base, name)
            f = rng.uniform(0.8, 0.99) if name in ("beta_1", "beta_2", "eps") else rng.uniform(0.7, 1.3)
            if name == "payload_mass":
                ch[name] = float(rng.uniform(0.0, 5.0))
            elif isinstance(v, tuple):
                ch[name] = tuple(float(x * rng.uniform(0.7, 1.3)) for x in v)
            else:
                ch[name] = float(min(v * f, 0.99) if name in ("beta_1", "beta_2", "eps") else v * f)
        out.append(base.replace(**ch))
    return tuple(out)


PS = _runs()


def _values(rng, shape, scale=1.0):
    """Ordinary values with exact zeros, negative zeros, subnormal and tiny values, and large ones mixed in."""
    x = rng.standard_normal(shape) * scale * 10.0 ** rng.uniform(-3, 0.5, shape)
    pick = rng.random(shape)
    x[pick < 0.1] = 0.0
    x[(pick >= 0.1) & (pick < 0.15)] = -0.0
    tiny = rng.choice([5e-324, -5e-324, 1e-310, -3e-308, 1e-200, -1e-30], shape)
    x[(pick >= 0.15) & (pick < 0.25)] = tiny[(pick >= 0.15) & (pick < 0.25)]
    x[(pick >= 0.25) & (pick < 0.28)] *= 1e6
    return x


def _equal(a, b, what):
    assert np.asarray(a).shape == np.asarray(b).shape, what
    assert np.array_equal(a, b, equal_nan=True), f"{what}: {np.max(np.abs(np.asarray(a) - b))}"
    # the bits too (array_equal calls 0.0 and -0.0 equal)
    assert np.array_equal(np.signbit(a), np.signbit(b)), f"{what}: sign of zero"


# ------------------------------------------------------------------ the numpy code the kernels replaced
def old_coriolis(model, q_v):
    out = np.empty(q_v.shape)
    w = model.kc[:, 0] * q_v[..., 2]
    out[..., 0], out[..., 1] = w * q_v[..., 1], -(w * q_v[..., 0])
    out[..., 2] = 0.0
    return out


def old_f(model, q_v):
    return -model.lam * q_v - model.g * old_coriolis(model, q_v)


# numpy's float64 power and cbrt may take a SIMD path (AVX512) whose last bit differs from the C library's with
# the operands' memory layout; the kernels call the C library's pow and cbrt, so the reference calls them too
_pow = np.frompyfunc(math.pow, 2, 1)
_cbrt = np.frompyfunc(math.cbrt, 1, 1)


def old_power_sign(x, p):
    return np.copysign(_pow(np.abs(x), p).astype(float), x)


def old_signed_sqrt(x):
    return np.copysign(np.sqrt(np.abs(x)), x)


def old_equivalent_control(model, c, epshat_v, q_a_ref, q_v_hat, v):
    return (c * epshat_v + q_a_ref - old_f(model, q_v_hat) + v) / model.g


def old_nominal_input(model, q_v_hat, tau):
    return model.g * (tau - old_coriolis(model, q_v_hat))


class OldPID:
    def __init__(self, ctl):
        self.kp, self.kd, self.ki, self.mode, self.model = ctl.kp, ctl.kd, ctl.ki, ctl.mode, ModelCoeffs.of(ctl.runs)
        self.integral = np.zeros((B, 3))
        self.internals = {}

    def compute(self, q, est, ref, dt):
        eps_p = ref.q - q
        epshat_v = ref.q_v - est.q_v
        self.integral = self.integral + eps_p * dt
        v = self.kp * eps_p + self.kd * epshat_v + self.ki * self.integral
        if self.mode == "direct":
            return v
        return old_equivalent_control(self.model, 0.0, epshat_v, ref.q_a, est.q_v, v)


class OldSTSM:
    def __init__(self, ctl):
        self.c, self.k1, self.k2, self.switching = ctl.c, ctl.k1, ctl.k2, ctl.switching
        self.model = ModelCoeffs.of(ctl.runs)
        self.w = np.zeros((B, 3))
        self.rstsm = isinstance(ctl, RobustSuperTwisting)
        if self.rstsm:
            self.beta_1, self.beta_2, self.eta_delta, self.gamma, self.Delta = (
                ctl.beta_1, ctl.beta_2, ctl.eta_delta, ctl.gamma, ctl.Delta)
            self.c_hat = self.c.copy()

    def robust_term(self, s, dt):
        if self.switching == "sign":
            return self.k1 * old_signed_sqrt(s) + self.k2 * np.sign(s)
        v = self.k1 * old_signed_sqrt(s) + self.w
        self.w = self.w + dt * self.k2 * np.sign(s)
        return v

    def compute(self, q, est, ref, dt):
        eps_p = ref.q - q
        epshat_v = ref.q_v - est.q_v
        if not self.rstsm:
            s = self.c * eps_p + epshat_v
            v = self.robust_term(s, dt)
            self.internals = {"s": s}
            return old_equivalent_control(self.model, self.c, epshat_v, ref.q_a, est.q_v, v)
        s = self.c_hat * old_power_sign(eps_p, self.beta_1) + old_power_sign(epshat_v, self.beta_2)
        v = self.robust_term(s, dt)
        tau = old_equivalent_control(self.model, self.c_hat, epshat_v, ref.q_a, est.q_v, v)
        self.internals = {"s": s, "c_hat": self.c_hat}
        a = np.abs(eps_p)
        rate = self.eta_delta * (eps_p**2 / (a + self.Delta) - self.gamma * a * self.c_hat)
        self.c_hat = self.c_hat + dt * rate
        return tau


def old_hgo_update(obs, st, q, tau, dt):
    """HighGainObserver.update as it was; ``st`` holds zp, zv, q_prev."""
    q = np.array(q, float)
    if dt > 0:
        P00, P01, P10, P11, Gq0, Gq1, Gu0, Gu1, G10, G11 = tuple(obs._coefficients(dt))
        u = old_nominal_input(obs.model, st["zv"], np.asarray(tau, float))
        zp, zv, q0 = st["zp"], st["zv"], st["q_prev"]
        dq = q - q0
        st["zp"] = P00 * zp + P01 * zv + Gq0 * q0 + Gu0 * u + G10 * dq
        st["zv"] = P10 * zp + P11 * zv + Gq1 * q0 + Gu1 * u + G11 * dq
    st["q_prev"] = q
    return st["zp"], st["zv"]


def old_hosmo_update(obs, st, q, tau, dt):
    """HOSMO.update as it was; ``st`` holds z0, z1, z2, q_prev."""
    q = np.array(q, float)
    tau = np.asarray(tau, float)
    if dt > 0:
        n = max(1, int(np.ceil(dt / obs.max_step - 1e-9)))
        h = dt / n
        decay, gain, gain2 = obs._factors(h)
        k0h, k2h = h * obs.k0, h * obs.k2
        z0, z1, z2 = st["z0"], st["z1"], st["z2"]
        for i in range(n):
            qi = st["q_prev"] + (q - st["q_prev"]) * (i / n)
            e = qi - z0
            r = _cbrt(e).astype(float)
            drive = z2 + old_nominal_input(obs.model, z1, tau) + obs.k1 * r
            z0 = z0 + gain * z1 + gain2 * drive + k0h * (r * np.abs(r))
            z1 = decay * z1 + gain * drive
            z2 = z2 + k2h * np.sign(e)
        st["z0"], st["z1"], st["z2"] = z0, z1, z2
    st["q_prev"] = q
    return st["z0"], st["z1"]


def old_rows_times(v, cols):
    prod = cols * v[:, None, :]
    out = prod[0] + prod[1]
    for j in range(2, len(cols)):
        out += prod[j]
    return out


def old_world_to_robot_rows(theta, v):
    s, c = np.sin(theta), np.cos(theta)
    out = np.empty(v.shape)
    out[2] = v[2]
    out[0] = s * v[0] - c * v[1]
    out[1] = c * v[0] + s * v[1]
    return out


def old_robot_to_world_rows(theta, v):
    s, c = np.sin(theta), np.cos(theta)
    out = np.empty(v.shape)
    out[2] = v[2]
    out[0] = s * v[0] + c * v[1]
    out[1] = s * v[1] - c * v[0]
    return out


def old_voltage(vm, theta, tau):
    return old_rows_times(old_world_to_robot_rows(theta, np.ascontiguousarray(tau.T)), vm.EpT_cols).T.copy()


def old_robot_force_rows(vm, U):
    return old_rows_times(np.ascontiguousarray(np.asarray(U, float).T), vm.Eg_cols)


def old_tau(vm, theta, U):
    return old_robot_to_world_rows(theta, old_robot_force_rows(vm, U)).T.copy()


def old_supply_apply(U_max, vm, y, tau, U):
    U_max = np.array([np.inf if u is None else u for u in U_max])
    limited, col = np.isfinite(U_max), U_max[:, None]
    if not limited.any():
        return U, tau
    U = np.clip(U, -col, col)
    return U, np.where(limited[:, None], old_tau(vm, y[:, 2], U), tau)


# ------------------------------------------------------------------ the checks
def _controller_inputs(rng):
    y = _values(rng, (B, 3), 0.5)
    q_v_hat = _values(rng, (B, 3), 0.3)
    ref = RefSample(y + _values(rng, (B, 3), 0.05), q_v_hat + _values(rng, (B, 3), 0.05),
                    _values(rng, (B, 3), 0.1))
    return y, Estimate(y + _values(rng, (B, 3), 1e-3), q_v_hat), ref


CONTROLLER_CASES = [(PID, {}), (PID, {"mode": "direct"}), (SuperTwisting, {}), (SuperTwisting, {"switching": "sign"}),
                    (RobustSuperTwisting, {}), (RobustSuperTwisting, {"switching": "sign"})]


@pytest.mark.parametrize("cls, options", CONTROLLER_CASES)
def test_controller_kernel_is_the_numpy_law(cls, options):
    rng = np.random.default_rng(7)
    ctl = cls(PS, **options)
    old = (OldPID if cls is PID else OldSTSM)(ctl)
    for k in range(STEPS):
        y, est, ref = _controller_inputs(rng)
        dt = DT if k != 3 else 2.5e-3
        _equal(ctl.compute(y, est, ref, dt), old.compute(y, est, ref, dt), f"tau, step {k}")
        assert set(ctl.internals) == set(getattr(old, "internals", {}))
        for name, val in getattr(old, "internals", {}).items():
            _equal(ctl.internals[name], val, f"{name}, step {k}")
        for state in ("integral", "w", "c_hat"):
            if hasattr(old, state):
                _equal(getattr(ctl, state), getattr(old, state), f"{state}, step {k}")


def test_controller_internals_of_a_step_are_not_changed_by_the_next():
    rng = np.random.default_rng(3)
    ctl = RobustSuperTwisting(PS)
    y, est, ref = _controller_inputs(rng)
    ctl.compute(y, est, ref, DT)
    kept = {k: v.copy() for k, v in ctl.internals.items()}
    held = ctl.internals
    ctl.compute(*_controller_inputs(rng), DT)
    for k in kept:
        _equal(held[k], kept[k], k)


def _observer_inputs(rng, q_prev):
    q = q_prev + _values(rng, (B, 3), 1e-3)
    return q, _values(rng, (B, 3), 200.0), _values(rng, (B, 3), 0.5)


@pytest.mark.parametrize("cls, options, dts", [
    (HighGainObserver, {}, (DT, DT, 2.5e-3, DT, 0.0, DT)),
    (HOSMO, {}, (DT, DT, 2.5e-3, DT, 0.0, DT)),
    (HOSMO, {"max_step": 4e-4}, (DT, 1e-3, 3e-3, DT)),
    (ExactObserver, {}, (DT, DT, 0.0))])
def test_observer_kernel_is_the_numpy_update(cls, options, dts):
    rng = np.random.default_rng(11)
    obs = cls(PS, **options)
    q0, v0 = _values(rng, (B, 3), 0.5), _values(rng, (B, 3), 0.2)
    est = obs.reset(q0, v0)
    _equal(est.q, q0, "reset q")
    _equal(est.q_v, v0, "reset q_v")
    if cls is HighGainObserver:
        st = {"zp": q0.copy(), "zv": v0.copy(), "q_prev": q0.copy()}
    elif cls is HOSMO:
        st = {"z0": q0.copy(), "z1": v0.copy(), "z2": np.zeros((B, 3)), "q_prev": q0.copy()}
    q_prev = q0
    for k, dt in enumerate(dts):
        q, tau, q_v_true = _observer_inputs(rng, q_prev)
        est = obs.update(q, tau, dt, q_v_true=q_v_true)
        if cls is HighGainObserver:
            want = old_hgo_update(obs, st, q, tau, dt)
        elif cls is HOSMO:
            want = old_hosmo_update(obs, st, q, tau, dt)
            _equal(obs.z2, st["z2"], f"z2, step {k}")
        else:
            want = (q, q_v_true)
        _equal(est.q, want[0], f"q_hat, step {k}")
        _equal(est.q_v, want[1], f"q_v_hat, step {k}")
        q_prev = q


def test_exact_observer_needs_the_true_velocity():
    obs = ExactObserver(PS)
    obs.reset(np.zeros((B, 3)), np.zeros((B, 3)))
    with pytest.raises(ValueError, match="true velocity"):
        obs.update(np.zeros((B, 3)), np.zeros((B, 3)), DT)


def test_voltage_map_kernels_are_the_numpy_map():
    rng = np.random.default_rng(5)
    vm = VoltageMap(PS)
    for k in range(STEPS):
        theta = _values(rng, (B,), 3.0)
        tau = _values(rng, (B, 3), 300.0)
        U = _values(rng, (B, 4), 20.0)
        _equal(vm.voltage(theta, tau), old_voltage(vm, theta, tau), "voltage")
        _equal(vm.tau(theta, U), old_tau(vm, theta, U), "tau")
        _equal(vm.robot_force_rows(U), old_robot_force_rows(vm, U), "robot_force_rows")
        _equal(vm.robot_force(U), old_robot_force_rows(vm, U).T, "robot_force")
    # the loop's strided heading column, and one parameter set over many rows (as a log is mapped)
    y = _values(rng, (B, 3), 3.0)
    _equal(vm.voltage(y[:, 2], tau), old_voltage(vm, y[:, 2], tau), "voltage, strided theta")
    one = VoltageMap(PS[2])
    theta, U = _values(rng, (40,), 3.0), _values(rng, (40, 4), 20.0)
    _equal(one.tau(theta, U), old_tau(one, theta, U), "tau, one parameter set")
    _equal(one.tau(theta[:1], np.broadcast_to(U[0], (1, 4))), old_tau(one, theta[:1], U[:1]), "tau, broadcast U")
    with pytest.raises(ValueError, match="7 runs got 40 rows"):
        vm.tau(theta, U)


@pytest.mark.parametrize("U_max", [[10.0] * B, [None, 8.0, None, 3.0, 12.0, None, 0.5], [None] * B])
def test_supply_limit_kernel_is_the_numpy_limit(U_max):
    rng = np.random.default_rng(9)
    vm = VoltageMap(PS)
    limits = np.array([np.inf if u is None else u for u in U_max])
    for k in range(STEPS):
        y, tau = _values(rng, (B, 3), 3.0), _values(rng, (B, 3), 300.0)
        U = vm.voltage(y[:, 2], tau)
        U[0, 1], U[1, 2] = np.nan, -np.inf
        U_want, tau_want = old_supply_apply(U_max, vm, y, tau, U)
        U_out, tau_out = np.empty_like(U), np.empty_like(tau)
        supply_limit(vm.Eg_cols, np.isfinite(limits), limits, np.ascontiguousarray(y[:, 2]), tau, U, U_out, tau_out)
        _equal(U_out, U_want, "U")
        _equal(tau_out, tau_want, "tau applied")


# ------------------------------------------------------------------ the kernel convention, as a compiled loop calls it
def test_kernels_called_directly_are_the_block_methods():
    """What the chunk loop does: ``kernel(block.kernel_args(dt), ...)`` into its own arrays, the state
    updated in place; the same numbers as the block's own method."""
    rng = np.random.default_rng(13)
    blocks = [(RobustSuperTwisting(PS), RobustSuperTwisting(PS)), (PID(PS), PID(PS))]
    for by_method, direct in blocks:
        for k in range(3):
            y, est, ref = _controller_inputs(rng)
            tau = by_method.compute(y, est, ref, DT)
            out, internals = np.empty((B, 3)), np.empty((len(direct.INTERNALS), B, 3))
            direct.kernel(direct.kernel_args(DT), y, est.q_v, ref.q, ref.q_v, ref.q_a, DT, out, internals)
            _equal(out, tau, "tau")
            for i, name in enumerate(direct.INTERNALS):
                _equal(internals[i], by_method.internals[name], name)
    for cls in (HighGainObserver, HOSMO):
        by_method, direct = cls(PS), cls(PS)
        q0 = _values(rng, (B, 3), 0.5)
        by_method.reset(q0, np.zeros((B, 3)))
        direct.reset(q0, np.zeros((B, 3)))
        args = direct.kernel_args(DT)          # once: the state arrays are updated in place
        for k in range(3):
            q, tau, _ = _observer_inputs(rng, q0)
            est = by_method.update(q, tau, DT)
            q_hat, q_v_hat = np.empty((B, 3)), np.empty((B, 3))
            direct.kernel(args, q, tau, np.zeros((0, 3)), DT, q_hat, q_v_hat)
            _equal(q_hat, est.q, f"{cls.name} q_hat")
            _equal(q_v_hat, est.q_v, f"{cls.name} q_v_hat")


class _Mine(Controller):
    def compute(self, q, est, ref, dt):
        return np.zeros((self.batch_size, 3))


class _TweakedHGO(HighGainObserver):
    def update(self, q, tau, dt, q_v_true=None):
        return super().update(q, tau, dt, q_v_true)


class _PIDWithState(PID):
    def reset(self):
        super().reset()
        self.calls = 0


def test_a_block_without_its_own_kernel_runs_on_the_python_path():
    mine = _Mine(PS)
    assert mine.kernel is None and kernel_of(mine, "compute") is None
    with pytest.raises(NotImplementedError, match="_Mine has no kernel"):
        mine.kernel_args(DT)
    assert kernel_of(_TweakedHGO(PS), "update") is None            # its update overrides the kernel's
    assert kernel_of(HighGainObserver(PS), "update") is HighGainObserver.kernel
    assert kernel_of(_PIDWithState(PS), "compute") is PID.kernel    # compute untouched: the kernel stands
    assert kernel_of(RobustSuperTwisting(PS), "compute") is RobustSuperTwisting.kernel


def test_a_division_by_zero_gives_numpy_inf_not_an_exception():
    """numpy's error model in the laws' functions too (they compile inside the kernels): a diverging run
    overflows to inf/nan as the numpy loop did, and the loop's divergence check stops it."""
    rng = np.random.default_rng(17)
    ctl = RobustSuperTwisting(PS)
    old = OldSTSM(ctl)
    zero_g = ModelCoeffs(g=np.zeros((B, 3)), lam=ctl.model.lam, kc=ctl.model.kc)
    ctl.model = old.model = zero_g
    y, est, ref = _controller_inputs(rng)
    with np.errstate(all="ignore"):
        want = old.compute(y, est, ref, DT)
    assert not np.isfinite(want).any()
    _equal(ctl.compute(y, est, ref, DT), want, "tau with g = 0")
