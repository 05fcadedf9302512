"""The same numbers on another machine: two result tables cell by cell, the claims' spread, numpy's math probed.

    python -m benchmarks study cross_machine A.csv B.csv [--by plant] [--top 12]
    python -m benchmarks study cross_machine A/results.json B/results.json      # the claims' verdicts as well
    python -m benchmarks study cross_machine A/results.csv B/results.csv --spread   # writes the spread file
    python -m benchmarks study cross_machine --probe
    python -m benchmarks study cross_machine --nudge power,circle_load,rstsm-hosmo,ideal   # or cbrt, arctan2

Compare (:func:`mecanum_twin.studies.reproduction.spread.compare`): how many cells differ in any bit, and per
metric column the number of differing cells, the largest relative difference and the row where it is; with
``by`` the same per value of that column. ``spread``: the per-plant spreads of the claims' figures, written to
``spread_file`` (default the shipped one the claims read).

Probe: the float64 functions the simulation loop and its setup call (sin, cos, exp, cbrt, power with a
non-integer exponent), numpy against Python's ``math`` (the C library) on fixed inputs like the loop's: numpy
2.x uses the C library for all of them on a CPU without AVX-512, and its own SIMD kernels (exp, cbrt, power) on
one with it (``numpy_simd`` of the machine record). Nudge: one run with FUNC rounding one result in 64 the
other way by one ulp: how far the figures move from a last-bit change.
"""
from __future__ import annotations

import math
from pathlib import Path

from mecanum_twin.studies.reproduction import spread as S

NUDGED = ("power", "cbrt", "arctan2")


def probe_inputs():
    """Inputs like the loop's: headings and reference phases (sin, cos), errors of 1e-7..1e-1 m (cbrt, power
    with the RSTSM's exponent 0.6), -lam h of the ETD and HOSMO coefficients (exp)."""
    import numpy as np
    rng = np.random.default_rng(16)
    return {
        "sin": (rng.uniform(-7.0, 7.0, 20000),),
        "cos": (rng.uniform(-7.0, 7.0, 20000),),
        "exp": (-rng.uniform(1e-4, 5.0, 20000),),
        "cbrt": (np.copysign(10.0 ** rng.uniform(-9, -1, 20000), rng.uniform(-1, 1, 20000)),),
        "power": (10.0 ** rng.uniform(-9, 0, 20000), np.full(20000, 0.6)),
    }


def probe_math(rep) -> None:
    import numpy as np
    from numpy._core._multiarray_umath import __cpu_features__ as feats
    libm = {"sin": math.sin, "cos": math.cos, "exp": math.exp, "cbrt": math.cbrt, "power": math.pow}
    rep.line(f"numpy {np.__version__}; AVX512_SKX: {bool(feats.get('AVX512_SKX'))}, "
             f"AVX2: {bool(feats.get('AVX2'))}, FMA3: {bool(feats.get('FMA3'))}")
    for name, args in probe_inputs().items():
        got = getattr(np, name)(*args)
        ref = np.array([libm[name](*xs) for xs in zip(*args)])
        n = int(np.count_nonzero(got.view(np.int64) != ref.view(np.int64)))
        ulp = int(np.abs(got.view(np.int64) - ref.view(np.int64)).max())
        rep.data.setdefault("probe", {})[name] = {"differ": n, "of": len(ref), "max_ulp": ulp}
        rep.line(f"np.{name:<6} vs math.{libm[name].__name__:<5}: {n:>5} of {len(ref)} differ in some bit "
                 f"(max {ulp} ulp)")


def _nudged(x, y):
    import numpy as np
    x, y = np.asarray(x, float), np.array(y, float)
    pick = (np.broadcast_to(x, y.shape).view(np.uint64) * np.uint64(0x9E3779B97F4A7C15) >> np.uint64(58)) == 0
    y[pick] = np.nextafter(y[pick], np.inf)
    return y


def nudge_run(rep, func: str, scenario: str, method: str, plant: str) -> None:
    import numpy as np

    import mecanum_twin.blocks.controllers as controllers
    from mecanum_twin import load_scenario, simulate_batch

    def figures():
        m = simulate_batch([load_scenario(scenario, {"method": method, "plant": plant})])[0].metrics
        return {"pos_max_last_10s": max(m["max_error_last_10s"][:2]),
                "max_error_last_10s_theta": m["max_error_last_10s"][2],
                "rms_position_error_last_10s": m["rms_position_error_last_10s"]}
    base = figures()
    if func == "power":      # the RSTSM's [x]^beta, eq. (20): a ** with an array exponent, not a numpy attribute
        orig, where, name = controllers.power_sign, controllers, "power_sign"
        new = lambda x, p: _nudged(x, orig(x, p))   # noqa: E731
    else:
        orig, where, name = getattr(np, func), np, func
        new = (lambda x: _nudged(x, orig(x))) if func == "cbrt" else (lambda y, x: _nudged(y, orig(y, x)))  # noqa: E731
    setattr(where, name, new)
    try:
        moved = figures()
    finally:
        setattr(where, name, orig)
    rep.line(f"{scenario} {method} {plant}, {func} nudged by one ulp on one result in 64:")
    for k in base:
        rep.line(f"  {k:<30} {base[k]!r:>24} -> {moved[k]!r:<24} ({S.rel(base[k], moved[k]):.2g})")


def report(rep, a: Path, b: Path, by: str, top: int) -> None:
    r = S.compare(a, b, by or None)
    rep.data["compare"] = r
    rep.line(f"{a} vs {b}: rows matched by {', '.join(r['keys'])}"
             + (f" ({r['missing']} rows of A not in B)" if r["missing"] else ""))
    rep.line(f"{r['differ']} of {r['cells']} cells differ (timing columns excluded)")
    rep.line(f"runs whose outcome differs: {len(r['outcomes'])}")
    for o in r["outcomes"]:
        rep.line(f"  {o}")
    if by:
        for g, (n, d) in sorted(r["groups"].items()):
            rep.line(f"  {by} = {g}: {d} of {n} cells differ")
    cols = sorted(((m, *v) for m, v in r["columns"].items() if v[0]), key=lambda t: -t[2])
    rep.line(f"{'column':<42} {'differ':>6} {'max rel diff':>12}  where")
    for m, n, best, at in cols[:top] if top else cols:
        rep.line(f"{m:<42} {n:>6} {best:>12.3g}  {at}")
    if by:
        for g, gm in sorted(r["group_max"].items()):
            rep.line(f"largest per column, {by} = {g}:")
            for m, (d, at) in sorted(gm.items(), key=lambda t: -t[1][0])[:top or None]:
                rep.line(f"  {m:<40} {d:>12.3g}  {at}")
    if a.suffix == ".json" and b.suffix == ".json":
        for ln in S.compare_claims(a, b):
            rep.line(ln)


def run(rep, paths: list = (), by: str = "", top: int = 0, probe: bool = False, spread: bool = False,
        spread_file: str = str(S.SPREAD_FILE), nudge: list = ()) -> int:
    if probe:
        probe_math(rep)
        return 0
    if nudge:
        if len(nudge) != 4 or nudge[0] not in NUDGED:
            raise SystemExit(f"--nudge FUNC,SCENARIO,METHOD,PLANT; FUNC one of {', '.join(NUDGED)}")
        nudge_run(rep, *nudge)
        return 0
    if len(paths) != 2:
        raise SystemExit("cross_machine: two tables to compare (A B), or --probe, or --nudge")
    a, b = (Path(p) for p in paths)
    if spread:
        got = rep.data["spread"] = S.spreads(a, b)
        for plant, row in got.items():
            rep.line(f"{plant}: " + ", ".join(f"{k} {v:g}" for k, v in row.items()))
        S.write_spread(Path(spread_file), got, [str(a), str(b)], rep.command)
        rep.line(f"wrote {spread_file}")
        return 0
    report(rep, a, b, by, top)
    return 0
