"""The kinematic replay as ``mecanum-twin replay LOG --kinematic`` runs it (docs/logs.md, "Kinematic replay"): each
plant's prediction (:func:`mecanum_twin.logs.kinematic.replay_ideal`, :func:`mecanum_twin.logs.kinematic_twin.
replay_twin`), compared with the log's pose, and the files it writes: ``kinematic.json`` (the errors per plant and
segment, the odometry used) and ``kinematic.csv`` (t, the logged pose, each plant's)."""
from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np

from mecanum_twin.io.files import atomic_write, float_table_csv, write_json
from mecanum_twin.io.logfile import Log
from mecanum_twin.logs.kinematic import Odometry, pose_errors, replay_ideal


def kinematic_replay(log: Log, odo: Odometry, plants: Sequence[str], **twin) -> dict:
    """The kinematic replay on each of ``plants`` (``"ideal"``, ``"mujoco"``: :func:`.kinematic_twin.replay_twin`
    with ``twin``'s options): plant -> ``{"pose": (N, 3), "errors": pose_errors}``."""
    out = {}
    for name in plants:
        if name == "ideal":
            pose = replay_ideal(log, odo)[0]
        else:
            from mecanum_twin.logs.kinematic_twin import replay_twin   # mujoco: only when asked for
            pose = replay_twin(log, odo, **twin)[0]
        out[name] = {"pose": pose, "errors": pose_errors(log, pose)}
    return out


def replay_report(log: Log, odo: Odometry, done: dict, source: str) -> tuple[dict, list[str], np.ndarray]:
    """kinematic.json's content, and kinematic.csv's header and table (t, the logged pose, each plant's)."""
    report = {"replay": {"log": source, "kind": "kinematic", "rows": len(log.t), "segments": len(log.segments),
                         "wheels": "phi" if log.phi is not None else "w",
                         "odometry": {"r": odo.params.r, "l_1 + l_2": odo.params.l_1 + odo.params.l_2,
                                      **{k: (list(v) if isinstance(v, tuple) else v)
                                         for k, v in odo.factors().items()}}},
              **{name: d["errors"] for name, d in done.items()}}
    header = ["t", "x", "y", "theta"] + [f"{name}_{c}" for name in done for c in ("x", "y", "theta")]
    table = np.column_stack([log.t, log.pose] + [d["pose"] for d in done.values()])
    return report, header, table


def write_kinematic(out: Path, log: Log, odo: Odometry, done: dict, source: str) -> tuple[dict, list[Path]]:
    """kinematic.json and kinematic.csv in ``out``: the report and the paths."""
    report, header, table = replay_report(log, odo, done, source)
    atomic_write(out / "kinematic.csv", float_table_csv(header, table))
    write_json(out / "kinematic.json", report)
    return report, [out / "kinematic.json", out / "kinematic.csv"]


def summary_lines(report: dict, plants) -> list[str]:
    """The command's lines: what was replayed, each plant's errors."""
    r = report["replay"]
    lines = [f"replayed {r['log']} kinematically: {r['rows']} rows, {r['segments']} segment(s), the wheels' "
             f"{r['wheels']} through eq. (4)'s forward kinematics from the first measured pose"]
    for name in plants:
        e = report[name]
        lines.append(f"  {name}: position error RMS {e['position_rms']:.4g} m, at the end {e['position_end']:.4g} m; "
                     f"heading RMS {e['heading_rms']:.4g} rad, at the end {e['heading_end']:.4g} rad")
    return lines
