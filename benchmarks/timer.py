"""The one timer: best of N repeats, the compared paths alternated round by round in one run.

Load from other processes only ever slows a run down, so the least time of the repeats is the least disturbed
figure; alternating A and B (A B A B ...) lets a load change hit both alike, so their ratio is fair.
"""
from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from typing import Any, Callable


@dataclass
class Best:
    """The least time seen over the repeats, the process CPU time of that sample and what the call returned
    with it; every sample's time and returned value in order."""
    s: float = math.inf
    cpu: float = math.inf
    value: Any = None
    samples: list[float] = field(default_factory=list)
    values: list = field(default_factory=list)


def rounds(fns: dict[str, Callable[[], Any]], repeats: int,
           time_of: Callable[[Any], float] | None = None) -> dict[str, Best]:
    """Each of ``fns`` called once per round, in turn, for ``repeats`` rounds: the best sample of each.
    ``time_of(value)``: the time to compare, taken from what the call returned (a figure the code measured
    itself, such as ``Result.wall_time_s``); by default the call's own wall time."""
    best = {name: Best() for name in fns}
    for _ in range(max(repeats, 1)):
        for name, fn in fns.items():
            t0, c0 = time.perf_counter(), time.process_time()
            value = fn()
            wall, cpu = time.perf_counter() - t0, time.process_time() - c0
            s = wall if time_of is None else time_of(value)
            b = best[name]
            b.samples.append(s)
            b.values.append(value)
            if s < b.s:
                b.s, b.cpu, b.value = s, cpu, value
    return best


def best_of(fn: Callable[[], Any], repeats: int, time_of: Callable[[Any], float] | None = None) -> Best:
    """One path's best of ``repeats``."""
    return rounds({"": fn}, repeats, time_of)[""]


def compare(a: Callable[[], Any], b: Callable[[], Any], repeats: int,
            time_of: Callable[[Any], float] | None = None) -> tuple[Best, Best, float]:
    """A against B, alternated pair by pair: both bests and the ratio A / B of their times."""
    got = rounds({"a": a, "b": b}, repeats, time_of)
    return got["a"], got["b"], got["a"].s / got["b"].s
