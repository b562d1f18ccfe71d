"""Levant differentiator (3.3): O(tau) and O(eps^(1/2)) accuracy, chattering, exact cases.

The test signal is a sum of three sines, f(t) = sum a_i sin(w_i t + p_i), with
Lb = max |f''| on a fine grid. Errors are taken over t in [3, 10] s, after convergence from
z(0) = (f(0), 0). The studies are in :mod:`beam_bringup.one_mode_study`.
"""

from beam_bringup.one_mode_study import (
    differentiator_accuracy,
    differentiator_chattering,
    differentiator_noise,
    ramp_convergence,
    SETTLED_S,
    SIGNAL_DURATION_S,
    SIGNAL_LIPSCHITZ,
    sum_of_sines,
)
import numpy as np
from numpy.testing import assert_allclose, assert_array_equal
import pytest

from beam_estimation.differentiator import (
    DifferentiatorSettings,
    LevantDifferentiator,
    VARIANTS,
)

DURATION_S = SIGNAL_DURATION_S
LIPSCHITZ = SIGNAL_LIPSCHITZ
signal = sum_of_sines


@pytest.mark.parametrize('variant', VARIANTS)
def test_noise_free_error_is_first_order_in_tau(variant: str) -> None:
    _, slope = differentiator_accuracy(variant)
    assert abs(slope - 1.0) <= 0.2
    assert f'{slope:.4f}' == {'implicit': '1.0000', 'explicit': '0.9748'}[variant]


@pytest.mark.parametrize('variant', VARIANTS)
def test_noisy_error_is_square_root_in_eps(variant: str) -> None:
    _, slope = differentiator_noise(variant)
    assert abs(slope - 0.5) <= 0.15
    if variant == 'implicit':
        assert f'{slope:.4f}' == '0.4655'


def test_implicit_chattering_is_far_below_explicit() -> None:
    amplitudes = differentiator_chattering(1.0 / 800.0)
    ratio = amplitudes['explicit'][0] / amplitudes['implicit'][0]
    assert ratio >= 10.0
    assert f'{ratio:.1f}' == '9280.6'


def test_implicit_equals_backward_difference_in_the_sliding_set() -> None:
    """Lb >= max |f''| keeps the implicit step in its sliding set: z1_k = (f_k - f_k-1)/tau."""
    tau = 1.0 / 800.0
    t = np.arange(0.0, DURATION_S, tau)
    f = signal(t)
    differentiator = LevantDifferentiator(tau, LIPSCHITZ)
    estimate = differentiator.batch(f)
    keep = t[1:] >= SETTLED_S
    assert_allclose(estimate[1:, 1][keep], (np.diff(f) / tau)[keep], rtol=0, atol=1e-10)
    assert_array_equal(estimate[:, 0][t >= SETTLED_S], f[t >= SETTLED_S])
    assert differentiator.in_sliding_set


@pytest.mark.parametrize('tau', [1.0 / 100.0, 1.0 / 800.0, 1.0 / 10000.0])
def test_implicit_is_exact_in_finite_time_for_a_ramp(tau: float) -> None:
    converged_at, final_error, _ = ramp_convergence(tau)
    assert converged_at < 2.0
    assert final_error <= 1e-9


@pytest.mark.parametrize('variant', VARIANTS)
def test_batch_equals_step_and_refuses_non_finite(variant: str) -> None:
    tau = 1.0 / 800.0
    t = np.arange(0.0, 2.0, tau)
    rng = np.random.default_rng(7)
    f = signal(t) + rng.uniform(-1e-3, 1e-3, t.size)
    f[100] = np.nan
    f[200] = np.inf
    stepped = LevantDifferentiator(tau, LIPSCHITZ, variant=variant)
    by_step = np.array([stepped.step(value) for value in f])
    batched = LevantDifferentiator(tau, LIPSCHITZ, variant=variant)
    by_batch = batched.batch(f)
    assert_allclose(by_batch, by_step, rtol=1e-12, atol=1e-12)
    assert np.all(np.isfinite(by_step))
    assert stepped.rejected_updates == batched.rejected_updates == 2
    assert_array_equal(by_step[100], by_step[99])     # refused: the state is unchanged
    stepped.reset()
    assert_array_equal(stepped.batch(f[:50]), by_step[:50])


def test_channel_names_settings_and_gains() -> None:
    differentiator = LevantDifferentiator.from_settings(
        0.001, DifferentiatorSettings(16.0, alpha2=20.0, variant='explicit'))
    assert differentiator.channel_names == ('x1_hat_m', 'x2_hat_m_per_s')
    assert differentiator.alpha1 == pytest.approx(1.5 * 4.0)
    assert differentiator.alpha2 == 20.0
    assert differentiator.variant == 'explicit'
    assert LevantDifferentiator(0.001, 16.0).alpha2 == pytest.approx(1.1 * 16.0)


@pytest.mark.parametrize(('kwargs', 'name'), [
    ({'sample_period_s': 0.0}, 'sample_period_s'),
    ({'lipschitz_bound': -1.0}, 'lipschitz_bound'),
    ({'alpha1': np.nan}, 'alpha1'),
    ({'alpha2': 0.0}, 'alpha2'),
    ({'variant': 'euler'}, 'variant'),
])
def test_bad_arguments_are_named(kwargs: dict, name: str) -> None:
    arguments = {'sample_period_s': 0.001, 'lipschitz_bound': 1.0} | kwargs
    with pytest.raises(ValueError, match=name):
        LevantDifferentiator(**arguments)
