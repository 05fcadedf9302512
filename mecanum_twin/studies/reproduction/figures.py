"""PNG figures of ``mecanum-twin reproduce``, one per figure of the paper's Section 5, ideal model and twin side
by side (one subplot column per plant).

matplotlib is an optional extra (``pip install 'mecanum-twin[report]'``) and is imported only when a figure
is drawn. No pyplot: figures are ``matplotlib.figure.Figure`` objects rendered by Agg, so nothing global
(backend, open windows) is touched and a headless machine works.

Input: ``series[(path, method, plant)]``, the decimated arrays of :func:`mecanum_twin.studies.reproduction.cases.figure_series`.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

from mecanum_twin.io.files import write_png
from mecanum_twin.blocks.methods import PRESETS

INSTALL_HINT = "pip install 'mecanum-twin[report]' (or: pip install 'matplotlib>=3.8')"

# every preset's colour and display name, from its one declaration (a new preset is drawn without an edit here)
COLORS = {name: p.color for name, p in PRESETS.items()}
LABELS = {name: p.label for name, p in PRESETS.items()}
PLANT_TITLES = {"ideal": "ideal model (eq. 2)", "mujoco": "MuJoCo twin"}
AXIS = ("x", "y", "theta")
DPI = 100


class MissingMatplotlib(RuntimeError):
    """matplotlib is not installed; ``str()`` says what to install."""


def require_matplotlib():
    """Import matplotlib's object API or raise :class:`MissingMatplotlib` naming the package to install."""
    try:
        from matplotlib.figure import Figure  # noqa: PLC0415  (optional extra)
    except ImportError:
        raise MissingMatplotlib(f"figures need matplotlib, which is not installed: {INSTALL_HINT}; "
                                "or pass --no-figures") from None
    return Figure


def _grid(plants, nrows, title, height=2.6, width=6.0, sharey="row"):
    Figure = require_matplotlib()
    fig = Figure(figsize=(width * len(plants), height * nrows + 0.8), layout="constrained")
    axs = np.asarray(fig.subplots(nrows, len(plants), squeeze=False, sharex=True, sharey=sharey))
    fig.suptitle(title)
    for j, pl in enumerate(plants):
        axs[0, j].set_title(PLANT_TITLES.get(pl, pl))
        axs[-1, j].set_xlabel("t [s]")
    return fig, axs


def _methods(series, path, plant):
    return [m for m in COLORS if (path, m, plant) in series]


def _legend(axs, i=0, **kw):
    """A legend on the first column's row ``i``, if anything there has a label (a subset run may have none)."""
    ax = axs[i, 0]
    if ax.get_legend_handles_labels()[0]:
        ax.legend(fontsize=kw.pop("fontsize", 7), loc=kw.pop("loc", "best"), **kw)


# ------------------------------------------------------------------ Figs. 3-5, 11: x-y paths
def paths(series, plants, path, title, out: Path) -> Path:
    """Reference and each method in the x-y plane; the bottom row zooms on the start (initial transient)."""
    Figure = require_matplotlib()
    fig = Figure(figsize=(5.2 * len(plants), 9.6), layout="constrained")
    axs = np.asarray(fig.subplots(2, len(plants), squeeze=False))
    fig.suptitle(title)
    for j, pl in enumerate(plants):
        ms = _methods(series, path, pl)
        if not ms:
            continue
        ref = series[(path, ms[0], pl)]["q_ref"]
        for row, ax in enumerate(axs[:, j]):
            ax.plot(ref[:, 0], ref[:, 1], "k--", lw=1.2, label="reference")
            for m in ms:
                q = series[(path, m, pl)]["q"]
                ax.plot(q[:, 0], q[:, 1], color=COLORS[m], lw=0.9, label=LABELS[m])
            ax.set_aspect("equal", adjustable="datalim" if row == 0 else "box")
            ax.set_xlabel("x [m]")
            ax.set_ylabel("y [m]")
        axs[0, j].set_title(PLANT_TITLES.get(pl, pl))
        # zoom: a box around the start pose that contains every method's first second
        starts = np.concatenate([series[(path, m, pl)]["q"][:100, :2] for m in ms] + [ref[:100, :2]])
        lo, hi = starts.min(0), starts.max(0)
        pad = 0.15 * max(hi - lo) + 1e-3
        axs[1, j].set_xlim(lo[0] - pad, hi[0] + pad)
        axs[1, j].set_ylim(lo[1] - pad, hi[1] + pad)
        axs[1, j].set_title("start (first second)", fontsize=9)
    _legend(axs)
    return write_png(out, fig, DPI)


# ------------------------------------------------------------------ Figs. 6, 12: tracking errors
def errors(series, plants, path, title, out: Path, event_time=None) -> Path:
    """|e_x|, |e_y|, |e_theta| on a log axis (block maxima over 10 control periods)."""
    fig, axs = _grid(plants, 3, title)
    for j, pl in enumerate(plants):
        for m in _methods(series, path, pl):
            s = series[(path, m, pl)]
            for i in range(3):
                axs[i, j].semilogy(s["t"], np.maximum(s["abs_error"][:, i], 1e-12), color=COLORS[m], lw=0.8,
                                   label=LABELS[m])
        for i in range(3):
            axs[i, j].set_ylabel(f"|e_{AXIS[i]}| [{'rad' if i == 2 else 'm'}]")
            axs[i, j].grid(True, which="major", alpha=0.3)
            if event_time is not None:
                axs[i, j].axvline(event_time, color="k", lw=0.8, ls=":")
    _legend(axs)
    return write_png(out, fig, DPI)


# ------------------------------------------------------------------ Fig. 7: sliding surfaces
def surfaces(series, plants, out: Path, path="circle") -> Path:
    """|s_i| on a log axis: linear surface (14) of STSM-HOSMO against the double-power surface (20)."""
    fig, axs = _grid(plants, 3, "Fig. 7: sliding variable |s| (STSM: linear surface (14); RSTSM: double-power (20))")
    for j, pl in enumerate(plants):
        for m in ("stsm-hosmo", "rstsm-hosmo", "rstsm-hgo"):
            s = series.get((path, m, pl))
            if s is None or "abs_s" not in s:
                continue
            for i in range(3):
                axs[i, j].semilogy(s["t"], np.maximum(s["abs_s"][:, i], 1e-12), color=COLORS[m], lw=0.8,
                                   label=LABELS[m])
        for i in range(3):
            axs[i, j].set_ylabel(f"|s_{i + 1}|")
            axs[i, j].grid(True, alpha=0.3)
    _legend(axs)
    return write_png(out, fig, DPI)


# ------------------------------------------------------------------ Figs. 8, 13: c_hat
def c_hat(series, plants, path, title, out: Path, event_time=None) -> Path:
    fig, axs = _grid(plants, 3, title)
    for j, pl in enumerate(plants):
        for m in ("rstsm-hosmo", "rstsm-hgo"):
            s = series.get((path, m, pl))
            if s is None or "c_hat" not in s:
                continue
            for i in range(3):
                axs[i, j].plot(s["t"], s["c_hat"][:, i], color=COLORS[m], lw=1.0, label=LABELS[m])
        for i in range(3):
            axs[i, j].set_ylabel(f"c_hat_{i + 1} [1/s]")
            axs[i, j].grid(True, alpha=0.3)
            axs[i, j].ticklabel_format(axis="y", useOffset=False)
            if event_time is not None:
                axs[i, j].axvline(event_time, color="k", lw=0.8, ls=":")
    _legend(axs)
    return write_png(out, fig, DPI)


# ------------------------------------------------------------------ Fig. 9: observers
def observers(series, plants, out: Path, path="circle") -> Path:
    """Velocity estimate of the HGO (in RSTSM-HGO) and the HOSMO (in RSTSM-HOSMO) against the true velocity,
    and the estimation errors (log)."""
    fig, axs = _grid(plants, 5, "Fig. 9: observers: velocity estimate vs truth (HGO in RSTSM-HGO, HOSMO in RSTSM-HOSMO)",
                     height=2.2)
    names = (("rstsm-hgo", "HGO"), ("rstsm-hosmo", "HOSMO"))
    units = ("m/s", "m/s", "rad/s")
    for j, pl in enumerate(plants):
        for k, (m, name) in enumerate(names):
            s = series.get((path, m, pl))
            if s is None:
                continue
            for i in range(3):
                if k == 0:
                    axs[i, j].plot(s["t"], s["q_v"][:, i], "k-", lw=2.2, alpha=0.35, label="truth")
                axs[i, j].plot(s["t"], s["q_v_hat"][:, i], color=COLORS[m], lw=0.8, ls="-" if k == 0 else "--",
                               label=f"{name} estimate")
            axs[3, j].semilogy(s["t"], np.maximum(np.max(s["abs_vel_est_error"][:, :2], axis=1), 1e-12),
                               color=COLORS[m], lw=0.8, label=f"{name}")
            axs[4, j].semilogy(s["t"], np.maximum(np.max(s["abs_pose_est_error"][:, :2], axis=1), 1e-14),
                               color=COLORS[m], lw=0.8, label=f"{name}")
        for i in range(3):
            axs[i, j].set_ylabel(f"v_{AXIS[i]} [{units[i]}]")
        axs[3, j].set_ylabel("max |v - v_hat|, x/y [m/s]")
        axs[4, j].set_ylabel("max |q - q_hat|, x/y [m]")
        for a in axs[:, j]:
            a.grid(True, alpha=0.3)
    _legend(axs)
    _legend(axs, 3)
    return write_png(out, fig, DPI)


# ------------------------------------------------------------------ Fig. 10: control inputs
def _envelope_rows(series, plants, path, key, ncomp, title, ylabel, out: Path, t_skip=1.0) -> Path:
    """One row per method; each component drawn as its block min/max band. The y range is set by t >= t_skip
    (the initial transient asks for far more) and the overall peak is written in the panel."""
    methods = [m for m in COLORS if any((path, m, pl) in series for pl in plants)]
    fig, axs = _grid(plants, max(1, len(methods)), title, height=2.0, sharey=False)
    comp_colors = ("tab:blue", "tab:orange", "tab:green", "tab:purple")
    for j, pl in enumerate(plants):
        for i, m in enumerate(methods):
            s = series.get((path, m, pl))
            ax = axs[i, j]
            if s is None:
                continue
            lo, hi, t = s[key + "_min"], s[key + "_max"], s["t"]
            for c in range(ncomp):
                ax.fill_between(t, lo[:, c], hi[:, c], color=comp_colors[c], alpha=0.5, lw=0.3,
                                label=f"{key}{'_' + AXIS[c] if ncomp == 3 else c + 1}")
            late = t >= t_skip
            if late.any():
                ymin, ymax = float(lo[late].min()), float(hi[late].max())
                pad = 0.1 * (ymax - ymin) + 1e-9
                ax.set_ylim(ymin - pad, ymax + pad)
            peak = float(max(np.abs(lo).max(), np.abs(hi).max()))
            ax.text(0.99, 0.95, f"{LABELS[m]}: peak |{key}| {peak:.3g} (y range: t >= {t_skip:g} s)",
                    transform=ax.transAxes, ha="right", va="top", fontsize=7)
            ax.set_ylabel(ylabel)
            ax.grid(True, alpha=0.3)
    _legend(axs, fontsize=6, loc="lower left", ncol=ncomp)
    return write_png(out, fig, DPI)


def voltages(series, plants, out: Path, path="circle") -> Path:
    return _envelope_rows(series, plants, path, "U", 4, "Fig. 10: motor voltages U1..U4 (eq. 23), circle", "U [V]", out)


def forces(series, plants, out: Path, path="circle") -> Path:
    return _envelope_rows(series, plants, path, "tau", 3, "Fig. 10: generalized force tau (world frame), circle",
                          "tau [N, N m]", out)


# ------------------------------------------------------------------ the twin's contacts
def slip(series, plants, out: Path, path="circle") -> Path | None:
    if "mujoco" not in plants:
        return None
    fig, axs = _grid(["mujoco"], 1, "Twin only: largest wheel contact slip speed (block max), circle", height=3.0)
    ax = axs[0, 0]
    for m in COLORS:
        s = series.get((path, m, "mujoco"))
        if s is not None and "slip_max" in s:
            ax.semilogy(s["t"], np.maximum(s["slip_max"], 1e-9), color=COLORS[m], lw=0.8, label=LABELS[m])
    ax.set_ylabel("slip [m/s]")
    ax.grid(True, alpha=0.3)
    _legend(axs)
    return write_png(out, fig, DPI)


# ------------------------------------------------------------------ all of them
def figure_tasks(plants, out_dir: Path, load_time: float = 20.0) -> list[tuple]:
    """(function name, paths whose series it draws, args...) for every figure."""
    d = out_dir
    tasks = [
        ("paths", ("circle",), "circle", "Fig. 3: circular reference (25) + disturbance (26)", d / "fig03_circle.png"),
        ("paths", ("eight",), "eight", "Fig. 4: eight-shaped reference + (26)", d / "fig04_eight.png"),
        ("paths", ("anti_c",), "anti_c", "Fig. 5: anti-C-shaped reference + (26)", d / "fig05_anti_c.png"),
        ("errors", ("circle",), "circle", "Fig. 6: tracking error on the circle", d / "fig06_errors.png"),
        ("surfaces", ("circle",), d / "fig07_surfaces.png"),
        ("c_hat", ("circle",), "circle", "Fig. 8: adaptive c_hat (21), circle", d / "fig08_c_hat.png"),
        ("observers", ("circle",), d / "fig09_observers.png"),
        ("voltages", ("circle",), d / "fig10_voltages.png"),
        ("forces", ("circle",), d / "fig10_tau.png"),
        ("paths", ("circle_load",), "circle_load", f"Fig. 11: circle + (26), 50 kg load at {load_time:g} s",
         d / "fig11_load_paths.png"),
        ("errors", ("circle_load",), "circle_load", f"Fig. 12: tracking error, 50 kg load at {load_time:g} s",
         d / "fig12_load_errors.png", load_time),
        ("c_hat", ("circle_load",), "circle_load", f"Fig. 13: c_hat with the 50 kg load at {load_time:g} s",
         d / "fig13_c_hat_load.png", load_time),
    ]
    if "mujoco" in plants:
        tasks.append(("slip", ("circle",), d / "twin_slip.png"))
    return tasks


def _draw(task) -> Path | None:
    name, series, plants, args = task
    return globals()[name](series, plants, *args)


def draw_all(series, plants, out_dir: Path, load_time: float = 20.0, jobs: int = 1) -> list[Path]:
    """Every figure into ``out_dir`` (on ``jobs`` processes: rendering is CPU-bound); returns the files written.
    A figure whose path was not run is skipped."""
    require_matplotlib()
    out_dir.mkdir(parents=True, exist_ok=True)
    have = {k[0] for k in series}
    tasks = []
    for name, paths_needed, *args in figure_tasks(plants, out_dir, load_time):
        if not set(paths_needed) <= have:
            continue
        sub = {k: v for k, v in series.items() if k[0] in paths_needed}   # send each process only its data
        tasks.append((name, sub, list(plants), args))
    if jobs > 1 and len(tasks) > 1:
        from concurrent.futures import ProcessPoolExecutor  # noqa: PLC0415

        with ProcessPoolExecutor(max_workers=min(jobs, len(tasks))) as pool:
            files = list(pool.map(_draw, tasks))
    else:
        files = [_draw(t) for t in tasks]
    return [f for f in files if f is not None]
