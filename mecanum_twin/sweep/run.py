"""Run a sweep: expand it, skip what is on disk (``resume``), spread the batches over a backend, write files.

Every finished batch goes to its own part file at once (atomically), so an interrupted or crashed sweep keeps
every finished run; ``runs.csv``, ``summary.csv`` and ``sweep.json`` are (re)written from the part files when
the sweep ends, however it ends.
"""
from __future__ import annotations

import datetime
import json
import os
import time
from contextlib import closing
from dataclasses import dataclass, field
from pathlib import Path

from .. import files as run_outputs
from ..progress import ProgressBar
from . import outputs as so
from ..errors import check_count, make_out_dir, require_plant
from ..runner import RAY_MAX_RETRIES, BatchLost, Runner, check_backend
from .backends import sweep_job
from .expand import Plan, cost_order, expand
from .spec import Sweep, SweepError, load_sweep


@dataclass
class SweepOutcome:
    plan: Plan
    records: dict[int, dict]            # run id -> record (every run on disk, this session's and earlier ones)
    summary: list[dict]
    status: str                         # complete | incomplete (batches lost) | interrupted
    out: Path
    ran: int = 0                        # runs run by this call
    wall_s: float = 0.0
    lost: list[tuple[int, str]] = field(default_factory=list)

    @property
    def failed(self) -> list[dict]:
        return [r for r in self.records.values() if r["status"] != "complete"]


class _Bar:
    """The progress bar with runs per second in its label (ProgressBar adds the time left)."""

    def __init__(self, name: str, total_todo: int, done_before: int, total: int):
        self.bar = ProgressBar(f"sweep {name}", delay=0.5)
        self.todo, self.before, self.total = total_todo, done_before, total
        self.t0 = time.monotonic()

    def __call__(self, ran: int) -> None:
        rate = ran / max(time.monotonic() - self.t0, 1e-9)
        self.bar.label = f"sweep: {self.before + ran}/{self.total} runs, {rate:.3g} runs/s"
        self.bar(ran, self.todo)

    def close(self) -> None:
        self.bar.close()


def run_sweep(sweep: Sweep | str | Path, out: str | Path, *, backend: str = "local", jobs: int | None = None,
              address: str | None = None, resume: bool = False, batch_size: int | None = None,
              progress: bool = False, on_batch=None, ray_retries: int = RAY_MAX_RETRIES) -> SweepOutcome:
    """Run ``sweep`` (a :class:`Sweep`, a file or a shipped name) into ``out``.

    ``on_batch(batch, runs_done_this_call)`` is called after each batch is on disk (a test stops a sweep
    there). Raises :class:`SweepError`, ``BackendError`` or :class:`~mecanum_twin.errors.UsageError` (a bad
    ``jobs``, ``batch_size`` or backend) on bad input, before anything runs; re-raises
    ``KeyboardInterrupt`` after writing the files of what finished."""
    check_backend(backend, address)
    for option, n in (("--jobs", jobs), ("--batch-size", batch_size)):
        if n is not None:
            check_count(option, n)
    if not isinstance(sweep, Sweep):
        sweep = load_sweep(sweep)
    if batch_size is not None:
        sweep.batch_size = batch_size
    plan = expand(sweep)
    if "mujoco" in sweep.plants:
        require_plant("mujoco", f"{sweep.source}: plants")
    out = make_out_dir(out)
    state_path = out / "sweep.json"
    prev = None
    if resume:
        try:
            prev = json.loads(state_path.read_text(encoding="utf-8"))
        except (OSError, ValueError):
            raise SweepError(f"--resume: {out} holds no sweep to resume (no readable sweep.json)") from None
        if prev.get("fingerprint") != plan.fingerprint:
            raise SweepError(f"--resume: {out} holds another sweep (the sweep file, its base scenario or the "
                             "batch size changed); run without --resume to start afresh")
    (out / so.PARTS).mkdir(exist_ok=True)

    if resume:
        records, done, _ = so.read_parts(out, plan.fingerprint)
    else:
        records, done = {}, set()
    todo = [b for b in cost_order(plan) if b not in done]
    jobs = (os.cpu_count() or 1) if jobs is None else jobs
    if backend != "ray":
        jobs = min(jobs, max(len(todo), 1))
    runner = Runner(jobs, backend, address, ray_retries)     # fails here if Ray is missing or --jobs is bad
    try:
        if not resume:
            so.clear_parts(out)
        workers = runner.workers
        meta = {"sweep": {"name": sweep.name, "file": sweep.source, "base": str(sweep.base_path),
                          "description": sweep.description, "text": sweep.text},
                "fingerprint": plan.fingerprint, "runs": len(plan.runs), "batches": len(plan.batches),
                "points": len(plan.points), "batch_size": sweep.batch_size or "auto",
                "sessions": (prev or {}).get("sessions", []) if resume else [],
                "versions": so.versions(), "machine": so.machine()}
        this = {"started": datetime.datetime.now().isoformat(timespec="seconds"), "backend": backend,
                "workers": workers, "address": address, "resumed_with": len(records)}
        meta["sessions"].append(this)
        meta["status"] = "running"
        run_outputs.atomic_write(state_path, run_outputs.dumps_json(meta))

        payloads = [(b, [(rid, plan.runs[rid].raw) for rid in plan.batches[b]]) for b in todo]
        stream = runner.run(sweep_job(plan.source), payloads)
        bar = _Bar(sweep.name, sum(len(p[1]) for p in payloads), len(records), len(plan.runs)) if progress else None
        lost: list[tuple[int, str]] = []
        ran, status, t0 = 0, "interrupted", time.perf_counter()
        try:
            with closing(stream):
                for b, out_b in stream:
                    if isinstance(out_b, BatchLost):
                        lost.append((b, out_b.why))
                        continue
                    if out_b.interrupted:     # Ctrl-C reached its loop: not a result, its runs stay missing
                        continue
                    recs = out_b.rows
                    so.write_part(out, plan.fingerprint, b, recs)
                    records.update({r["run"]: r for r in recs})
                    ran += len(recs)
                    if bar is not None:
                        bar(ran)
                    if on_batch is not None:
                        on_batch(b, ran)
            status = "complete" if not lost else "incomplete"
        finally:
            if bar is not None:
                bar.close()
            wall = time.perf_counter() - t0
            summary = so.summary_rows(plan, records)
            this.update(runs_run=ran, wall_s=wall, runs_per_s=ran / wall if wall > 0 else None)
            meta.update(status=status, runs_done=len(records),
                        runs_failed=sum(r["status"] != "complete" for r in records.values()),
                        batches_lost=[{"batch": b, "why": w} for b, w in lost])
            run_outputs.atomic_write(out / "runs.csv", so.runs_csv(plan, records))
            run_outputs.atomic_write(out / "summary.csv", so.summary_csv(summary))
            meta["findings"] = so.sweep_findings(plan, records, meta)
            run_outputs.atomic_write(out / "findings.md", so.findings_markdown(meta["findings"]))
            run_outputs.atomic_write(state_path, run_outputs.dumps_json(meta))
    finally:
        runner.close()
    return SweepOutcome(plan, records, summary, status, out, ran, wall, lost)
