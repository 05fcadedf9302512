"""The MuJoCo twin of the robot, built with ``mujoco.MjSpec`` from a :class:`~mecanum_twin.model.params.Params`.

Everything physical comes from ``Params`` (so a scenario override of ``m_1`` or ``r`` changes the model);
the choices the paper leaves open (roller count and shape, contact settings) are module constants,
explained in docs/twin.md.

Frames (paper eq. 1): the chassis body frame is ``(x_c, y_c, z)``: ``x_c`` is the wheels' rolling direction,
``y_c`` is along the axles. The paper's ``theta`` is the heading of ``y_c``, so the chassis yaw is
``psi = theta - pi/2`` and the chassis rotation is ``R(theta)`` of eq. (1) (``kinematics.rotation``).

Wheel ``i`` (eq. 4's row ``i``) sits at ``(sx_i l_1, sy_i l_2)`` with the axle along ``+y_c`` (positive wheel
speed rolls toward ``+x_c``); its bottom roller's axis is ``(1, s_i, 0)/sqrt(2)``, so that at the contact
``omega_i r = v_cx + s_i v_cy``, which with the wheel positions gives exactly the rows of ``E`` (eq. 4).

``python -m mecanum_twin.plants.mujoco.model`` writes models/mecanum.xml (robot, options, actuators) and models/scene.xml
(floor + light, includes the robot) from default ``Params``; a test keeps them in step with this builder.
"""
from __future__ import annotations

import functools
import math
import pathlib
from dataclasses import dataclass

import mujoco
import numpy as np
from scipy.optimize import minimize_scalar

from mecanum_twin.model.params import ModelCoeffs, Params
from mecanum_twin.plants.mujoco.options import MUJOCO_OPTIONS

# --- wheel layout: row i of E (eq. 4) ------------------------------------------------------------------
WHEEL_CORNERS = np.array([[1, 1], [1, -1], [-1, -1], [-1, 1]], dtype=float)  # (sign of x/l_1, sign of y/l_2)
ROLLER_HANDEDNESS = np.array([-1.0, 1.0, -1.0, 1.0])  # s_i: omega_i r = v_cx + s_i v_cy at the contact

# --- choices the paper leaves open (docs/twin.md) --------------------------------------------------------
N_ROLLERS = 10                 # per wheel; contour ripple ~2e-5 m for the ellipsoid below (8: 5e-5, 12: 1e-5)
ROLLER_MINOR = 0.4             # roller ellipsoid minor semi-axis b, as a fraction of r
ROLLER_MASS_FRACTION = 0.1     # of m_2, shared by the N rollers; the hub carries the rest (assembly = m_2, J_2, J_3)
FRICTION = Params().floor_friction  # Coulomb coefficient roller/floor (rubber on a hard floor): Params' default
CONTACT_SOLREF = (0.004, 1.0)  # contact time constant [s] (>= 2x the 1 ms default step), critical damping
CONTACT_SOLIMP = (0.95, 0.99, 0.001, 0.5, 2.0)  # impedance: stiffer than the default (0.9, 0.95) to cut creep
IMPRATIO = 100.0               # elliptic cones: friction rows 100x harder than normal rows (slip suppression)
SOLVER_ITERATIONS = 20         # Newton converges in ~2-5; the cap only bounds rare hard steps
SOLVER_TOLERANCE = 1e-10       # Newton is quadratic near the solution: tight tolerance is cheap
# wheel friction loss (F_c > 0): much harder than MuJoCo's default (0.02 s; 0.9, 0.95), whose softness lets a
# wheel below the dead band creep at 23 % of its frictionless speed; these: 0.01 % (docs/twin.md, "Effects")
FRICTIONLOSS_SOLREF = (0.002, 1.0)
FRICTIONLOSS_SOLIMP = (0.9999, 0.9999, 0.001, 0.5, 2.0)
CHASSIS_THICKNESS = 0.05       # [m] only for the chassis roll/pitch inertias (Table 1 gives J_1 about z only)

# --- integration of the motor damping (docs/twin.md, "Integrator") -------------------------------------
FIDELITY = MUJOCO_OPTIONS["fidelity"].choices
ACTUATORS = MUJOCO_OPTIONS["actuator"].choices  # default: <general> with eq. (2)'s motor law; <dcmotor>: MuJoCo's  # default: theta-method on the motor damping; fast: backward Euler

# contact sensor per roller (found, force in the contact frame, position): the plant's slip report reads
# these instead of the solver's per-contact arrays, so it is computed for the whole batch in numpy
ROLLER_SENSOR_DATA = 1 | 2 | 16   # mjCONDATA_FOUND | mjCONDATA_FORCE | mjCONDATA_POS: 7 numbers
ROLLER_SENSOR_DIM = 7

CONTACT_BITS = 2               # rollers: contype=2, conaffinity=0; floor: contype=0, conaffinity=2


@dataclass(frozen=True)
class RollerGeometry:
    """Ellipsoid rollers: semi-axes ``a`` (along the roller axis), ``b``, ``b``; centres at ``d`` from the axle.

    The wheel's rolling contour is the support function of the union of rollers seen from the floor,
    ``h(phi) = d cos(phi) + sqrt(a^2 sin^2(phi)/2 + b^2 (1 - sin^2(phi)/2))`` for the roller nearest the floor
    (wheel turned by ``phi`` from it, roller axis at 45 deg in the tangent plane). ``a`` minimises the
    peak-to-peak of the contour over a roller pitch; ``d`` makes its mean exactly ``r`` (then one wheel
    turn advances ``2 pi r``: Cauchy's perimeter formula).
    """

    n: int
    d: float
    a: float
    b: float
    ripple: float  # peak-to-peak of the contour [m]

    @staticmethod
    def contour(phi: np.ndarray, d: float, a: float, b: float, n: int) -> np.ndarray:
        """Axle height above a flat floor vs wheel angle ``phi`` (envelope of the nearest rollers)."""
        k = np.arange(-1, 2)[:, None]
        p = (phi + np.pi / n) % (2 * np.pi / n) - np.pi / n + 2 * np.pi * k / n   # angle from each near roller
        s2 = np.sin(p) ** 2
        return np.max(d * np.cos(p) + np.sqrt(a * a * s2 / 2 + b * b * (1 - s2 / 2)), axis=0)


@functools.lru_cache(maxsize=32)
def roller_geometry(r: float, n: int | None = None, minor: float = ROLLER_MINOR) -> RollerGeometry:
    """Ellipsoid roller shape for a wheel of radius ``r`` (see :class:`RollerGeometry`)."""
    n = N_ROLLERS if n is None else n
    b = minor * r
    phi = np.linspace(-np.pi / n, np.pi / n, 801)
    d = r - b
    a = math.sqrt(b * (b + 2 * d))   # second-order-exact contour at phi = 0, the start of the search
    for _ in range(4):               # alternate: a for least ripple, d for mean radius r (converges in 2-3)
        res = minimize_scalar(lambda a_: np.ptp(RollerGeometry.contour(phi, d, a_, b, n)),
                              bounds=(0.8 * a, 1.3 * a), method="bounded", options={"xatol": 1e-9})
        a = float(res.x)
        d += r - float(np.mean(RollerGeometry.contour(phi, d, a, b, n)))
    ripple = float(np.ptp(RollerGeometry.contour(phi, d, a, b, n)))
    return RollerGeometry(n=n, d=d, a=a, b=b, ripple=ripple)


def _rot_y(phi: float) -> np.ndarray:
    c, s = math.cos(phi), math.sin(phi)
    return np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]])


def _rot_z(a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])


def _quat(R: np.ndarray) -> np.ndarray:
    q = np.zeros(4)
    mujoco.mju_mat2Quat(q, np.ascontiguousarray(R).ravel())
    return q


def _roller_frames(geo: RollerGeometry, s: float):
    """Roller centres (n, 3) and orientations (n, 3, 3) in the wheel frame; roller k at angle 2 pi k / n
    about the axle from the bottom, its local x-axis (spin axis) the bottom roller's ``(1, s, 0)/sqrt 2``
    carried round."""
    R0 = _rot_z(s * math.pi / 4)
    Rs = [_rot_y(2 * math.pi * k / geo.n) for k in range(geo.n)]
    pos = np.array([R @ np.array([0.0, 0.0, -geo.d]) for R in Rs])
    return pos, np.array([R @ R0 for R in Rs])


def _roller_inertia(m: float, geo: RollerGeometry) -> np.ndarray:
    """Solid ellipsoid about its centre, principal axes (a, b, b)."""
    a, b = geo.a, geo.b
    return m / 5 * np.array([2 * b * b, a * a + b * b, a * a + b * b])


def _hub_inertia(p: Params, geo: RollerGeometry, m_roller: float) -> np.ndarray:
    """Hub inertia so that hub + rollers have ``diag(J_3, J_2, J_3)`` about the wheel centre (axle = y)."""
    pos, rot = _roller_frames(geo, 1.0)
    I_r = _roller_inertia(m_roller, geo)
    total = sum(R @ np.diag(I_r) @ R.T + m_roller * (c @ c * np.eye(3) - np.outer(c, c)) for c, R in zip(pos, rot))
    hub = np.diag([p.J_3, p.J_2, p.J_3]) - total
    assert np.allclose(hub, np.diag(np.diag(hub)), atol=1e-12), "roller ring must be axisymmetric"
    return np.diag(hub).copy()


def _chassis_inertia(p: Params) -> np.ndarray:
    """``J_1`` about z (Table 1 / params); roll and pitch from a plate ``2l_1 x 2l_2 x CHASSIS_THICKNESS``,
    raised if needed to keep the triangle inequality when ``J_1`` is overridden."""
    t2 = CHASSIS_THICKNESS**2
    ixx = p.m_1 * ((2 * p.l_2) ** 2 + t2) / 12
    iyy = p.m_1 * ((2 * p.l_1) ** 2 + t2) / 12
    scale = max(1.0, p.J_1 / (ixx + iyy))
    return np.array([ixx * scale, iyy * scale, p.J_1])


def payload_inertia(p: Params, mass: float) -> np.ndarray:
    """Payload: a uniform plate of the chassis footprint; about z this is ``Params.payload_J``."""
    ixx = mass * (2 * p.l_2) ** 2 / 12
    iyy = mass * (2 * p.l_1) ** 2 / 12
    return np.array([ixx, iyy, ixx + iyy])


def motor_actuator_params(p: Params, theta: float = 0.0) -> tuple[float, float, float]:
    """DC motor of a wheel (the law behind D in eq. 3): ``(gear, gain, bias_velocity)`` of the actuator.

    MuJoCo force ``= gain U + bias_v * (gear omega)``, joint torque ``= gear * force``. The wheel torque is
    ``tau_w = r_e (k_a/R_a) U - r_e^2 (k_a k_b/R_a + k_v) omega``; the fraction ``theta`` of its damping is
    carried by the wheel joint instead (:func:`wheel_joint_damping`), the actuator keeps ``1 - theta``.
    """
    return p.r_e, p.k_a / p.R_a, -(1.0 - theta) * (p.k_a * p.k_b / p.R_a + p.k_v)


def wheel_joint_damping(p: Params, theta: float) -> float:
    """The joint's share ``theta r_e^2 (k_a k_b/R_a + k_v)`` of the motor damping [N m s / rad]."""
    return theta * p.motor_damping


def wheel_motor_params(p: Params, theta: float = 0.0) -> list[tuple[float, float, float, float]]:
    """Per wheel: ``(gear, gain, bias_velocity, joint_damping)`` of :func:`motor_actuator_params` and
    :func:`wheel_joint_damping` with the per-wheel factors ``R_a_scale`` .. ``k_v_scale`` (docs/twin.md,
    "Effects"). Four motors alike (the default): the scalar functions themselves, so the model is unchanged."""
    if not p.per_wheel:
        return [(*motor_actuator_params(p, theta), wheel_joint_damping(p, theta))] * 4
    gain, damp = p.wheel_motor()   # k_a/R_a and k_a k_b/R_a + k_v per wheel, in the scalars' order
    return [(p.r_e, float(g), -(1.0 - theta) * float(d), theta * (p.r_e**2 * float(d))) for g, d in zip(gain, damp)]


def theta_method_ratio(x, theta):
    """Time constant a theta-method step gives a first-order lag, over the true one, at ``x = h / tau``:
    ``v+ = v (1 - (1 - theta) x) / (1 + theta x)``, so ``tau' / tau = -x / ln((1 - (1 - theta) x) / (1 + theta x))``
    (``theta = 1``: backward Euler, ``h / ln(1 + h/tau)``; ``theta = 1/2``: the trapezoidal rule)."""
    x = np.asarray(x, float)
    return -x / np.log((1.0 - (1.0 - theta) * x) / (1.0 + theta * x))


def step_time_constant(dt: float, v: np.ndarray) -> float:
    """63.2 % time of a step response ``v`` sampled every ``dt`` from rest at t = 0 (final value: mean of the
    last fifth). Between the two samples around the crossing, ``1 - v/v_final`` is interpolated in log
    (exact for a first-order lag at any sampling, so a coarse physics step is not mistaken for a slow
    response); linearly where the response overshoots."""
    y = np.concatenate([[0.0], np.asarray(v, float) / np.mean(v[-len(v) // 5:])])
    target = 1.0 - math.exp(-1.0)
    i = int(np.argmax(y >= target))
    a, b = 1.0 - y[i - 1], 1.0 - y[i]
    if b > 0.0 and a > b:
        return dt * (i - 1 + math.log(a / (1.0 - target)) / math.log(a / b))
    return dt * (i - 1 + (target - y[i - 1]) / (y[i] - y[i - 1]))


def damping_split(p: Params, h: float) -> float:
    """Implicit fraction ``theta`` of the motor damping that makes the twin's velocity time constants
    closest to the continuous model's, worst axis first (minimax of ``|tau'/tau - 1|`` over the three axes'
    ``h lam`` of eq. 2, ``lam = D_ii / M_ii``).

    Why this works: the ``discrete`` integrator puts the joint damping ``theta D`` into the solver's metric
    ``M + h theta D`` (implicit), and under the PGS solver the actuator's remaining ``(1 - theta) D`` is
    explicit (MuJoCo excludes actuator terms from the PGS metric). One step is then the theta-method on the
    motor damping, with the contacts solved in the same metric. ``theta >= 1/2`` keeps it A-stable; at
    ``theta = 1/2`` (trapezoidal) the error is second order, and the minimax over the axes' different
    ``h lam`` lands slightly above it.
    """
    x = h * ModelCoeffs.of(p).lam[0]
    res = minimize_scalar(lambda th: float(np.max(np.abs(theta_method_ratio(x, th) - 1.0))),
                          bounds=(0.5, 1.0), method="bounded", options={"xatol": 1e-6})
    return float(res.x)


def build_robot_spec(p: Params, *, timestep: float = 1e-3, fidelity: str = "default", integrator: str = "discrete",
                     impratio: float = IMPRATIO, noslip_iterations: int = 0,
                     iterations: int = SOLVER_ITERATIONS, rollers: int = N_ROLLERS,
                     actuator: str = "general", lifted: bool = False, nsample: int | None = None) -> mujoco.MjSpec:
    """The robot (chassis, payload, 4 wheels x ``N_ROLLERS`` rollers, 4 motors) and the physics options.

    Integrator ``discrete`` solves the contacts in the same metric ``M + h D`` that integrates the motors'
    very stiff velocity damping (wheel alone ~0.6 ms), so contact forces see the damping the step applies
    (``implicitfast`` and ``Euler`` solve contacts against ``M`` alone: docs/twin.md). ``fidelity``:

    * ``"default"``: the motor damping split between joint (implicit) and actuator (explicit under PGS) by
      :func:`damping_split`, a theta-method whose time constants are within ~2 % of the continuous model;
    * ``"fast"``: all damping in the actuator, Newton solver: backward Euler on the motor damping, time
      constants 25 % (x, y) and 47 % (yaw) too long at 1 ms (docs/twin.md); slightly cheaper.

    ``integrator`` other than ``discrete`` (diagnostics) keeps the fast setting's actuator and solver.
    ``rollers`` (per wheel) is exposed for diagnostics (docs/fidelity.md); the default is the model.
    ``actuator``: ``"general"`` (the model: eq. (2)'s motor law, exact) or ``"dcmotor"`` (MuJoCo's own DC motor,
    one constant ``sqrt(k_a k_b)``: docs/twin.md, "Effects"; it keeps the whole motor damping in the actuator, as
    ``fast``). ``lifted``: the robot on a stand, its wheels in the air (contacts and gravity off, the chassis welded
    to the world at the model's reference pose: theta = pi/2 at the origin, the plant's default reset). ``nsample``:
    the length of each motor's ctrl history (default: what ``motor_delay`` needs, none without a delay); the
    plant gives every run of a batch the longest, since a batch's models must share one state layout.
    The effects of ``Params`` (``F_c``, ``roller_damping``, ``floor_friction``, the per-wheel factors,
    ``motor_delay``) enter here; at their defaults the model is the paper's, element for element.
    """
    if fidelity not in FIDELITY:
        raise ValueError(f"unknown fidelity {fidelity!r}; allowed: {', '.join(FIDELITY)}")
    if actuator not in ACTUATORS:
        raise ValueError(f"unknown actuator {actuator!r}; allowed: {', '.join(ACTUATORS)}")
    split = fidelity == "default" and integrator == "discrete" and actuator == "general"
    theta = damping_split(p, timestep) if split else 0.0
    spec = mujoco.MjSpec()
    spec.modelname = "mecanum"
    spec.compiler.inertiafromgeom = mujoco.mjtInertiaFromGeom.mjINERTIAFROMGEOM_FALSE
    spec.compiler.autolimits = True
    _set_physics_options(spec.option, timestep=timestep, integrator=integrator, impratio=impratio,
                         iterations=iterations, noslip_iterations=noslip_iterations, pgs=split)
    geo = roller_geometry(p.r, rollers)
    roller_cls = _add_defaults(spec, geo, p)
    chassis = _add_chassis(spec, p)
    if nsample is None:
        nsample = delay_samples(p.motor_delay, timestep) if p.motor_delay > 0.0 else 0
    _add_wheels(spec, chassis, p, geo, theta, roller_cls, actuator, nsample)
    if lifted:   # on a stand: no floor, no weight, the chassis welded to the world at its reference pose
        spec.option.disableflags |= mujoco.mjtDisableBit.mjDSBL_CONTACT | mujoco.mjtDisableBit.mjDSBL_GRAVITY
        spec.add_equality(name="stand", type=mujoco.mjtEq.mjEQ_WELD, objtype=mujoco.mjtObj.mjOBJ_BODY,
                          name1="chassis", solref=list(FRICTIONLOSS_SOLREF))
    return spec


def _set_physics_options(opt, *, timestep, integrator, impratio, iterations, noslip_iterations, pgs) -> None:
    """The ``<option>`` settings (docs/twin.md's table)."""
    opt.timestep = timestep
    opt.integrator = getattr(mujoco.mjtIntegrator, f"mjINT_{integrator.upper()}")
    opt.cone = mujoco.mjtCone.mjCONE_ELLIPTIC
    opt.impratio = impratio
    # PGS keeps the actuator's share of the damping explicit (the theta-method above); Newton folds it in
    opt.solver = mujoco.mjtSolver.mjSOL_PGS if pgs else mujoco.mjtSolver.mjSOL_NEWTON
    opt.iterations = iterations
    opt.tolerance = SOLVER_TOLERANCE
    opt.noslip_iterations = noslip_iterations
    opt.jacobian = mujoco.mjtJacobian.mjJAC_SPARSE   # 2x faster than dense here (50 dofs, ~12 rows)
    # exact constraint-space diagonal: the rollers' tiny spin inertia would otherwise dominate the
    # compile-time approximation (soft, creeping contacts), and it follows run-time payload changes
    opt.enableflags |= mujoco.mjtEnableBit.mjENBL_DIAGEXACT


def _add_defaults(spec: mujoco.MjSpec, geo: RollerGeometry, p: Params):
    """Default classes: contacts only roller <-> floor (rollers never touch each other, the hub or the
    chassis); returns the rollers' class."""
    main = spec.default
    main.geom.contype = 0
    main.geom.conaffinity = 0
    main.geom.condim = 3
    roller_cls = spec.add_default("roller", main)
    roller_cls.geom.type = mujoco.mjtGeom.mjGEOM_ELLIPSOID
    roller_cls.geom.size = [geo.a, geo.b, geo.b]
    roller_cls.geom.contype = CONTACT_BITS
    roller_cls.geom.friction = [p.floor_friction, 0.0, 0.0]
    roller_cls.geom.solref = list(CONTACT_SOLREF)
    roller_cls.geom.solimp = list(CONTACT_SOLIMP)
    roller_cls.geom.rgba = [0.15, 0.15, 0.15, 1]
    roller_cls.joint.type = mujoco.mjtJoint.mjJNT_HINGE
    roller_cls.joint.axis = [1, 0, 0]
    if p.roller_damping > 0.0:          # the rollers' bearings (0: frictionless, the paper's ideal rollers)
        roller_cls.joint.damping = [p.roller_damping, 0.0, 0.0]
    return roller_cls


def _add_chassis(spec: mujoco.MjSpec, p: Params):
    """The chassis (free joint) and the payload welded to it; returns the chassis body."""
    chassis = spec.worldbody.add_body(name="chassis", pos=[0, 0, p.r])
    chassis.add_freejoint(name="root")
    chassis.mass = p.m_1
    chassis.ipos = [0, 0, 0]   # COM at axle height: no load transfer, as in the planar model (docs/twin.md)
    chassis.inertia = _chassis_inertia(p).tolist()
    chassis.explicitinertial = True
    chassis.add_geom(name="deck", type=mujoco.mjtGeom.mjGEOM_BOX,
                     size=[p.l_1 + 0.6 * p.r, p.l_2 - 0.9 * p.r, 0.3 * p.r], rgba=[0.3, 0.45, 0.7, 1])

    payload = chassis.add_body(name="payload", pos=[0, 0, 0])
    payload.ipos = [0, 0, 0]
    payload.mass = p.payload_mass
    payload.inertia = payload_inertia(p, p.payload_mass).tolist()
    payload.explicitinertial = True
    payload.add_geom(name="payload_plate", type=mujoco.mjtGeom.mjGEOM_BOX, pos=[0, 0, 0.35 * p.r],
                     size=[0.8 * p.l_1, 0.6 * p.l_2, 0.05 * p.r], rgba=[0.8, 0.6, 0.2, 0.4], group=2)
    return chassis


def _add_wheels(spec: mujoco.MjSpec, chassis, p: Params, geo: RollerGeometry, theta: float, roller_cls,
                actuator: str = "general", nsample: int = 0) -> None:
    """The four wheels (hub on a hinge, its rollers on their own hinges) and their motors; ``theta`` is the
    joint's share of the motor damping (:func:`damping_split`)."""
    m_roller = ROLLER_MASS_FRACTION * p.m_2 / geo.n
    motors = wheel_motor_params(p, theta)
    hub_I = _hub_inertia(p, geo, m_roller)
    I_r = _roller_inertia(m_roller, geo)
    for i, ((sx, sy), s) in enumerate(zip(WHEEL_CORNERS, ROLLER_HANDEDNESS), start=1):
        gear, gain, bias_v, joint_damping = motors[i - 1]
        wheel = chassis.add_body(name=f"wheel{i}", pos=[sx * p.l_1, sy * p.l_2, 0.0])
        joint = wheel.add_joint(name=f"wheel{i}", type=mujoco.mjtJoint.mjJNT_HINGE, axis=[0, 1, 0],
                                armature=p.J_m * p.r_e**2,           # reflected rotor inertia (eq. 3: J_m r_e^2)
                                damping=joint_damping)
        if p.F_c > 0.0:   # gearbox and bearings: dry friction at the wheel axle (a friction-loss constraint)
            joint.frictionloss = p.F_c
            joint.solref_friction = list(FRICTIONLOSS_SOLREF)
            joint.solimp_friction = list(FRICTIONLOSS_SOLIMP)
        wheel.ipos = [0, 0, 0]
        wheel.mass = p.m_2 - geo.n * m_roller
        wheel.inertia = hub_I.tolist()
        wheel.explicitinertial = True
        wheel.add_geom(name=f"hub{i}", type=mujoco.mjtGeom.mjGEOM_CYLINDER, size=[0.5 * geo.d, 0.3 * p.r],
                       quat=[math.sqrt(0.5), math.sqrt(0.5), 0, 0], rgba=[0.7, 0.7, 0.7, 1])
        pos, rot = _roller_frames(geo, s)
        for k in range(geo.n):
            roller = wheel.add_body(name=f"wheel{i}_roller{k}", pos=pos[k].tolist(), quat=_quat(rot[k]).tolist())
            roller.ipos = [0, 0, 0]
            roller.mass = m_roller
            roller.inertia = I_r.tolist()
            roller.explicitinertial = True
            roller.add_joint(roller_cls, name=f"wheel{i}_roller{k}")
            roller.add_geom(roller_cls, name=f"wheel{i}_roller{k}")
        if actuator == "dcmotor":
            act = _add_dcmotor(spec, p, i, joint)
        else:
            act = spec.add_actuator(name=f"motor{i}", target=f"wheel{i}", trntype=mujoco.mjtTrn.mjTRN_JOINT,
                                    dyntype=mujoco.mjtDyn.mjDYN_NONE, gaintype=mujoco.mjtGain.mjGAIN_FIXED,
                                    biastype=mujoco.mjtBias.mjBIAS_AFFINE, gear=[gear, 0, 0, 0, 0, 0],
                                    gainprm=[gain] + [0.0] * 9, biasprm=[0.0, 0.0, bias_v] + [0.0] * 7)
        if nsample > 0:   # the engine's own ring buffer of ctrl; read at time - delay (zero-order hold)
            act.nsample = nsample
            act.delay = p.motor_delay


def delay_samples(delay: float, timestep: float) -> int:
    """Length of an actuator's ctrl history for a delay of ``delay`` seconds at physics step ``timestep``: the
    samples it spans plus two (the one being read and a margin)."""
    return int(math.ceil(delay / timestep - 1e-9)) + 2


def _add_dcmotor(spec: mujoco.MjSpec, p: Params, i: int, joint):
    """MuJoCo's ``<dcmotor>`` for wheel i (one constant ``K = sqrt(k_a k_b)``, resistance ``R_a``, gear
    ``r_e``); the motor's viscous friction ``k_v`` goes to the joint as ``r_e^2 k_v`` (the joint's damping
    attribute; the ``fast`` setting's backward Euler on it), and ``F_c`` stays the joint's friction loss."""
    w = i - 1
    R_a = p.R_a * p.R_a_scale[w]
    k_a, k_b = p.k_a * p.k_a_scale[w], p.k_b * p.k_b_scale[w]
    joint.damping = [p.r_e**2 * (p.k_v * p.k_v_scale[w]), 0.0, 0.0]
    act = spec.add_actuator(name=f"motor{i}", target=f"wheel{i}", trntype=mujoco.mjtTrn.mjTRN_JOINT,
                            gear=[p.r_e, 0, 0, 0, 0, 0])
    act.set_to_dcmotor(motorconst=[k_a, k_b], resistance=R_a)
    return act


def _add_floor(spec: mujoco.MjSpec, friction: float = FRICTION) -> None:
    spec.add_texture(name="grid", type=mujoco.mjtTexture.mjTEXTURE_2D, builtin=mujoco.mjtBuiltin.mjBUILTIN_CHECKER,
                     rgb1=[0.2, 0.3, 0.4], rgb2=[0.3, 0.4, 0.5], width=300, height=300)
    spec.add_material(name="grid", texrepeat=[8, 8], reflectance=0.1,
                      textures=["", "grid"] + [""] * 8)
    spec.worldbody.add_light(name="sun", pos=[0, 0, 5], dir=[0, 0, -1], type=mujoco.mjtLightType.mjLIGHT_DIRECTIONAL)
    spec.worldbody.add_geom(name="floor", type=mujoco.mjtGeom.mjGEOM_PLANE, size=[10, 10, 0.1], material="grid",
                            contype=0, conaffinity=CONTACT_BITS, condim=3, friction=[friction, 0.0, 0.0],
                            solref=list(CONTACT_SOLREF), solimp=list(CONTACT_SOLIMP))


def _roller_names(rollers: int):
    return [f"wheel{i}_roller{k}" for i in range(1, 5) for k in range(rollers)]


def _add_contact_sensors(spec: mujoco.MjSpec, rollers: int) -> None:
    """One contact sensor per roller against the floor (``ROLLER_SENSOR_DATA``), wheel-major order."""
    for name in _roller_names(rollers):
        spec.add_sensor(name=f"{name}_contact", type=mujoco.mjtSensor.mjSENS_CONTACT,
                        objtype=mujoco.mjtObj.mjOBJ_GEOM, objname=name,
                        reftype=mujoco.mjtObj.mjOBJ_GEOM, refname="floor", intprm=[ROLLER_SENSOR_DATA, 0, 1])


def build_scene_spec(p: Params, **options) -> mujoco.MjSpec:
    """Robot + floor + the rollers' contact sensors: what the plant simulates (``options`` as
    :func:`build_robot_spec`)."""
    spec = build_robot_spec(p, **options)
    spec.modelname = "mecanum_scene"
    _add_floor(spec, p.floor_friction)
    _add_contact_sensors(spec, options.get("rollers", N_ROLLERS))
    return spec


def build_model(p: Params, **options) -> mujoco.MjModel:
    """Compiled scene model for parameters ``p``."""
    return build_scene_spec(p, **options).compile()


# --- the committed XML files ---------------------------------------------------------------------------
from mecanum_twin.data import MODELS_DIR  # noqa: E402  (shipped with the package)


def robot_xml(p: Params | None = None) -> str:
    """models/mecanum.xml: robot, options and motors, from default ``Params`` unless given."""
    return build_robot_spec(p or Params()).to_xml()


def scene_xml(robot_file: str = "mecanum.xml") -> str:
    """models/scene.xml: floor, light and the rollers' contact sensors; includes the robot file (MuJoCo's
    viewer loads it directly)."""
    spec = mujoco.MjSpec()
    spec.modelname = "mecanum_scene"
    _add_floor(spec)
    xml = spec.to_xml()
    head, sep, tail = xml.partition(">\n")           # after <mujoco model="...">
    sensors = "".join(f'    <contact name="{n}_contact" geom1="{n}" geom2="floor" num="1" data="found force pos"/>\n'
                      for n in _roller_names(N_ROLLERS))
    body, end, rest = tail.rpartition("</mujoco>")
    return f'{head}{sep}  <include file="{robot_file}"/>\n{body}\n  <sensor>\n{sensors}  </sensor>\n{end}{rest}'


def write_models(directory: pathlib.Path = MODELS_DIR) -> list[pathlib.Path]:
    directory.mkdir(parents=True, exist_ok=True)
    out = [directory / "mecanum.xml", directory / "scene.xml"]
    out[0].write_text(robot_xml())
    out[1].write_text(scene_xml())
    return out


if __name__ == "__main__":
    for f in write_models():
        print(f"wrote {f}")
