"""Run outputs: ``metrics.json``, ``timeseries.csv`` (docs/outputs.md) and the compare table.

The files themselves (atomic writes, JSON, CSV cells at full precision) are :mod:`mecanum_twin.io.files`.
"""
from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from mecanum_twin.io.files import atomic_write, csv_text, dumps_json, float_table_csv, number_cell
from mecanum_twin.sim.scenario import scenario_dict
from mecanum_twin.sim.series import csv_columns

# Metrics that depend on the machine, not on the run (left out when comparing runs for determinism).
TIMING_KEYS = ("wall_time_s", "realtime_factor")


# ------------------------------------------------------------------ one run
def metrics_record(result) -> dict:
    """What metrics.json holds: the run's metrics, its message, and the scenario summary."""
    rec = dict(result.metrics)
    rec.setdefault("complete", result.complete)
    rec["status"] = result.status          # complete, diverged or interrupted (Result.status)
    rec["message"] = result.message
    if result.scenario is not None:
        rec["scenario"] = scenario_dict(result.scenario)
    return rec


def timeseries_columns(result) -> list[tuple[str, np.ndarray]]:
    """The CSV's columns in order (:func:`mecanum_twin.sim.series.csv_columns`, from the series declaration)."""
    return csv_columns(result)


def timeseries_csv(result) -> str:
    cols = timeseries_columns(result)
    return float_table_csv([name for name, _ in cols], np.column_stack([c for _, c in cols]))


def write_run(result, out_dir: str | os.PathLike) -> dict[str, Path]:
    """Write ``metrics.json`` and ``timeseries.csv`` of one run into ``out_dir`` (created if needed).

    Returns the paths written. An incomplete (diverged or interrupted) run is written too, with
    ``"complete": false``.
    """
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    paths = {"metrics": out / "metrics.json", "timeseries": out / "timeseries.csv"}
    atomic_write(paths["timeseries"], timeseries_csv(result))
    atomic_write(paths["metrics"], dumps_json(metrics_record(result)))
    return paths


# ------------------------------------------------------------------ several runs
_AXES = ("x", "y", "theta")


def summary_row(result) -> dict:
    """A flat record of one run's headline figures (compare.csv row)."""
    m = result.metrics
    row = {"method": result.method, "plant": result.plant, "complete": bool(result.complete)}
    for i, ax in enumerate(_AXES):
        row[f"rms_{ax}"] = m["rms_error"][i]
    for i, ax in enumerate(_AXES):
        row[f"max_last10_{ax}"] = m["max_error_last_10s"][i]
    for key in ("settling_time_s", "response_time_s", "peak_voltage_V", "control_effort_Vs",
                "chattering_index_V", "sim_time_s", "wall_time_s", "realtime_factor"):
        row[key] = m.get(key, float("nan"))
    row["message"] = result.message
    return row


def compare_csv(results) -> str:
    rows = [summary_row(r) for r in results]
    if not rows:
        return ""
    keys = list(rows[0])
    return csv_text(keys, ([r[k] for k in keys] for r in rows))


def format_table(results) -> str:
    """An aligned text table of several runs: RMS and last-10 s max error per axis, settling, peak voltage,
    real-time factor, status. Errors in m (x, y) and rad (theta); "-" where undefined (never settled)."""
    head = ["method", "plant", "rms x", "rms y", "rms th", "max10 x", "max10 y", "max10 th",
            "settle s", "peak V", "RTF", "status"]
    rows = []
    for r in results:
        m = r.metrics
        rows.append([r.method, r.plant, *(number_cell(v) for v in m["rms_error"]),
                     *(number_cell(v) for v in m["max_error_last_10s"]), number_cell(m["settling_time_s"]),
                     number_cell(m["peak_voltage_V"], ".4g"), number_cell(m["realtime_factor"], ".3g"),
                     "complete" if r.complete else r.status.upper()])
    widths = [max(len(str(x)) for x in col) for col in zip(head, *rows)]
    left = {0, 1, len(head) - 1}   # text columns left-aligned, numbers right-aligned

    def line(cells):
        return "  ".join(str(c).ljust(w) if i in left else str(c).rjust(w)
                         for i, (c, w) in enumerate(zip(cells, widths))).rstrip()

    out = [line(head), line(["-" * w for w in widths])] + [line(r) for r in rows]
    out.append("errors: x, y in m, theta in rad; max10 = max |error| over the last 10 s; "
               "RTF = simulated s per wall s")
    return "\n".join(out)
