"""A log's metadata read once (mecanum_twin/logs/setup.py): typed fields of a twin's log, one line for a bad
value, and replay and identification reading it once per log, not once per prediction."""
from __future__ import annotations

import numpy as np
import pytest

from mecanum_twin.cli.main import main
from mecanum_twin.io.logfile import Log
from mecanum_twin.io.tomlfile import InputError
from mecanum_twin.logs import replay, setup
from mecanum_twin.logs.run import run_to_log
from mecanum_twin.logs.setup import LogSetup, log_setup
from mecanum_twin.model.disturbances import NoDisturbance
from mecanum_twin.model.params import Params


@pytest.fixture(scope="module")
def twin_log(tmp_path_factory):
    out = tmp_path_factory.mktemp("run")
    assert main(["run", "circle", "--quiet", "--set", "duration=1", "--set", "params.m_1=11.0",
                 "--out", str(out)]) == 0
    return run_to_log(out)


def test_a_twin_logs_metadata_as_typed_fields(twin_log):
    s = log_setup(twin_log)
    assert isinstance(s, LogSetup) and s.params == Params(m_1=11.0)
    assert type(s.disturbance).__name__ == "Sinusoidal" and s.events == ()
    assert s.control_period == twin_log.metadata["control_period"] and s.options_for("mujoco") == {}
    assert log_setup(Log(twin_log.t, twin_log.U)) == LogSetup()      # a robot's log names nothing


def test_payload_events_hold_from_the_first_sample_at_or_after_them():
    t = np.arange(6) * 0.1
    log = Log(t, np.zeros((6, 4)), metadata={"events": [{"kind": "payload", "time": 0.25, "mass": 2.0}]})
    np.testing.assert_array_equal(log_setup(log).payload_schedule(log, 0.5), [0.5, 0.5, 0.5, 2.0, 2.0, 2.0])


@pytest.mark.parametrize("meta, needles", [
    ({"params": {"m_1": -1.0}}, ["log metadata", "params.m_1"]),
    ({"disturbance": {"kind": "gusts"}}, ["log metadata", "disturbance.kind", "gusts"]),
    ({"plant_options": {"mujoco": {"solver": 3}}}, ["log metadata", "plant_options.mujoco.solver"]),
    ({"plant_options": {"gazebo": {}}}, ["log metadata", "plant_options.gazebo", "unknown plant"]),
    ({"sensing": {"noise": "x"}}, ["log metadata", "sensing.noise"]),
])
def test_bad_metadata_is_one_line(meta, needles):
    with pytest.raises(InputError) as err:
        log_setup(Log([0.0, 0.1], np.zeros((2, 4)), metadata=meta))
    msg = str(err.value)
    assert "\n" not in msg and all(n in msg for n in needles), msg


def test_identify_reads_each_logs_metadata_once(twin_log, monkeypatch):
    from mecanum_twin.studies.identify.run import identify_logs
    from mecanum_twin.studies.identify.spec import parse_fit

    reads = []
    real = setup.parse_disturbance
    monkeypatch.setattr(setup, "parse_disturbance", lambda *a: reads.append(1) or real(*a))
    monkeypatch.setattr(replay, "log_setup", lambda log: pytest.fail("predict read the metadata again"))
    spec = parse_fit({"plant": "ideal", "fit": {"plant_params.m_1": {"lo": 5.0, "hi": 20.0}},
                      "options": {"segment": 0.25}})
    res = identify_logs([twin_log], spec)
    assert res.replays > 3 and len(reads) == 2       # the fit's part and the held-out part: once each
    assert abs(res.identified.m_1 / 11.0 - 1) < 1e-6   # the log's own disturbance applied, as before


def test_predict_with_a_given_setup_is_the_same(twin_log):
    a = replay.predict(twin_log, "ideal", segment_s=0.25)
    b = replay.predict(twin_log, "ideal", segment_s=0.25, setup=log_setup(twin_log))
    np.testing.assert_array_equal(a.pose, b.pose)
    c = replay.predict(twin_log, "ideal", segment_s=0.25, setup=LogSetup())     # no disturbance, Table 1
    assert c.disturbance == "none" and c.params == (Params(),) and not np.array_equal(a.pose, c.pose)
    assert isinstance(replay.log_disturbance(twin_log), type(log_setup(twin_log).disturbance))
    assert not isinstance(replay.log_disturbance(twin_log), NoDisturbance)
