"""What a tune writes: ``tuned.toml``, ``history.csv``, ``report.md``, ``convergence.png`` (docs/tuning.md).

Every file is written atomically (:func:`mecanum_twin.io.files.atomic_write`); numbers keep full precision
(``repr``), so ``history.csv`` reads back to the same floats (that is what ``--resume`` relies on).
"""
from __future__ import annotations

import csv
import io
import math
import os
from pathlib import Path

from mecanum_twin.data import SCENARIO_DIR
from mecanum_twin.io.files import atomic_write, toml_value
from mecanum_twin.studies.tune.objective import PENALTY, RunScore, describe
from mecanum_twin.io.tomlfile import read_toml
from mecanum_twin.studies.tune.spec import TuneError, TuneSpec

FIXED = ("generation", "candidate", "evaluation")
PER_RUN = ("error", "heading", "effort", "score", "status")
FIGURE = "convergence.png"


# ------------------------------------------------------------------ history.csv
def history_header(spec: TuneSpec) -> list[str]:
    runs = [f"{rs.name}_{k}" for rs in spec.scenarios for k in PER_RUN]
    return [*FIXED, *spec.space.labels, "objective", *runs]


def history_csv(spec: TuneSpec, candidates) -> str:
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(history_header(spec))
    for c in candidates:
        per = [x for s in c.scores for x in (repr(s.error), repr(s.heading), repr(s.effort), repr(s.score), s.status)]
        w.writerow([c.generation, c.index, c.evaluation, *map(repr, c.values), repr(c.objective), *per])
    return buf.getvalue()


def read_history(path: Path, spec: TuneSpec) -> list[dict]:
    """The rows of an earlier ``history.csv`` of the same tune (``--resume``); [] if there is none."""
    if not path.is_file():
        return []
    try:
        text = path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise TuneError(f"--resume: {path}: cannot read: {exc}") from None
    rows = list(csv.reader(io.StringIO(text)))
    header = history_header(spec)
    if not rows or rows[0] != header:
        raise TuneError(f"--resume: {path}: its columns are not this tune's ({', '.join(header[3:-1])}); "
                        "remove the file or drop --resume")
    n = len(spec.space)
    out = []
    try:
        for r in rows[1:]:
            per = r[4 + n:]
            scores = [RunScore(error=float(per[i]), heading=float(per[i + 1]), effort=float(per[i + 2]),
                               score=float(per[i + 3]), status=per[i + 4]) for i in range(0, len(per), len(PER_RUN))]
            out.append({"generation": int(r[0]), "candidate": int(r[1]), "values": [float(x) for x in r[3:3 + n]],
                        "objective": float(r[3 + n]), "scores": scores})
    except (ValueError, IndexError):
        raise TuneError(f"--resume: {path}: line {len(out) + 2} is not a history row; remove the file or drop "
                        "--resume") from None
    return out


# ------------------------------------------------------------------ tuned.toml
def set_args(params: dict) -> str:
    """The tuned gains as ``--set`` options for ``mecanum-twin run``."""
    return " ".join(f"--set 'params.{k}={toml_value(v)}'" for k, v in params.items())


def tuned_toml(spec: TuneSpec, params: dict, summary: str) -> str:
    lines = [f"# Tuned gains: mecanum-twin tune {spec.source} ({spec.method} on the {spec.plant} plant).",
             *[f"# {s}" for s in summary.splitlines()],
             "# Use: paste the [params] table into a scenario file, or pass the gains to run/compare as",
             f"#   {set_args(params)}",
             "[params]"]
    lines += [f"{k} = {toml_value(v)}" for k, v in params.items()]
    return "\n".join(lines) + "\n"


def tuned_overrides(path: str | os.PathLike) -> dict:
    """A ``tuned.toml``'s gains as overrides for :func:`mecanum_twin.load_scenario` (``{"params.c": [..]}``)."""
    raw = read_toml(Path(path), TuneError)[0]
    params = raw.get("params")
    if not isinstance(params, dict):
        raise TuneError(f"{path}: params: expected a [params] table of gains")
    return {f"params.{k}": v for k, v in params.items()}


# ------------------------------------------------------------------ convergence.png
def draw_convergence(outcome, default_objective: float, path: Path) -> Path:
    """Objective vs evaluations: every candidate (penalized ones on a band at the top) and the best so far."""
    from matplotlib.figure import Figure  # optional extra: the command checks it is installed first

    ev = [c.evaluation for c in outcome.candidates]
    obj = [c.objective for c in outcome.candidates]
    ok = [(e, o) for e, o in zip(ev, obj) if o < PENALTY]
    fig = Figure(figsize=(6.4, 3.6), dpi=100)
    ax = fig.add_subplot()
    if ok:
        ax.scatter(*zip(*ok), s=8, color="tab:gray", alpha=0.6, label="candidate")
    shown = [o for _, o in ok] + ([default_objective] if math.isfinite(default_objective) else [])
    top = max(shown) if shown else 1.0
    bad = [e for e, o in zip(ev, obj) if o >= PENALTY]
    if bad:
        ax.scatter(bad, [top * 1.5] * len(bad), s=10, marker="x", color="tab:red", label="penalized (diverged, ...)")
    ax.step(ev, outcome.best_so_far(), where="post", color="tab:blue", label="best so far")
    if math.isfinite(default_objective):
        ax.axhline(default_objective, color="tab:orange", ls="--", label="default gains")
    ax.set_yscale("log")
    ax.set_xlabel("evaluated candidates")
    ax.set_ylabel("objective [m]")
    ax.legend(fontsize=8, loc="best")
    ax.grid(alpha=0.3)
    fig.tight_layout()
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp.png")
    try:
        fig.savefig(tmp)
        os.replace(tmp, path)
    finally:
        tmp.unlink(missing_ok=True)
    return path


# ------------------------------------------------------------------ report.md
def _mm(v: float) -> str:
    return "-" if v != v else f"{1e3 * v:.4g}"


def _g(v: float) -> str:
    return "-" if v != v else f"{v:.4g}"


def _vec(v) -> str:
    return ", ".join(f"{x:.4g}" for x in v) if isinstance(v, (list, tuple)) else f"{v:.4g}"


def gains_table(spec: TuneSpec, default_params, tuned: dict) -> list[str]:
    dims = {d.param: [] for d in spec.space.dims}
    for d in spec.space.dims:
        dims[d.param].append(f"{d.label}: [{d.lo:g}, {d.hi:g}] {d.scale}")
    rows = ["| gain | default | tuned | search range |", "|---|---|---|---|"]
    for k, v in tuned.items():
        rows.append(f"| {k} | {_vec(getattr(default_params, k))} | {_vec(v)} | {'; '.join(dims[k])} |")
    return rows


def check_table(spec: TuneSpec, c) -> list[str]:
    rows = [f"| scenario | duration [s] | {spec.objective.error} [mm] default | tuned | heading error [mrad] "
            f"default | tuned | {spec.objective.effort} default | tuned | status default / tuned |",
            "|---|---|---|---|---|---|---|---|---|"]
    for rs, d, a, b in zip(c.runs, c.duration_s, c.default, c.tuned):
        rows.append(f"| {rs.name} | {d:g} | {_mm(a.error)} | {_mm(b.error)} | {_mm(a.heading)} | {_mm(b.heading)} | "
                    f"{_g(a.effort)} | {_g(b.effort)} | {a.status} / {b.status} |")
    rows.append(f"| **objective** | | **{_g(c.objective(spec, 'default'))}** | **{_g(c.objective(spec, 'tuned'))}** "
                f"| | | | | {c.verdict(spec)} |")
    return rows


def summary_lines(spec: TuneSpec, checks) -> list[str]:
    """One line per check: default vs tuned objective and the verdict (printed and in the report)."""
    out = []
    for c in checks:
        where = f"{c.title} ({c.plant}{', ' + c.note.split(' (')[0] if c.note else ''})"
        if c.skipped:
            out.append(f"{where}: not checked: {c.skipped}")
        else:
            out.append(f"{where}: objective default {_g(c.objective(spec, 'default'))} -> tuned "
                       f"{_g(c.objective(spec, 'tuned'))}: {c.verdict(spec)}")
    return out


def report_md(spec: TuneSpec, meta: dict, outcome, default_params, tuned: dict, checks, figure: str | None) -> str:
    best = outcome.best
    tuning = next(c for c in checks if c.key == "tuning")
    r = tuning.ratio(spec)
    L = [f"# Tune: {spec.name}", "", *([spec.description, ""] if spec.description else []),
         f"Command: `{meta['command']}` ({meta['date']}, {meta['machine']}).",
         "",
         f"- Method **{spec.method}** tuned on the **{spec.plant}** plant, scenarios: "
         f"{', '.join(rs.name for rs in spec.scenarios)}"
         + (f" (every run shortened to {meta['duration']:g} s)" if meta.get("duration") else "") + ".",
         f"- Objective: {describe(spec.objective)}.",
         f"- Search: differential evolution ({spec.strategy}, mutation {spec.mutation[0]:g}-{spec.mutation[1]:g}, "
         f"recombination {spec.recombination:g}), seed {spec.seed}, {outcome.generations} generations x "
         f"{spec.population} candidates = {len(outcome.candidates)} evaluated (budget {spec.budget}); each "
         f"generation is one batch of {spec.population} x {len(spec.scenarios)} runs on {meta.get('where') or str(meta['jobs']) + ' process(es)'}"
         + (f"; {outcome.replayed} read back from history.csv (--resume)" if outcome.replayed else "") + ".",
         f"- Time: search {meta['search_s']:.1f} s, validation {meta['checks_s']:.1f} s, total {meta['total_s']:.1f} s.",
         "",
         "## Gains", "", *gains_table(spec, default_params, tuned), "",
         f"Best candidate: evaluation {best.evaluation} (generation {best.generation}), objective {_g(best.objective)}. "
         f"The search started from the default gains (projected on the search space: objective "
         f"{_g(outcome.candidates[0].objective)}).", "",
         f"**On the tuning scenarios the tuned objective is {r:.2f}x better than the default gains' "
         f"({_g(tuning.objective(spec, 'default'))} -> {_g(tuning.objective(spec, 'tuned'))}).**", "",
         "## Validation: do the tuned gains transfer?", "",
         *[f"- {s}" for s in summary_lines(spec, checks)], ""]
    for c in checks:
        L += [f"### {c.title[0].upper() + c.title[1:]} ({c.plant} plant)", ""]
        if c.note:
            L += [f"Runs {c.note}.", ""]
        L += ([f"Not checked: {c.skipped}.", ""] if c.skipped else [*check_table(spec, c), ""])
    L += ["## Convergence", ""]
    L += ([f"![objective vs evaluations]({figure})", ""] if figure else
          [f"(No figure: {meta.get('figure_note', 'matplotlib is not installed')}.)", ""])
    L += ["Every candidate and its objective: `history.csv`. The tuned gains: `tuned.toml`, for `run`/`compare`:",
          "", "```", f"mecanum-twin run {_shown_path(spec.scenarios[0].path)} {set_args(tuned)}", "```", ""]
    return "\n".join(L)


def _shown_path(path: str) -> str:
    """A shipped scenario as the checkout's ``scenarios/`` link shows it; any other file as given."""
    p = Path(path)
    return f"scenarios/{p.name}" if p.parent == SCENARIO_DIR else path


def write_text(path: Path, text: str) -> None:
    try:
        atomic_write(path, text)
    except OSError as exc:
        raise TuneError(f"--out {path.parent}: cannot write {path.name}: {exc.strerror or exc}") from None
