"""The paper's Table 1 (plus the values it leaves out) and the model matrices of eqs. (3)-(7).

One frozen dataclass, :class:`Params`, is the single source of truth: the ideal plant, the MuJoCo
model builder, the observers and the controllers all read it. A scenario overrides any field.

The two inertias Table 1 omits get physically derived defaults (docs/equations.md):

* ``J_1`` (chassis about z): uniform plate of ``2 l_1 x 2 l_2``: ``m_1 ((2l_1)^2 + (2l_2)^2) / 12``.
* ``J_2`` (wheel about its axle): uniform disc: ``m_2 r^2 / 2``.
"""
from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from mecanum_twin.compiled import jitable
from mecanum_twin.io.tomlfile import Option

Vec3 = tuple[float, float, float]
Vec4 = tuple[float, float, float, float]


def _field(default, unit: str, doc: str, *, lo=0.0, lo_open=True, hi=None):
    """A :class:`Params` field with its declaration (:class:`~mecanum_twin.io.tomlfile.Option`: unit, meaning and
    the allowed values, which the scenario validator reads): > 0 unless said otherwise; an upper bound given
    here is excluded too (the (0, 1) of ``eps`` and the powers of (20))."""
    kind = "vector" if isinstance(default, tuple) else "number"
    n = len(default) if isinstance(default, tuple) else 3
    opt = Option(kind, default, doc, lo=lo, hi=hi, lo_open=lo_open, hi_open=hi is not None, unit=unit, n=n)
    return field(default=default, metadata={"option": opt})


def _plate_inertia(m: float, a: float, b: float) -> float:
    return m * (a * a + b * b) / 12.0


@dataclass(frozen=True)
class Params:
    """Every symbol of the paper's Table 1 and Section 5, in SI units.

    ``J_1`` and ``J_2`` default to ``None`` and are then derived (see module docstring). Each field declares
    its unit, meaning and allowed values (:data:`PARAM_OPTIONS`), which a scenario's ``[params]`` is checked
    against.
    """

    # --- robot (Table 1) ---
    m_1: float = _field(7.0, "kg", "chassis mass (Table 1)")
    m_2: float = _field(0.4, "kg", "mass of one wheel", lo_open=False)
    J_1: float | None = _field(None, "kg m^2", "chassis inertia about z (not in Table 1)")
    J_2: float | None = _field(None, "kg m^2", "wheel inertia about its axle (not in Table 1)")
    J_3: float = _field(4.69e-4, "kg m^2", "wheel inertia about the vertical", lo_open=False)
    r_e: float = _field(64.0, "", "gear ratio")
    R_a: float = _field(1.9, "Ohm", "armature resistance")
    k_a: float = _field(0.013, "N m/A", "torque constant")
    k_b: float = _field(0.0133, "V s/rad", "back-EMF constant")
    k_v: float = _field(0.001, "N m s/rad", "motor viscous friction", lo_open=False)
    r: float = _field(0.05, "m", "wheel radius")
    l_1: float = _field(0.22, "m", "half length")
    l_2: float = _field(0.35, "m", "half width")
    J_m: float = _field(5.7e-7, "kg m^2", "rotor inertia", lo_open=False)
    # --- sliding-mode controller (Table 1; see docs/equations.md for the reading) ---
    c: Vec3 = _field((2.42, 2.42, 7.19), "", "surface coefficients c_i of (14)/(20), also initial c_hat_i of (21)")
    k_1: Vec3 = _field((1.7, 1.7, 10.22), "", "super-twisting proportional gains [accel^(1/2) units]")
    k_2: Vec3 = _field((1.42, 1.42, 51.11), "", "super-twisting switching gains [accel units]")
    beta_1: float = _field(0.6, "", "power on eps_p in the double-power surface (20)", hi=1.0)
    beta_2: float = _field(0.6, "", "power on eps_v in the double-power surface (20)", hi=1.0)
    gamma: float = _field(1e-4, "", "leakage of the adaptive law (21)", lo_open=False)
    Delta: float = _field(1e-3, "m", "boundary term of (21)")
    eta_delta: float = _field(100.0, "", "adaptation rate of (21)")
    # --- high-gain observer (8) ---
    alpha_1: float = _field(2.0, "", "HGO gain of (8): h1 = alpha_1/eps")
    alpha_2: float = _field(1.0, "", "HGO gain of (8): h2 = alpha_2/eps^2")
    eps: float = _field(0.05, "", "HGO small parameter of (8)", hi=1.0)
    # --- PID (24), Section 5 ---
    k_p: Vec3 = _field((13.0, 13.0, 50.0), "", "PID (24) proportional gains")
    k_d: Vec3 = _field((1.0, 1.0, 5.0), "", "PID (24) derivative gains", lo_open=False)
    k_I: Vec3 = _field((1.75, 1.75, 0.75), "", "PID (24) integral gains", lo_open=False)
    # --- HOSMO of ref. [20] (not given by the paper: Levant's gains, L = 2.1 eta) ---
    hosmo_lambda: Vec3 = _field((2.0, 2.12, 1.1), "", "HOSMO (Levant) coefficients l1, l2, l3")
    hosmo_L: Vec3 = _field((1.285, 1.285, 46.41), "", "HOSMO perturbation-derivative bound L per axis")
    # --- payload carried on the chassis (0 = none); its inertia is a plate of the chassis footprint
    payload_mass: float = _field(0.0, "kg", "mass carried from the start", lo_open=False)
    # --- effects of a real robot the paper leaves out (docs/twin.md, "Effects"); the plant reads them, the
    # controllers and observers do not. Each default is the paper's model: at the defaults nothing changes.
    F_c: float = _field(0.0, "N m", "dry (Coulomb) friction torque of each wheel's gearbox and bearings, at the "
                        "wheel axle (the motor-side torque times r_e); dead band |U| < R_a F_c / (k_a r_e)",
                        lo_open=False)
    roller_damping: float = _field(0.0, "N m s/rad", "viscous friction of each roller's bearing (twin only)",
                                   lo_open=False)
    floor_friction: float = _field(1.0, "", "Coulomb coefficient of the rollers on the floor (twin only)")
    R_a_scale: Vec4 = _field((1.0, 1.0, 1.0, 1.0), "", "per-wheel factor on R_a (plant only)")
    k_a_scale: Vec4 = _field((1.0, 1.0, 1.0, 1.0), "", "per-wheel factor on k_a (plant only)")
    k_b_scale: Vec4 = _field((1.0, 1.0, 1.0, 1.0), "", "per-wheel factor on k_b (plant only)")
    k_v_scale: Vec4 = _field((1.0, 1.0, 1.0, 1.0), "", "per-wheel factor on k_v (plant only)", lo_open=False)
    motor_delay: float = _field(0.0, "s", "delay from the voltage command to the motors", lo_open=False)
    # --- the motor drivers of a speed-driven robot (``[drive] kind = "speed"``; docs/equations.md, "The motor
    # driver"): plant side, so ``[plant_params]`` sets the robot's own. The defaults are a PI tuned by
    # mecanum_twin.blocks.drivers.pi_design at Table 1's parameters for a 100 rad/s speed loop (rounded to 3 digits)
    drive_kp: float = _field(1.87, "V s/rad", "speed-loop proportional gain of each wheel's driver", lo_open=False)
    drive_ki: float = _field(1020.0, "V/rad", "speed-loop integral gain of each wheel's driver", lo_open=False)
    drive_kff: float = _field(10.2, "V s/rad", "feed-forward of the speed setpoint (the motor's volts per rad/s)",
                              lo_open=False)
    drive_period: float = _field(0.001, "s", "period of the drivers' speed loop: a whole divisor of control_period "
                                 "and a whole multiple of the plant's physics step")
    drive_counts: float = _field(0.0, "counts/turn", "encoder counts per wheel turn the drivers measure speed with "
                                 "(0: the true wheel speed)", lo_open=False)
    drive_kp_scale: Vec4 = _field((1.0, 1.0, 1.0, 1.0), "", "per-wheel factor on drive_kp", lo_open=False)
    drive_ki_scale: Vec4 = _field((1.0, 1.0, 1.0, 1.0), "", "per-wheel factor on drive_ki", lo_open=False)
    drive_kff_scale: Vec4 = _field((1.0, 1.0, 1.0, 1.0), "", "per-wheel factor on drive_kff", lo_open=False)
    # --- the kinematic tracking controller (method ``kinematic``) above the drivers
    kin_k: Vec3 = _field((5.0, 5.0, 5.0), "1/s", "pose-error gain K of the kinematic law, per world axis "
                         "(x, y, theta)", lo_open=False)

    def __post_init__(self) -> None:
        if self.J_1 is None:
            object.__setattr__(self, "J_1", _plate_inertia(self.m_1, 2 * self.l_1, 2 * self.l_2))
        if self.J_2 is None:
            object.__setattr__(self, "J_2", 0.5 * self.m_2 * self.r**2)
        for name, f in self.__dataclass_fields__.items():
            v = getattr(self, name)
            if isinstance(v, list):
                object.__setattr__(self, name, tuple(float(x) for x in v))

    def replace(self, **changes) -> "Params":
        """A copy with some fields changed. Derived ``J_1``/``J_2`` are re-derived unless given."""
        base = {f.name: getattr(self, f.name) for f in dataclasses.fields(self)}
        for derived, deps in (("J_1", ("m_1", "l_1", "l_2")), ("J_2", ("m_2", "r"))):
            if derived not in changes and any(d in changes for d in deps) and self._derived(derived):
                base[derived] = None
        base.update(changes)
        return Params(**base)

    def _derived(self, name: str) -> bool:
        ref = Params(**{f.name: getattr(self, f.name) for f in dataclasses.fields(self)} | {name: None})
        return np.isclose(getattr(ref, name), getattr(self, name), rtol=1e-12, atol=0.0)

    @property
    def payload_J(self) -> float:
        return _plate_inertia(self.payload_mass, 2 * self.l_1, 2 * self.l_2)

    @property
    def wheel_inertia(self) -> float:
        """``I + J_m r_e^2``: wheel plus reflected rotor inertia about the axle (eq. 3)."""
        return self.J_2 + self.J_m * self.r_e**2

    @property
    def motor_gain(self) -> float:
        """``r_e k_a / R_a``: wheel torque per volt [N m / V]."""
        return self.r_e * self.k_a / self.R_a

    @property
    def per_wheel(self) -> bool:
        """Whether the four motors differ (a ``*_scale`` field not all ones)."""
        return any(getattr(self, n) != (1.0, 1.0, 1.0, 1.0) for n in WHEEL_SCALES)

    def wheel_motor(self) -> tuple[np.ndarray, np.ndarray]:
        """Per wheel (4,): ``k_a/R_a`` [N m/(V)] motor-side torque per volt and ``k_a k_b/R_a + k_v``
        [N m s/rad] motor-side damping, with the ``*_scale`` factors (at all ones: the scalars' exact bits)."""
        R_a = self.R_a * np.asarray(self.R_a_scale)
        k_a = self.k_a * np.asarray(self.k_a_scale)
        k_b = self.k_b * np.asarray(self.k_b_scale)
        k_v = self.k_v * np.asarray(self.k_v_scale)
        return k_a / R_a, k_a * k_b / R_a + k_v

    @property
    def motor_damping(self) -> float:
        """``r_e^2 (k_a k_b / R_a + k_v)``: wheel torque per wheel speed [N m s / rad]."""
        return self.r_e**2 * (self.k_a * self.k_b / self.R_a + self.k_v)


# name -> declaration (unit, meaning, allowed values) of every field, in field order
PARAM_OPTIONS: dict[str, Option] = {f.name: f.metadata["option"] for f in dataclasses.fields(Params)}
PARAM_NAMES = tuple(PARAM_OPTIONS)
VECTOR_PARAMS = tuple(n for n, o in PARAM_OPTIONS.items() if o.kind == "vector")
WHEEL_SCALES = ("R_a_scale", "k_a_scale", "k_b_scale", "k_v_scale")   # per-wheel motor factors, 4-vectors
# Eq. (2)'s motors act on the wheels only through ``motor_terms``: where no current is measured, these fields are
# seen only through those combinations (a direction that keeps them is invisible to any data of the wheels or pose).
MOTOR_FIELDS = ("R_a", "k_a", "k_b", "k_v", *WHEEL_SCALES)


def motor_terms(p: "Params") -> np.ndarray:
    """What the plants use of :data:`MOTOR_FIELDS`: per wheel ``k_a/R_a`` and ``k_a k_b/R_a + k_v``, (8,)
    (:meth:`Params.wheel_motor`)."""
    return np.concatenate(p.wheel_motor())


# ---------------------------------------------------------------- model matrices, eqs. (3)-(7)
def E_matrix(p: Params) -> np.ndarray:
    """Eq. (4): E, 4x3, robot-frame velocity -> wheel angular speeds [rad/s]."""
    a = p.l_1 + p.l_2
    return np.array([[1, -1, -a], [1, 1, a], [1, -1, a], [1, 1, -a]], dtype=float) / p.r


def B_matrix() -> np.ndarray:
    """Eq. (4): B, the skew matrix of the C term."""
    return np.array([[0.0, 1.0, 0.0], [-1.0, 0.0, 0.0], [0.0, 0.0, 0.0]])


def M_C(p: Params) -> np.ndarray:
    """Eq. (4): rigid-body inertia of chassis (+ payload) and wheel masses."""
    m = p.m_1 + p.payload_mass + 4 * p.m_2
    J = 4 * p.m_2 * (p.l_1**2 + p.l_2**2) + p.J_1 + p.payload_J + 4 * p.J_3
    return np.diag([m, m, J])


def EtE(p: Params) -> np.ndarray:
    """``E^T E`` (the paper's ``E E^T`` in eq. 3, which only has a 3x3 reading)."""
    E = E_matrix(p)
    return E.T @ E


def M_matrix(p: Params) -> np.ndarray:
    """Eq. (3): ``M = M_C + (I + J_m r_e^2) E^T E``."""
    return M_C(p) + p.wheel_inertia * EtE(p)


def C_matrix(p: Params, q_v: np.ndarray) -> np.ndarray:
    """Eq. (3): ``C(qdot) = (4/r^2)(I + J_m r_e^2) thetadot B``; ``q_v`` may be batched (..., 3)."""
    thd = np.asarray(q_v)[..., 2, None, None]
    return (4.0 / p.r**2) * p.wheel_inertia * thd * B_matrix()


def D_matrix(p: Params) -> np.ndarray:
    """Eq. (3): ``D = r_e^2 (k_a k_b / R_a + k_v) E^T E``."""
    return p.motor_damping * EtE(p)


def G_diag(p: Params) -> np.ndarray:
    """Eq. (7): ``G = diag(1/M_11, 1/M_22, 1/M_33)`` (exact: M is diagonal), as a 3-vector g."""
    return 1.0 / np.diag(M_matrix(p))


def f_drift(p: Params, q_v: np.ndarray) -> np.ndarray:
    """Eq. (6): ``f(q_v) = -M^{-1} [C(q_v) + D] q_v`` for one parameter set, (..., 3) (reference form)."""
    q_v = np.asarray(q_v, float)
    C = C_matrix(p, q_v)
    return -np.einsum("ij,...jk,...k->...i", np.linalg.inv(M_matrix(p)), C + D_matrix(p), q_v)


@jitable
def coriolis_xy(kc, xdot, ydot, thetadot):
    """Eq. (3)'s ``C(q_v) q_v = kc thetadot B q_v`` by components, ``B q_v = (ydot, -xdot, 0)``: its x and y
    components ``(kc thetadot ydot, -kc thetadot xdot)`` (the theta one is 0).

    The one place the C term is computed (:meth:`ModelCoeffs.coriolis_force`, the ideal plant's axis-major
    loop and the kernels, per run). Element-wise (no matrix product), so a run's numbers do not depend on the
    batch it is in."""
    w = kc * thetadot
    return w * ydot, -(w * xdot)


@jitable
def drift(lam, g, q_v, C_q_v):
    """Eq. (6) per axis with eq. (3)'s diagonal D and M: ``f(q_v) = -lam q_v - g C(q_v) q_v``, ``lam = D_ii/M_ii``,
    ``g = 1/M_ii`` and ``C_q_v`` the axis's component of :func:`coriolis_xy` (0 for theta)."""
    return -lam * q_v - g * C_q_v


@dataclass(frozen=True)
class ModelCoeffs:
    """Eqs. (3)-(7) reduced to the few numbers a hot loop needs (M, D diagonal; C is theta-dot B), for a batch
    of parameter sets: row i belongs to run i.

    ``f(q_v) = -lam * q_v - g * C(q_v) q_v``; built once per parameter set (and again on a payload change).
    """

    g: np.ndarray      # (B, 3) 1/M_ii, eq. (7)
    lam: np.ndarray    # (B, 3) D_ii / M_ii: velocity decay rates [1/s]
    kc: np.ndarray     # (B, 1) (4/r^2)(I + J_m r_e^2), the C-term coefficient

    @staticmethod
    def of(params: "Params | Sequence[Params]") -> "ModelCoeffs":
        """Coefficients of one parameter set (a batch of one) or of a sequence of them."""
        ps = as_batch(params)
        m = np.array([np.diag(M_matrix(p)) for p in ps])
        d = np.array([np.diag(D_matrix(p)) for p in ps])
        kc = np.array([[4.0 / p.r**2 * p.wheel_inertia] for p in ps])
        return ModelCoeffs(g=1.0 / m, lam=d / m, kc=kc)

    def coriolis_force(self, q_v: np.ndarray) -> np.ndarray:
        """Eq. (3)'s ``C(q_v) q_v`` (a generalized force), (B, 3), from :func:`coriolis_xy`: the ideal plant,
        the observers' nominal model and f use it."""
        out = np.empty(q_v.shape if q_v.shape == self.g.shape else np.broadcast_shapes(q_v.shape, self.g.shape))
        # per-run columns: no (B, 1) x (B, 3) broadcast (slow in numpy)
        out[..., 0], out[..., 1] = coriolis_xy(self.kc[:, 0], q_v[..., 0], q_v[..., 1], q_v[..., 2])
        out[..., 2] = 0.0
        return out

    def f(self, q_v: np.ndarray) -> np.ndarray:
        """Eq. (6) with eq. (3)'s C and D: the drift of the ideal model, (B, 3)."""
        q_v = np.asarray(q_v, dtype=float)
        return drift(self.lam, self.g, q_v, self.coriolis_force(q_v))


# the fields of the effects the paper leaves out (docs/twin.md, "Effects"): at their defaults, the paper's model
EFFECT_FIELDS = ("F_c", "roller_damping", "floor_friction", *WHEEL_SCALES, "motor_delay")
# the speed drive's fields (its drivers and the kinematic controller): read only by a speed-driven run
DRIVE_FIELDS = ("drive_kp", "drive_ki", "drive_kff", "drive_period", "drive_counts", "drive_kp_scale",
                "drive_ki_scale", "drive_kff_scale", "kin_k")


def params_dict(p: Params) -> dict:
    """``dataclasses.asdict(p)`` without the effect and drive fields that are at their defaults (:data:`EFFECT_FIELDS`,
    :data:`DRIVE_FIELDS`): a run of the paper's model writes the same summary (metrics.json, recordings) as before
    they existed."""
    out = dataclasses.asdict(p)
    for name in EFFECT_FIELDS + DRIVE_FIELDS:
        if out[name] == PARAM_OPTIONS[name].default:
            del out[name]
    return out


def as_batch(params: Params | Sequence[Params]) -> tuple[Params, ...]:
    """One parameter set or a sequence of them, as a tuple (a single run is a batch of one)."""
    ps = (params,) if isinstance(params, Params) else tuple(params)
    if not ps or not all(isinstance(p, Params) for p in ps):
        raise TypeError("expected a Params or a non-empty sequence of Params")
    return ps


def stacked(ps: Sequence[Params], name: str, width: int = 3) -> np.ndarray:
    """Field ``name`` of every run as a (B, width) array (a scalar field is repeated across the width)."""
    return np.array([np.broadcast_to(np.asarray(getattr(p, name), float), (width,)) for p in ps])
