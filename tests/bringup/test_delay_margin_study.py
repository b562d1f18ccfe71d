"""The plants of beam_bringup.delay_margin_study: the delayed one exact with no delay, and the
commands shifted by whole samples with one; the gauge tip the bridge's (2.27) of the strain."""

from __future__ import annotations

from beam_control.closed_loop import simulate_closed_loop
from beam_control.controller_parameters import parameter_defaults, settings_from_parameters
from beam_control.controllers import VibrationController
from beam_plant.sensors import tip_from_strain
import numpy as np
import pytest

from beam_bringup.delay_margin_study import (
    DelayedPlant,
    gain_overrides,
    GaugeTip,
    last_second_rms,
    plant,
    RATE_HZ,
)

SAMPLES = 400


def controller() -> VibrationController:
    return VibrationController(1.0 / RATE_HZ, settings_from_parameters(parameter_defaults()))


def test_no_delay_is_the_plant_itself() -> None:
    direct = simulate_closed_loop(plant(), controller(), SAMPLES)
    delayed = simulate_closed_loop(DelayedPlant(plant(), 0), controller(), SAMPLES)
    np.testing.assert_array_equal(delayed.tip_true_m, direct.tip_true_m)
    np.testing.assert_array_equal(delayed.command_v, direct.command_v)


@pytest.mark.parametrize('delay', [1, 3])
def test_the_command_reaches_the_plant_delay_samples_late(delay: int) -> None:
    run = simulate_closed_loop(DelayedPlant(plant(), delay), controller(), SAMPLES)
    # The voltage reported at sample k is what was applied over [t_(k-1), t_k): the command
    # of sample k - 1 - delay (0 V before the first).
    np.testing.assert_array_equal(run.applied_voltage_v[1:delay + 1], 0.0)
    np.testing.assert_allclose(run.applied_voltage_v[delay + 1:],
                               run.command_v[:SAMPLES - delay - 1], rtol=0, atol=1e-12)


def test_the_gauge_tip_is_the_bridges_tip_of_the_measured_strain() -> None:
    direct, gauge = plant(), GaugeTip(plant())
    for _ in range(50):
        seen, own = gauge.sample(), direct.sample()
        assert seen.measured[0] == pytest.approx(
            float(tip_from_strain(own.measured[1], direct.config.beam.setup)), rel=1e-15)
        np.testing.assert_array_equal(seen.measured[1:], own.measured[1:])
        np.testing.assert_array_equal(seen.true, own.true)
        gauge.advance(5.0)
        direct.advance(5.0)


def test_the_hil_gains_are_the_scenarios_and_keep_usde_damping_on_the_gauge_tip() -> None:
    assert gain_overrides('profile') == {}
    assert gain_overrides('hil_virtual_crio') == {'beta': 20.0, 'measurement_lowpass_hz': 20.0}
    free = last_second_rms(None, 0)
    # Three samples late on the gauge's tip: worse than no control with the profile's gains,
    # damped with the scenario's.
    assert last_second_rms('usde', 3, 'gauge', 'profile') > free
    assert last_second_rms('usde', 3, 'gauge', 'hil_virtual_crio') < 1e-6 * free
