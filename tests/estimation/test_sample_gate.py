"""The admission policy of the estimator nodes, without ROS."""

from __future__ import annotations

import numpy as np
from numpy.testing import assert_allclose
import pytest

from beam_estimation.sample_gate import SampleGate
from beam_estimation.velocity import VelocitySource

P = 1_250_000  # 800 Hz in ns


def test_period_is_learned_and_bad_samples_rejected() -> None:
    gate = SampleGate()
    assert gate.admit(0, [0.0, 0.0]).first
    assert gate.sample_period_ns is None
    assert gate.admit(P, [0.1, 0.0]).fill == 0
    assert gate.sample_period_ns == P
    assert gate.admit(2 * P, [float('nan'), 0.0]).verdict == 'non_finite'
    assert gate.admit(2 * P, [0.0, float('inf')]).verdict == 'non_finite'
    assert gate.admit(P, [0.0, 0.0]).verdict == 'not_later'  # backwards
    assert gate.admit(2 * P, [0.0, 0.0]).accepted
    assert gate.admit(2 * P, [0.0, 0.0]).verdict == 'not_later'  # duplicate
    assert gate.counts == {'accepted': 3, 'non_finite': 2, 'not_later': 2,
                           'bridged_samples': 0, 'restarts': 0, 'irregular': 0}


def test_gaps_are_bridged_up_to_the_limit_then_restart() -> None:
    gate = SampleGate(sample_period_ns=P, max_gap_samples=3)
    gate.admit(0, [0.0])
    assert gate.admit(4 * P, [0.0]).fill == 3
    admission = gate.admit(9 * P, [0.0])
    assert admission.restart and admission.fill == 0
    gate.admit(int(9.5 * P), [0.0])
    assert gate.counts['irregular'] == 1
    assert gate.counts['bridged_samples'] == 3 and gate.counts['restarts'] == 1


@pytest.mark.parametrize('bad', [{'sample_period_ns': 0}, {'max_gap_samples': -1},
                                 {'tolerance': 0.6}])
def test_bad_settings(bad: dict) -> None:
    with pytest.raises(ValueError):
        SampleGate(**bad)


def test_euler_velocity_is_the_backward_difference() -> None:
    tau = 1e-3
    x = 0.3 + 2.0 * np.arange(10) * tau + 5.0 * (np.arange(10) * tau) ** 2
    out = VelocitySource(tau, 'euler').batch(x)
    assert_allclose(out[0], [x[0], 0.0])
    assert_allclose(out[1:, 1], np.diff(x) / tau, rtol=1e-12)


def test_levant_velocity_of_a_ramp_is_exact() -> None:
    tau = 1.0 / 800
    t = np.arange(800) * tau
    out = VelocitySource(tau, 'levant', lipschitz_bound=10.0).batch(0.01 - 0.5 * t)
    assert_allclose(out[-100:, 1], -0.5, atol=1e-9)


def test_every_estimator_kernel_compiles() -> None:
    from beam_estimation.kernels import compile_kernels
    assert compile_kernels() >= 0.0
