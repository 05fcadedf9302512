"""A log replayed on each plant in turn (``mecanum-twin replay``), and the files the replay writes: ``replay.json``
(:func:`~mecanum_twin.logs.replay.compare`) and ``replay.csv`` (:func:`~mecanum_twin.logs.replay.replay_table`);
docs/logs.md, "Replay". Its Rerun recording is :func:`mecanum_twin.recording.replay.write_replay_recording`'s."""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from mecanum_twin.io.files import atomic_write, float_table_csv, write_json
from mecanum_twin.io.logfile import Log, LogError
from mecanum_twin.logs import replay
from mecanum_twin.model.params import params_dict


@dataclass
class Replayed:
    """Each plant's :class:`~mecanum_twin.logs.replay.Prediction` (those done where a Ctrl-C stopped them), the
    comparison with the log and whether it was interrupted."""

    preds: dict
    report: dict
    interrupted: bool


def replay_plants(log: Log, plants, params, segment_s, options: dict, source: str, *, setup=None,
                  params_source: dict | None = None, inputs: str | None = None) -> Replayed | None:
    """``log`` predicted on each of ``plants`` in turn (``options[plant]``: its options), compared with the log;
    ``source`` names the log in its errors and in the report; ``setup``: its metadata read once
    (:func:`~mecanum_twin.logs.setup.log_setup`); ``params_source``: where the parameters came from
    (:meth:`~mecanum_twin.logs.param_sources.ParamSources.to_json`), kept in the report with the values;
    ``inputs``: what drives the plants (:func:`~mecanum_twin.logs.replay.replay_inputs`). A
    Ctrl-C keeps the plants done; None where it came before the first."""
    preds, interrupted = {}, False
    try:
        for name in plants:
            try:
                pred = replay.predict(log, name, params, segment_s, options[name], setup=setup, inputs=inputs)
            except LogError as exc:     # the log's rows and timing: named with its file
                raise LogError(f"{source}: {str(exc).removeprefix('log: ')}") from None
            preds[name] = pred
            if pred.interrupted:
                interrupted = True
                break
    except KeyboardInterrupt:
        interrupted = True
    if not preds:
        return None
    report = replay.compare(log, preds)
    report["replay"]["interrupted"] = interrupted
    report["replay"]["log"] = source
    if params_source is not None:
        report["replay"]["params"] = {**params_source, "values": params_dict(next(iter(preds.values())).params[0])}
    return Replayed(preds, report, interrupted)


def write_replay(out: Path, log: Log, done: Replayed) -> list[Path]:
    """``replay.json`` and ``replay.csv`` in ``out``: the paths written."""
    header, table = replay.replay_table(log, done.preds)
    atomic_write(out / "replay.csv", float_table_csv(header, table))
    write_json(out / "replay.json", done.report)
    return [out / "replay.json", out / "replay.csv"]
