"""A run the twin already made, as a log: ``timeseries.csv`` and ``metrics.json`` of a run directory
(docs/outputs.md) into a :class:`~mecanum_twin.io.logfile.Log`, with the scenario's provenance in the
metadata. The pose is the plant's, before measurement noise, and ``U`` the voltages applied (after the
supply clip): a noiseless log, for the round trip of a twin run through replay. (``run --log-out`` writes
the log with the scenario's sensing applied instead: :mod:`.logout`.)"""
from __future__ import annotations

import csv
import json
from pathlib import Path

import numpy as np

from mecanum_twin.io.logfile import GROUPS, INPUTS, METADATA, REQUIRED, Log, LogError, check_values

COLUMNS = REQUIRED + INPUTS["U"] + GROUPS["w"] + GROUPS["pose"]      # what timeseries.csv gives a log


def _without_none(obj):
    """JSON's nulls dropped (TOML has none): a key with no value is the scenario's default."""
    if isinstance(obj, dict):
        return {k: _without_none(v) for k, v in obj.items() if v is not None}
    if isinstance(obj, list):
        return [_without_none(v) for v in obj if v is not None]
    return obj


def provenance(scenario: dict) -> dict:
    """Log metadata from metrics.json's ``scenario`` object: its name, file, plant, method, seed, control
    period, the plant's parameters and the raw ``[sensing]``, ``[disturbance]`` and ``events`` (which a replay
    applies)."""
    raw = scenario.get("raw", {})
    meta = {"robot": f"mecanum-twin ({scenario.get('plant')})", "voltage_source": "measured",
            "scenario": scenario.get("name"), "scenario_file": scenario.get("source"),
            "plant": scenario.get("plant"), "method": scenario.get("method"), "seed": scenario.get("seed"),
            "control_period": scenario.get("control_period"), "integration_step": scenario.get("integration_step"),
            "plant_options": raw.get("plant_options"), "params": scenario.get("plant_params"),
            "sensing": raw.get("sensing"), "disturbance": raw.get("disturbance"), "events": raw.get("events")}
    return {k: _without_none(v) for k, v in meta.items() if v is not None}


def run_to_log(run_dir) -> Log:
    """The log of the run in ``run_dir`` (its ``timeseries.csv``, and ``metrics.json`` when present)."""
    run_dir = Path(run_dir)
    ts = run_dir / "timeseries.csv"
    try:
        with ts.open(newline="") as fh:
            header = [h.strip() for h in next(csv.reader(fh), [])]
        table = np.loadtxt(ts, delimiter=",", skiprows=1, ndmin=2, comments=None)
    except FileNotFoundError:
        raise LogError(f"{ts}: not found; allowed: a run directory (mecanum-twin run --out DIR)") from None
    except (OSError, ValueError) as exc:
        raise LogError(f"{ts}: cannot read: {exc}".splitlines()[0]) from None
    missing = [c for c in COLUMNS if c not in header]
    if missing:
        raise LogError(f"{ts}: no column {', '.join(missing)}; required: {', '.join(COLUMNS)} (a run's timeseries)")
    cols = {c: table[:, header.index(c)] for c in COLUMNS}
    check_values(str(ts), cols, lambda k: f"line {k + 2}")
    meta = {}
    metrics = run_dir / "metrics.json"
    if metrics.exists():
        try:
            record = json.loads(metrics.read_text())
            meta = provenance(record.get("scenario", {}))
        except (OSError, ValueError) as exc:
            raise LogError(f"{metrics}: cannot read: {exc}".splitlines()[0]) from None
        if record.get("status") in METADATA["status"].choices:     # complete, diverged or interrupted
            meta["status"] = record["status"]
    meta["notes"] = f"from the twin's run {run_dir}: the plant's pose before measurement noise, the applied U"

    def stack(names):
        return np.column_stack([cols[c] for c in names])
    return Log(cols["t"], stack(INPUTS["U"]), w=stack(GROUPS["w"]), pose=stack(GROUPS["pose"]), metadata=meta)
