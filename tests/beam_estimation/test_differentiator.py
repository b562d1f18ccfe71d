"""Levant differentiator (3.3): O(tau) and O(eps^(1/2)) accuracy, chattering, exact cases.

The test signal is a sum of three sines, f(t) = sum a_i sin(w_i t + p_i), with
Lb = max |f''| on a fine grid. Errors are taken over t in [3, 10] s, after convergence from
z(0) = (f(0), 0). Run with ``-s`` to see the printed numbers.
"""

import math

import numpy as np
from numpy.testing import assert_allclose, assert_array_equal
import pytest

from beam_estimation.differentiator import (
    DifferentiatorSettings,
    LevantDifferentiator,
    VARIANTS,
)

AMPLITUDES = np.array([1.0, 0.5, 0.2])
FREQUENCIES = np.array([2.0, 5.0, 11.0])      # rad/s
PHASES = np.array([0.0, 1.0, 2.0])
DURATION_S = 10.0
SETTLED_S = 3.0


def signal(t: np.ndarray, order: int = 0) -> np.ndarray:
    """The order-th derivative of f at t."""
    t = np.asarray(t, dtype=float)[:, None]
    phase = FREQUENCIES * t + PHASES + order * math.pi / 2.0
    return (AMPLITUDES * FREQUENCIES ** order * np.sin(phase)).sum(axis=1)


LIPSCHITZ = float(np.max(np.abs(signal(np.linspace(0.0, 20.0, 400001), 2))))


def derivative_error(variant: str, tau: float, noise: np.ndarray | None = None
                     ) -> tuple[np.ndarray, np.ndarray]:
    """(t, x2_hat - f') over the whole run."""
    t = np.arange(0.0, DURATION_S, tau)
    samples = signal(t) if noise is None else signal(t) + noise
    estimate = LevantDifferentiator(tau, LIPSCHITZ, variant=variant).batch(samples)
    return t, estimate[:, 1] - signal(t, 1)


def settled_max(t: np.ndarray, error: np.ndarray) -> float:
    return float(np.max(np.abs(error[t >= SETTLED_S])))


def chattering_amplitude(t: np.ndarray, error: np.ndarray) -> float:
    """Peak-to-peak over the settled window of e_k minus its centred 9-sample mean.

    The local mean keeps the smooth part of the error (the O(tau) lag); what is left is the
    sample-rate switching of the sign term.
    """
    local_mean = np.convolve(error, np.ones(9) / 9.0, mode='same')
    keep = t >= SETTLED_S
    keep[-4:] = False
    return float(np.ptp((error - local_mean)[keep]))


@pytest.mark.parametrize('variant', VARIANTS)
def test_noise_free_error_is_first_order_in_tau(variant: str) -> None:
    taus = np.array([1 / 200, 1 / 400, 1 / 800, 1 / 1600, 1 / 3200, 1 / 6400])
    errors = np.array([settled_max(*derivative_error(variant, tau)) for tau in taus])
    slope = np.polyfit(np.log(taus), np.log(errors), 1)[0]
    print(f'\n{variant}: Lb = {LIPSCHITZ:.4f} m/s^2; max |x2_hat - df/dt| for tau = 1/200 .. '
          f'1/6400 s: {np.array2string(errors, precision=4)}; slope {slope:.4f}')
    assert abs(slope - 1.0) <= 0.2


@pytest.mark.parametrize('variant', VARIANTS)
def test_noisy_error_is_square_root_in_eps(variant: str) -> None:
    tau = 1e-4
    levels = np.array([1e-4, 1e-3, 1e-2])
    errors = []
    for level in levels:
        rng = np.random.default_rng(20240601)
        noise = rng.uniform(-level, level, int(round(DURATION_S / tau)))
        errors.append(settled_max(*derivative_error(variant, tau, noise)))
    slope = np.polyfit(np.log(levels), np.log(errors), 1)[0]
    print(f'\n{variant}: tau = 1e-4 s, uniform noise eps = {levels}: max error '
          f'{np.array2string(np.array(errors), precision=4)}; slope {slope:.4f}')
    assert abs(slope - 0.5) <= 0.15


def test_implicit_chattering_is_far_below_explicit() -> None:
    tau = 1.0 / 800.0
    amplitudes = {}
    for variant in VARIANTS:
        t, error = derivative_error(variant, tau)
        amplitudes[variant] = chattering_amplitude(t, error)
        print(f'\n{variant}: tau = 1/800 s, chattering amplitude {amplitudes[variant]:.4e} m/s,'
              f' max |error| {settled_max(t, error):.4e} m/s')
    ratio = amplitudes['explicit'] / amplitudes['implicit']
    print(f'explicit / implicit chattering: {ratio:.1f}')
    assert ratio >= 10.0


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
    offset, slope = 0.3, -1.7
    t = np.arange(0.0, 5.0, tau)
    f = offset + slope * t
    estimates = {variant: LevantDifferentiator(tau, 10.0, variant=variant).batch(f)
                 for variant in VARIANTS}
    error = np.abs(estimates['implicit'][:, 1] - slope)
    outside = np.flatnonzero(error > 1e-9)
    converged_at = t[outside[-1] + 1] if outside.size else 0.0
    explicit_error = np.abs(estimates['explicit'][:, 1] - slope)[t >= 4.0].max()
    print(f'\ntau = {tau:.3g} s: implicit x2_hat = c1 to 1e-9 from t = {converged_at:.4f} s '
          f'on (final error {error[-1]:.1e}); explicit max error over [4, 5] s '
          f'{explicit_error:.3e}')
    assert converged_at < 2.0
    assert error[-1] <= 1e-9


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
