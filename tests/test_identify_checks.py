"""Issue 18, the rest: ``--params identified.toml`` on ``sweep`` and ``tune`` (the two-command route of
docs/calibration.md), the coverage of the 95 % intervals through the replay, and lifted data, which carry no
chassis mass."""
from __future__ import annotations

import csv
import io
import textwrap
from pathlib import Path

from mecanum_twin.cli import main

IDENTIFIED = "[plant_params]\nm_1 = 11.5\nk_v = 0.004\n"      # as identify writes it (plus a commented [params])
BASE = """
name = "short_circle"
duration = 0.3
method = "rstsm-hgo"
[trajectory]
kind = "circle"
radius = 0.5
omega = 0.3141592653589793
[disturbance]
kind = "sinusoidal"
[initial]
offset = [0.0, 0.0, 0.0]
"""


def _rows(path: Path) -> list[list[str]]:
    """A CSV without the columns that time things (they differ between any two runs)."""
    rows = list(csv.reader(io.StringIO(path.read_text())))
    keep = [i for i, h in enumerate(rows[0]) if not (h.endswith("_s") or "time" in h or h == "wall")]
    return [[r[i] for i in keep] for r in rows]


def _files(tmp_path: Path) -> tuple[Path, Path, Path]:
    """identified.toml, the base scenario without plant_params, the same with the file's values in it."""
    (tmp_path / "identified.toml").write_text(IDENTIFIED)
    (tmp_path / "bad.toml").write_text("[params]\nm_1 = 11.5\n")
    (tmp_path / "base.toml").write_text(BASE)
    (tmp_path / "with.toml").write_text(BASE + "[plant_params]\nm_1 = 11.5\nk_v = 0.004\n")
    return tmp_path / "identified.toml", tmp_path / "base.toml", tmp_path / "with.toml"


SWEEP = """
name = "s"
base = "{base}"
methods = ["pid"]
seed = 7
[grid]
"params.eps" = [0.05, 0.02]
{extra}
"""


def test_sweep_params_file_is_the_base_scenario_s_plant_params(tmp_path):
    """``sweep --params identified.toml``: the same runs.csv as a base scenario with the file's values in its
    [plant_params]; the sweep's own keys win (a grid over m_1 keeps its values); a bad file: exit 2."""
    from mecanum_twin.sweep.command import _apply_params
    from mecanum_twin.sweep.expand import expand
    from mecanum_twin.sweep.spec import load_sweep

    ident, base, with_ = _files(tmp_path)
    for name, b in (("a", base), ("b", with_), ("c", base)):
        (tmp_path / f"{name}.toml").write_text(SWEEP.format(base=b, extra=""))
    argv = ["--jobs", "1", "--quiet"]
    assert main(["sweep", str(tmp_path / "a.toml"), "--params", str(ident), "--out", str(tmp_path / "oa"), *argv]) == 0
    assert main(["sweep", str(tmp_path / "b.toml"), "--out", str(tmp_path / "ob"), *argv]) == 0
    assert main(["sweep", str(tmp_path / "c.toml"), "--out", str(tmp_path / "oc"), *argv]) == 0
    a, b, c = (_rows(tmp_path / o / "runs.csv") for o in ("oa", "ob", "oc"))
    assert a == b and a != c
    (tmp_path / "g.toml").write_text(SWEEP.format(base=base, extra='"plant_params.m_1" = [9.0, 10.0]'))
    sw = load_sweep(tmp_path / "g.toml")
    _apply_params(sw, str(ident))
    runs = expand(sw).runs
    assert [r.raw["plant_params"]["m_1"] for r in runs] == [9.0, 9.0, 10.0, 10.0] or \
        sorted(r.raw["plant_params"]["m_1"] for r in runs) == [9.0, 9.0, 10.0, 10.0]
    assert all(r.raw["plant_params"]["k_v"] == 0.004 for r in runs)
    assert main(["sweep", str(tmp_path / "a.toml"), "--params", str(tmp_path / "bad.toml"), "--out",
                 str(tmp_path / "od"), *argv]) == 2


TUNE = """
method = "rstsm-hgo"
scenarios = ["{scenario}"]
seed = 0
budget = 5
[search]
population = 5
[[parameters]]
name = "c"
axes = "shared"
bounds = [0.5, 10000.0]
scale = "log"
[validation]
held_out = []
twin_duration = 0.3
"""


def test_tune_params_file_is_every_run_s_plant_params(tmp_path, capsys):
    """``tune --params identified.toml``: the same history.csv as a tune on a scenario with the file's values in
    its [plant_params], not the one without; a bad file: exit 2, one line."""
    ident, base, with_ = _files(tmp_path)
    for name, s in (("a", base), ("b", with_)):
        (tmp_path / f"t{name}.toml").write_text(TUNE.format(scenario=s))

    def tune(f, out, *extra):
        return main(["tune", str(tmp_path / f), "--out", str(tmp_path / out), "--quiet", "--no-figures", *extra])

    assert tune("ta.toml", "oa", "--params", str(ident)) == 0
    assert tune("tb.toml", "ob") == 0
    assert tune("ta.toml", "oc") == 0
    a, b, c = (_rows(tmp_path / o / "history.csv")[1:] for o in ("oa", "ob", "oc"))   # header: scenario names
    assert a == b and a != c
    capsys.readouterr()
    assert tune("ta.toml", "od", "--params", str(tmp_path / "bad.toml")) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "bad.toml" in err and "[plant_params]" in err
