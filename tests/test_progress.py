"""The progress bar: redrawn with carriage returns on a terminal, plain lines (or nothing) elsewhere."""
import io

from mecanum_twin.io.progress import PLAIN_STEP_PERCENT, ProgressBar, is_terminal


class _Clock:
    def __init__(self):
        self.t = 0.0

    def __call__(self):
        return self.t


class _Terminal(io.StringIO):
    def isatty(self):
        return True


def _drive(bar, clock, n=10_000, seconds=5.0):
    for k in range(1, n + 1):
        clock.t = k * seconds / n
        bar(k, n)
    bar.close()


def test_non_terminal_stream_gets_plain_lines_without_carriage_returns():
    clock, buf = _Clock(), io.StringIO()           # a log file, CI: not a terminal
    bar = ProgressBar("run", stream=buf, clock=clock)
    assert not bar.tty
    _drive(bar, clock)
    text = buf.getvalue()
    assert "\r" not in text
    lines = text.splitlines()
    # drawing starts after the 2 s delay (40 %): one line per PLAIN_STEP_PERCENT from there, the last at 100 %
    assert len(lines) == 100 // PLAIN_STEP_PERCENT - 4 + 1
    assert lines[0].startswith("run [") and "100.0%" in lines[-1] and text.endswith("\n")
    percents = [float(line.split("]")[1].split("%")[0]) for line in lines]
    assert percents == sorted(percents) and percents[0] >= 40.0


def test_non_terminal_short_run_prints_nothing():
    clock, buf = _Clock(), io.StringIO()
    bar = ProgressBar("x", stream=buf, clock=clock)
    _drive(bar, clock, n=100, seconds=1.9)
    assert buf.getvalue() == ""


def test_terminal_is_detected_and_redrawn_in_place():
    clock, buf = _Clock(), _Terminal()
    bar = ProgressBar("run", stream=buf, clock=clock)
    assert bar.tty and is_terminal(buf)
    _drive(bar, clock)
    text = buf.getvalue()
    assert "\n" not in text and text.count("\r") > 10


def test_a_stream_without_isatty_counts_as_no_terminal():
    class Sink:
        def __init__(self):
            self.parts = []

        def write(self, s):
            self.parts.append(s)

        def flush(self):
            pass

    s = Sink()
    clock = _Clock()
    bar = ProgressBar("run", stream=s, clock=clock)
    _drive(bar, clock)
    assert not is_terminal(s) and s.parts and not any("\r" in p for p in s.parts)
