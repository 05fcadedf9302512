"""A recording of finished runs: all of them in one file (or viewer), each under ``/runs/<label>``."""
from __future__ import annotations

import rerun as rr

from mecanum_twin.model.params import Params
from mecanum_twin.recording.layout import about_markdown, blueprint, error_peak, view_box
from mecanum_twin.recording.logger import RunLogger, RunSpec, safe_label
from mecanum_twin.recording.panels import result_log
from mecanum_twin.recording.sinks import Stream


def unique_labels(labels: list[str]) -> list[str]:
    """The labels, a later one that would share an entity path with an earlier one numbered ``-2``, ``-3``."""
    seen: dict[str, int] = {}
    out = []
    for lab in labels:
        n = seen.get(safe_label(lab), 0)
        seen[safe_label(lab)] = n + 1
        out.append(lab if n == 0 else f"{lab}-{n + 1}")
    return out


def write_recording(results: list, path: str | None, *, labels: list[str] | None = None, spawn: bool = False,
                    connect: str | None = None) -> None:
    """Write the runs into one recording at ``path`` (atomically) and/or stream it to a viewer.

    ``labels`` name the runs (default ``<method>-<plant>``); each run lives under ``/runs/<label>``.
    """
    if not results:
        raise ValueError("write_recording: no results")
    if labels is None:
        labels = [f"{r.method}-{r.plant}" for r in results]
    if len(labels) != len(results):
        raise ValueError(f"write_recording: {len(labels)} labels for {len(results)} results")
    if path is None and not spawn and connect is None:
        raise ValueError("write_recording: give a path, spawn=True or connect=ADDR")
    labels = unique_labels(list(labels))
    logs = [result_log(r) for r in results]
    specs = [RunSpec.of(lab, i, d.keys(), len(results) > 1) for i, (lab, d) in enumerate(zip(labels, logs))]
    stream = Stream(path, spawn, connect)
    try:
        rec = stream.rec
        center, extent = view_box(results[0].q_ref)
        rec.send_blueprint(blueprint(specs, center, extent, error_peak(results)), make_active=True, make_default=True)
        rec.log("/about", rr.TextDocument(about_markdown(specs), media_type=rr.MediaType.MARKDOWN), static=True)
        for res, d, spec in zip(results, logs, specs):
            sc = res.scenario
            t_end = float(res.t[-1]) if len(res.t) else 0.0
            logger = RunLogger(rec, spec, sc.plant_params if sc is not None else Params())
            logger.log_static(res.q_ref, sc.U_max if sc is not None else None, t_end)
            logger.rows(d, 0, len(res.t))
            logger.finish(res, t_end)
        stream.close()
    except BaseException:
        stream.abort()
        raise
