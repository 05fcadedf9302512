"""What the twin's ``actuator = "dcmotor"`` option (MuJoCo's own ``<dcmotor>``) changes against the default
``<general>`` actuator that carries eq. (2)'s motor law exactly (docs/twin.md, "Effects").

(1) a lifted wheel's 6 V step response (63 % time constant, steady speed) and the robot's on the floor (x and
yaw), for ``general`` (default fidelity and ``fast``) and ``dcmotor``, beside eq. (2)'s figures, and (2) a
closed-loop circle's tracking error (RSTSM-HGO, ``seconds`` long) on each. ``<dcmotor>`` has one constant
``K = sqrt(k_a k_b)`` where Table 1 has ``k_a = 0.013 != k_b = 0.0133``: its torque per volt is ``K / R_a``
(+1.1 %) and its back-EMF damping ``K^2 / R_a`` (+2.3 %).
"""
from __future__ import annotations

import math

import numpy as np

from benchmarks.timer import best_of
from mecanum_twin.model.disturbances import NoDisturbance
from mecanum_twin.model.kinematics import world_to_robot
from mecanum_twin.model.params import E_matrix, ModelCoeffs, Params
from mecanum_twin.plants.mujoco.model import step_time_constant
from mecanum_twin.plants.mujoco.plant import MujocoPlant
from mecanum_twin.sim.scenario import load_scenario
from mecanum_twin.sim.simulate import simulate

P = Params()
SETTINGS = (("general", {}), ("general fast", {"fidelity": "fast"}), ("dcmotor", {"actuator": "dcmotor"}))
START = [0.0, 0.0, math.pi / 2]
QUICK = {"seconds": 2.0}


def responses(opts: dict, U, steps: int, lifted: bool, h: float = 1e-3):
    """Wheel 1 speed and robot-frame velocity every physics step from rest under constant ``U`` (4,)."""
    pl = MujocoPlant(P, NoDisturbance(), lifted=lifted, **opts)
    pl.reset(START, [0, 0, 0])
    w, v = [], []
    for k in range(steps):
        pl.step(np.asarray(U, float)[None], k * h, h)
        w.append(pl.info().wheel_speed[0, 0])
        v.append(world_to_robot(pl.measure()[:, 2], pl.info().q_v)[0])
    return np.array(w), np.array(v)


def run(rep, seconds: float = 10.0) -> int:
    K = math.sqrt(P.k_a * P.k_b)
    d_gen, d_dc = P.r_e**2 * (P.k_a * P.k_b / P.R_a + P.k_v), P.r_e**2 * (K * K / P.R_a + P.k_v)
    J_w = P.wheel_inertia
    rep.line("1. step responses (6 V on every wheel; h = 1 ms)")
    rep.line(f"   eq. (2) lifted wheel: tau = {1e3 * J_w / d_gen:.3f} ms, speed = {6 * P.motor_gain / d_gen:.4f} rad/s "
             f"(with K = sqrt(k_a k_b): {1e3 * J_w / d_dc:.3f} ms, {6 * P.r_e * K / P.R_a / d_dc:.4f} rad/s)")
    lam = ModelCoeffs.of(P).lam[0]
    rep.line(f"   eq. (2) on the floor: tau_x = {1e3 / lam[0]:.2f} ms, tau_yaw = {1e3 / lam[2]:.2f} ms")
    Ux = 6.0 * np.sign(np.array([1.0, 0, 0]) @ E_matrix(P).T)
    Uw = 6.0 * np.sign(np.array([0, 0, 1.0]) @ E_matrix(P).T)
    for name, opts in SETTINGS:
        w, _ = responses(opts, np.full(4, 6.0), 40, lifted=True)
        _, vx = responses(opts, Ux, 200, lifted=False)
        _, vw = responses(opts, Uw, 200, lifted=False)
        rep.line(f"   {name:13s} lifted wheel: tau = {1e3 * step_time_constant(1e-3, w):.3f} ms, speed = "
                 f"{w[-1]:.4f} rad/s | floor x: tau = {1e3 * step_time_constant(1e-3, vx[:, 0]):.2f} ms, v = "
                 f"{vx[-1, 0]:.5f} m/s | yaw: tau = {1e3 * step_time_constant(1e-3, vw[:, 2]):.2f} ms, w = "
                 f"{vw[-1, 2]:.5f} rad/s")
    rep.line(f"2. closed loop: circle, rstsm-hgo, {seconds:g} s on the twin")
    for name, opts in SETTINGS:
        sc = load_scenario("circle", ["plant=mujoco", f"duration={seconds}"])
        b = best_of(lambda: simulate(sc, **opts), 1)
        m = b.value.metrics
        rep.line(f"   {name:13s} rms error x, y, theta = {', '.join(f'{e:.5f}' for e in m['rms_error'])}; "
                 f"last 10 s position rms = {m['rms_position_error_last_10s']:.5f} m; "
                 f"peak |U| = {m['peak_voltage_V']:.2f} V; wall {b.s:.1f} s")
    return 0
