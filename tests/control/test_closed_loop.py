"""simulate_closed_loop with the real PlantSimulation: order of operations and determinism."""

from __future__ import annotations

import dataclasses

from beam_plant.plant import PlantConfig, PlantSimulation
import numpy as np
from numpy.testing import assert_allclose, assert_array_equal
import pytest

from beam_control.closed_loop import ClosedLoopRun, simulate_closed_loop
from beam_control.controllers import (
    ControllerSettings,
    one_mode_model_from_modal,
    VibrationController,
)
from beam_control.metrics import settling_time_s

RATE_HZ = 800.0


def noisy_plant(modes: int = 1) -> PlantSimulation:
    """The physical Galerkin beam (not the published presets), with tip noise."""
    return PlantSimulation(PlantConfig(model='galerkin', modes=modes, sample_rate_hz=RATE_HZ,
                                       tip_release_m=0.01, tip_noise_std_m=1e-5,
                                       noise_seed=42))


def usde_controller() -> VibrationController:
    """The USDE law on the plant's own first mode (b_bar = -0.16 m/(s^2 V) here)."""
    modal = noisy_plant().model.modal_parameters()
    model = one_mode_model_from_modal(modal.natural_frequency[0], modal.damping_ratio[0],
                                      modal.input_gain[0])
    return VibrationController(1.0 / RATE_HZ, ControllerSettings(law='usde', model=model))


def test_no_control_equals_the_open_loop_plant() -> None:
    run = simulate_closed_loop(noisy_plant(modes=2), VibrationController(
        1.0 / RATE_HZ, ControllerSettings(law='none')), 1000)
    measured, true = noisy_plant(modes=2).batch(np.zeros(1000))
    assert_array_equal(run.tip_measured_m, measured[:, 0])
    assert_array_equal(run.strain_measured, measured[:, 1])
    assert_array_equal(run.tip_true_m, true[:, 0])
    assert_array_equal(run.applied_voltage_v, 0.0)
    assert_array_equal(run.command_v, 0.0)


def test_runs_are_deterministic_and_follow_the_documented_order() -> None:
    n = 600
    progress: list[tuple[int, int]] = []
    run = simulate_closed_loop(noisy_plant(), usde_controller(), n,
                               progress=lambda done, total: progress.append((done, total)))
    again = simulate_closed_loop(noisy_plant(), usde_controller(), n)
    for field in dataclasses.fields(ClosedLoopRun):
        assert_array_equal(getattr(run, field.name), getattr(again, field.name),
                           err_msg=field.name)
    assert progress == [(n, n)]
    # the loop by hand: sample, step on (measured tip, measured voltage), advance
    plant, ctrl = noisy_plant(), usde_controller()
    commands = []
    for _ in range(n):
        sample = plant.sample()
        step = ctrl.step(sample.measured[0], sample.measured[2])
        plant.advance(step.command_v)
        commands.append(step.command_v)
    assert_array_equal(run.command_v, commands)
    # the voltage reported at k + 1 is the one applied after the command of sample k
    assert_array_equal(run.applied_voltage_v[1:], run.applied_command_v[:-1])
    assert_allclose(run.time_s, np.arange(n) / RATE_HZ, rtol=1e-15, atol=0)
    assert run.stamp_ns.dtype == np.int64
    control = run.control
    assert_array_equal(control.parameters, run.parameters)
    assert control.row(5).command_v == run.command_v[5]


def test_control_shortens_the_free_vibration() -> None:
    free = simulate_closed_loop(noisy_plant(), VibrationController(
        1.0 / RATE_HZ, ControllerSettings(law='none')), int(2 * RATE_HZ))
    controlled = simulate_closed_loop(noisy_plant(), usde_controller(), int(2 * RATE_HZ))
    assert settling_time_s(controlled.time_s, controlled.tip_true_m) < 0.5
    assert settling_time_s(free.time_s, free.tip_true_m) == np.inf  # still ringing at 2 s
    with pytest.raises(ValueError, match='n_samples'):
        simulate_closed_loop(noisy_plant(), usde_controller(), -1)
    empty = simulate_closed_loop(noisy_plant(), usde_controller(), 0)
    assert empty.command_v.shape == (0,) and empty.parameters.shape == (0, 2)
