"""The injected input disturbance of the plant: a matched force the controller cannot see."""

import math

import numpy as np
from numpy.testing import assert_allclose
import pytest

from beam_plant.plant import (
    disturbance_v,
    PlantConfig,
    PlantConfigError,
    PlantSimulation,
)


def test_disturbance_is_the_step_plus_the_sine():
    cfg = PlantConfig(model='thesis_one_mode', disturbance_step_v=2.0,
                      disturbance_step_time_s=0.5, disturbance_sine_amplitude_v=0.3,
                      disturbance_sine_frequency_hz=3.0)
    assert disturbance_v(cfg, 0.25) == pytest.approx(0.3 * math.sin(2 * math.pi * 0.75))
    assert disturbance_v(cfg, 0.5) == pytest.approx(2.0 + 0.3 * math.sin(2 * math.pi * 1.5))


def test_disturbance_acts_like_an_unreported_input():
    """With d(t) added after the limits, the beam moves as if commanded u + d(t_k)."""
    n = 400
    disturbed = PlantConfig(model='thesis_one_mode', tip_release_m=0.0, disturbance_step_v=5.0,
                            disturbance_step_time_s=0.1, disturbance_sine_amplitude_v=1.0,
                            disturbance_sine_frequency_hz=7.0)
    clean = disturbed.replace(disturbance_step_v=0.0, disturbance_sine_amplitude_v=0.0)
    commands = np.full(n, 1.0)
    measured, true = PlantSimulation(disturbed).batch(commands)
    equivalent = commands + np.array(
        [disturbance_v(disturbed, k / disturbed.sample_rate_hz) for k in range(n)])
    reference_measured, reference_true = PlantSimulation(clean).batch(equivalent)
    assert_allclose(true[:, :2], reference_true[:, :2], rtol=0, atol=1e-15)
    # The applied-voltage channel reports the command only, never the disturbance.
    assert_allclose(measured[1:, 2], 1.0, rtol=0, atol=0)
    assert np.max(np.abs(true[:, 0])) > 1e-3


@pytest.mark.parametrize('name, value', [
    ('disturbance_step_v', math.inf), ('disturbance_sine_amplitude_v', 2e4),
    ('disturbance_step_time_s', -1.0), ('disturbance_sine_frequency_hz', math.nan)])
def test_bad_disturbance_settings_are_named(name, value):
    with pytest.raises(PlantConfigError, match=name):
        PlantConfig(**{name: value})
