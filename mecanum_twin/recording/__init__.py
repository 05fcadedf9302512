"""Rerun recordings of runs: the time-series panels beside a 3-D view of the robot, on one timeline in
simulation seconds, with a saved default layout and the scenario, parameters and metrics as text.

One recording (application id ``mecanum-twin``) holds one or more runs, each under its own label::

    /runs/<label>/scene/...   3-D: robot (chassis + spinning wheels), estimate (observer ghost), trail,
                              reference (static path), target (q_d), cmd_velocity (arrow)
    /runs/<label>/plots/...   time series: position_error, error, tau, voltage, voltage_limit, wheel_speed,
                              s, c_hat, observer_position, observer_velocity, slip
    /runs/<label>/info        markdown: scenario, method, parameters, metrics
    /about                    markdown: what each panel shows, which colour is which run

Modules: ``geometry`` (the robot from the twin's compiled model), ``panels`` (the quantities plotted),
``logger`` (one run, in columns), ``layout`` (the blueprint), ``write`` (finished runs), ``live`` (a run
streamed while it goes), ``sinks`` (file, viewer). docs/recording.md.
"""
from __future__ import annotations

from mecanum_twin.recording.geometry import RobotGeometry, WheelGeometry, robot_geometry
from mecanum_twin.recording.layout import blueprint
from mecanum_twin.recording.live import LiveRecorder
from mecanum_twin.recording.logger import ARROW_SECONDS, TIMELINE, RunLogger, RunSpec, run_markdown
from mecanum_twin.recording.panels import QUANTITIES, result_log
from mecanum_twin.recording.sinks import APP_ID, has_display, view
from mecanum_twin.recording.write import write_recording

__all__ = ["APP_ID", "ARROW_SECONDS", "QUANTITIES", "TIMELINE", "LiveRecorder", "RobotGeometry", "RunLogger",
           "RunSpec", "WheelGeometry", "blueprint", "has_display", "result_log", "robot_geometry", "run_markdown",
           "view", "write_recording"]
