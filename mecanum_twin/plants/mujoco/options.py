"""The twin's plant options, declared without importing MuJoCo (the scenario validator reads them)."""
from mecanum_twin.blocks.base import Option

MUJOCO_MAX_STEP = 1e-3   # [s] the twin's physics step at most (contact and motor stiffness)

MUJOCO_OPTIONS = {
    "fidelity": Option("choice", "default", "motor damping integration: 'default' (within 2 % of eq. (2)'s time "
                       "constants at 1 ms) or 'fast' (backward Euler, +25 % / +47 %; docs/twin.md)",
                       choices=("default", "fast")),
    "integrator": Option("choice", None, "MuJoCo integrator (default: the documented model's)",
                         choices=("discrete", "implicitfast", "implicit", "Euler", "RK4")),
    "impratio": Option("number", None, "frictional-to-normal constraint impedance ratio", lo=0.0, lo_open=True),
    "noslip_iterations": Option("int", None, "noslip solver iterations", lo=0),
    "iterations": Option("int", None, "main solver iterations", lo=1),
    "rollers": Option("int", None, "rollers per wheel", lo=3),
    "actuator": Option("choice", "general", "motor model: 'general' (eq. (2)'s motor law, k_a != k_b exact) or "
                       "'dcmotor' (MuJoCo's <dcmotor>, one constant sqrt(k_a k_b); docs/twin.md)",
                       choices=("general", "dcmotor")),
    "lifted": Option("bool", False, "the robot on a stand: wheels in the air (contacts and gravity off)"),
}
