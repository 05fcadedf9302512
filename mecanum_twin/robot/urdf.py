"""A four-Mecanum base's URDF into the twin's ``[params]`` (docs/robot.md): the wheels, their radius, ``l_1``,
``l_2`` and the chassis' and wheels' masses and inertias, read with MuJoCo's own URDF parser
(``mujoco.MjSpec.from_file``), never compiled: so meshes (``package://`` paths a description references) are
neither needed nor loaded. MjSpec keeps each link as a body (pose in its parent, the inertial's origin, mass and
full inertia) and each joint with its axis; it drops the visuals (``discardvisual``) and keeps the collision
shapes. It keeps a joint's URDF type only as a hinge: ``continuous`` is a hinge with range ``[0, 0]``, a
``revolute`` one with its ``<limit>``.

Frames: the base link's, ``x`` forward, ``y`` left, ``z`` up (REP 103), which are the paper's ``x_c``, ``y_c``,
``z`` (docs/logs.md, "Conventions"; eq. (1)'s ``theta`` is the heading of ``y_c``, so a ROS yaw is ``theta -
pi/2``). Wheels are numbered as the rows of eq. (4)'s ``E``: 1 front left, 2 front right, 3 rear right, 4 rear
left; a positive wheel speed rolls toward ``+x``, i.e. turns about ``+y``: a joint whose axis is ``-y`` in the
base frame (a mirrored right-hand wheel, by its axis or a rotated origin) has sign ``-1``.
"""
from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from mecanum_twin.io.files import atomic_write, toml_value
from mecanum_twin.io.tomlfile import InputError
from mecanum_twin.model.params import PARAM_OPTIONS, Params

WHEELS = ("front left", "front right", "rear right", "rear left")   # eq. (4)'s rows 1..4
AXLE_TOLERANCE_DEG = 10.0     # a wheel's axle within this of the base's y axis; a joint within it of z is not a wheel
READ = ("r", "l_1", "l_2", "m_1", "J_1", "m_2", "J_2", "J_3")   # the Params fields a URDF can give
NOT_IN_URDF = ("r_e", "R_a", "k_a", "k_b", "k_v", "J_m")         # the motors and gears: no URDF element holds them


class URDFError(InputError):
    """A file that is not a URDF of a four-wheel base; ``str()`` is the one-line message."""


@dataclass(frozen=True)
class Wheel:
    """One wheel joint, in the base link's frame."""

    joint: str
    link: str
    position: tuple[float, float, float]     # the joint's anchor (the wheel link's origin) [m]
    axis: tuple[float, float, float]         # the joint axis, unit
    sign: int                                # +1: a positive joint speed rolls toward +x; -1: mirrored
    radius: float | None
    radius_source: str
    mass: float                              # the wheel's subtree (rollers included) [kg]
    axle_inertia: float                      # about its axle [kg m^2]
    vertical_inertia: float                  # about the vertical through its anchor [kg m^2]


@dataclass(frozen=True)
class RobotDescription:
    """What :func:`read_urdf` determined. ``params``: the values to write (a ``[params]`` table); ``read``:
    field -> where it was read; ``defaults``: field -> why it was not (the value written is the default, or
    nothing for a derived ``J_1``/``J_2``); ``notes``: other findings, one line each."""

    name: str
    source: str
    base: str
    wheels: tuple[Wheel, Wheel, Wheel, Wheel]
    params: dict
    read: dict
    defaults: dict
    notes: tuple[str, ...]
    chassis_links: tuple[str, ...]


# --- geometry -----------------------------------------------------------------------------------------
def _quat_mat(q) -> np.ndarray:
    import mujoco

    m = np.empty(9)
    mujoco.mju_quat2Mat(m, np.asarray(q, float) / np.linalg.norm(q))
    return m.reshape(3, 3)


def _world_poses(spec) -> dict:
    """Body name -> (R, p): its frame in the URDF's root (MjSpec's world) frame, composed down the tree."""
    poses = {spec.worldbody.name: (np.eye(3), np.zeros(3))}
    for b in spec.bodies[1:]:          # parents come before their children
        R0, p0 = poses[b.parent.name]
        poses[b.name] = (R0 @ _quat_mat(b.quat), p0 + R0 @ np.asarray(b.pos, float))
    return poses


def _inertial(b) -> tuple[float, np.ndarray, np.ndarray]:
    """(mass, centre of mass, inertia about it) of body ``b`` in its own frame; the URDF's inertia is given in
    the inertial's origin frame (``ipos``, ``iquat``)."""
    if not b.explicitinertial or b.mass <= 0:
        return 0.0, np.zeros(3), np.zeros((3, 3))
    f = np.asarray(b.fullinertia, float)
    if np.isfinite(f[0]):
        xx, yy, zz, xy, xz, yz = f
        inertia = np.array([[xx, xy, xz], [xy, yy, yz], [xz, yz, zz]])
    else:
        inertia = np.diag(np.asarray(b.inertia, float))
    R = _quat_mat(b.iquat)
    return float(b.mass), np.asarray(b.ipos, float), R @ inertia @ R.T


def _about_line(parts, point, axis) -> float:
    """Moment of inertia of ``parts`` [(m, com, I) in one frame] about the line through ``point`` along
    ``axis`` (unit): ``a^T I a + m |d - (d.a) a|^2`` summed (parallel axes)."""
    total = 0.0
    for m, com, inertia in parts:
        d = com - point
        total += axis @ inertia @ axis + m * float(d @ d - (d @ axis) ** 2)
    return total


# --- reading ------------------------------------------------------------------------------------------
def _load(path: Path):
    import mujoco

    if not path.is_file():
        raise URDFError(f"{path}: file not found")
    try:
        root = ET.parse(path).getroot()
    except ET.ParseError as exc:
        raise URDFError(f"{path}: not a URDF: not XML ({exc})") from None
    if root.tag != "robot":
        raise URDFError(f"{path}: not a URDF: the root element is <{root.tag}>; allowed: <robot> (URDF; expand "
                        "a xacro first: xacro robot.urdf.xacro > robot.urdf)")
    try:
        spec = mujoco.MjSpec.from_file(str(path))
    except ValueError as exc:
        raise URDFError(f"{path}: MuJoCo's URDF parser refuses it: {' '.join(str(exc).split())}") from None
    return root.get("name", ""), spec


def _base(spec, src) -> str:
    names = [b.name for b in spec.bodies[1:]]
    if "base_link" in names:
        return "base_link"
    roots = [b.name for b in spec.worldbody.bodies]
    if len(roots) != 1:
        raise URDFError(f"{src}: no link base_link and {len(roots)} root links; allowed: one tree with a base_link")
    return roots[0]


def _ancestors(body):
    """The bodies above ``body``, up to MjSpec's world (the URDF's root frame)."""
    while body.name != "world":
        body = body.parent
        yield body


def _subtree(spec, root) -> list:
    return [b for b in spec.bodies[1:] if b.name == root or root in {a.name for a in _ancestors(b)}]


def _wheel_joints(spec, base, poses, src):
    """The continuous joints hanging from the base with no other hinge between (rollers hang from a wheel),
    whose axis is not vertical (a spinning sensor's is)."""
    Rb, _ = poses[base]
    found, skipped = [], []
    for j in spec.joints:
        body = j.parent
        continuous = j.type.name == "mjJNT_HINGE" and tuple(j.range) == (0.0, 0.0)
        chain = [body] + list(_ancestors(body))
        if not continuous or base not in [b.name for b in chain[1:]]:
            continue
        between = chain[1:[b.name for b in chain].index(base)]
        if any(jj.type.name == "mjJNT_HINGE" for b in between for jj in b.joints):
            continue
        axis = Rb.T @ poses[body.name][0] @ np.asarray(j.axis, float)
        axis /= np.linalg.norm(axis)
        if abs(axis[2]) > math.sin(math.radians(AXLE_TOLERANCE_DEG)):
            skipped.append(j.name)
            continue
        found.append((j, body, axis))
    if len(found) != 4:
        names = ", ".join(j.name for j, _, _ in found) or "none"
        raise URDFError(f"{src}: not a four-wheel base: {len(found)} wheel joints ({names}); allowed: exactly "
                        "four continuous joints hanging from the base link with horizontal axes"
                        + (f" (vertical ones skipped: {', '.join(skipped)})" if skipped else ""))
    return found


def _radius(body, m, J_axle):
    """The wheel's radius: its largest collision cylinder or sphere, else its inertial as a uniform disc."""
    shapes = [(float(g.size[0]), g.type.name) for g in body.geoms
              if g.type.name in ("mjGEOM_CYLINDER", "mjGEOM_SPHERE")]
    if shapes:
        r, kind = max(shapes)
        return r, f"collision {'cylinder' if kind == 'mjGEOM_CYLINDER' else 'sphere'}"
    if m > 0 and J_axle > 0:
        return math.sqrt(2.0 * J_axle / m), "inertial as a uniform disc, sqrt(2 I_axle / m)"
    return None, "no collision cylinder or sphere, no inertial"


def read_urdf(path) -> RobotDescription:
    """The four-Mecanum base described by the URDF at ``path``. Every problem is one :class:`URDFError` line:
    not a file, not XML, not a ``<robot>``, refused by MuJoCo's parser, not exactly four wheel joints, wheels
    not one at each corner, axles not along the base's ``y`` axis."""
    path = Path(path)
    src = str(path)
    name, spec = _load(path)
    base = _base(spec, src)
    poses = _world_poses(spec)
    Rb, pb = poses[base]

    def in_base(body_name):
        R, p = poses[body_name]
        return Rb.T @ R, Rb.T @ (p - pb)

    def parts(bodies):
        out = []
        for b in bodies:
            m, com, inertia = _inertial(b)
            if m > 0:
                R, p = in_base(b.name)
                out.append((m, p + R @ com, R @ inertia @ R.T))
        return out

    found = _wheel_joints(spec, base, poses, src)
    anchors = [in_base(body.name)[1] + in_base(body.name)[0] @ np.asarray(j.pos, float) for j, body, _ in found]
    centre = np.mean(anchors, axis=0)
    slots: dict[int, tuple] = {}
    for (j, body, axis), a in zip(found, anchors):
        front, left = a[0] > centre[0], a[1] > centre[1]
        slot = {(True, True): 0, (True, False): 1, (False, False): 2, (False, True): 3}[(front, left)]
        if slot in slots:
            raise URDFError(f"{src}: wheel joints {slots[slot][0].name} and {j.name} are both {WHEELS[slot]} of the "
                            "wheels' centre; allowed: one wheel at each corner")
        if abs(axis[1]) < math.cos(math.radians(AXLE_TOLERANCE_DEG)):
            raise URDFError(f"{src}: wheel joint {j.name}: axis {np.round(axis, 3).tolist()} in {base}'s frame; "
                            f"allowed: along {base}'s y axis (x forward, y left: the rolling direction is x)")
        slots[slot] = (j, body, axis, a)

    wheels, wheel_bodies = [], set()
    for k in range(4):
        j, body, axis, a = slots[k]
        bodies = _subtree(spec, body.name)
        wheel_bodies |= {b.name for b in bodies}
        ps = parts(bodies)
        m = sum(p[0] for p in ps)
        J_axle = _about_line(ps, a, axis)
        J_vert = _about_line(ps, a, np.array([0.0, 0.0, 1.0]))
        r, how = _radius(body, m, J_axle)
        wheels.append(Wheel(j.name, body.name, tuple(map(float, a)), tuple(map(float, axis)),
                            1 if axis[1] > 0 else -1, r, how, m, J_axle, J_vert))
    chassis = [b for b in spec.bodies[1:] if b.name not in wheel_bodies]
    massive = [b.name for b in chassis if _inertial(b)[0] > 0]
    return _describe(name, src, base, tuple(wheels), centre, parts(chassis), massive)


def _describe(name, src, base, wheels, centre, chassis_parts, chassis_links) -> RobotDescription:
    defaults, read, notes, params = {}, {}, [], {}
    default = Params()

    def take_default(field, why):
        params[field] = getattr(default, field)
        defaults[field] = f"{why}; default {getattr(default, field)!r} {PARAM_OPTIONS[field].unit}".rstrip()

    radii = [w.radius for w in wheels if w.radius is not None]
    if radii:
        params["r"] = float(np.mean(radii))
        read["r"] = "; ".join(sorted({w.radius_source for w in wheels if w.radius is not None})) + \
            " of the wheel links" + (" (the mean of the four)" if len(set(radii)) > 1 else "")
        if len(radii) < 4:
            notes.append("wheel radius read for " + ", ".join(w.joint for w in wheels if w.radius is not None)
                         + " only")
        if max(radii) - min(radii) > 1e-9 * max(radii):
            notes.append("wheel radii differ: " + ", ".join(f"{w.joint} {w.radius!r} m" for w in wheels if w.radius))
    else:
        take_default("r", "no wheel link has a collision cylinder or sphere or an inertial")
    pos = np.array([w.position for w in wheels])
    half = np.abs(pos[:, :2] - centre[:2])
    params["l_1"], params["l_2"] = float(half[:, 0].mean()), float(half[:, 1].mean())
    read["l_1"] = read["l_2"] = "the wheel joints' origins, half their spread along x and along y"
    for k, axis in ((0, "x"), (1, "y")):
        if np.ptp(half[:, k]) > 1e-9:
            notes.append(f"the wheels are not a rectangle: half spreads along {axis} "
                         + ", ".join(f"{h!r}" for h in half[:, k]) + f" m; l_{k + 1} is their mean")
    if np.hypot(*centre[:2]) > 1e-6:
        notes.append(f"{base}'s origin is {np.round(centre[:2], 6).tolist()} m off the wheels' centre in x, y: "
                     f"the twin's chassis centre is the wheels' centre; a pose logged for {base} is that far from it")

    m_1 = sum(p[0] for p in chassis_parts)
    if m_1 > 0:
        params["m_1"] = m_1
        read["m_1"] = "the inertials of " + ", ".join(chassis_links) + " (every link with a mass, the wheels' excepted)"
        J_1 = _about_line(chassis_parts, centre, np.array([0.0, 0.0, 1.0]))
        if J_1 > 0:
            params["J_1"] = J_1
            read["J_1"] = "the same inertials, about the vertical through the wheels' centre"
        else:
            defaults["J_1"] = "the chassis inertials have no inertia; J_1 derived as a plate m_1 ((2 l_1)^2 + " \
                "(2 l_2)^2) / 12"
    else:
        take_default("m_1", "no chassis link has an inertial")
        defaults["J_1"] = "no chassis inertial; J_1 derived as a plate m_1 ((2 l_1)^2 + (2 l_2)^2) / 12"
    masses = [w.mass for w in wheels]
    if min(masses) > 0:
        params["m_2"] = float(np.mean(masses))
        read["m_2"] = "the wheel links' inertials (with what hangs from them), the mean of the four"
        params["J_2"] = float(np.mean([w.axle_inertia for w in wheels]))
        read["J_2"] = "the same, about each wheel's axle"
        params["J_3"] = float(np.mean([w.vertical_inertia for w in wheels]))
        read["J_3"] = "the same, about the vertical through each wheel's centre"
        if np.ptp(masses) > 1e-9 * max(masses):
            notes.append("wheel masses differ: " + ", ".join(f"{w.joint} {w.mass!r} kg" for w in wheels))
    else:
        why = "no inertial on " + ", ".join(w.link for w in wheels if w.mass <= 0)
        take_default("m_2", why)
        defaults["J_2"] = f"{why}; J_2 derived as a disc m_2 r^2 / 2"
        take_default("J_3", why)
    return RobotDescription(name, src, base, wheels, params, read, defaults, tuple(notes), tuple(chassis_links))


# --- writing ------------------------------------------------------------------------------------------
def params_text(desc: RobotDescription, table: str = "params") -> str:
    """The ``[params]`` (or ``[plant_params]``) table, with comments saying where each value came from."""
    lines = [f"# mecanum-twin robot: read from {desc.source} (robot {desc.name!r}, base link {desc.base!r}) with "
             "MuJoCo's URDF parser", "# wheels, as eq. (4)'s rows (base frame: x forward, y left):"]
    for k, w in enumerate(desc.wheels):
        x, y, _ = w.position
        lines.append(f"#   {k + 1} {WHEELS[k]}: joint {w.joint} at x = {x!r}, y = {y!r} m, axis "
                     f"{'+y' if w.sign > 0 else '-y (mirrored: sign -1)'}")
    lines += [f"# note: {n}" for n in desc.notes]
    lines += [f"# not read: {k}: {why}" for k, why in desc.defaults.items()]
    lines.append(f"# not in a URDF: {', '.join(NOT_IN_URDF)} (motors and gears): Table 1's values apply unless set")
    lines.append(f"[{table}]")
    for k in READ:
        if k in desc.params:
            how = desc.read.get(k) or "not read: default"
            lines.append(f"{k} = {toml_value(desc.params[k])}    # [{PARAM_OPTIONS[k].unit}] {how}")
    return "\n".join(lines) + "\n"


def write_robot(desc: RobotDescription, out, table: str = "params") -> None:
    """Write ``out``, the parameters table (:func:`params_text`), atomically."""
    atomic_write(out, params_text(desc, table))


def topic_map_fields(desc: RobotDescription) -> dict:
    """The arguments of :func:`mecanum_twin.logs.bag.topic_map_skeleton` for this robot: its wheel joints in
    eq. (4)'s order, their signs, its name and the geometry ``r, l_1, l_2`` its twist maps through."""
    return {"joints": [w.joint for w in desc.wheels], "signs": [w.sign for w in desc.wheels], "robot": desc.name,
            "source": f"the wheel joints of {desc.source}",
            "geometry": {k: desc.params[k] for k in ("r", "l_1", "l_2")}}
