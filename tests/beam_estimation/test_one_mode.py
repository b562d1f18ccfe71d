"""One-mode adaptive estimator (3.5)-(3.9) and the differentiator chain, Section 3.3.1.

Scenario of Section 3.3.1: the plant is released at a 0.01 m tip deflection and runs free
(u = 0; the thesis applies no voltage in these simulations). Gains are the thesis's:
Gamma = diag(1e11, 1e8) on the one-mode plant, diag(1e7, 1e10) on the FD K = 10 plant (in the
order Theta = [Theta1, Theta2] as printed), kf = 0.001 s, l = 0.1 1/s. Theta_hat(0) is zero
unless a row says '50 % low'. The estimates are read at t = 5 s. Run with ``-s`` for the
tables.
"""

import math

from beam_plant.finite_difference import finite_difference_model
from beam_plant.model import LinearBeamModel
from beam_plant.presets import make_preset
from beam_plant.simulation import ExactSimulator
import numpy as np
from numpy.testing import assert_allclose, assert_array_equal
import pytest
import scipy.linalg

from beam_estimation.differentiator import DifferentiatorSettings
from beam_estimation.one_mode import (
    exact_adaptation_step,
    OneModeChain,
    OneModeEstimator,
    OneModeGains,
)

RELEASE_M = 0.01
DURATION_S = 5.0
CH3_THETA = (0.83, 1600.0)
CH3_B11 = 9.64
CH3_GAINS = OneModeGains(adaptation_gain=(1e11, 1e8))
FD_GAINS = OneModeGains(adaptation_gain=(1e7, 1e10))
TIP_LIPSCHITZ = 40.0    # m/s^2: the Ch. 3 tip acceleration peaks at 16, the FD tip's at 66


def released_tip(model: LinearBeamModel, rate_hz: float) -> np.ndarray:
    """Tip displacement [m] at t_k = k / rate, k < 5 s * rate, released from rest, u = 0."""
    simulator = ExactSimulator(model, 1.0 / rate_hz)
    simulator.reset(model.release_state(RELEASE_M))
    return simulator.batch(np.zeros(int(round(DURATION_S * rate_hz))))[:, 0]


def fd_truth() -> tuple[LinearBeamModel, float, float, float]:
    """(model, Theta1 = 2 zeta1 omega1, Theta2 = omega1^2, b_bar1) of the FD K = 10 model."""
    model = finite_difference_model(10)
    modal = model.modal_parameters()
    omega = float(modal.natural_frequency[0])
    return (model, 2.0 * float(modal.damping_ratio[0]) * omega, omega ** 2,
            float(modal.input_gain[0]))


def relative(estimate: float, truth: float) -> float:
    return (estimate - truth) / truth


def chain_final(tip: np.ndarray, rate_hz: float, b11: float, gains: OneModeGains,
                variant: str = 'implicit', align: bool = True) -> np.ndarray:
    settings = DifferentiatorSettings(TIP_LIPSCHITZ, variant=variant)
    chain = OneModeChain(1.0 / rate_hz, b11, settings, gains, align_half_sample=align)
    out = chain.batch(tip, 0.0)
    assert chain.rejected_updates == 0
    assert not chain.estimator.frozen
    return out[-1]


def print_row(label: str, final: np.ndarray, theta1: float, theta2: float) -> None:
    print(f'{label:<52} {final[2]:>10.5f} {relative(final[2], theta1):>+10.2e} '
          f'{final[3]:>11.4f} {relative(final[3], theta2):>+10.2e}')


def print_header(title: str) -> None:
    print(f'\n{title}\n{"case":<52} {"Theta1":>10} {"rel":>10} {"Theta2":>11} {"rel":>10}')


@pytest.fixture(scope='module')
def ch3_plant() -> LinearBeamModel:
    return make_preset('ch3_one_mode')


def test_ch3_release_10khz(ch3_plant: LinearBeamModel) -> None:
    tip = released_tip(ch3_plant, 10000.0)
    print_header('Ch. 3 one-mode plant, 10 kHz, t = 5 s (truth 0.83, 1600)')
    low = OneModeGains(adaptation_gain=(1e11, 1e8), initial_parameters=(0.415, 800.0))
    rows = {
        'implicit, aligned, trapezoid (default)': chain_final(tip, 1e4, CH3_B11, CH3_GAINS),
        'same, Theta_hat(0) 50 % low': chain_final(tip, 1e4, CH3_B11, low),
        'implicit, not aligned': chain_final(tip, 1e4, CH3_B11, CH3_GAINS, align=False),
        'implicit, aligned, first-order hold': chain_final(
            tip, 1e4, CH3_B11,
            OneModeGains(adaptation_gain=(1e11, 1e8), filter_method='first_order_hold')),
        'explicit (thesis form), aligned': chain_final(
            tip, 1e4, CH3_B11, CH3_GAINS, variant='explicit'),
        'explicit (thesis form), not aligned': chain_final(
            tip, 1e4, CH3_B11, CH3_GAINS, variant='explicit', align=False),
    }
    for label, final in rows.items():
        print_row(label, final, *CH3_THETA)
    for label in ('implicit, aligned, trapezoid (default)', 'same, Theta_hat(0) 50 % low'):
        final = rows[label]
        assert abs(relative(final[3], CH3_THETA[1])) <= 0.005      # the brief's bound
        assert abs(relative(final[2], CH3_THETA[0])) <= 0.15
        assert abs(relative(final[3], CH3_THETA[1])) <= 1e-4       # what this chain reaches
        assert abs(relative(final[2], CH3_THETA[0])) <= 1e-3
        assert final[4] == pytest.approx(math.sqrt(final[3]))
        assert final[5] == pytest.approx(final[2] / (2.0 * final[4]))


def test_ch3_release_800hz(ch3_plant: LinearBeamModel) -> None:
    tip = released_tip(ch3_plant, 800.0)
    print_header('Ch. 3 one-mode plant, 800 Hz, t = 5 s (truth 0.83, 1600)')
    rows = {
        'implicit, aligned, trapezoid (default)': chain_final(tip, 800.0, CH3_B11, CH3_GAINS),
        'implicit, not aligned': chain_final(tip, 800.0, CH3_B11, CH3_GAINS, align=False),
        'implicit, aligned, first-order hold': chain_final(
            tip, 800.0, CH3_B11,
            OneModeGains(adaptation_gain=(1e11, 1e8), filter_method='first_order_hold')),
        'explicit (thesis form), aligned': chain_final(
            tip, 800.0, CH3_B11, CH3_GAINS, variant='explicit'),
    }
    for label, final in rows.items():
        print_row(label, final, *CH3_THETA)
    final = rows['implicit, aligned, trapezoid (default)']
    assert abs(relative(final[3], CH3_THETA[1])) <= 0.01
    assert abs(relative(final[3], CH3_THETA[1])) <= 1e-3
    assert abs(relative(final[2], CH3_THETA[0])) <= 0.01
    # the warping of the trapezoid rule: Theta2_hat = ((2/tau) tan(omega tau / 2))^2, to O(tau^4)
    warped = (2 * 800.0 * math.tan(math.sqrt(CH3_THETA[1]) / (2 * 800.0))) ** 2
    assert final[3] == pytest.approx(warped, rel=2e-5)


def test_fd10_release() -> None:
    model, theta1, theta2, b11 = fd_truth()
    print_header(f'FD K = 10 plant, t = 5 s (truth {theta1:.5f}, {theta2:.4f}; '
                 f'b_bar1 = {b11:.5f})')
    rows = {}
    for rate in (10000.0, 800.0):
        tip = released_tip(model, rate)
        rows[f'{rate:.0f} Hz, implicit, aligned (default)'] = chain_final(tip, rate, b11, FD_GAINS)
        rows[f'{rate:.0f} Hz, same with the Ch. 3 gains diag(1e11, 1e8)'] = chain_final(
            tip, rate, b11, CH3_GAINS)
        rows[f'{rate:.0f} Hz, warm-up 0.3 s (higher modes decayed)'] = chain_final(
            tip, rate, b11, OneModeGains(adaptation_gain=(1e7, 1e10), warmup_s=0.3))
    for label, final in rows.items():
        print_row(label, final, theta1, theta2)
    for rate in ('10000', '800'):
        final = rows[f'{rate} Hz, implicit, aligned (default)']
        assert abs(relative(final[3], theta2)) <= 0.02
        assert abs(relative(final[2], theta1)) <= 0.2
        warm = rows[f'{rate} Hz, warm-up 0.3 s (higher modes decayed)']
        assert abs(relative(warm[3], theta2)) <= 1e-3
        assert abs(relative(warm[2], theta1)) <= 0.01


def test_fd10_mode_shape_matches_the_tip_gain() -> None:
    """With the modal mass rho A L of (2.108), the FD first mode has W1(L) = -2 to 0.6 %.

    So the chain's output gain -2 and the residue-based b_bar1 of the model describe the same
    modal coordinate (b_bar1 is defined with W1(L) = -2 exactly).
    """
    model, _, theta2, b_residue = fd_truth()
    mechanics = model.second_order
    assert mechanics is not None
    squared, vectors = scipy.linalg.eigh(mechanics.stiffness, mechanics.mass)
    beam_mass = 7723.13 * 8.0e-5 * 0.36                        # rho A L [kg]
    dx = 0.36 / 10
    shape = vectors[:, 0] * math.sqrt(beam_mass / (dx * vectors[:, 0] @ mechanics.mass
                                                   @ vectors[:, 0]))
    shape *= -np.sign(shape[-1])
    b_shape = (shape @ mechanics.input_vector) / (shape @ mechanics.mass @ shape)
    print(f'\nFD K = 10: W1(L) = {shape[-1]:.5f}; b_bar1 from the shape {b_shape:.6f}, '
          f'from the tip residue {b_residue:.6f} (ratio {b_residue / b_shape:.5f}, '
          f'W1(L)/-2 = {shape[-1] / -2:.5f}); omega1^2 {squared[0]:.4f} = {theta2:.4f}')
    assert shape[-1] == pytest.approx(-2.0, rel=0.01)
    assert b_residue == pytest.approx(b_shape * shape[-1] / -2.0, rel=1e-9)
    assert squared[0] == pytest.approx(theta2, rel=1e-9)


def exact_states(model: LinearBeamModel, rate_hz: float, voltage: np.ndarray) -> np.ndarray:
    """States x_k (N, 2) at t_k, released at 0.01 m, voltage[k] held over [t_k, t_k+1)."""
    simulator = ExactSimulator(model, 1.0 / rate_hz)
    simulator.reset(model.release_state(RELEASE_M))
    states = np.empty((voltage.size, 2))
    for k, value in enumerate(voltage):
        states[k] = simulator.state
        simulator.step(value)
    return states


@pytest.mark.parametrize('excitation', ['free release', '7 Hz square wave, 10 V'])
def test_exact_states_converge_to_the_truth(ch3_plant: LinearBeamModel,
                                            excitation: str) -> None:
    rate = 10000.0
    n = int(DURATION_S * rate)
    t = np.arange(n) / rate
    voltage = np.zeros(n) if excitation == 'free release' else 10.0 * np.sign(
        np.sin(2 * np.pi * 7.0 * t + 0.1))
    states = exact_states(ch3_plant, rate, voltage)
    estimator = OneModeEstimator(1.0 / rate, CH3_B11, CH3_GAINS)
    held = np.concatenate([[0.0], voltage[:-1]])       # the voltage over [t_k-1, t_k)
    out = estimator.batch(states[:, 0], states[:, 1], held)
    errors = [relative(out[-1, i], CH3_THETA[i]) for i in range(2)]
    print(f'\nexact states, {excitation}, 10 kHz, t = 5 s: Theta_hat = {out[-1, :2]}, '
          f'relative errors {errors[0]:+.2e}, {errors[1]:+.2e}; '
          f'lambda_min(M) = {estimator.excitation_level:.3e}')
    assert max(abs(e) for e in errors) < 1e-4


def test_printed_sign_diverges(ch3_plant: LinearBeamModel) -> None:
    """(3.9) as printed, +Gamma W: the error grows (thesis gains overflow within ms)."""
    rate = 10000.0
    voltage = np.zeros(int(0.5 * rate))
    states = exact_states(ch3_plant, rate, voltage)
    start = (0.5 * CH3_THETA[0], 0.5 * CH3_THETA[1])
    soft = {'adaptation_gain': (1e3, 1e7), 'initial_parameters': start}
    results = {}
    for law in ('stable', 'printed'):
        estimator = OneModeEstimator(1.0 / rate, CH3_B11, OneModeGains(law=law, **soft))
        out = estimator.batch(states[:, 0], states[:, 1], 0.0)
        results[law] = np.abs(out[-1, 1] - CH3_THETA[1])
        assert np.all(np.isfinite(out))
    thesis = OneModeEstimator(1.0 / rate, CH3_B11,
                              OneModeGains(law='printed', initial_parameters=start))
    thesis_out = thesis.batch(states[:, 0], states[:, 1], 0.0)
    print(f'\n|Theta2_hat - 1600| after 0.5 s from 800, Gamma = diag(1e3, 1e7): stable '
          f'{results["stable"]:.3e}, printed {results["printed"]:.3e}; printed with the '
          f'thesis gains: {thesis.rejected_updates} of {voltage.size} updates refused as '
          f'non-finite, Theta_hat held at {thesis_out[-1, :2]}')
    assert results['stable'] < 1.0
    assert results['printed'] > 1e3
    assert thesis.rejected_updates > 0


def test_adaptation_step_matches_expm() -> None:
    """The closed-form step against scipy's expm of the augmented affine system."""
    rng = np.random.default_rng(3)
    for gamma, tau in (((1e11, 1e8), 1e-4), ((1e2, 1e6), 1e-3), ((1.0, 1.0), 0.1)):
        for singular in (False, True):
            factor = rng.normal(size=(2, 2)) * np.array([[0.2], [0.005]])
            m = factor @ factor.T * (1e-2 if not singular else 0.0)
            if singular:
                column = np.array([0.2, 0.004])
                m = 1e-2 * np.outer(column, column)
            n = rng.normal(size=2) * np.array([0.2, 0.005]) * 1e-2
            theta = np.array([0.4, 900.0])
            augmented = np.zeros((3, 3))
            augmented[:2, :2] = -np.diag(gamma) @ m * tau
            augmented[:2, 2] = np.diag(gamma) @ n * tau
            reference = (scipy.linalg.expm(augmented) @ np.append(theta, 1.0))[:2]
            result = exact_adaptation_step(theta, m, n, gamma, tau)
            scale = np.abs(reference) + np.abs(theta)
            assert_allclose(result / scale, reference / scale, rtol=0, atol=1e-9)


def test_batch_equals_step_and_non_finite_is_refused(ch3_plant: LinearBeamModel) -> None:
    rate = 2000.0
    tip = released_tip(ch3_plant, rate)[:4000]
    rng = np.random.default_rng(11)
    voltage = rng.uniform(-5.0, 5.0, tip.size)
    tip = tip + rng.uniform(-1e-5, 1e-5, tip.size)
    tip[1500] = np.nan
    voltage[2500] = np.inf
    settings = DifferentiatorSettings(TIP_LIPSCHITZ)

    def chain() -> OneModeChain:
        return OneModeChain(1.0 / rate, CH3_B11, settings, CH3_GAINS)

    stepped = chain()
    by_step = np.array([stepped.step(y, u) for y, u in zip(tip, voltage)])
    batched = chain()
    by_batch = batched.batch(tip, voltage)
    assert_allclose(by_batch, by_step, rtol=1e-12, atol=1e-12)
    assert np.all(np.isfinite(by_step))
    assert stepped.rejected_updates == batched.rejected_updates == 2
    assert_array_equal(by_step[1500], by_step[1499])
    assert stepped.channel_names == ('x1_hat_m', 'x2_hat_m_per_s', 'theta1_per_s',
                                     'theta2_per_s2', 'omega_rad_per_s', 'zeta')

    x1 = by_step[:, 0].copy()
    x2 = by_step[:, 1].copy()
    x2[700] = np.nan
    estimator = OneModeEstimator(1.0 / rate, CH3_B11, CH3_GAINS)
    single = []
    for k in range(x1.size):
        if k == 700:
            before = (estimator.parameters, estimator.filtered_states, estimator.auxiliary,
                      estimator.sample_index)
        single.append(estimator.step(x1[k], x2[k], voltage[k] if k != 2500 else 0.0))
        if k == 700:
            assert_array_equal(estimator.parameters, before[0])
            assert_array_equal(estimator.filtered_states, before[1])
            assert_array_equal(estimator.auxiliary[0], before[2][0])
            assert estimator.sample_index == before[3]
    held = voltage.copy()
    held[2500] = 0.0
    other = OneModeEstimator(1.0 / rate, CH3_B11, CH3_GAINS)
    assert_allclose(other.batch(x1, x2, held), np.array(single), rtol=1e-12, atol=1e-12)
    assert estimator.rejected_updates == other.rejected_updates == 1


def test_reset_keeps_parameters_on_request(ch3_plant: LinearBeamModel) -> None:
    rate = 2000.0
    tip = released_tip(ch3_plant, rate)
    chain = OneModeChain(1.0 / rate, CH3_B11, DifferentiatorSettings(TIP_LIPSCHITZ), CH3_GAINS)
    chain.batch(tip[:4000], 0.0)
    learned = chain.estimator.parameters
    chain.reset(keep_parameters=True)
    assert_array_equal(chain.estimator.parameters, learned)
    assert chain.excitation_level == 0.0
    # a restart on the moving beam: the warm-up keeps the filter transient out of M and N
    out = chain.batch(tip[4000:], 0.0)
    assert abs(relative(out[-1, 3], CH3_THETA[1])) < 1e-3
    chain.reset()
    assert_array_equal(chain.estimator.parameters, [0.0, 0.0])


@pytest.mark.parametrize(('gains', 'name'), [
    ({'adaptation_gain': (1e11, -1.0)}, 'adaptation_gain'),
    ({'filter_time_constant_s': 0.0}, 'filter_time_constant_s'),
    ({'forgetting_rate_per_s': -0.1}, 'forgetting_rate_per_s'),
    ({'initial_parameters': (np.nan, 0.0)}, 'initial_parameters'),
    ({'excitation_threshold': -1.0}, 'excitation_threshold'),
    ({'warmup_s': -1.0}, 'warmup_s'),
    ({'filter_method': 'euler'}, 'filter_method'),
    ({'law': 'plus'}, 'law'),
])
def test_bad_gains_are_named(gains: dict, name: str) -> None:
    with pytest.raises(ValueError, match=name):
        OneModeGains(**gains)


def test_bad_arguments_are_named() -> None:
    with pytest.raises(ValueError, match='sample_period_s'):
        OneModeEstimator(0.0, 1.0)
    with pytest.raises(ValueError, match='model_input_gain'):
        OneModeEstimator(0.001, np.nan)
    with pytest.raises(ValueError, match='tip_mode_shape'):
        OneModeChain(0.001, 1.0, DifferentiatorSettings(1.0), tip_mode_shape=0.0)
    with pytest.raises(ValueError, match='lipschitz_bound'):
        OneModeChain(0.001, 1.0, DifferentiatorSettings(0.0))
