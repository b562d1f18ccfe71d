"""The gate that takes the controller's model from an estimator's modal estimate."""

from __future__ import annotations

import numpy as np
import pytest

from beam_control.model_update import ModalModel, ModelUpdateGate, ModelUpdateSettings

RATE_HZ = 100.0


def _stream(seconds: float, omega: float, zeta: float, gain: float,
            excitation: float = 1.0) -> tuple[np.ndarray, ...]:
    n = int(round(seconds * RATE_HZ))
    t = np.arange(n) / RATE_HZ
    return (t, np.full(n, omega), np.full(n, zeta), np.full(n, gain), np.full(n, excitation))


def test_a_steady_excited_estimate_is_taken_after_the_steady_time() -> None:
    gate = ModelUpdateGate(ModelUpdateSettings(steady_time_s=0.5, min_interval_s=10.0))
    updates = gate.batch(*_stream(2.0, 114.0, 0.005, -3.0))
    # The stretch starts at sample 0 and is long enough at t = 0.5 s (sample 50).
    assert [index for index, _ in updates] == [50]
    assert updates[0][1] == ModalModel(114.0, 0.005, -3.0)
    assert gate.model == ModalModel(114.0, 0.005, -3.0)
    model = gate.model.nominal()
    assert model.stiffness == pytest.approx(114.0 ** 2, rel=1e-15)
    assert model.damping == pytest.approx(2 * 0.005 * 114.0, rel=1e-15)


def test_no_update_below_the_excitation_threshold_or_for_invalid_estimates() -> None:
    gate = ModelUpdateGate(ModelUpdateSettings(excitation_threshold=0.5, steady_time_s=0.1))
    assert gate.batch(*_stream(2.0, 100.0, 0.01, 1.0, excitation=0.4)) == []
    t, omega, zeta, gain, excitation = _stream(2.0, 100.0, 0.01, 1.0)
    assert gate.batch(t, omega, zeta, gain, excitation, valid=False) == []
    omega[::5] = np.nan                       # never steady for 0.1 s
    assert gate.batch(t, omega, zeta, gain, excitation) == []
    assert gate.model is None


def test_an_estimate_that_wanders_is_not_steady() -> None:
    gate = ModelUpdateGate(ModelUpdateSettings(steady_time_s=0.5, steady_tolerance=0.01))
    t, omega, zeta, gain, excitation = _stream(3.0, 100.0, 0.01, 1.0)
    omega *= 1.0 + 0.05 * np.sin(2 * np.pi * 3.0 * t)      # 5 % at 3 Hz
    assert gate.batch(t, omega, zeta, gain, excitation) == []


def test_each_update_moves_the_model_by_at_most_the_set_fraction() -> None:
    initial = ModalModel(50.0, 0.02, 2.0)      # the true beam: 100 rad/s, 0.01, 3.0
    settings = ModelUpdateSettings(steady_time_s=0.2, max_relative_change=0.5,
                                   min_interval_s=1.0)
    gate = ModelUpdateGate(settings, initial)
    updates = gate.batch(*_stream(5.0, 100.0, 0.01, 3.0))
    models = [model for _, model in updates]
    assert models[0] == ModalModel(75.0, 0.01, 3.0)
    assert models[1] == ModalModel(100.0, 0.01, 3.0)
    times = [index / RATE_HZ for index, _ in updates]
    assert np.all(np.diff(times) >= settings.min_interval_s)
    assert gate.updates == len(updates)


def test_an_estimate_of_the_other_input_gain_sign_is_refused_and_counted() -> None:
    gate = ModelUpdateGate(ModelUpdateSettings(steady_time_s=0.2), ModalModel(100.0, 0.01, 3.0))
    assert gate.batch(*_stream(2.0, 100.0, 0.01, -3.0)) == []
    assert gate.sign_conflicts > 0
    assert gate.model == ModalModel(100.0, 0.01, 3.0)


def test_batch_equals_step_and_reset_starts_over() -> None:
    rng = np.random.default_rng(3)
    t, omega, zeta, gain, excitation = _stream(6.0, 100.0, 0.01, 3.0)
    omega = omega * (1.0 + 0.003 * rng.standard_normal(omega.size))
    excitation = np.where(t < 1.0, 0.0, 1.0)
    settings = ModelUpdateSettings(excitation_threshold=0.5, steady_time_s=0.3)
    gate = ModelUpdateGate(settings, ModalModel(60.0, 0.02, 2.0))
    stepped = [(k, m) for k, row in enumerate(zip(t, omega, zeta, gain, excitation))
               if (m := gate.step(*row)) is not None]
    gate.reset()
    assert gate.model == ModalModel(60.0, 0.02, 2.0)
    assert gate.batch(t, omega, zeta, gain, excitation) == stepped
    assert stepped and stepped[0][0] >= 130      # excitation from 1 s, then 0.3 s steady


@pytest.mark.parametrize('field, value', [
    ('excitation_threshold', -1.0), ('steady_time_s', 0.0), ('steady_tolerance', 0.0),
    ('max_relative_change', -0.1), ('min_interval_s', float('nan'))])
def test_bad_settings_are_refused_by_name(field: str, value: float) -> None:
    with pytest.raises(ValueError, match=field):
        ModelUpdateSettings(**{field: value})


def test_an_estimate_that_agrees_with_the_model_is_no_update() -> None:
    gate = ModelUpdateGate(ModelUpdateSettings(steady_time_s=0.2, min_interval_s=0.5))
    updates = gate.batch(*_stream(5.0, 100.0, 0.01, 3.0))
    assert len(updates) == 1 and gate.updates == 1
