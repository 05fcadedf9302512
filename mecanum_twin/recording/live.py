"""Streaming a run while it goes: a monitor for the loop that sends its chunks to a viewer and/or a file."""
from __future__ import annotations

import atexit
import time
import weakref

import rerun as rr

from mecanum_twin.model.params import Params
from mecanum_twin.recording.layout import about_markdown, blueprint, view_box
from mecanum_twin.recording.logger import RunLogger, RunSpec
from mecanum_twin.recording.panels import result_log
from mecanum_twin.recording.sinks import Stream

LIVE_SEND_INTERVAL_S = 0.2   # coalesce the loop's 100-step chunks into one send per this much wall time

_LIVE: "weakref.WeakSet[LiveRecorder]" = weakref.WeakSet()


@atexit.register
def _close_unfinished() -> None:
    """At exit, recorders never finished (Ctrl-C, or a caller that skipped ``finish``): viewers get the rows
    seen so far, half-written files are dropped."""
    for r in list(_LIVE):
        if not r._done and r._logger is not None:
            try:
                r._send()
            except Exception:  # noqa: BLE001  (exiting anyway: closing the sinks matters more)
                pass
        r.abort()


class LiveRecorder:
    """Monitor for ``simulate(..., monitors=[rec])``: streams the run to a viewer (and/or a file) while it goes.

    Rows are sent with ``send_columns`` as the loop reports them, coalesced to one send per
    :data:`LIVE_SEND_INTERVAL_S` of wall time. Call :meth:`finish` with the result to log the run's text and
    close the stream; ``with LiveRecorder(...) as rec:`` discards a half-written file if the run raises.
    ``scenario`` (optional) lets the drawing use its parameters and supply limit from the first chunk; without
    it the default ``Params`` are drawn until :meth:`finish` corrects them.
    """

    def __init__(self, label: str, *, spawn: bool = False, connect: str | None = None, path: str | None = None,
                 scenario=None):
        self.label, self.scenario = label, scenario
        self._stream = Stream(path, spawn, connect)
        self._logger: RunLogger | None = None
        self._log, self._sent, self._pending, self._t_send = None, 0, 0, 0.0
        self._done = False
        _LIVE.add(self)

    def on_chunk(self, log: dict, k0: int, k1: int) -> None:
        if self._done or not self._stream.active:
            return
        self._log, self._pending = log, k1
        if self._logger is None:
            self._start(log)
        if time.perf_counter() - self._t_send >= LIVE_SEND_INTERVAL_S:
            self._send()

    def _start(self, log: dict) -> None:
        sc = self.scenario
        spec = RunSpec.of(self.label, 0, log.keys())
        rec = self._stream.rec
        center, extent = view_box(log["q_ref"])   # the loop samples the whole reference before the first step
        rec.send_blueprint(blueprint([spec], center, extent), make_active=True, make_default=True)
        rec.log("/about", rr.TextDocument(about_markdown([spec]), media_type=rr.MediaType.MARKDOWN), static=True)
        self._logger = RunLogger(rec, spec, sc.plant_params if sc is not None else Params())
        if sc is not None:
            self._logger.log_static(log["q_ref"], sc.U_max, sc.duration)
        else:
            self._logger.log_static(log["q_ref"])

    def _send(self) -> None:
        if self._pending > self._sent:
            self._logger.rows(self._log, self._sent, self._pending)
            self._sent = self._pending
        self._t_send = time.perf_counter()

    def finish(self, result) -> None:
        """Send the last rows and the run's text (scenario, parameters, metrics), then close the stream."""
        if self._done:
            return
        try:
            if self._stream.active:
                if self._logger is None:      # no chunk seen (e.g. a zero-length run): log from the result
                    self.on_chunk(result_log(result), 0, len(result.t))
                self._send()
                self._logger.finish(result, float(result.t[-1]) if len(result.t) else 0.0)
            self._stream.close()
        except BaseException:
            self._stream.abort()
            raise
        finally:
            self._done = True

    def abort(self) -> None:
        """Stop without finishing: close the sinks and delete the unfinished file (never ``path`` itself)."""
        if not self._done:
            self._done = True
            self._stream.abort()

    def __enter__(self) -> "LiveRecorder":
        return self

    def __exit__(self, exc_type, exc, tb) -> None:
        if exc_type is not None:
            self.abort()
