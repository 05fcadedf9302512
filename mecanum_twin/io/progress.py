"""A one-line progress bar on stderr, for ``simulate(..., progress=bar)``.

Short runs stay silent: nothing is drawn until ``delay`` seconds have passed, so a 1 s run prints nothing.
The time left is estimated from the pace since the first report, so what came before it (the first chunk's
compile of the kernels, :mod:`mecanum_twin.compiled`) does not count as progress.
On a terminal the bar is one line redrawn with carriage returns, at most once per ``interval`` seconds, so it
costs nothing next to the loop. Where the stream is not a terminal (CI, a log file, a pipe) there are no
carriage returns: a plain line each time another :data:`PLAIN_STEP_PERCENT` of the run is done, which a log
reader sees as separate lines.

Hand-written rather than a library's: it is one bar, and rich (which detects non-terminals; tqdm by default
does not) would be a new dependency of the package for it.
"""
from __future__ import annotations

import sys
import time

PLAIN_STEP_PERCENT = 10      # not a terminal: one line per this much progress


def is_terminal(stream) -> bool:
    """Whether ``stream`` is an interactive terminal (a stream without ``isatty`` counts as not)."""
    try:
        return bool(stream.isatty())
    except (AttributeError, ValueError):     # no isatty, or a closed stream
        return False


class ProgressBar:
    """Callable as ``bar(k, N)`` (``simulate``'s progress hook); call :meth:`close` when the run ends.

    ``tty``: draw the redrawn bar (True) or plain lines (False); default: whether ``stream`` is a terminal."""

    def __init__(self, label: str = "", *, stream=None, delay: float = 2.0, interval: float = 0.1,  # noqa: PLR0913
                 width: int = 30, clock=time.monotonic, tty: bool | None = None):
        self.label = label
        self.stream = stream if stream is not None else sys.stderr
        self.tty = is_terminal(self.stream) if tty is None else tty
        self.delay, self.interval, self.width = delay, interval, width
        self._clock = clock
        self._t0 = clock()
        self._next = self._t0 + delay      # the next time a redraw is allowed
        self._drawn = False
        self._last_len = 0
        self._printed_step = -1            # plain lines: the last PLAIN_STEP_PERCENT step printed
        self._first = None                 # (time, k) of the first report: the pace is measured from there

    def __call__(self, k: int, n: int) -> None:
        now = self._clock()
        if self._first is None:
            self._first = (now, k)
        if now < self._next and k < n:
            return
        if now - self._t0 < self.delay:    # finished before the delay: stay silent
            return
        self._next = now + self.interval
        if self.tty:
            self._draw(k, n, now - self._t0)
        else:
            self._plain(k, n, now - self._t0)

    def _text(self, k: int, n: int, elapsed: float) -> str:
        frac = k / n if n > 0 else 1.0
        filled = int(round(self.width * frac))
        bar = "#" * filled + "-" * (self.width - filled)
        t1, k1 = self._first if self._first is not None else (self._t0, 0)
        done = k - k1                      # the steps since the first report, in the seconds since it
        eta = (self._t0 + elapsed - t1) * (n - k) / done if done > 0 else float("nan")
        eta_s = f"{eta:5.0f} s left" if eta == eta else "   ?  s left"
        return f"{self.label} [{bar}] {100 * frac:5.1f}%  {elapsed:5.0f} s elapsed, {eta_s}"

    def _draw(self, k: int, n: int, elapsed: float) -> None:
        line = self._text(k, n, elapsed)
        pad = " " * max(0, self._last_len - len(line))   # erase leftovers of a longer previous line
        self.stream.write("\r" + line + pad)
        self.stream.flush()
        self._last_len = len(line)
        self._drawn = True

    def _plain(self, k: int, n: int, elapsed: float) -> None:
        step = int(100 * (k / n if n > 0 else 1.0)) // PLAIN_STEP_PERCENT
        if step > self._printed_step:
            self._printed_step = step
            self.stream.write(self._text(k, n, elapsed) + "\n")
            self.stream.flush()

    def close(self) -> None:
        """Erase the bar (only if one was drawn), so what is printed next starts on a clean line."""
        if self._drawn:
            self.stream.write("\r" + " " * self._last_len + "\r")
            self.stream.flush()
            self._drawn = False

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()
        return False
