"""One-mode adaptive estimator (3.5)-(3.9) and the differentiator chain, Section 3.3.1.

Scenario of Section 3.3.1: the plant is released at a 0.01 m tip deflection and runs free
(u = 0; the thesis applies no voltage in these simulations). Gains are the thesis's:
Gamma = diag(1e11, 1e8) on the one-mode plant, diag(1e7, 1e10) on the FD K = 10 plant (in the
order Theta = [Theta1, Theta2] as printed), kf = 0.001 s, l = 0.1 1/s. Theta_hat(0) is zero
unless a row says '50 % low'. The estimates are read at t = 5 s. The studies and their
tables are in :mod:`beam_bringup.one_mode_study`.
"""

import math

from beam_bringup.one_mode_study import (
    CH3_GAINS,
    ch3_release_table,
    CH3_THETA,
    exact_state_estimate,
    exact_states,
    fd10_mode_shape,
    fd10_release_table,
    fd_truth,
    relative,
    released_tip,
    TIP_LIPSCHITZ,
)
from beam_msgs_py.thesis import CH3_INPUT_GAIN as CH3_B11
from beam_plant.model import LinearBeamModel
from beam_plant.presets import make_preset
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


@pytest.fixture(scope='module')
def ch3_plant() -> LinearBeamModel:
    return make_preset('ch3_one_mode')


def check_run(row) -> np.ndarray:
    assert row.rejected_updates == 0
    assert not row.frozen
    return row.final


def test_ch3_release_10khz() -> None:
    rows = ch3_release_table(10000.0)
    for row in rows.values():
        check_run(row)
    for label in ('implicit, aligned, trapezoid (default)', 'same, Theta_hat(0) 50 % low'):
        final = rows[label].final
        assert abs(relative(final[3], CH3_THETA[1])) <= 0.005      # the brief's bound
        assert abs(relative(final[2], CH3_THETA[0])) <= 0.15
        assert abs(relative(final[3], CH3_THETA[1])) <= 1e-4       # what this chain reaches
        assert abs(relative(final[2], CH3_THETA[0])) <= 1e-3
        assert final[4] == pytest.approx(math.sqrt(final[3]))
        assert final[5] == pytest.approx(final[2] / (2.0 * final[4]))
    # the figures as printed in the docs (Theta2 +2.7e-6, Theta1 +4.0e-6)
    rel1, rel2 = rows['implicit, aligned, trapezoid (default)'].relative_errors(*CH3_THETA)
    assert (f'{rel2:+.1e}', f'{rel1:+.1e}') == ('+2.7e-06', '+4.0e-06')


def test_ch3_release_800hz() -> None:
    rows = ch3_release_table(800.0)
    for row in rows.values():
        check_run(row)
    final = rows['implicit, aligned, trapezoid (default)'].final
    assert abs(relative(final[3], CH3_THETA[1])) <= 0.01
    assert abs(relative(final[3], CH3_THETA[1])) <= 1e-3
    assert abs(relative(final[2], CH3_THETA[0])) <= 0.01
    # the warping of the trapezoid rule: Theta2_hat = ((2/tau) tan(omega tau / 2))^2, to O(tau^4)
    warped = (2 * 800.0 * math.tan(math.sqrt(CH3_THETA[1]) / (2 * 800.0))) ** 2
    assert final[3] == pytest.approx(warped, rel=2e-5)
    rel1, rel2 = rows['implicit, aligned, trapezoid (default)'].relative_errors(*CH3_THETA)
    assert (f'{rel2:+.1e}', f'{rel1:+.1e}') == ('+4.2e-04', '+6.3e-04')


def test_fd10_release() -> None:
    _, theta1, theta2, _ = fd_truth()
    rows = fd10_release_table()
    for row in rows.values():
        check_run(row)
    for rate in ('10000', '800'):
        final = rows[f'{rate} Hz, implicit, aligned (default)'].final
        assert abs(relative(final[3], theta2)) <= 0.02
        assert abs(relative(final[2], theta1)) <= 0.2
        warm = rows[f'{rate} Hz, warm-up 0.3 s (higher modes decayed)'].final
        assert abs(relative(warm[3], theta2)) <= 1e-3
        assert abs(relative(warm[2], theta1)) <= 0.01
    assert f'{rows["10000 Hz, implicit, aligned (default)"].final[3]:.1f}' == '1513.1'


def test_fd10_mode_shape_matches_the_tip_gain() -> None:
    """With the modal mass rho A L of (2.108), the FD first mode has W1(L) = -2 to 0.6 %.

    So the chain's tip mode shape -2 and the residue-based b_bar1 of the model describe the
    same modal coordinate (b_bar1 is defined with W1(L) = -2 exactly).
    """
    shape = fd10_mode_shape()
    assert shape['tip_mode_shape'] == pytest.approx(-2.0, rel=0.01)
    assert shape['input_gain_from_residue'] == pytest.approx(
        shape['input_gain_from_shape'] * shape['tip_mode_shape'] / -2.0, rel=1e-9)
    assert shape['omega_squared'] == pytest.approx(shape['theta2'], rel=1e-9)


@pytest.mark.parametrize('square_wave_v', [0.0, 10.0], ids=['free release', '7 Hz, 10 V'])
def test_exact_states_converge_to_the_truth(square_wave_v: float) -> None:
    final, _ = exact_state_estimate(square_wave_v)
    errors = [relative(final[i], CH3_THETA[i]) for i in range(2)]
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
    assert np.all(np.isfinite(thesis_out))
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
