"""Where the paper's claims hold over a finished sweep: each grid point's four runs are one "experiment" for
:func:`mecanum_twin.studies.reproduction.claims.evaluate` (the same rules and verdicts as ``mecanum-twin reproduce``).

Only the claims measurable from one path's metrics can get a verdict here: accuracy (A1-A6: ``max_xy_error``
is the claims' ``pos_max_last_10s``), response and settling (R1-R3, S2). The others need paths, load steps or
figures a sweep's runs.csv does not have; they are listed as not measurable, never as failing.

With Monte Carlo draws, each draw of a grid point is evaluated on its own and the table gives the share of
draws where the claim holds.
"""
from __future__ import annotations

import csv
import json
import dataclasses
import math
from dataclasses import dataclass
from pathlib import Path

from mecanum_twin.studies.reproduction.claims import CLAIMS, HOLDS, NA, NOT, PART, evaluate
from mecanum_twin.studies.reproduction.rows import CaseRow, Figures
from mecanum_twin.io.files import write_png
from mecanum_twin.studies.reproduction.report import md_table   # the report's own table writer

SHORT_VERDICT = {HOLDS: "holds", PART: "part", NOT: "no", NA: "n/a"}
_TEXT = {"run", "point", "draw", "method", "plant", "seed", "status", "reason"}


@dataclass
class ClaimRegions:
    sweep: str
    base: str                         # the sweep's base scenario file
    path: str                         # the path label the claims are read on ("circle")
    keys: list[str]                   # the grid keys (columns of the table)
    points: list[tuple]               # (plant, point, values dict)
    verdicts: dict[str, list[list[str]]]   # claim id -> per point, the verdicts of its draws
    measured: dict[str, list[list[str]]]   # claim id -> per point, the figures each verdict came from
    measurable: list[str]             # claim ids with a verdict at some point
    unmeasurable: list[str]

    def share(self, cid: str, i: int, verdict: str = HOLDS) -> float:
        v = self.verdicts[cid][i]
        return sum(x == verdict for x in v) / len(v) if v else math.nan


def _num(s: str):
    try:
        return float(s)
    except ValueError:
        return s


def read_runs(out: Path) -> tuple[list[str], list[dict]]:
    with open(out / "runs.csv", newline="") as fh:
        reader = csv.DictReader(fh)
        head = list(reader.fieldnames or [])
        return head, list(reader)


def claim_regions(out: str | Path, path: str = "circle") -> ClaimRegions:
    """Evaluate the claims at every grid point (and draw) of the sweep in ``out`` (its runs.csv)."""
    out = Path(out)
    head, rows = read_runs(out)
    info = json.loads((out / "sweep.json").read_text()).get("sweep", {})
    name, base = info.get("name", out.name), Path(info.get("base", "?")).name
    varied = head[head.index("plant") + 1 : head.index("seed")]
    groups: dict[tuple, dict[int, list[dict]]] = {}
    for r in rows:
        groups.setdefault((r["plant"], int(r["point"])), {}).setdefault(int(r["draw"]), []).append(r)
    # grid keys: the varied columns constant within a point (Monte Carlo keys change from draw to draw)
    keys = [k for k in varied if all(len({r[k] for d in g.values() for r in d}) == 1 for g in groups.values())]
    points, verdicts, measured = [], {c.id: [] for c in CLAIMS}, {c.id: [] for c in CLAIMS}
    for (plant, p), draws in groups.items():
        first = next(iter(draws.values()))[0]
        points.append((plant, p, {k: first[k] for k in keys}))
        outcome_per_draw = [evaluate([_claim_row(r, path) for r in runs]) for _, runs in sorted(draws.items())]
        for c in CLAIMS:
            verdicts[c.id].append([o[c.id].verdict for o in outcome_per_draw])
            measured[c.id].append([o[c.id].measured for o in outcome_per_draw])
    measurable = [c.id for c in CLAIMS if any(v != NA for vs in verdicts[c.id] for v in vs)]
    return ClaimRegions(name, base, path, keys, points, verdicts, measured, measurable,
                        [c.id for c in CLAIMS if c.id not in measurable])


def _claim_row(r: dict, path: str) -> CaseRow:
    """A runs.csv row as a claims row (:class:`~mecanum_twin.studies.reproduction.rows.CaseRow`): the path, the
    method and plant, completion, the metrics and the figures runs.csv has."""
    row = {k: _num(v) for k, v in r.items() if k not in _TEXT}
    names = {f.name for f in dataclasses.fields(Figures)}
    figs = Figures(**{k: v for k, v in row.items() if k in names})
    figs.pos_max_last_10s = row.get("max_xy_error", math.nan)
    return CaseRow(path=path, method=r["method"], plant=r["plant"], variant=None, scenario=path, overrides=(),
                   complete=r["status"] == "complete", message=r.get("reason", ""), metrics=row, figures=figs,
                   voltage_limit_V=None)


def _cell(reg: ClaimRegions, cid: str, i: int) -> str:
    v = reg.verdicts[cid][i]
    if len(v) == 1:
        return SHORT_VERDICT[v[0]]
    return f"{100 * reg.share(cid, i):.0f} %"


def claims_markdown(reg: ClaimRegions) -> str:
    """The report section: per claim where it holds (or that nothing in the sweep makes it hold), then the table."""
    text = {c.id: c.text for c in CLAIMS}
    n = len(reg.points)
    lines = [f"## Where the paper's claims hold: sweep `{reg.sweep}`", "",
             f"Each grid point's runs (every method, base scenario `{reg.base}`, read as the claims' "
             f"`{reg.path}`) are judged by the rules of "
             "`mecanum_twin.studies.reproduction.claims` (docs/reproduction.md), as `mecanum-twin reproduce` judges the "
             f"shipped defaults. {n} grid points" + (f" over {', '.join(f'`{k}`' for k in reg.keys)}" if reg.keys
                                                    else "") + ".", ""]
    for cid in reg.measurable:
        holds = [i for i in range(n) if reg.share(cid, i) == 1.0]
        some = [i for i in range(n) if 0 < reg.share(cid, i) < 1.0]
        part = [i for i in range(n) if reg.verdicts[cid][i] and all(v == PART for v in reg.verdicts[cid][i])]
        if holds:
            where = f"holds at {len(holds)} of {n} points"
            vary = _what_varies(reg, holds)
            where += f" ({vary})" if vary else ""
        else:
            where = "**no grid point of this sweep makes it hold**" + (
                f" (holds only in part at {len(part)} of {n})" if part else "")
        if some:
            where += f"; holds for some draws only at {len(some)}"
        lines.append(f"* **{cid}** {text[cid]}: {where}.")
    if reg.unmeasurable:
        lines += ["", "Not measurable from this sweep (they need other paths, the load step or figures runs.csv "
                      f"does not hold): {', '.join(reg.unmeasurable)}."]
    head = ["plant", *reg.keys, *reg.measurable]
    rows = [[plant, *(vals[k] for k in reg.keys), *(_cell(reg, c, i) for c in reg.measurable)]
            for i, (plant, _, vals) in enumerate(reg.points)]
    lines += ["", *md_table(head, rows), "",
              "holds / part / no: the claim's verdict (holds, holds only in part, does not hold); with Monte Carlo "
              "draws, the share of draws where it holds."]
    return "\n".join(lines) + "\n"


def _what_varies(reg: ClaimRegions, idx: list[int]) -> str:
    """The region in words: per grid key, the values it takes where the claim holds (when not all of them)."""
    parts = []
    for k in reg.keys:
        allv = list(dict.fromkeys(vals[k] for _, _, vals in reg.points))
        sub = list(dict.fromkeys(reg.points[i][2][k] for i in idx))
        if len(sub) < len(allv):
            parts.append(f"{k} in {{{', '.join(sub)}}}")
    return "; ".join(parts)


def _code(reg: ClaimRegions, cid: str, i: int) -> float:
    """Colour value of a cell: the share of draws where the claim holds, a part-verdict counting half."""
    v = reg.verdicts[cid][i]
    if not v or all(x == NA for x in v):
        return math.nan
    return sum(1.0 if x == HOLDS else 0.5 if x == PART else 0.0 for x in v) / len(v)


def heatmaps(reg: ClaimRegions, out: str | Path) -> list[Path]:
    """One PNG per measurable claim (``out/claim_<id>.png``): the first grid key across, the second up, one
    panel per value of the other keys (and per plant). Needs matplotlib (``pip install 'mecanum-twin[report]'``)."""
    import itertools

    import numpy as np

    from mecanum_twin.studies.reproduction.figures import DPI, require_matplotlib

    Figure = require_matplotlib()
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    keys = reg.keys
    kx = keys[0] if keys else None
    ky = keys[1] if len(keys) > 1 else None
    rest = keys[2:]
    vals = {k: list(dict.fromkeys(v[k] for _, _, v in reg.points)) for k in keys}
    plants = list(dict.fromkeys(p for p, _, _ in reg.points))
    panels = [(pl, combo) for pl in plants for combo in itertools.product(*(vals[k] for k in rest))]
    index = {(pl, tuple(v[k] for k in keys)): i for i, (pl, _, v) in enumerate(reg.points)}
    text = {c.id: c.text for c in CLAIMS}
    paths = []
    for cid in reg.measurable:
        ncol = min(len(panels), 4)
        nrow = math.ceil(len(panels) / ncol)
        fig = Figure(figsize=(3.2 * ncol + 0.8, 2.6 * nrow + 0.9), layout="constrained")
        axs = np.asarray(fig.subplots(nrow, ncol, squeeze=False))
        fig.suptitle(f"{cid}: {text[cid]}\nshare of the verdict 'holds' (part = 1/2), sweep {reg.sweep}", fontsize=9)
        im = None
        for ax, (pl, combo) in zip(axs.flat, panels):
            xs = vals[kx] if kx else [""]
            ys = vals[ky] if ky else [""]
            grid = np.full((len(ys), len(xs)), np.nan)
            for a, x in enumerate(xs):
                for b, y in enumerate(ys):
                    key = tuple(v for v in ([x] if kx else []) + ([y] if ky else []) + list(combo))
                    i = index.get((pl, key))
                    if i is not None:
                        grid[b, a] = _code(reg, cid, i)
            im = ax.imshow(grid, origin="lower", vmin=0.0, vmax=1.0, cmap="RdYlGn", aspect="auto")
            ax.set_xticks(range(len(xs)), xs, fontsize=7, rotation=30)
            ax.set_yticks(range(len(ys)), ys, fontsize=7)
            ax.set_xlabel(kx or "", fontsize=8)
            ax.set_ylabel(ky or "", fontsize=8)
            ax.set_title(", ".join([pl, *(f"{k}={v}" for k, v in zip(rest, combo))]), fontsize=8)
        for ax in list(axs.flat)[len(panels):]:
            ax.set_axis_off()
        if im is not None:
            fig.colorbar(im, ax=axs, shrink=0.8, label="holds")
        paths.append(write_png(out / f"claim_{cid}.png", fig, DPI))
    return paths
