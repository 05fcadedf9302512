"""report.md's figures (issue 18, "Outputs"; docs/calibration.md, "What it writes"), PNG through matplotlib's Agg:

* ``residuals.png`` (:func:`residuals`): per signal group, the weighted residual (predicted - logged) / noise
  against time over the fitted and the validation pieces, identified parameters (nominal faint): the cells
  of the fit's own residual vector (:func:`residual_series`, from :func:`~.run.part_residual`);
* ``predicted.png`` (:func:`predicted`): per logged signal, logged, nominal-predicted and identified-predicted
  on the validation pieces (the fitted ones when nothing was validated), the pieces back to back, and a
  zoom on the first of them;
* ``convergence.png`` (:func:`convergence`): the cost (0.5 SSR) of every parameter set the solver ran, per
  round, log scale, the points it accepted joined.

The replays they draw are :func:`report_data`'s: one ``predict`` per part with the nominal and the identified
parameters (:func:`~.run.part_predictions`), those the fit's and the validation's errors came from, shared with
the validation recording (:mod:`.outputs`).
matplotlib is the optional extra ``report`` and is imported only here, when a figure is drawn (no pyplot:
``Figure`` objects rendered by Agg; each PNG written to a temporary name and renamed, ``files.atomic_write``).
"""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from mecanum_twin.io.files import write_png
from mecanum_twin.io.logfile import UNITS
from mecanum_twin.logs.replay import SIGNALS, logged
from mecanum_twin.studies.identify.run import (GROUP_NAMES, IDENTIFIED, NOMINAL, IdentifyResult, part_predictions,
                                               part_residual, part_series)
from mecanum_twin.studies.identify.spec import SIGNAL_GROUPS

FIGURES = ("residuals.png", "predicted.png", "convergence.png")
DPI = 100
ZOOM_S = 0.5              # s: the zoom of predicted.png, on the first piece's start
MEAN_S = 0.05             # s: the moving mean of residuals.png (a bias or drift under the noise)
BINS = 800                # runs of points per line drawn (_line): about one per pixel of the wider axes
GAP = 0.02                # a later log starts this share of the total time after the one before (time axis)
COLORS = {"logged": "0.15", "nominal": "tab:orange", "identified": "tab:blue"}


class MissingMatplotlib(RuntimeError):
    """matplotlib is not installed; ``str()`` says what to install."""


def require_matplotlib():
    """matplotlib's ``Figure`` or :class:`MissingMatplotlib` naming the extra to install."""
    from mecanum_twin.studies.reproduction.figures import INSTALL_HINT

    try:
        from matplotlib.figure import Figure  # noqa: PLC0415  (optional extra)
    except ImportError:
        raise MissingMatplotlib(f"matplotlib is not installed: {INSTALL_HINT}") from None
    return Figure


@dataclass
class ReportData:
    """What the figures and the recording draw: per fitted and per validation part its prediction for the
    nominal and the identified parameters (:data:`NOMINAL`, :data:`IDENTIFIED`), and ``offsets``: per source
    (:class:`~.run.ReportPieces`) what is added to its log time on the common time axis (0 for the first
    log; a later log after the one before)."""

    res: IdentifyResult
    fit: list
    validation: list
    offsets: dict[int, float]

    @property
    def pieces(self):
        return self.res.pieces


def _offsets(rp) -> dict[int, float]:
    span: dict[int, tuple[float, float]] = {}
    for pt, src in [*zip(rp.fit, rp.fit_source), *zip(rp.validation, rp.validation_source)]:
        span[src] = (float(pt.log.t[0]), float(pt.log.t[-1]))
    total = sum(b - a for a, b in span.values())
    out, end = {}, None
    for src in sorted(span):
        a, b = span[src]
        out[src] = 0.0 if end is None else end + GAP * total - a
        end = b + out[src]
    return out


def report_data(res: IdentifyResult) -> ReportData:
    """The replays the figures draw (two parameter sets per part); KeyboardInterrupt where Ctrl-C stops one."""
    rp = res.pieces
    ps = [res.base, res.identified]
    fit, val = rp.fit_predictions, rp.validation_predictions      # those the errors came from, unless Ctrl-C
    return ReportData(res, fit if fit is not None else part_predictions(rp.fit, rp.replay, ps),
                      val if val is not None else part_predictions(rp.validation, rp.replay, ps), _offsets(rp))


def residual_series(data: ReportData, k: int) -> dict[str, dict[str, np.ndarray]]:
    """Per signal, parameter set ``k``'s weighted residual cells over every fitted and validation piece on the
    common time axis, sorted by time: ``t``, ``r`` (noise units), ``piece`` (a number per piece, for the
    line breaks) and ``validation`` (bool). The fitted cells with ``k = IDENTIFIED`` are the fit's residual
    vector at the optimum, reordered."""
    rp = data.pieces
    acc: dict[str, dict[str, list]] = {}
    n = 0
    for parts, preds, srcs, val in ((rp.fit, data.fit, rp.fit_source, False),
                                    (rp.validation, data.validation, rp.validation_source, True)):
        for pt, pred, src in zip(parts, preds, srcs):
            rows, sig, r = part_residual(pt, pred, k)
            for s in dict.fromkeys(sig):
                m = sig == s
                d = acc.setdefault(s, {"t": [], "r": [], "piece": [], "validation": []})
                d["t"].append(pt.log.t[rows[m]] + data.offsets[src])
                d["r"].append(r[m])
                d["piece"].append(n + pred.piece_of[rows[m]])
                d["validation"].append(np.full(int(m.sum()), val))
            n += len(pt.cut)
    out = {}
    for s in [s for s in SIGNALS if s in acc]:
        d = {key: np.concatenate(v) for key, v in acc[s].items()}
        order = np.argsort(d["t"], kind="stable")
        out[s] = {key: v[order] for key, v in d.items()}
    return out


def _line(segs: list[tuple[np.ndarray, np.ndarray]], bins: int) -> tuple[np.ndarray, np.ndarray]:
    """For drawing only: the segments ``(t, v)`` (pieces) as one line with a NaN between them (no line across a
    restart), each reduced to the min and the max of every run of ``k`` consecutive points at their own
    times, ``k`` such that about ``bins`` runs cover all of it: a 1 kHz log is a few points per pixel, and
    the extremes (a contact event, a spike) stay drawn. NaN values are dropped first."""
    n = sum(len(t) for t, _ in segs)
    k = max(1, n // max(bins, 1))
    ts, vs = [], []
    for t, v in segs:
        ok = np.isfinite(v)
        t, v = np.asarray(t, float)[ok], np.asarray(v, float)[ok]
        if k > 2 and len(t) > 2 * k:
            m = len(t) // k * k
            blk = v[:m].reshape(-1, k)
            base = np.arange(0, m, k)
            lo, hi = base + blk.argmin(1), base + blk.argmax(1)
            idx = np.sort(np.concatenate([lo, hi, np.arange(m, len(t))]))
            t, v = t[idx], v[idx]
        ts += [t, [np.nan]]
        vs += [v, [np.nan]]
    if not ts:
        return np.zeros(0), np.zeros(0)
    return np.concatenate(ts[:-1]), np.concatenate(vs[:-1])


def _moving_mean(t: np.ndarray, v: np.ndarray, seconds: float) -> np.ndarray:
    """The centred mean of ``v`` over about ``seconds`` (in samples of the median interval), normalised at
    the ends (no zeros padded in)."""
    dt = float(np.median(np.diff(t))) if len(t) > 1 else 1.0
    n = max(1, int(round(seconds / dt)) if dt > 0 else 1)
    if n == 1 or len(v) < 2:
        return v
    box = np.ones(n)
    return np.convolve(v, box, mode="same") / np.convolve(np.ones(len(v)), box, mode="same")


def _by_piece(d: dict[str, np.ndarray], mean_s: float | None = None) -> list[tuple[np.ndarray, np.ndarray]]:
    """A residual series (:func:`residual_series`) cut into its pieces; with ``mean_s`` each piece's moving mean."""
    cut = np.flatnonzero(np.diff(d["piece"]) != 0) + 1
    segs = list(zip(np.split(d["t"], cut), np.split(d["r"], cut)))
    return segs if mean_s is None else [(t, _moving_mean(t, v, mean_s)) for t, v in segs]


def _source_marks(ax, data: ReportData, label: bool) -> None:
    rp = data.pieces
    if len(data.offsets) < 2:
        return
    starts = {}
    for pt, src in [*zip(rp.fit, rp.fit_source), *zip(rp.validation, rp.validation_source)]:
        starts[src] = float(pt.log.t[0]) + data.offsets[src]
    for src, t0 in sorted(starts.items()):
        ax.axvline(t0, color="0.3", lw=0.8, ls=":")
        if label:
            ax.annotate(rp.sources[src], (t0, 1.0), xycoords=("data", "axes fraction"), xytext=(2, -2),
                        textcoords="offset points", va="top", fontsize=7, color="0.3")


def residuals(data: ReportData, out: Path) -> Path:
    """residuals.png: one panel per signal group; symlog y (linear inside +-1 noise level)."""
    Figure = require_matplotlib()
    nom, ide = residual_series(data, NOMINAL), residual_series(data, IDENTIFIED)
    groups = [g for g in ("w", "pose", "i") if any(s in ide for s in SIGNAL_GROUPS[g])]
    fig = Figure(figsize=(11, 2.4 * max(len(groups), 1) + 0.9), layout="constrained")
    axs = np.atleast_1d(fig.subplots(max(len(groups), 1), 1, squeeze=False, sharex=True)[:, 0])
    fig.suptitle(f"Weighted residual (predicted - logged) / noise: identified in colour (bold: its {1e3 * MEAN_S:g} ms "
                 "mean; faint: raw), nominal grey; shaded: the validation pieces", fontsize=10)
    rp = data.pieces
    spans = [(float(pt.log.t[a]) + data.offsets[src], float(pt.log.t[b - 1]) + data.offsets[src])
             for pt, src in zip(rp.validation, rp.validation_source) for a, b in pt.cut]
    for ax, g in zip(axs, groups):
        for j, (a, b) in enumerate(spans):
            ax.axvspan(a, b, color="tab:orange", alpha=0.12, lw=0, label="validation" if j == 0 else None)
        ax.axhspan(-1.0, 1.0, color="0.85", alpha=0.5, lw=0, label="±1 noise level")
        for j, s in enumerate(s for s in SIGNAL_GROUPS[g] if s in ide):
            first = j == 0
            ax.plot(*_line(_by_piece(nom[s]), BINS), color="0.45", lw=0.5, alpha=0.2)
            ax.plot(*_line(_by_piece(nom[s], MEAN_S), BINS), color="0.35", lw=0.9, ls="--", alpha=0.6,
                    label="nominal" if first else None)
            ax.plot(*_line(_by_piece(ide[s]), BINS), color=f"C{j}", lw=0.5, alpha=0.3)
            ax.plot(*_line(_by_piece(ide[s], MEAN_S), BINS), color=f"C{j}", lw=1.3, label=s)
        ax.set_yscale("symlog", linthresh=1.0)
        ax.set_ylabel(f"{GROUP_NAMES[g].split(' (')[0]}\n[noise units]")
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.0, 1.0))
        _source_marks(ax, data, ax is axs[0])
    axs[-1].set_xlabel("t [s]" + (" (logs one after the other)" if len(data.offsets) > 1 else ""))
    return write_png(out, fig, DPI)


def _back_to_back(parts, preds) -> tuple[list, list]:
    """The pieces of ``parts`` one after the other: per piece ``(part, pred, rows, tau)`` (``tau`` its time from
    the first piece's start, each piece starting one sample interval after the one before) and the starts."""
    out, starts, tau0 = [], [], 0.0
    for pt, pred in zip(parts, preds):
        for a, b in pt.cut:
            rows = np.arange(a, b)
            t = pt.log.t[rows]
            dt = float(np.median(np.diff(t))) if len(t) > 1 else 0.0
            out.append((pt, pred, rows, tau0 + t - t[0]))
            starts.append((tau0, float(t[0])))
            tau0 += float(t[-1] - t[0]) + dt
    return out, starts


def predicted(data: ReportData, out: Path) -> Path:
    """predicted.png: per logged signal a row; left the pieces back to back, right the first ZOOM_S s."""
    Figure = require_matplotlib()
    rp = data.pieces
    parts, preds, what = rp.validation, data.validation, "validation pieces"
    if not parts:
        parts, preds, what = rp.fit, data.fit, "fitted pieces (nothing was validated)"
    sigs = [s for s in SIGNALS if any(s in pt.factor for pt in parts)]
    pieces, starts = _back_to_back(parts, preds)
    first = float(pieces[0][3][-1]) if pieces else 0.0
    total = float(pieces[-1][3][-1]) if pieces else 0.0
    zoom = min(ZOOM_S, first) if total > 4 * ZOOM_S else None     # a zoom of most of the plot says nothing more
    height, width = 1.55 * len(sigs) + 1.5, 13 if zoom else 10
    fig = Figure(figsize=(width, height))      # a fixed layout (inches): constrained costs seconds at 22 axes
    fig.subplots_adjust(left=1.05 / width, right=1 - 0.2 / width, top=1 - 0.9 / height, bottom=0.75 / height,
                        hspace=0.3, wspace=0.25)
    axs = fig.subplots(len(sigs), 2 if zoom else 1, squeeze=False, sharex="col",
                       width_ratios=(3, 1) if zoom else None)
    fig.suptitle(f"Predicted against logged on the {what}, back to back\n(dotted: a piece's start, restarted "
                 "from the logged state; its log time above" + ("; the pose with the initial offset the fit "
                                                                "profiles out)" if any(pt.offsets for pt in parts)
                                                                else ")"),
                 fontsize=10, y=1 - 0.1 / height)
    series = {(id(pt), k): part_series(pt, pred, k) for pt, pred in zip(parts, preds) for k in (NOMINAL, IDENTIFIED)}
    for i, s in enumerate(sigs):
        mine = [(pt, rows, tau) for pt, _, rows, tau in pieces if s in pt.factor]
        lines = {"logged": [(tau, logged(pt.log)[s][rows]) for pt, rows, tau in mine]}
        for k, name in ((NOMINAL, "nominal"), (IDENTIFIED, "identified")):
            lines[name] = [(tau, series[id(pt), k][s][rows]) for pt, rows, tau in mine]
        for j, ax in enumerate(axs[i]):
            for name, segs in lines.items():
                if j == 1:      # the zoom: its own samples, unreduced
                    segs = [(t[t <= zoom], v[t <= zoom]) for t, v in segs[:1]]
                ax.plot(*_line(segs, BINS if j == 0 else 0), color=COLORS[name], lw=0.7 if name == "logged" else 0.8,
                        ls="--" if name == "nominal" else "-",
                        label=name if name == "logged" else f"{name} predicted")
            ax.grid(True, alpha=0.3)
        unit = UNITS.get(s, UNITS.get(s.rstrip("1234"), ""))
        axs[i, 0].set_ylabel(f"{s} [{unit}]")
    for ax in axs[:, 0]:
        ax.vlines([tau0 for tau0, _ in starts], 0, 1, transform=ax.get_xaxis_transform(), color="0.4", lw=0.6,
                  ls=":")
    for tau0, t0 in starts:
        if len(starts) <= 40:
            axs[0, 0].annotate(f"t={t0:g} s", (tau0, 1.0), xycoords=("data", "axes fraction"), xytext=(2, 2),
                               textcoords="offset points", fontsize=6, color="0.3")
    if zoom:
        axs[0, 1].set_xlim(0.0, zoom)
        axs[0, 1].set_title(f"zoom: the first {zoom:.3g} s", fontsize=9)
        axs[-1, 1].set_xlabel("[s]")
    fig.legend(*axs[0, 0].get_legend_handles_labels(), loc="lower center", ncol=3, fontsize=8)
    axs[-1, 0].set_xlabel(f"time in the {what.split(' (')[0]}, back to back [s]")
    return write_png(out, fig, DPI)


def convergence(res: IdentifyResult, out: Path) -> Path:
    """convergence.png: every evaluation's cost in the order run (Jacobian columns and trial points), the
    trial points marked, the accepted ones joined; a line where a round starts (with what it froze)."""
    Figure = require_matplotlib()
    idf = res.idf
    fig = Figure(figsize=(10, 4.2), layout="constrained")
    ax = fig.subplots()
    costs = np.concatenate([np.asarray(r.history, float) for r in idf.rounds]) if idf.rounds else np.zeros(0)
    pos = costs[np.isfinite(costs) & (costs > 0)]
    floor = float(pos.min()) * 0.5 if pos.size else 1e-30     # a cost of exactly 0 drawn at the bottom
    x0, prev_free, prev_value = 0, None, None
    profile = idf.profile
    for n, r in enumerate(idf.rounds):
        c = np.maximum(np.asarray(r.history, float), floor)
        x = x0 + np.arange(len(c))
        first = n == 0
        ax.plot(x, c, ".", color="0.6", ms=3, label="every parameter set run" if first else None)
        trials = [i for i in r.trials if i < len(c)]
        rejected = [i for i in trials if i not in set(r.accepted)]
        ax.plot(x[rejected], c[rejected], "x", color="tab:red", ms=5, label="trial point, rejected" if first else None)
        acc = [i for i in r.accepted if i < len(c)]
        ax.plot(x[acc], c[acc], "o-", color="tab:blue", ms=4, lw=1.0, label="accepted point" if first else None)
        if profile is not None and (n == 0 or r.values[profile.index] != prev_value):
            # a profiled parameter's next value starts its own rounds
            text = f"{idf.spec.params[profile.index].label} = {r.values[profile.index]:g}"
        elif n > 0:
            froze = [idf.spec.params[i].label for i in (prev_free or ()) if i not in r.free]
            text = f"round {n + 1}" + (f": {', '.join(froze)} frozen" if froze else "")
        else:
            text = None
        if text is not None:
            if n > 0:
                ax.axvline(x0 - 0.5, color="0.3", lw=0.8, ls=":")
            ax.annotate(text, (x0, 1.0), xycoords=("data", "axes fraction"), xytext=(3, -3),
                        textcoords="offset points", va="top", fontsize=8, color="0.3", rotation=90 if profile else 0)
        prev_free, x0 = r.free, x0 + len(c)
        prev_value = r.values[profile.index] if profile is not None else None
    m = max((r.residual.size for r in idf.rounds), default=0)
    if m:       # the cost of a residual of pure noise at the noise levels it is divided by
        ax.axhline(0.5 * m, color="tab:green", lw=0.9, ls="--", label=f"noise level: 0.5 x {m} cells")
    ax.set_yscale("log")
    ax.set_xlabel("evaluation (parameter sets in the order run, all rounds)")
    ax.set_ylabel("cost 0.5 SSR [noise units²]")
    ax.set_title(f"Convergence: {len(idf.rounds)} round(s), status {idf.status}", fontsize=10)
    ax.grid(True, which="major", alpha=0.3)
    fig.legend(*ax.get_legend_handles_labels(), loc="outside lower center", ncol=4, fontsize=8)
    return write_png(out, fig, DPI)


def draw(data: ReportData | None, res: IdentifyResult, out_dir: Path) -> list[Path]:
    """Every figure into ``out_dir`` (``data`` None: the convergence only, the replays did not run).
    MissingMatplotlib before any is drawn where matplotlib is missing."""
    require_matplotlib()
    paths = [convergence(res, out_dir / "convergence.png")]
    if data is not None:
        paths = [residuals(data, out_dir / "residuals.png"), predicted(data, out_dir / "predicted.png"), *paths]
    return paths


__all__ = ["FIGURES", "MissingMatplotlib", "ReportData", "report_data", "residual_series", "residuals", "predicted",
           "convergence", "draw", "require_matplotlib"]
