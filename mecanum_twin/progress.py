"""A one-line progress bar on stderr, for ``simulate(..., progress=bar)``.

Short runs stay silent: nothing is drawn until ``delay`` seconds have passed, so a 1 s run prints nothing.
Redraws are throttled to one per ``interval`` seconds so the bar costs nothing next to the loop.
"""
from __future__ import annotations

import sys
import time


class ProgressBar:
    """Callable as ``bar(k, N)`` (``simulate``'s progress hook); call :meth:`close` when the run ends."""

    def __init__(self, label: str = "", *, stream=None, delay: float = 2.0, interval: float = 0.1,
                 width: int = 30, clock=time.monotonic):
        self.label = label
        self.stream = stream if stream is not None else sys.stderr
        self.delay, self.interval, self.width = delay, interval, width
        self._clock = clock
        self._t0 = clock()
        self._next = self._t0 + delay      # the next time a redraw is allowed
        self._drawn = False
        self._last_len = 0

    def __call__(self, k: int, n: int) -> None:
        now = self._clock()
        if now < self._next and k < n:
            return
        if now - self._t0 < self.delay:    # finished before the delay: stay silent
            return
        self._next = now + self.interval
        self._draw(k, n, now - self._t0)

    def _draw(self, k: int, n: int, elapsed: float) -> None:
        frac = k / n if n > 0 else 1.0
        filled = int(round(self.width * frac))
        bar = "#" * filled + "-" * (self.width - filled)
        eta = elapsed * (1 - frac) / frac if frac > 0 else float("nan")
        eta_s = f"{eta:5.0f} s left" if eta == eta else "   ?  s left"
        line = f"{self.label} [{bar}] {100 * frac:5.1f}%  {elapsed:5.0f} s elapsed, {eta_s}"
        pad = " " * max(0, self._last_len - len(line))   # erase leftovers of a longer previous line
        self.stream.write("\r" + line + pad)
        self.stream.flush()
        self._last_len = len(line)
        self._drawn = True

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
