"""The series declaration (mecanum_twin/sim/series.py) drives the Result, timeseries.csv, docs/outputs.md and the
recording: every declared series appears in each, nothing else does, and a new entry is enough to add one."""
from __future__ import annotations

import csv
import io
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest
from rerun.chunk import RrdReader

from mecanum_twin import recording, simulate_batch
from mecanum_twin import simulate
from mecanum_twin.sim.outputs import timeseries_csv
from mecanum_twin.plants import PlantInfo
from mecanum_twin.sim.scenario import build_scenario
from mecanum_twin.sim.series import ARRAYS, GROUPS, SERIES, Group, csv_table
from mecanum_twin.sim.simulate import build_blocks

ROOT = Path(__file__).resolve().parents[1]


class _Reporting:
    """The ideal plant, reporting a slip and a diagnostic as a twin does (lazily, as functions)."""

    def __init__(self, inner):
        self.inner = inner

    def __getattr__(self, name):
        return getattr(self.inner, name)

    def info(self):
        i = self.inner.info()
        return PlantInfo(i.q_v, i.wheel_speed, slip=lambda: np.repeat(i.q_v[:, :1], 4, axis=1),
                         diagnostics=lambda: {"height": i.q_v[:, 2:3] + 1.0})


@pytest.fixture(scope="module")
def twin_like():
    """RSTSM (it has s and c_hat) on a plant that reports slip and diagnostics: every declared series."""
    sc = build_scenario({"duration": 0.3, "method": "rstsm-hosmo", "supply": {"U_max": 150.0}}, "all.toml")
    plant, _, _ = build_blocks(sc)
    return simulate(sc, plant=_Reporting(plant))


def _declared_columns(drive: str | None = "voltage") -> list[str]:
    """The declared columns a run on ``drive`` writes (None: every drive's)."""
    return [c for s in SERIES for x in (s.members if isinstance(s, Group) else (s,)) for c in x.columns
            if drive is None or getattr(x, "drive", "") in ("", drive)]


def test_names_are_unique_and_every_series_is_a_result_attribute(twin_like):
    names = [s.name for s in SERIES] + [m.name for g in GROUPS for m in g.members]
    assert len(names) == len(set(names))
    n = len(twin_like.t)
    for s in ARRAYS:
        arr = getattr(twin_like, s.name)
        if s.drive == "speed":          # a speed drive's series: absent from a voltage-driven run
            assert arr is None, s.name
            continue
        assert arr.shape == ((n,) if s.name == "t" else (n, s.width)), s.name
    assert set(twin_like.internals) == {"s", "c_hat"} and set(twin_like.diagnostics) == {"height"}
    np.testing.assert_array_equal(twin_like.diagnostics["height"][:, 0], twin_like.q_v[:, 2] + 1.0)
    np.testing.assert_array_equal(twin_like.slip[:, 3], twin_like.q_v[:, 0])


def test_csv_header_is_the_declared_columns_in_order(twin_like):
    header = next(csv.reader(io.StringIO(timeseries_csv(twin_like))))
    assert header == _declared_columns()
    assert "x" in header and "slip4" in header and "c_hat3" in header
    assert not any(c.startswith(("height", "vx_d")) for c in header)   # diagnostics, q_v_ref: not written


def test_docs_table_is_the_declaration():
    text = (ROOT / "docs" / "outputs.md").read_text(encoding="utf-8")
    assert csv_table() in text, "docs/outputs.md's timeseries.csv table: paste mecanum_twin.sim.series.csv_table()"
    rows = csv_table().splitlines()[2:]
    assert len(rows) == sum(1 for s in SERIES for x in (s.members if isinstance(s, Group) else (s,)) if x.columns)
    for c in _declared_columns(None):      # each column named, or the end of a range `U1` .. `U4`
        assert any(f"`{c}`" in r or (f"`{c[:-1]}1` .. `" in r) for r in rows), c


def _plot_entities(path: Path, root: str) -> set[str]:
    prefix = f"{root}/plots/"
    return {c.entity_path[len(prefix):] for c in RrdReader(path).store().stream()
            if c.entity_path.startswith(prefix) and not c.is_static}


def test_recording_panels_are_the_declared_ones(twin_like, tmp_path):
    path = tmp_path / "all.rrd"
    recording.write_recording([twin_like], str(path), labels=["run"])
    panels = {x.panel.entity for s in SERIES for x in (s.members if isinstance(s, Group) else (s,)) if x.panel}
    assert panels >= {"error", "tau", "voltage", "wheel_speed", "s", "c_hat", "slip"}
    # besides the declared panels: the position-error summary and the supply limit's two lines
    assert _plot_entities(path, "/runs/run") == panels | {"position_error", "voltage_limit"}


def test_not_kept_runs_have_empty_declared_series():
    sc = build_scenario({"duration": 0.05}, "a.toml")
    res = simulate_batch([sc, sc], keep=[1])[0]
    for s in ARRAYS:
        arr = getattr(res, s.name)
        assert arr is None if s.optional else arr.shape == ((0,) if s.name == "t" else (0, s.width)), s.name
    assert res.internals == {} and res.diagnostics == {} and res.metrics["rms_error"]


ADD_ONE_ENTRY = """
import importlib.util, sys, types
import numpy as np
spec = importlib.util.find_spec("mecanum_twin")
pkg = types.ModuleType("mecanum_twin")          # the package without its __init__, so that series.py is
pkg.__path__ = list(spec.submodule_search_locations)   # the first module of it to load: then add one entry
sys.modules["mecanum_twin"] = pkg
from mecanum_twin.sim import series as S
S.SERIES = S.SERIES + (S.Series(
    "tau_applied", ("N", "N", "N m"), "loop", "the force the observer is told (after the supply limit)",
    ("tau_ax", "tau_ay", "tau_atheta"), read="tau_applied",
    panel=S.Panel("tau_applied", "τ", "applied force", ("τa_x", "τa_y", "τa_θ"), ("N", "N", "N m"))),)
S.ARRAYS = tuple(s for s in S.SERIES if isinstance(s, S.Series))
S.BY_NAME = {s.name: s for s in S.ARRAYS}
from mecanum_twin.sim.scenario import build_scenario
from mecanum_twin.sim.simulate import simulate
from mecanum_twin.sim.outputs import timeseries_csv
from mecanum_twin import recording
from rerun.chunk import RrdReader
res = simulate(build_scenario({"duration": 0.2, "supply": {"U_max": 3.0}}, "x.toml"))
clipped = np.abs(res.U).max(1) >= 3.0
assert clipped.any() and not clipped.all()
np.testing.assert_allclose(res.tau_applied[~clipped], res.tau[~clipped], rtol=1e-9, atol=1e-9)
assert np.abs(res.tau_applied[clipped] - res.tau[clipped]).max() > 1.0
header = timeseries_csv(res).splitlines()[0].split(",")
assert header[-3:] == ["tau_ax", "tau_ay", "tau_atheta"], header
recording.write_recording([res], sys.argv[1], labels=["run"])
got = [c for c in RrdReader(sys.argv[1]).store().stream() if c.entity_path == "/runs/run/plots/tau_applied"]
assert got and any(not c.is_static for c in got)
print("ok", res.tau_applied.shape)
"""


def test_adding_a_series_is_one_entry(tmp_path):
    """One Series appended to SERIES (before the rest of the package loads) is logged by the loop, is a Result
    attribute, a CSV column and a recording panel, with nothing else edited."""
    out = subprocess.run([sys.executable, "-c", textwrap.dedent(ADD_ONE_ENTRY), str(tmp_path / "x.rrd")],
                         cwd=ROOT, capture_output=True, text=True, timeout=240)
    assert out.returncode == 0, out.stderr[-2000:]
    assert out.stdout.split() == ["ok", "(201,", "3)"]
