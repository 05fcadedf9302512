"""A :class:`~.spec.Sweep` -> its runs (grid x zip x Monte Carlo draws x methods x plants) and their batches.

Everything here is a function of the sweep file alone, so the runs, their seeds and the batches are the same
whatever the backend or the number of workers, and ``--resume`` finds the same plan again:

* run ``i`` (its position in the order plants, methods, grid points, draws) gets the scenario seed
  ``SeedSequence(sweep seed, spawn_key=(0, i))``;
* Monte Carlo key ``j`` draws its ``count`` values from ``SeedSequence(sweep seed, spawn_key=(1, j))``; draw
  ``d`` is the same at every grid point and for every method and plant (common random numbers: the methods
  are compared on the same perturbed plants);
* runs with the same timing and block kinds (:func:`group_key`) are cut into batches of ``batch_size``
  (:func:`batch_length`).

Every run's scenario is built here (in the main process), so a value the scenario rejects is a one-line error
naming the sweep file and the sweep key before anything runs.
"""
from __future__ import annotations

import copy
import hashlib
import itertools
import json
import math
import re
from dataclasses import dataclass

import numpy as np

from mecanum_twin.blocks.methods import PRESETS
from mecanum_twin.sim.scenario import Scenario, ScenarioError, build_scenario
from mecanum_twin.studies.sweep.spec import MAX_BATCH, MIN_BATCHES, Sweep, SweepError, check_size

_TOKEN = re.compile(r"([A-Za-z_][A-Za-z0-9_]*)|\[(\d+)\]")


@dataclass(frozen=True)
class Run:
    id: int
    point: int            # grid point (grid x zip combination): summary.csv groups by (method, plant, point)
    draw: int             # Monte Carlo draw (0 without draws)
    method: str
    plant: str
    seed: int
    values: dict          # varied key -> value, in Sweep.varied order
    raw: dict             # the run's whole scenario table: what a worker builds (no file needed there)
    group: tuple          # group_key of its scenario


@dataclass
class Plan:
    sweep: Sweep
    runs: list[Run]
    batches: list[list[int]]     # run ids per batch
    points: list[dict]           # grid point -> its grid/zip values
    fingerprint: str             # hash of everything that decides the results (resume checks it)

    @property
    def source(self) -> str:
        return str(self.sweep.base_path)


def _tokens(key: str) -> list:
    return [name if name else int(idx) for name, idx in _TOKEN.findall(key)]


def set_key(raw: dict, key: str, value, src: str, where: str) -> None:
    """``raw[key] = value`` for a dotted key with list indices (``events[0].mass``), tables made as needed; an
    index must name an existing list entry of the base scenario."""
    toks = _tokens(key)
    node = raw
    for i, tok in enumerate(toks[:-1]):
        nxt_is_index = isinstance(toks[i + 1], int)
        if isinstance(tok, int):
            if not isinstance(node, list) or tok >= len(node):
                raise SweepError(f"{src}: {where}: the base scenario has no {_path(toks[: i + 1])} (a list index "
                                 "must name an existing entry)")
            node = node[tok]
            continue
        if not isinstance(node, dict):
            raise SweepError(f"{src}: {where}: {_path(toks[:i])} is not a table, cannot set {key}")
        if tok not in node:
            if nxt_is_index:
                raise SweepError(f"{src}: {where}: the base scenario has no list {_path(toks[: i + 1])}")
            node[tok] = {}
        node = node[tok]
    last = toks[-1]
    if isinstance(last, int):
        if not isinstance(node, list) or last >= len(node):
            raise SweepError(f"{src}: {where}: the base scenario has no {_path(toks)} (a list index must name an "
                             "existing entry)")
    elif not isinstance(node, dict):
        raise SweepError(f"{src}: {where}: {_path(toks[:-1])} is not a table, cannot set {key}")
    node[last] = value


def _path(toks) -> str:
    out = ""
    for t in toks:
        out += f"[{t}]" if isinstance(t, int) else (("." if out else "") + t)
    return out


def batch_length(groups: list[int], batch_size: int | None) -> int:
    """Runs per batch for groups of these sizes: the file's ``batch_size``, else the largest up to MAX_BATCH that
    still makes at least MIN_BATCHES batches in all (or one per run, in a sweep of fewer runs)."""
    if batch_size is not None:
        return batch_size
    want = min(MIN_BATCHES, sum(groups))
    return next(s for s in range(MAX_BATCH, 0, -1) if sum(math.ceil(g / s) for g in groups) >= want)


def group_key(sc: Scenario) -> tuple:
    """Runs that can share one batch: the same timing and the same kinds of blocks."""
    return (sc.duration, sc.control_period, sc.plant, sc.integration_step, sc.controller, sc.observer) + (
        (sc.drive, sc.plant_params.drive_period) if sc.drive != "voltage" else ())   # a speed drive's period too


def run_seed(sweep_seed: int, index: int) -> int:
    return int(np.random.SeedSequence(sweep_seed, spawn_key=(0, index)).generate_state(1)[0])


def draw_values(sweep: Sweep, j: int) -> np.ndarray:
    """The ``count`` raw samples of Monte Carlo key ``j`` (before ``relative`` scaling)."""
    d = sweep.draws[j]
    rng = np.random.default_rng(np.random.SeedSequence(sweep.seed, spawn_key=(1, j)))
    if d.dist == "uniform":
        return rng.uniform(d.a, d.b, sweep.mc_count)
    if d.dist == "normal":
        return rng.normal(d.a, d.b, sweep.mc_count)
    return np.exp(rng.uniform(np.log(d.a), np.log(d.b), sweep.mc_count))    # log-uniform


def base_value(sc: Scenario, key: str):
    """The base scenario's value of ``key`` (what ``relative = true`` multiplies): from the built scenario, so a
    default or a derived value (``J_1`` from the chassis) counts, not only what the file writes."""
    toks = _tokens(key)
    node = sc.raw
    for t in toks:
        try:
            node = node[t]
        except (KeyError, IndexError, TypeError):
            node = None
            break
    if node is None and len(toks) == 2 and toks[0] in ("params", "plant_params"):
        node = getattr(getattr(sc, toks[0]), toks[1], None)
    if node is None and len(toks) == 1:
        node = getattr(sc, toks[0], None)
    if isinstance(node, tuple):
        node = list(node)
    return node


def _scale(base, x: float):
    if isinstance(base, list) and all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in base):
        return [float(v) * x for v in base]
    return float(base) * x


def _build(raw: dict, sweep: Sweep, values: dict, run_desc: str) -> Scenario:
    """Build (validate) one run's scenario; a rejection names the sweep key behind it."""
    src = str(sweep.base_path)
    try:
        return build_scenario(raw, src)
    except ScenarioError as exc:
        msg = str(exc)
        msg = msg[len(src) + 2:] if msg.startswith(src + ": ") else msg
        skey = msg.split(": ", 1)[0]
        where = next((w for k, w in sweep.origin.items()
                      if skey == k or skey.startswith((k + ".", k + "[")) or k.startswith((skey + ".", skey + "["))),
                     "base")
        detail = f" ({run_desc})" if run_desc else ""
        raise SweepError(f"{sweep.source}: {where}: the scenario rejects it{detail}: {msg}") from None


def expand(sweep: Sweep, *, max_runs: int | None = None) -> Plan:
    """Every run of the sweep, its scenario built and checked, and the batches. A sweep of more than
    ``max_runs`` runs (default: the limit :func:`~.spec.load_sweep` was given) is refused (:class:`SweepError`)
    before any is built."""
    check_size(sweep, max_runs)
    src = sweep.source
    base = copy.deepcopy(sweep.base_raw)
    for k, v in sweep.set.items():
        set_key(base, k, v, src, sweep.origin[k])
    head = copy.deepcopy(base)
    head.update(method=sweep.methods[0], plant=sweep.plants[0])
    base_sc = _build(head, sweep, {}, "")

    mc: list[list] = []
    for j, d in enumerate(sweep.draws):
        xs = draw_values(sweep, j)
        if d.relative:
            b = base_value(base_sc, d.key)
            if b is None or isinstance(b, (bool, str, dict)):
                raise SweepError(f"{src}: {sweep.origin[d.key]}.relative: needs a numeric base value; the base "
                                 f"scenario has {b!r} for {d.key}")
            mc.append([_scale(b, float(x)) for x in xs])
        else:
            mc.append([float(x) for x in xs])

    axis_lens = [len(next(iter(ax.values()))) for ax in sweep.axes]
    points = []
    for combo in itertools.product(*(range(n) for n in axis_lens)):
        pv = {}
        for ax, i in zip(sweep.axes, combo):
            pv.update({k: vals[i] for k, vals in ax.items()})
        points.append(pv)

    runs: list[Run] = []
    for plant in sweep.plants:
        for method in sweep.methods:
            for p, pv in enumerate(points):
                for d in range(sweep.mc_count):
                    i = len(runs)
                    values = {**pv, **{dr.key: mc[j][d] for j, dr in enumerate(sweep.draws)}}
                    raw = copy.deepcopy(base)
                    seed = run_seed(sweep.seed, i)
                    raw.update(method=method, plant=plant, seed=seed)
                    if PRESETS[method].drive == "speed":     # kinematic: the robot's drivers speed-driven
                        raw["drive"] = {**raw.get("drive", {}), "kind": "speed"}
                    for k, v in values.items():
                        set_key(raw, k, v, src, sweep.origin[k])
                    desc = ", ".join(f"{k}={v!r}" for k, v in values.items())
                    sc = _build(raw, sweep, values, f"run {i}: {method}, {plant}" + (f", {desc}" if desc else ""))
                    runs.append(Run(i, p, d, method, plant, seed, values, raw, group_key(sc)))

    groups: dict[tuple, list[int]] = {}
    for r in runs:
        groups.setdefault(r.group, []).append(r.id)
    size = batch_length([len(ids) for ids in groups.values()], sweep.batch_size)
    batches = []       # each group in ceil(n / size) near-equal batches, in run order
    for ids in groups.values():
        k = math.ceil(len(ids) / size)
        batches += [ids[len(ids) * j // k : len(ids) * (j + 1) // k] for j in range(k)]
    fp = hashlib.sha256(json.dumps({"runs": [[r.id, r.raw] for r in runs], "batches": batches},
                                   sort_keys=True, default=repr).encode()).hexdigest()[:16]
    return Plan(sweep, runs, batches, points, fp)


def cost_order(plan: Plan) -> list[int]:
    """Batch indices, most expensive first (the twin, long runs, big batches), so no long one runs last."""
    def cost(b):   # control steps x runs; the weight only orders the twin (much slower per step) first
        duration, period, plant = plan.runs[plan.batches[b][0]].group[:3]
        return duration / period * len(plan.batches[b]) * (50.0 if plant == "mujoco" else 1.0)
    return sorted(range(len(plan.batches)), key=lambda b: (-cost(b), b))
