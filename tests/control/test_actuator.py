"""ActuatorGuard: clipping, slew limiting and non-finite requests, step against batch."""

from __future__ import annotations

import math

import numpy as np
from numpy.testing import assert_array_equal
import pytest

from beam_control.actuator import ActuatorGuard, ActuatorLimits


@pytest.mark.parametrize('changes, field', [
    ({'voltage_min_v': math.nan}, 'voltage_min_v'),
    ({'voltage_max_v': math.inf}, 'voltage_max_v'),
    ({'voltage_min_v': 5.0, 'voltage_max_v': 5.0}, 'voltage_min_v'),
    ({'slew_rate_v_per_s': -1.0}, 'slew_rate_v_per_s'),
    ({'slew_rate_v_per_s': math.inf}, 'slew_rate_v_per_s'),
    ({'voltage_max_v': '250'}, 'voltage_max_v'),
])
def test_limits_are_validated_naming_the_field(changes: dict, field: str) -> None:
    with pytest.raises(ValueError, match=field):
        ActuatorLimits(**changes)


def test_defaults_are_the_ch5_saturation() -> None:
    limits = ActuatorLimits()
    assert (limits.voltage_min_v, limits.voltage_max_v) == (-100.0, 250.0)
    assert limits.slew_rate_v_per_s == 0.0
    assert limits.rest_voltage_v == 0.0
    assert ActuatorLimits(10.0, 20.0).rest_voltage_v == 10.0


def test_clipping_and_the_saturated_flag() -> None:
    guard = ActuatorGuard(ActuatorLimits(-100.0, 250.0), 1.25e-3)
    assert guard.step(12.5) == 12.5 and not guard.saturated
    assert guard.step(300.0) == 250.0 and guard.saturated
    assert guard.step(-1e300) == -100.0 and guard.saturated
    assert guard.step(250.0) == 250.0 and not guard.saturated
    assert guard.non_finite_requests == 0


def test_non_finite_requests_give_zero_volts_clipped_and_are_counted() -> None:
    guard = ActuatorGuard(ActuatorLimits(-1.0, 1.0), 1e-3)
    for request in (math.nan, math.inf, -math.inf):
        assert guard.step(request) == 0.0
        assert guard.saturated
    assert guard.non_finite_requests == 3
    # 0 V outside the range: the fallback is clipped into it
    shifted = ActuatorGuard(ActuatorLimits(10.0, 20.0), 1e-3)
    assert shifted.step(math.nan) == 10.0
    assert shifted.non_finite_requests == 1
    guard.reset()
    assert guard.non_finite_requests == 0 and guard.last_output_v == 0.0


def test_slew_limit_ramps_from_rest_and_stays_inside_the_range() -> None:
    period = 1e-3
    guard = ActuatorGuard(ActuatorLimits(-100.0, 250.0, slew_rate_v_per_s=1000.0), period)
    out = guard.batch(np.full(20, 50.0))
    # 1 V per sample from 0 V: 1, 2, ..., 20 (exact in binary up to the rounding of 1e-3*1e3)
    np.testing.assert_allclose(out, np.arange(1.0, 21.0), rtol=0, atol=1e-12)
    assert guard.saturated
    assert np.all(np.abs(np.diff(np.concatenate([[0.0], out]))) <= 1.0 + 1e-12)
    # a rest voltage outside the range: limits win, the first output is clipped
    shifted = ActuatorGuard(ActuatorLimits(10.0, 20.0, slew_rate_v_per_s=1.0), period)
    assert shifted.step(15.0) == 10.0 + 1e-3
    assert 10.0 <= shifted.step(-50.0) <= 20.0


def test_changing_limits_keeps_the_last_output() -> None:
    guard = ActuatorGuard(ActuatorLimits(slew_rate_v_per_s=100.0), 0.01)
    guard.step(10.0)
    assert guard.last_output_v == 1.0
    guard.limits = ActuatorLimits(-0.5, 0.5, slew_rate_v_per_s=100.0)
    assert guard.step(10.0) == 0.5
    with pytest.raises(ValueError, match='limits'):
        guard.limits = (-1.0, 1.0)  # type: ignore[assignment]


@pytest.mark.parametrize('slew', [0.0, 2000.0])
def test_batch_equals_repeated_step(slew: float) -> None:
    rng = np.random.default_rng(7)
    requests = rng.normal(0.0, 200.0, 500)
    requests[rng.integers(0, 500, 40)] = np.nan
    requests[rng.integers(0, 500, 10)] = np.inf
    requests[rng.integers(0, 500, 10)] = -1e308
    limits = ActuatorLimits(-100.0, 250.0, slew_rate_v_per_s=slew)
    by_step = ActuatorGuard(limits, 1.25e-3)
    by_batch = ActuatorGuard(limits, 1.25e-3)
    stepped = np.array([by_step.step(r) for r in requests])
    batched = np.concatenate([by_batch.batch(requests[:123]), by_batch.batch(requests[123:])])
    assert_array_equal(batched, stepped)
    assert by_batch.non_finite_requests == by_step.non_finite_requests
    assert by_batch.saturated == by_step.saturated
    assert by_batch.last_output_v == by_step.last_output_v
    assert np.all(np.isfinite(stepped)) and stepped.min() >= -100.0 and stepped.max() <= 250.0
    assert by_batch.batch([]).shape == (0,)


def test_guard_rejects_bad_construction() -> None:
    with pytest.raises(ValueError, match='sample_period_s'):
        ActuatorGuard(ActuatorLimits(), 0.0)
    with pytest.raises(ValueError, match='limits'):
        ActuatorGuard((-1.0, 1.0), 1e-3)  # type: ignore[arg-type]
