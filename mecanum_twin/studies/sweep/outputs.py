"""What a sweep writes in ``DIR/`` (docs/sweeps.md): ``runs.csv``, ``summary.csv``, ``sweep.json`` and, while it
runs, ``parts/batch-NNNNN.json`` (one per finished batch, written atomically: an interrupted sweep keeps every
finished run, and ``--resume`` reads them back).

``findings.md`` and ``sweep.json``'s ``findings`` say what the runs found (:mod:`.findings`, from runs.csv alone).

``runs.csv`` is a function of the records alone, sorted by run id, so it is the same whatever the order in
which batches finished, the number of workers or the backend; only the timing columns
(:data:`mecanum_twin.sim.outputs.TIMING_KEYS`) differ between machines and runs.
"""
from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np

from mecanum_twin.io.machine import versions as machine_versions
from mecanum_twin.sim.metrics import max_xy_error
from mecanum_twin.io.files import atomic_write, csv_cell
from mecanum_twin.sim.outputs import TIMING_KEYS

PARTS = "parts"
_AXES = ("x", "y", "theta")
_NOT_FIGURES = ("complete", "method", "plant")      # in metrics.json, but columns of their own here

# summary.csv's figures: (metrics column, label in the printed table). Accuracy: the claims' figure (larger of
# |e_x|, |e_y| over the last 10 s) and the RMS position error over the same window; effort: voltage, chattering.
SUMMARY_FIGURES = (
    ("max_xy_error", "max|e| [m]"),
    ("rms_position_error_last_10s", "rms [m]"),
    ("peak_voltage_V", "peak U [V]"),
    ("chattering_index_V", "chatter [V]"),
)
STATS = ("mean", "p95", "worst")


# ------------------------------------------------------------------ one run's record
def metric_cells(metrics: dict) -> dict:
    """A run's metrics as flat CSV cells: per-axis lists -> ``name_x``, ``name_y``, ``name_theta``; plus
    ``max_xy_error`` (:func:`mecanum_twin.sim.metrics.max_xy_error`)."""
    out: dict = {}
    if "max_error_last_10s" in metrics:
        out["max_xy_error"] = max_xy_error(metrics["max_error_last_10s"])
    for k, v in metrics.items():
        if k in _NOT_FIGURES:
            continue
        if isinstance(v, (list, tuple, np.ndarray)):
            names = _AXES if len(v) == 3 else [str(i + 1) for i in range(len(v))]
            out.update({f"{k}_{n}": _plain(x) for n, x in zip(names, v)})
        else:
            out[k] = _plain(v)
    return out


def _plain(v):
    if isinstance(v, np.generic):
        return v.item()
    return v


def record(run_id: int, status: str, reason: str, metrics: dict) -> dict:
    """What a worker returns per run (and a part file stores)."""
    return {"run": run_id, "status": status, "reason": reason, "metrics": metric_cells(metrics)}


# ------------------------------------------------------------------ part files
def part_path(out: Path, batch: int) -> Path:
    return out / PARTS / f"batch-{batch:05d}.json"


def write_part(out: Path, fingerprint: str, batch: int, records: list[dict]) -> None:
    # json with NaN/Infinity (Python reads them back): the exact floats, not the null of sweep.json
    atomic_write(part_path(out, batch), json.dumps({"fingerprint": fingerprint, "batch": batch,
                                                    "runs": records}) + "\n")


def read_parts(out: Path, fingerprint: str) -> tuple[dict[int, dict], set[int], list[Path]]:
    """The finished runs on disk: (run id -> record, finished batch indices, part files of another sweep)."""
    recs, done, foreign = {}, set(), []
    for p in sorted((out / PARTS).glob("batch-*.json")):
        try:
            data = json.loads(p.read_text(encoding="utf-8"))
        except (OSError, ValueError):
            foreign.append(p)
            continue
        if data.get("fingerprint") != fingerprint:
            foreign.append(p)
            continue
        done.add(int(data["batch"]))
        for r in data["runs"]:
            recs[int(r["run"])] = r
    return recs, done, foreign


def clear_parts(out: Path) -> None:
    for p in (out / PARTS).glob("batch-*.json"):
        p.unlink()


# ------------------------------------------------------------------ runs.csv
def _cell(v) -> str:
    if isinstance(v, (list, tuple)):
        return csv_cell(json.dumps(v))
    return csv_cell(v)


def metric_columns(records: list[dict]) -> list[str]:
    """Metric columns in first-seen order over the records (sorted by run id), timing columns last."""
    cols: dict[str, None] = {}
    for r in records:
        cols.update(dict.fromkeys(r["metrics"]))
    names = [c for c in cols if c not in TIMING_KEYS]
    return names + [c for c in TIMING_KEYS if c in cols]


def runs_table(plan, records: dict[int, dict]) -> tuple[list[str], list[list]]:
    recs = [records[i] for i in sorted(records)]
    mcols = metric_columns(recs)
    varied = plan.sweep.varied
    head = ["run", "point", "draw", "method", "plant", *varied, "seed", "status", "reason", *mcols]
    rows = []
    for rec in recs:
        run = plan.runs[rec["run"]]
        m = rec["metrics"]
        rows.append([run.id, run.point, run.draw, run.method, run.plant, *(run.values[k] for k in varied),
                     run.seed, rec["status"], rec["reason"], *(m.get(c) for c in mcols)])
    return head, rows


def runs_csv(plan, records: dict[int, dict]) -> str:
    head, rows = runs_table(plan, records)
    return "\n".join([",".join(csv_cell(h) for h in head)] + [",".join(_cell(v) for v in r) for r in rows]) + "\n"


# ------------------------------------------------------------------ summary
def _stats(xs: list[float]) -> dict:
    a = np.asarray([x for x in xs if x is not None and math.isfinite(x)], float)
    if len(a) == 0:
        return dict.fromkeys(STATS, math.nan)
    return {"mean": float(a.mean()), "p95": float(np.percentile(a, 95)), "worst": float(a.max())}


def summary_rows(plan, records: dict[int, dict]) -> list[dict]:
    """Per (plant, method, grid point): runs, failed share, and mean / p95 / worst of each summary figure over
    its complete runs (a failed run has no meaningful figure; its share is the ``failed_share`` column)."""
    cells: dict[tuple, list[dict]] = {}
    for i in sorted(records):
        run = plan.runs[i]
        cells.setdefault((run.plant, run.method, run.point), []).append(records[i])
    grid_keys = [k for ax in plan.sweep.axes for k in ax]
    out = []
    for (plant, method, point), recs in sorted(cells.items(), key=lambda kv: plan.runs[kv[1][0]["run"]].id):
        ok = [r for r in recs if r["status"] == "complete"]
        row = {"method": method, "plant": plant, "point": point,
               **{k: plan.points[point][k] for k in grid_keys},
               "runs": len(recs), "failed": len(recs) - len(ok), "failed_share": (len(recs) - len(ok)) / len(recs)}
        for fig, _ in SUMMARY_FIGURES:
            for s, v in _stats([r["metrics"].get(fig) for r in ok]).items():
                row[f"{fig}_{s}"] = v
        out.append(row)
    return out


def summary_csv(rows: list[dict]) -> str:
    if not rows:
        return ""
    keys = list(rows[0])
    return "\n".join([",".join(csv_cell(k) for k in keys)] + [",".join(_cell(r[k]) for k in keys) for r in rows]) + "\n"


def _g(v) -> str:
    if isinstance(v, float):
        return "-" if math.isnan(v) else f"{v:.3g}"
    if isinstance(v, (list, tuple)):
        return "[" + ",".join(_g(float(x)) for x in v) + "]"
    return str(v)


def format_summary(rows: list[dict], grid_keys: list[str], limit: int = 60) -> str:
    """The printed table: one line per (method, plant, grid point); at most ``limit`` lines (the file has all)."""
    head = ["method", "plant", *grid_keys, "runs", "failed"]
    for fig, label in SUMMARY_FIGURES:
        head += [f"{label} mean", "p95", "worst"] if fig == "max_xy_error" else [f"{label} mean"]
    lines = []
    for r in rows[:limit]:
        cells = [r["method"], r["plant"], *(_g(r[k]) for k in grid_keys), str(r["runs"]),
                 f"{100 * r['failed_share']:.0f} %"]
        for fig, _ in SUMMARY_FIGURES:
            cells += [_g(r[f"{fig}_{s}"]) for s in (STATS if fig == "max_xy_error" else ("mean",))]
        lines.append(cells)
    widths = [max(len(c) for c in col) for col in zip(head, *lines)]
    text = ["  ".join(c.ljust(w) if i < 2 else c.rjust(w) for i, (c, w) in enumerate(zip(cells, widths))).rstrip()
            for cells in [head, ["-" * w for w in widths], *lines]]
    if len(rows) > limit:
        text.append(f"... {len(rows) - limit} more lines in summary.csv")
    text.append("max|e| = larger of |e_x|, |e_y| over the last 10 s; rms = RMS position error over the last 10 s; "
                "statistics over the complete runs")
    return "\n".join(text)


# ------------------------------------------------------------------ sweep.json
def versions() -> dict:
    return machine_versions(("ray",))


# ------------------------------------------------------------------ findings
# (.findings imported when called: ``python -m mecanum_twin.studies.sweep.findings DIR`` must find it not yet imported)
def sweep_findings(plan, records: dict[int, dict], meta: dict | None = None) -> dict:
    """What the runs found (:func:`mecanum_twin.studies.sweep.findings.findings`), read from the text of ``runs.csv``
    so that ``python -m mecanum_twin.studies.sweep.findings DIR`` finds the same; ``meta`` is sweep.json's content.
    Its ``text`` is the one-paragraph summary the command prints."""
    from mecanum_twin.studies.sweep.findings import findings, table_from_csv

    return findings(*table_from_csv(runs_csv(plan, records)), meta)


def findings_markdown(f: dict) -> str:
    """findings.md's text for :func:`sweep_findings`'s result."""
    from mecanum_twin.studies.sweep.findings import markdown

    return markdown(f)


def incomplete_message(f: dict, where: str = "findings.md") -> str:
    """``9 of 50 pid runs diverged: see findings.md``; empty when every run completed."""
    from mecanum_twin.studies.sweep.findings import incomplete_message as message

    return message(f, where)


def read_findings(out: str | Path) -> dict:
    """The findings a finished sweep wrote into ``out/sweep.json`` (what ``mecanum-twin sweep`` prints:
    ``read_findings(out)["text"]``); computed from ``out/runs.csv`` when sweep.json has none."""
    try:
        f = json.loads((Path(out) / "sweep.json").read_text(encoding="utf-8")).get("findings")
    except (OSError, ValueError):
        f = None
    if f is None:
        from mecanum_twin.studies.sweep.findings import from_dir

        f = from_dir(out)
    return f
