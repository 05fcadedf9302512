"""Sweeps: many runs of one base scenario (grids, zipped lists, Monte Carlo draws), batched, on local cores or
Ray (docs/sweeps.md). ``run_sweep(file, out)`` is the notebook API; ``mecanum-twin sweep`` the command.

Modules: :mod:`.spec` (the sweep file), :mod:`.expand` (runs, seeds, batches), :mod:`.recipe` (a sweep's batch
for :mod:`mecanum_twin.sim.runner`), :mod:`.outputs` (runs.csv, summary.csv, sweep.json), :mod:`.findings` (findings.md: what the runs found), :mod:`.run` (the loop), :mod:`.command` (the CLI).
"""
from mecanum_twin.studies.sweep.expand import Plan, Run, expand
from mecanum_twin.studies.sweep.run import SweepOutcome, run_sweep
from mecanum_twin.studies.sweep.spec import POSE_NOISE_KEY, SWEEP_DIR, Sweep, SweepError, load_sweep

__all__ = ["Plan", "Run", "expand", "SweepOutcome", "run_sweep", "POSE_NOISE_KEY", "SWEEP_DIR", "Sweep",
           "SweepError", "load_sweep"]
