"""What an identification writes (issue 18, "Outputs"), from an :class:`~.identifiability.Identification`:

* :func:`identified_toml`: ``identified.toml``'s text, a ``[plant_params]`` table of every fitted value (a frozen
  one at its nominal value, with the reason as a comment) and the same values as a commented ``[params]``
  table for the controller's model;
* :func:`summary`: identify.json's parameter and solver part (the command adds ``fit`` and ``validation``, the
  per-signal errors it gets from the replay, and ``engine_s``);
* :func:`parameter_table`: report.md's parameter table, and :func:`correlation_table` its correlation matrix;
* :func:`validation_recording`: ``validation.rrd``, the Rerun recording of the validation replay (the logged
  robot as a ghost beside the nominal and the identified predictions, :mod:`mecanum_twin.recording.replay`).

The ``identify`` command (:mod:`.command`) writes them, with the errors of :mod:`.run`.
"""
from __future__ import annotations

import math

from mecanum_twin.io.files import toml_value
from mecanum_twin.model.params import Params
from mecanum_twin.studies.identify.identifiability import Identification, summary


def identified_values(idf: Identification, base: Params = Params()) -> dict[str, object]:
    """``{field: value}`` of every fitted field (a vector field whole, its other entries from ``base``)."""
    p = idf.spec.to_params(idf.result.values, base)
    return {name: getattr(p, name) for name in dict.fromkeys(q.name for q in idf.spec.params)}


def identified_toml(idf: Identification, base: Params = Params(), *, header: str = "") -> str:
    """identified.toml: a scenario (or ``--params FILE``) reads its ``[plant_params]`` table."""
    frozen = {idf.spec.params[i].name for i in idf.frozen}
    reasons = {idf.spec.params[i].label: r for i, r in idf.frozen.items()}
    lines = [f"# {line}" for line in header.splitlines()] if header else []
    lines += [f"# identified by mecanum-twin identify (fit file: {idf.spec.source}; status: {idf.status})",
              "# parameters the data did not determine are at their nominal value, said below and in identify.json",
              "[plant_params]"]
    values = identified_values(idf, base)
    for name, v in values.items():
        note = "; ".join(f"{k}: {reasons[k]}" for k in reasons if k == name or k.startswith(name + "["))
        comment = f"   # not identifiable, {note}" if name in frozen or note else ""
        lines.append(f"{name} = {toml_value(v)}{comment}")
    lines += ["", "# The same values for the controller's model (uncomment to give the controller the identified",
              "# robot too; the paper's controller is designed on its nominal Table 1):", "# [params]"]
    lines += [f"# {name} = {toml_value(v)}" for name, v in values.items()]
    return "\n".join(lines) + "\n"


def _g(x) -> str:
    return "-" if x is None else ("inf" if isinstance(x, float) and math.isinf(x) else f"{x:.5g}")


def parameter_table(idf: Identification) -> str:
    """report.md's parameter table (Markdown)."""
    rows = ["| parameter | unit | nominal | identified | 95 % interval | identifiable | reason |",
            "|---|---|---|---|---|---|---|"]
    for key, e in idf.parameters().items():
        ci = "-" if e["ci95"] is None else f"[{_g(e['ci95'][0])}, {_g(e['ci95'][1])}]"
        ok = {True: "yes", False: "**no**", None: "?"}[e["identifiable"]]
        rows.append(f"| `{key.removeprefix('plant_params.')}` | {e['unit'] or '-'} | {_g(e['nominal'])} | "
                    f"{_g(e['value'])} | {ci} | {ok} | {e['reason'] or ''} |")
    return "\n".join(rows) + "\n"


def correlation_table(idf: Identification) -> str:
    """report.md's correlation matrix of the free parameters (Markdown)."""
    c = idf.correlation()
    if not c["labels"]:
        return "(no correlation: the fit was interrupted or nothing was free)\n"
    rows = ["| | " + " | ".join(f"`{n}`" for n in c["labels"]) + " |", "|---" * (len(c["labels"]) + 1) + "|"]
    for n, row in zip(c["labels"], c["matrix"]):
        rows.append(f"| `{n}` | " + " | ".join("-" if x is None else f"{x:+.2f}" for x in row) + " |")
    return "\n".join(rows) + "\n"


RECORDED_ROWS = 10_000      # validation.rrd holds at most about this many rows (about 0.5 kB each per signal group)


def recording_stride(data) -> int:
    """Every how many rows of the validation pieces validation.rrd keeps: 1, or the smallest stride that keeps
    at most :data:`RECORDED_ROWS` (a 1 kHz log's 10 s; each piece's first and last row always kept)."""
    n = sum(b - a for pt in data.pieces.validation for a, b in pt.cut)
    return max(1, -(-n // RECORDED_ROWS))


def validation_log(data, stride: int = 1):
    """The validation pieces of :class:`~.figures.ReportData` as one log on the figures' time axis (every
    ``stride``-th row of each piece, and its last), with the nominal and identified predictions at its rows
    (the pose as the fit compares it, :func:`~.run.part_series`: each piece's initial offset profiled out where
    ``options.pose_offsets``) and each row's piece: ``(log, {"nominal": Prediction, "identified":
    Prediction}, piece)``; None where nothing was validated."""
    import dataclasses

    import numpy as np

    from mecanum_twin.io.logfile import Log
    from mecanum_twin.studies.identify.run import IDENTIFIED, NOMINAL, part_series

    rp = data.pieces
    if not rp.validation:
        return None
    cols: dict[str, list] = {}
    piece, n = [], 0
    for pt, pred, src in zip(rp.validation, data.validation, rp.validation_source):
        rows = np.concatenate([np.unique(np.r_[np.arange(a, b, stride), b - 1]) for a, b in pt.cut])
        piece.append(n + pred.piece_of[rows])
        n += len(pt.cut)
        log = pt.log
        ser = [part_series(pt, pred, k) for k in range(len(pred.params))]     # the pose as the fit compares it
        got = {"t": log.t[rows] + data.offsets[src], "U": log.U[rows] if log.U is not None else pred.U[IDENTIFIED, rows],
               "pose_p": np.stack([np.column_stack([d[c][rows] for c in ("x", "y", "theta")]) for d in ser]),
               "w_p": pred.w[:, rows], "i_p": None if pred.i is None else pred.i[:, rows]}
        for name in ("w", "pose", "i"):
            v = getattr(log, name)
            got[name] = None if v is None else v[rows]
        for k, v in got.items():
            cols.setdefault(k, []).append(v)
    cat = {k: (None if any(x is None for x in v) else np.concatenate(v, axis=1 if k.endswith("_p") else 0))
           for k, v in cols.items()}
    log = Log(cat["t"], cat["U"], w=cat["w"], pose=cat["pose"], i=cat["i"], metadata={},
              segments=((0, len(cat["t"])),))
    first = data.validation[0]
    preds = {name: dataclasses.replace(first, params=(first.params[k],), pose=cat["pose_p"][k:k + 1],
                                       w=cat["w_p"][k:k + 1], i=None if cat["i_p"] is None else cat["i_p"][k:k + 1],
                                       pieces=(), piece_of=np.concatenate(piece))
             for name, k in (("nominal", NOMINAL), ("identified", IDENTIFIED))}
    return log, preds, np.concatenate(piece)


def validation_recording(data, path) -> int:
    """Write ``validation.rrd`` at ``path``: the validation pieces replayed (:func:`validation_log`, at
    :func:`recording_stride`) through :func:`~mecanum_twin.recording.replay.write_replay_recording`, the
    trails broken at each restart. Returns the stride; 0 (nothing written) where nothing was validated."""
    from mecanum_twin.recording.replay import write_replay_recording

    stride = recording_stride(data)
    got = validation_log(data, stride)
    if got is None:
        return 0
    log, preds, piece = got
    write_replay_recording(path, log, preds, piece)
    return stride
