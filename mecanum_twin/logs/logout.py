"""A run of the loop as a robot log (``mecanum-twin run ... --log-out LOG.csv``, docs/logs.md "Logs the twin
writes"): what a robot running the scenario would have logged.

* ``t``, ``U1``..``U4``: the control grid and the voltages applied (after the supply clip), held over
  ``[t_k, t_k+1)``; ``voltage_source = "measured"``: in the twin the applied voltage is the terminal voltage;
* ``x, y, theta``: the pose the observer and the controller saw (the ``y`` series: ``[sensing]``'s noise,
  quantization, sample-and-hold and delay applied);
* ``w1``..``w4``, ``phi1``..``phi4``: the wheel encoders of ``[sensing]`` (:func:`mecanum_twin.blocks.sensing.
  encoder_readings`) from the plant's wheel speeds;
* ``payload_mass``: the plant's payload per row, when the scenario has payload events;
* a speed-driven run (``[drive] kind = "speed"``) writes instead of the voltages what a ros2_control robot logs:
  the wheel-speed setpoints ``w_cmd1``..``w_cmd4`` and the twist command ``vx_cmd, vy_cmd, wz_cmd`` (robot
  frame), held like ``U`` (its drivers' voltages change within a control period and no such robot exposes them);
* metadata: the scenario's provenance (:func:`.run.provenance`, which replay reads to apply the disturbance
  and the events), ``pose_convention = "paper"``, and ``status``: a diverged or interrupted run is written
  with the rows it computed, marked so.
"""
from __future__ import annotations

import numpy as np

from mecanum_twin.sim.loop import events_by_step
from mecanum_twin.sim.scenario import scenario_dict
from mecanum_twin.blocks.sensing import encoder_readings
from mecanum_twin.io.logfile import MAX_VOLTAGE_V, Log, LogError, write_log
from mecanum_twin.logs.run import provenance


def payload_rows(sc, n: int) -> np.ndarray | None:
    """The plant's payload mass [kg] over rows ``0 .. n-1`` (an event acts from the step the loop applies it
    at, :func:`mecanum_twin.sim.loop.events_by_step`), or None when the scenario has no payload event."""
    if not sc.events:
        return None
    mass = np.full(n, float(sc.plant_params.payload_mass))
    for k, (m, _) in sorted(events_by_step([sc], sc.control_period).items()):
        mass[k:] = m[0]
    return mass


def _finite_rows(result) -> int:
    """Rows before the first one whose voltages are not a log's (non-finite or above :data:`MAX_VOLTAGE_V`:
    a diverged run's last row)."""
    bad = np.flatnonzero(~np.all(np.isfinite(result.U) & (np.abs(result.U) <= MAX_VOLTAGE_V), axis=1))
    return int(bad[0]) if bad.size else len(result.U)


def result_log(result) -> Log:
    """The log of a kept run's :class:`~mecanum_twin.sim.results.Result` (module doc). Rows from the first whose
    voltages a log cannot hold (not finite, or above :data:`MAX_VOLTAGE_V`: a diverging run) on are left out,
    and the notes say so; fewer than two rows left is a :class:`LogError`."""
    sc = result.scenario
    n = _finite_rows(result)
    if n < 2:
        raise LogError(f"log: the run has {n} row{'s' * (n != 1)} with voltages a log holds (finite, |U| <= "
                       f"{MAX_VOLTAGE_V:g} V); allowed: at least 2 rows")

    def rows(a):                      # an optional column: inf (a diverging state) is not sampled
        a = np.asarray(a, float)[:n]
        return np.where(np.isfinite(a), a, np.nan)
    phi, w = encoder_readings(sc.sensing, sc.control_period, np.asarray(result.wheel_speed, float)[:n], sc.seed)
    meta = provenance(scenario_dict(sc))
    meta["pose_convention"] = "paper"
    meta["status"] = result.status
    speed = result.w_cmd is not None
    applied = "the wheel-speed setpoints and twist commands" if speed else "the applied U"
    meta["notes"] = (f"from the twin's run (mecanum-twin run --log-out): the pose the controller saw, {applied}, "
                     "the [sensing] encoders" + ("" if result.complete else f"; {result.message}"))
    if n < len(result.t):
        meta["notes"] += (f"; the rows from t = {float(result.t[n]):.6g} s on are left out: voltages not finite or "
                          f"above {MAX_VOLTAGE_V:g} V")
    payload = payload_rows(sc, n)
    held = (dict(w_cmd=np.asarray(result.w_cmd, float)[:n], twist_cmd=np.asarray(result.twist_cmd, float)[:n])
            if speed else dict(U=np.asarray(result.U, float)[:n]))
    return Log(np.asarray(result.t, float)[:n], w=rows(w), phi=rows(phi), pose=rows(result.y), payload_mass=payload,
               metadata=meta, **held)


def write_result_log(path, result) -> Log:
    """Write :func:`result_log` atomically at ``path`` (``OSError`` when it cannot be written)."""
    log = result_log(result)
    write_log(path, log)
    return log
