"""Reference trajectories ``q_d(t)`` with analytic first and second derivatives. All vectorized over t.

* :class:`Circle` is eq. (25). The paper gives the eight-shaped and anti-C-shaped paths only as figures
  (Figs. 4-5); :class:`Eight` and :class:`AntiC` are smooth parametric stand-ins (docs/scenarios.md).
* :class:`Waypoints` lets users bring their own path: a C2 cubic spline (scipy) through timed poses.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from mecanum_twin.io.tomlfile import Option


@dataclass
class RefSample:
    """``q_d``, ``qdot_d`` and ``qddot_d`` at one time (or a batch: shape (..., 3))."""

    q: np.ndarray
    q_v: np.ndarray
    q_a: np.ndarray


class Reference:
    """``__call__(t) -> RefSample``, vectorized over an array of times. ``key`` identifies the path by its
    arguments, so runs on the same path share one sample in a batch (None: only the object itself).

    ``OPTIONS`` declares the constructor's keyword arguments (a scenario's ``[trajectory]`` keys of this kind):
    the scenario validator reads it."""

    name = "reference"
    key = None
    OPTIONS: dict[str, Option] = {}

    def __call__(self, t) -> RefSample:
        raise NotImplementedError


def _stack(*cols):
    return np.stack(np.broadcast_arrays(*cols), -1).astype(float)


class Circle(Reference):
    """Eq. (25): ``x_d = R sin(w t)``, ``y_d = R cos(w t)``, ``theta_d = -(w t + pi/2)``; R = 0.5 m,
    w = pi/10 rad/s (one clockwise lap in 20 s starting at (0, R)). The robot's y_c axis points at the centre."""

    name = "circle"
    OPTIONS = {
        "radius": Option("number", 0.5, "R", lo=0.0, lo_open=True, unit="m"),
        "omega": Option("number", np.pi / 10, "w (negative: the other way round)", lo=-10.0, hi=10.0, unit="rad/s"),
        "center": Option("vector", (0.0, 0.0), "centre", n=2, unit="m"),
    }

    def __init__(self, radius: float = 0.5, omega: float = np.pi / 10, center=(0.0, 0.0)):
        self.R, self.w, self.c = float(radius), float(omega), tuple(float(v) for v in center)
        self.key = ("circle", self.R, self.w, self.c)

    def __call__(self, t):
        t = np.asarray(t, float)
        R, w = self.R, self.w
        s, c = np.sin(w * t), np.cos(w * t)
        z = np.zeros_like(t)
        return RefSample(
            _stack(self.c[0] + R * s, self.c[1] + R * c, -(w * t + np.pi / 2)),
            _stack(R * w * c, -R * w * s, z - w),
            _stack(-R * w * w * s, -R * w * w * c, z),
        )


class Eight(Reference):
    """Eight-shaped path (lemniscate of Gerono): ``x_d = a sin(w t)``, ``y_d = y0 + b sin(w t) cos(w t)``; heading ``theta_d = theta0 + A_th sin(w t)`` (a smooth yaw swing, so the
    rotational axis is exercised too). Defaults: a = 0.5 m, b = 0.5 m, w = pi/10, y0 = 0.5 m (starts where
    the circle does), theta0 = -pi/2, A_th = 0.5 rad."""

    name = "eight"
    OPTIONS = {
        "a": Option("number", 0.5, "half-width along x", lo=0.0, lo_open=True, unit="m"),
        "b": Option("number", 0.5, "y amplitude scale", lo=0.0, lo_open=True, unit="m"),
        "omega": Option("number", np.pi / 10, "w", lo=-10.0, hi=10.0, unit="rad/s"),
        "y0": Option("number", 0.5, "y of the crossing point", unit="m"),
        "theta0": Option("number", -np.pi / 2, "mean heading", unit="rad"),
        "heading_amplitude": Option("number", 0.5, "heading swing A_th", unit="rad"),
    }

    def __init__(self, a: float = 0.5, b: float = 0.5, omega: float = np.pi / 10, y0: float = 0.5,
                 theta0: float = -np.pi / 2, heading_amplitude: float = 0.5):
        self.a, self.b, self.w, self.y0 = float(a), float(b), float(omega), float(y0)
        self.th0, self.A = float(theta0), float(heading_amplitude)
        self.key = ("eight", self.a, self.b, self.w, self.y0, self.th0, self.A)

    def __call__(self, t):
        t = np.asarray(t, float)
        a, b, w, A = self.a, self.b, self.w, self.A
        s1, c1 = np.sin(w * t), np.cos(w * t)
        s2, c2 = np.sin(2 * w * t), np.cos(2 * w * t)
        # y = b sin cos = (b/2) sin(2wt)
        return RefSample(
            _stack(a * s1, self.y0 + 0.5 * b * s2, self.th0 + A * s1),
            _stack(a * w * c1, b * w * c2, A * w * c1),
            _stack(-a * w * w * s1, -2 * b * w * w * s2, -A * w * w * s1),
        )


class AntiC(Reference):
    """Anti-C-shaped path: a 270-degree arc open to the left (a mirrored "C"), swept back and forth:
    ``phi(t) = Phi sin(w t)``, ``x_d = cx + R cos(phi)``, ``y_d = cy + R sin(phi)``, ``theta_d = phi - pi``
    (y_c towards the centre, as on the circle). Defaults: R = 0.5 m, Phi = 3 pi/4, w = pi/10,
    centre (0, 0)."""

    name = "anti_c"
    OPTIONS = {
        "radius": Option("number", 0.5, "arc radius R", lo=0.0, lo_open=True, unit="m"),
        "sweep": Option("number", 0.75 * np.pi, "half-sweep Phi", lo=0.0, hi=np.pi, lo_open=True, unit="rad"),
        "omega": Option("number", np.pi / 10, "w", lo=-10.0, hi=10.0, unit="rad/s"),
        "center": Option("vector", (0.0, 0.0), "arc centre", n=2, unit="m"),
    }

    def __init__(self, radius: float = 0.5, sweep: float = 0.75 * np.pi, omega: float = np.pi / 10, center=(0.0, 0.0)):
        self.R, self.Phi, self.w = float(radius), float(sweep), float(omega)
        self.c = tuple(float(v) for v in center)
        self.key = ("anti_c", self.R, self.Phi, self.w, self.c)

    def __call__(self, t):
        t = np.asarray(t, float)
        R, P, w = self.R, self.Phi, self.w
        phi = P * np.sin(w * t)
        dphi = P * w * np.cos(w * t)
        ddphi = -P * w * w * np.sin(w * t)
        s, c = np.sin(phi), np.cos(phi)
        return RefSample(
            _stack(self.c[0] + R * c, self.c[1] + R * s, phi - np.pi),
            _stack(-R * s * dphi, R * c * dphi, dphi),
            _stack(-R * (c * dphi**2 + s * ddphi), R * (-s * dphi**2 + c * ddphi), ddphi),
        )


class Waypoints(Reference):
    """User path: timed poses ``[[t, x, y, theta], ...]`` joined by a C2 cubic spline (``scipy`` CubicSpline).

    ``bc="clamped"`` (default) starts and ends at rest; ``"natural"`` or ``"not-a-knot"`` are scipy's other
    boundary conditions. Beyond the last time the reference holds the last pose.
    """

    name = "waypoints"
    OPTIONS = {
        "points": Option("rows", None, "timed poses [t, x, y, theta], t strictly increasing", n=4,
                         unit="s, m, m, rad", required=True),
        "bc": Option("choice", "clamped", "spline end conditions (scipy CubicSpline)",
                     choices=("clamped", "natural", "not-a-knot")),
    }

    def __init__(self, points, bc: str = "clamped"):
        pts = np.asarray(points, float)
        if pts.ndim != 2 or pts.shape[1] != 4 or len(pts) < 2:
            raise ValueError("waypoints need at least two rows of [t, x, y, theta]")
        if np.any(np.diff(pts[:, 0]) <= 0):
            raise ValueError("waypoint times must increase strictly")
        self.t_end = pts[-1, 0]
        from scipy.interpolate import CubicSpline   # noqa: PLC0415  (a user path only: scipy.interpolate is slow to import)

        self.spline = CubicSpline(pts[:, 0], pts[:, 1:], axis=0, bc_type=bc)
        self.key = ("waypoints", pts.tobytes(), bc)

    def __call__(self, t):
        t = np.asarray(t, float)
        tc = np.clip(t, self.spline.x[0], self.t_end)
        moving = (t <= self.t_end)[..., None]
        return RefSample(self.spline(tc), self.spline(tc, 1) * moving, self.spline(tc, 2) * moving)


REFERENCES = {"circle": Circle, "eight": Eight, "anti_c": AntiC, "waypoints": Waypoints}
