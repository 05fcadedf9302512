"""The search: :func:`scipy.optimize.differential_evolution` with ``vectorized=True``, so each generation's
whole population x the tuning scenarios is one :func:`mecanum_twin.simulate_batch` call (split over
``jobs`` processes or Ray's CPUs by the runner, in order, so the numbers do not depend on ``jobs``).

DE works on the unit cube; :class:`~mecanum_twin.studies.tune.spec.Space` maps it to gains (linear or log). The
initial population is a Latin hypercube drawn from the tune's seed, with the base scenario's gains as its
first member (DE's ``x0``), so the tuned gains are never worse than the starting point on the objective.

Resume: DE is deterministic given the seed and the objective values, so a resumed tune re-runs DE from the
start and answers every generation already in ``history.csv`` from the file instead of simulating it
(checking that the candidates are the same). It ends exactly where an uninterrupted tune would.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from mecanum_twin.io.progress import ProgressBar
from mecanum_twin.sim.runner import LostError, Recipe, contiguous, run_batch
from mecanum_twin.sim.runner import Runner
from mecanum_twin.sim.scenario import load_scenario
from mecanum_twin.studies.tune.objective import RunScore, aggregate, score_run
from mecanum_twin.studies.tune.spec import RunSpec, TuneError, TuneSpec, run_overrides


# ------------------------------------------------------------------ running candidates
def load_item(item):
    path, overrides = item
    return load_scenario(path, overrides)


def item_row(item, sc, res) -> dict:
    return {"metrics": res.metrics, "complete": res.complete, "message": res.message, "status": res.status,
            "duration": sc.duration}


# Each ``(scenario path, overrides)`` loaded in the worker, metrics only; a diverging candidate overflows on its
# way out: expected (penalized), so numpy's warnings are off.
TUNE_RECIPE = Recipe(load=load_item, row=item_row, keep=(), quiet_fp=True)


class Evaluator:
    """Runs lists of ``(path, overrides)`` through the runner (:class:`mecanum_twin.sim.runner.Runner`: here,
    ``jobs`` local processes, or Ray): contiguous slices, one batch task each, results in the order given (so
    ``jobs`` changes the speed, never the numbers). Ctrl-C (a run that came back interrupted) raises
    ``KeyboardInterrupt``: a generation is whole or not at all."""

    def __init__(self, jobs: int = 1, progress: bool = False, backend: str = "local", address: str | None = None):
        self.runner = Runner(jobs, backend, address)
        self.progress = progress        # a progress bar on stderr for in-process batches

    def run(self, items: list[tuple[str, dict]], label: str = "batch") -> list[dict]:
        if not items:
            return []
        tasks = [(k, (TUNE_RECIPE, part)) for k, part in enumerate(contiguous(items, self.runner.workers))]
        bar = (lambda key: ProgressBar(f"  {label}")) if self.progress else None
        try:
            outs = self.runner.run_all(run_batch, tasks, bar)
        except LostError as exc:
            raise TuneError(f"--backend {self.runner.backend}: {label}: {exc}; rerun with --resume") from None
        return [row for out in outs for row in out.rows]

    def close(self) -> None:
        self.runner.close()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()
        return False


def score_items(spec: TuneSpec, runs: list[RunSpec], plant: str, candidates: list[dict], runner: Evaluator,
                duration: float | None = None, extra: dict | None = None, label: str = "batch"
                ) -> list[list[RunScore]]:
    """Score each candidate (a dict of param overrides; ``{}``: the scenarios' own gains) on ``runs``:
    one batch of ``len(candidates) x len(runs)`` runs. Returns ``scores[candidate][run]``."""
    base = [run_overrides(spec, rs, plant, duration) | (extra or {}) for rs in runs]
    items = [(rs.path, b | cand) for cand in candidates for rs, b in zip(runs, base)]
    rows = runner.run(items, label)
    flat = [score_run(spec.objective, r["metrics"], r["complete"], r["message"], r["duration"]) for r in rows]
    n = len(runs)
    return [flat[i * n:(i + 1) * n] for i in range(len(candidates))]


# ------------------------------------------------------------------ the search
@dataclass
class Candidate:
    generation: int          # 0: the initial population
    index: int               # member within the generation
    evaluation: int          # 1-based count over the whole tune
    values: list[float]      # one per search dimension (Space.labels)
    objective: float
    scores: list[RunScore]   # per tuning scenario


@dataclass
class SearchOutcome:
    candidates: list[Candidate] = field(default_factory=list)
    replayed: int = 0        # candidates read back from history.csv (--resume)
    generations: int = 0

    @property
    def best(self) -> Candidate:
        """The first candidate with the lowest objective (DE is elitist: also its final best)."""
        return min(self.candidates, key=lambda c: (c.objective, c.evaluation))

    def best_so_far(self) -> list[float]:
        out, b = [], math.inf
        for c in self.candidates:
            b = min(b, c.objective)
            out.append(b)
        return out


def start_point(spec: TuneSpec) -> np.ndarray:
    """The unit point of the first tuning scenario's gains (as loaded with the tune's overrides)."""
    sc = load_scenario(spec.scenarios[0].path, run_overrides(spec, spec.scenarios[0], spec.plant))
    return spec.space.start(sc.params)


def run_search(spec: TuneSpec, runner: Evaluator, *, previous: list[dict] | None = None,
               on_generation=None, duration: float | None = None) -> SearchOutcome:
    """Run DE over ``spec.generations`` generations of ``spec.population`` candidates.

    ``previous``: rows of an earlier history.csv (``generation``, ``candidate``, the value columns,
    ``objective`` and the per-scenario columns, as :func:`mecanum_twin.studies.tune.report.read_history` returns them);
    those generations are replayed, not simulated. ``on_generation(outcome)`` is called after each generation
    (the command writes history.csv there, so an interrupted tune keeps every finished generation)."""
    from scipy.optimize import differential_evolution
    from scipy.stats import qmc

    space, S, G = spec.space, spec.population, spec.generations
    N = len(space)
    rng = np.random.default_rng(spec.seed)
    init = qmc.LatinHypercube(d=N, rng=rng).random(S)
    u0 = start_point(spec)
    old: dict[int, list[dict]] = {}
    for row in previous or []:
        old.setdefault(row["generation"], []).append(row)
    out = SearchOutcome()

    def objective(x: np.ndarray) -> np.ndarray:       # x: (N, S), DE's vectorized call: one generation
        g = out.generations
        if g >= G:      # DE does not call more often than maxiter + 1; a guard keeps the budget a promise
            raise RuntimeError(f"differential_evolution asked for generation {g + 1} of {G}")
        values = [space.values(u) for u in np.atleast_2d(x.T)]
        rows = old.get(g)
        if rows is not None and len(rows) == len(values):
            for i, (r, v) in enumerate(zip(rows, values)):
                if r["values"] != v:
                    raise _Mismatch(f"--resume: history.csv generation {g}, candidate {i} has other gains than "
                                    "this tune asks for (another tune file, seed or population wrote it); remove "
                                    "the file or drop --resume")
            scores = [r["scores"] for r in rows]
            out.replayed += len(rows)
        else:
            scores = score_items(spec, spec.scenarios, spec.plant, [space.overrides(v) for v in values], runner,
                                 duration, label=f"generation {g + 1}/{G}")
        n0 = len(out.candidates)
        for i, (v, sc) in enumerate(zip(values, scores)):
            out.candidates.append(Candidate(g, i, n0 + i + 1, v, aggregate(spec.objective, sc), sc))
        out.generations += 1
        if on_generation is not None:
            on_generation(out)
        return np.array([c.objective for c in out.candidates[n0:]])

    try:
        differential_evolution(objective, [(0.0, 1.0)] * N, strategy=spec.strategy, maxiter=G - 1, init=init,
                               mutation=spec.mutation, recombination=spec.recombination, rng=rng, polish=False,
                               vectorized=True, updating="deferred", tol=0.0, atol=0.0, x0=u0)
    except _Mismatch as exc:
        raise TuneError(str(exc)) from None
    return out


class _Mismatch(Exception):
    """history.csv is another tune's (not a ValueError: scipy would rewrap those as a RuntimeError)."""
