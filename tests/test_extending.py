"""Forgotten steps when the package is extended (docs/extending.md): each test here fails when a new entry was
declared in one place but not carried through the others."""
import numpy as np
import pytest

from mecanum_twin.scenario import load_scenario
from mecanum_twin.sensing import SENSING_OPTIONS, PoseSensor

# A value other than the default for every [sensing] key: a new sensor effect needs one here (the test below
# then checks that the sensor's shortcut for an ideal sensor does not skip it).
NON_DEFAULT = {"noise_std": [1e-3, 2e-3, 3e-3], "quantization": [1e-3, 1e-3, 1e-3], "sample_period": 0.002,
               "delay_steps": 2}


def test_every_sensing_key_has_a_trial_value():
    assert set(NON_DEFAULT) == set(SENSING_OPTIONS), "give the new [sensing] key a non-default value here"


@pytest.mark.parametrize("key", sorted(SENSING_OPTIONS))
def test_every_sensor_effect_changes_what_the_controller_sees(key):
    value = NON_DEFAULT[key]
    text = repr(value).replace("'", '"')
    sc = load_scenario("circle", ["duration=0.01", f"sensing.{key}={text}"])
    sensor = PoseSensor([sc.sensing], [sc.seed])
    rng = np.random.default_rng(0)
    q = np.cumsum(rng.normal(0.0, 0.01, (6, 1, 3)), axis=0)       # a moving pose, 6 control steps
    seen = np.array([sensor.measure(q[k], k) for k in range(6)])
    assert not sc.sensing.ideal and not sensor.ideal
    assert not np.array_equal(seen, q), f"sensing.{key} = {value} changes nothing the controller sees"
