"""The twin's plant options, declared without importing MuJoCo (the scenario validator reads them)."""
from ...blocks import Option

MUJOCO_OPTIONS = {
    "integrator": Option("choice", None, "MuJoCo integrator (default: the documented model's)",
                         choices=("discrete", "implicitfast", "implicit", "Euler", "RK4")),
    "impratio": Option("number", None, "frictional-to-normal constraint impedance ratio", lo=0.0, lo_open=True),
    "noslip_iterations": Option("int", None, "noslip solver iterations", lo=0),
    "iterations": Option("int", None, "main solver iterations", lo=1),
    "rollers": Option("int", None, "rollers per wheel", lo=3),
}
