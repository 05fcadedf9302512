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

from mecanum_twin.io import files as run_outputs
from mecanum_twin.io.machine import machine_info
from mecanum_twin.io.progress import ProgressBar
from mecanum_twin.studies.sweep import outputs as so
from mecanum_twin.io.errors import check_count, make_out_dir
from mecanum_twin.plants import require_plant
from mecanum_twin.sim.runner import RAY_MAX_RETRIES, Runner, TaskLost, check_backend, run_batch
from mecanum_twin.studies.sweep.recipe import sweep_recipe
from mecanum_twin.studies.sweep.expand import Plan, cost_order, expand
from mecanum_twin.studies.sweep.spec import Sweep, SweepError, load_sweep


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


@dataclass
class _Session:
    """What one call of :func:`run_sweep` carries from step to step: the plan, the records on disk, the state
    written to ``sweep.json`` (``meta``, this session's entry ``this``) and how the batches went."""
    sweep: Sweep
    plan: Plan
    out: Path
    records: dict[int, dict]
    meta: dict = field(default_factory=dict)
    this: dict = field(default_factory=dict)
    ran: int = 0
    status: str = "interrupted"         # until the stream ends without Ctrl-C
    wall: float = 0.0
    lost: list[tuple[int, str]] = field(default_factory=list)
    summary: list[dict] = field(default_factory=list)


def run_sweep(sweep: Sweep | str | Path, out: str | Path, *, backend: str = "local", jobs: int | None = None,
              address: str | None = None, resume: bool = False, batch_size: int | None = None,
              progress: bool = False, on_batch=None, ray_retries: int = RAY_MAX_RETRIES) -> SweepOutcome:
    """Run ``sweep`` (a :class:`Sweep`, a file or a shipped name) into ``out``.

    ``on_batch(batch, runs_done_this_call)`` is called after each batch is on disk (a test stops a sweep
    there). Raises :class:`SweepError`, ``BackendError`` or :class:`~mecanum_twin.io.errors.UsageError` (a bad
    ``jobs``, ``batch_size`` or backend) on bad input, before anything runs; re-raises
    ``KeyboardInterrupt`` after writing the files of what finished."""
    sweep, plan = _plan(sweep, backend, address, jobs, batch_size)
    out = make_out_dir(out)
    prev = _previous(out, plan) if resume else None
    (out / so.PARTS).mkdir(exist_ok=True)
    records, todo = _to_run(out, plan, resume)
    jobs = (os.cpu_count() or 1) if jobs is None else jobs
    if backend != "ray":
        jobs = min(jobs, max(len(todo), 1))
    runner = Runner(jobs, backend, address, ray_retries)     # fails here if Ray is missing or --jobs is bad
    try:
        if not resume:
            so.clear_parts(out)
        s = _Session(sweep, plan, out, records)
        _start(s, prev, backend, runner.workers, address)
        _run_batches(s, runner, todo, progress, on_batch)
    finally:
        runner.close()
    return SweepOutcome(plan, records, s.summary, s.status, out, s.ran, s.wall, s.lost)


def _plan(sweep, backend: str, address: str | None, jobs: int | None, batch_size: int | None) -> tuple[Sweep, Plan]:
    """Check the options, load the sweep and expand it: every bad input fails here, before anything is written."""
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
    return sweep, plan


def _previous(out: Path, plan: Plan) -> dict:
    """``--resume``: the ``sweep.json`` of the same sweep in ``out``, or a :class:`SweepError`."""
    try:
        prev = json.loads((out / "sweep.json").read_text(encoding="utf-8"))
    except (OSError, ValueError):
        raise SweepError(f"--resume: {out} holds no sweep to resume (no readable sweep.json)") from None
    if prev.get("fingerprint") != plan.fingerprint:
        raise SweepError(f"--resume: {out} holds another sweep (the sweep file, its base scenario or the "
                         "batch size changed); run without --resume to start afresh")
    return prev


def _to_run(out: Path, plan: Plan, resume: bool) -> tuple[dict[int, dict], list[int]]:
    """The records already on disk (``resume``; none otherwise) and the batches still to run, costliest first."""
    if resume:
        records, done, _ = so.read_parts(out, plan.fingerprint)
    else:
        records, done = {}, set()
    return records, [b for b in cost_order(plan) if b not in done]


def _start(s: _Session, prev: dict | None, backend: str, workers: int, address: str | None) -> None:
    """Write ``sweep.json`` as "running", with this session appended to the earlier ones (``--resume``)."""
    sweep, plan = s.sweep, s.plan
    s.meta = {"sweep": {"name": sweep.name, "file": sweep.source, "base": str(sweep.base_path),
                        "description": sweep.description, "text": sweep.text},
              "fingerprint": plan.fingerprint, "runs": len(plan.runs), "batches": len(plan.batches),
              "points": len(plan.points), "batch_size": sweep.batch_size or "auto",
              "sessions": (prev or {}).get("sessions", []),
              "versions": so.versions(), "machine": machine_info()}
    s.this = {"started": datetime.datetime.now().isoformat(timespec="seconds"), "backend": backend,
              "workers": workers, "address": address, "resumed_with": len(s.records)}
    s.meta["sessions"].append(s.this)
    s.meta["status"] = "running"
    run_outputs.atomic_write(s.out / "sweep.json", run_outputs.dumps_json(s.meta))


def _run_batches(s: _Session, runner: Runner, todo: list[int], progress: bool, on_batch) -> None:
    """Run the batches ``todo``, each written to its part file as it finishes; then, however the stream ends
    (done, batches lost, Ctrl-C, an error), write the sweep's files from what is on disk."""
    plan = s.plan
    recipe = sweep_recipe(plan.source)
    tasks = [(b, (recipe, [(rid, plan.runs[rid].raw) for rid in plan.batches[b]])) for b in todo]
    stream = runner.run(run_batch, tasks)
    bar = _Bar(s.sweep.name, sum(len(plan.batches[b]) for b in todo), len(s.records), len(plan.runs)) if progress else None
    t0 = time.perf_counter()
    try:
        with closing(stream):
            for b, out_b in stream:
                if not _keep_batch(s, b, out_b):
                    continue
                if bar is not None:
                    bar(s.ran)
                if on_batch is not None:
                    on_batch(b, s.ran)
        s.status = "complete" if not s.lost else "incomplete"
    finally:
        if bar is not None:
            bar.close()
        s.wall = time.perf_counter() - t0
        _write_files(s)


def _keep_batch(s: _Session, b: int, out_b) -> bool:
    """One batch back from the runner: its part file written and its records kept; False (nothing kept) for a
    batch lost (noted in ``s.lost``) or one that Ctrl-C stopped (not a result: its runs stay missing)."""
    if isinstance(out_b, TaskLost):
        s.lost.append((b, out_b.why))
        return False
    if out_b.interrupted:
        return False
    recs = out_b.rows
    so.write_part(s.out, s.plan.fingerprint, b, recs)
    s.records.update({r["run"]: r for r in recs})
    s.ran += len(recs)
    return True


def _write_files(s: _Session) -> None:
    """``runs.csv``, ``summary.csv``, ``findings.md`` and ``sweep.json`` (status, counts, lost batches,
    findings) from every record on disk."""
    plan, records, out = s.plan, s.records, s.out
    s.summary = so.summary_rows(plan, records)
    s.this.update(runs_run=s.ran, wall_s=s.wall, runs_per_s=s.ran / s.wall if s.wall > 0 else None)
    s.meta.update(status=s.status, runs_done=len(records),
                  runs_failed=sum(r["status"] != "complete" for r in records.values()),
                  batches_lost=[{"batch": b, "why": w} for b, w in s.lost])
    run_outputs.atomic_write(out / "runs.csv", so.runs_csv(plan, records))
    run_outputs.atomic_write(out / "summary.csv", so.summary_csv(s.summary))
    s.meta["findings"] = so.sweep_findings(plan, records, s.meta)
    run_outputs.atomic_write(out / "findings.md", so.findings_markdown(s.meta["findings"]))
    run_outputs.atomic_write(out / "sweep.json", run_outputs.dumps_json(s.meta))
