"""Forgotten steps when the package is extended (docs/extending.md): each test here fails when a new entry was
declared in one place but not carried through the others."""
import numpy as np
import pytest

from mecanum_twin.sim.scenario import load_scenario
from mecanum_twin.blocks.sensing import SENSING_OPTIONS, PoseSensor, SensorSpec, encoder_readings

# A value other than the default for every [sensing] key: a new sensor effect needs one here (the tests below
# then check that the sensor's shortcut for an ideal sensor does not skip it).
NON_DEFAULT = {"noise_std": [1e-3, 2e-3, 3e-3], "quantization": [1e-3, 1e-3, 1e-3], "sample_period": 0.002,
               "delay_steps": 2, "encoder_counts_per_rev": 64, "wheel_speed_noise_std": 0.1,
               "wheel_speed_source": "counts"}
# The wheel encoders' keys change the log a run writes (run --log-out), not what the controller sees: the
# paper's controller reads the pose only, so for these the pose the controller sees must stay the true one.
ENCODER_KEYS = {"encoder_counts_per_rev", "wheel_speed_noise_std", "wheel_speed_source"}
POSE_KEYS = sorted(set(SENSING_OPTIONS) - ENCODER_KEYS)


def test_every_sensing_key_has_a_trial_value():
    assert set(NON_DEFAULT) == set(SENSING_OPTIONS), "give the new [sensing] key a non-default value here"


def _sensed(key):
    value = NON_DEFAULT[key]
    text = repr(value).replace("'", '"')
    sc = load_scenario("circle", ["duration=0.01", f"sensing.{key}={text}"])
    sensor = PoseSensor([sc.sensing], [sc.seed])
    rng = np.random.default_rng(0)
    q = np.cumsum(rng.normal(0.0, 0.01, (6, 1, 3)), axis=0)       # a moving pose, 6 control steps
    seen = np.array([sensor.measure(q[k], k) for k in range(6)])
    return sc, sensor, q, seen


@pytest.mark.parametrize("key", POSE_KEYS)
def test_every_sensor_effect_changes_what_the_controller_sees(key):
    sc, sensor, q, seen = _sensed(key)
    assert not sc.sensing.ideal and not sensor.ideal
    assert not np.array_equal(seen, q), f"sensing.{key} = {NON_DEFAULT[key]} changes nothing the controller sees"


@pytest.mark.parametrize("key", sorted(ENCODER_KEYS))
def test_every_encoder_effect_changes_the_log_and_not_the_controller(key):
    sc, sensor, q, seen = _sensed(key)
    assert sc.sensing.ideal and sensor.ideal and np.array_equal(seen, q)    # the controller's pose: untouched
    assert not sc.sensing.encoder_ideal, f"SensorSpec.encoder_ideal does not know sensing.{key}"
    rng = np.random.default_rng(1)
    w = np.cumsum(rng.normal(0.0, 1.0, (50, 4)), axis=0)                  # wheel speeds [rad/s], 50 steps
    ideal = encoder_readings(SensorSpec(), sc.control_period, w, sc.seed)
    logged = encoder_readings(sc.sensing, sc.control_period, w, sc.seed)
    assert any(not np.array_equal(a, b, equal_nan=True) for a, b in zip(ideal, logged)), \
        f"sensing.{key} = {NON_DEFAULT[key]} changes nothing in the logged encoders"
