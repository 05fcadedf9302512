"""A log's commands as wheel-speed setpoints (docs/logs.md, "Commands"): a body twist mapped through eq. (4)'s
``E``, and the rule that a log holding both command groups holds them in agreement."""
from __future__ import annotations

import numpy as np

from mecanum_twin.io.logfile import Log, LogError
from mecanum_twin.model.params import E_matrix, Params

# |E v - w_cmd| <= ATOL + RTOL |w_cmd| per row and wheel: a twist and setpoints logged by one controller agree
# to far better (float32 messages, one sample of lag between topics at moderate accelerations)
COMMAND_ATOL_RAD_S = 0.05
COMMAND_RTOL = 0.05


def command_geometry(log: Log) -> tuple[Params, str]:
    """The ``Params`` whose ``r``, ``l_1``, ``l_2`` map the log's twist (eq. 4's ``E``): the log's metadata
    ``params`` where given (checked as a scenario's ``[params]``), else Table 1's; and which it was."""
    from mecanum_twin.sim.scenario import parse_params   # noqa: PLC0415  (the scenario's [params] check)

    if "params" not in log.metadata:
        return Params(), "Params() defaults"
    return parse_params("log metadata", "params", dict(log.metadata["params"]), Params()), "the log's params"


def twist_setpoints(p: Params, twist: np.ndarray) -> np.ndarray:
    """Eq. (4): the wheel speeds ``omega = E (v_x, v_y, omega_z)`` [rad/s] of a robot-frame twist, (..., 4)."""
    return np.asarray(twist, float) @ E_matrix(p).T


def wheel_setpoints(log: Log, p: Params | None = None) -> np.ndarray | None:
    """The log's wheel-speed setpoints (N, 4) [rad/s]: ``w_cmd`` where given, else its twist through ``E``
    (:func:`twist_setpoints`, geometry ``p`` or :func:`command_geometry`), else None."""
    if log.w_cmd is not None:
        return log.w_cmd
    if log.twist_cmd is None:
        return None
    return twist_setpoints(command_geometry(log)[0] if p is None else p, log.twist_cmd)


def check_commands(src: str, log: Log) -> None:
    """One line (:class:`LogError`) where the log holds both command groups and they disagree: the twist
    mapped through ``E`` (:func:`command_geometry`) differs from ``w_cmd`` by more than
    ``COMMAND_ATOL_RAD_S + COMMAND_RTOL |w_cmd|`` in some row and wheel."""
    if log.w_cmd is None or log.twist_cmd is None:
        return
    p, where = command_geometry(log)
    e = np.abs(twist_setpoints(p, log.twist_cmd) - log.w_cmd)
    bad = e > COMMAND_ATOL_RAD_S + COMMAND_RTOL * np.abs(log.w_cmd)
    if bad.any():
        k, j = (int(x) for x in np.argwhere(bad)[0])
        raise LogError(f"{src}: row {k} (t = {log.t[k]:g} s): the twist vx_cmd, vy_cmd, wz_cmd mapped through eq. "
                       f"(4)'s E (r = {p.r:g} m, l_1 + l_2 = {p.l_1 + p.l_2:g} m, from {where}) gives wheel {j + 1} "
                       f"{float(log.twist_cmd[k] @ E_matrix(p)[j]):.6g} rad/s against w_cmd{j + 1} = "
                       f"{float(log.w_cmd[k, j]):.6g}; allowed: within {COMMAND_ATOL_RAD_S:g} rad/s + "
                       f"{COMMAND_RTOL:g} |w_cmd| (give the robot's r, l_1, l_2 in the metadata's params, or "
                       "leave one group out)")
