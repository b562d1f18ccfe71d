"""Multi-mode I/O estimation of Ch. 4: regressor (4.2)-(4.8), laws (4.20), (4.26), (4.27),
extraction (4.9)-(4.11), and the Table 4.1 simulation of Section 4.4.1.

Scenario of Section 4.4.1: the I/O model (4.25) (preset 'thesis_io_two_mode', from rest), input a
square wave of amplitude 0.1 at 7 Hz, u(t) = 0.1 sign(sin(2 pi 7 t)) with u = +0.1 on the
first half period (MATLAB's square()), Lambda = (s + 100)^4, the thesis's gains for all three
laws in the order of Theta in (4.8), Theta_hat(0) = 0 (not given in the thesis). Estimates are
read at t = 10 s.
"""

import math

from beam_bringup import multi_mode_study
from beam_msgs_py.thesis import (
    IO_MODEL_DAMPING_RATIO,
    IO_MODEL_INPUT_GAIN,
    IO_MODEL_NATURAL_FREQUENCY_RAD_S,
)
from beam_plant.model import LinearBeamModel
from beam_plant.presets import io_coefficients, make_preset
from beam_plant.simulation import ExactSimulator
import numpy as np
from numpy.testing import assert_allclose, assert_array_equal
import pytest
import scipy.linalg

from beam_estimation.multi_mode import (
    AdaptiveGains,
    EstimatorSettings,
    extract_modal_parameters,
    filter_coefficients,
    GradientGains,
    IORegressor,
    LeastSquaresGains,
    METHODS,
    MultiModeEstimator,
    parameter_names,
    parameters_from_transfer_function,
    thesis_gains,
    transfer_function_from_parameters,
)

POLE = 100.0
DURATION_S = 10.0
AMPLITUDE_V = 0.1
SQUARE_HZ = 7
TRUE_MODAL = np.array(IO_MODEL_NATURAL_FREQUENCY_RAD_S + IO_MODEL_DAMPING_RATIO)
TABLE_4_1 = {    # omega1 [rad/s], omega2 [rad/s], zeta1, zeta2
    'true value': (39.1533, 245.3711, 0.0207, 0.13),
    'gradient': (38.8304, 245.0479, 0.0216, 0.1374),
    'least squares': (39.1339, 231.6241, 0.02, 0.1205),
    'adaptive': (39.1682, 245.3184, 0.0207, 0.13),
}
LABELS = {'adaptive': 'adaptive', 'gradient': 'gradient', 'ls': 'least squares'}
OMEGA = slice(7, 9)
ZETA = slice(9, 11)
B_BAR = slice(11, 13)
MODAL = slice(7, 11)
LAMBDA_P, LEVEL, VALID, FROZEN = 13, 14, 15, 16


def square_wave(rate_hz: int, count: int) -> np.ndarray:
    """u_k = 0.1 sign(sin(2 pi 7 t_k)), +0.1 on [0, 1/14) s, exactly on the integer grid."""
    k = np.arange(count)
    return np.where(((SQUARE_HZ * k) % rate_hz) * 2 < rate_hz, AMPLITUDE_V, -AMPLITUDE_V)


def simulate(model: LinearBeamModel, rate_hz: int, plant_input: np.ndarray
             ) -> tuple[np.ndarray, np.ndarray]:
    """(y_k, u for the estimator): y_k at t_k from rest; call k gets the voltage of
    [t_(k-1), t_k), i.e. the plant input of sample k - 1."""
    y = ExactSimulator(model, 1.0 / rate_hz).batch(plant_input)[:, 0]
    return y, np.concatenate([[0.0], plant_input[:-1]])


def true_theta(model: LinearBeamModel) -> np.ndarray:
    c = io_coefficients(model)
    return parameters_from_transfer_function(c.numerator, c.denominator, POLE)


@pytest.fixture(scope='module')
def table_runs() -> dict[int, dict[str, object]]:
    """The Table 4.1 scenario at 10 kHz and 800 Hz, all three laws with the thesis gains."""
    runs: dict[int, dict[str, object]] = {}
    for rate in (10000, 800):
        y, u = multi_mode_study.scenario_samples(rate)
        entry: dict[str, object] = {'y': y, 'u': u}
        entry.update(multi_mode_study.table_4_1_runs(rate))
        runs[rate] = entry
    return runs


def relative(values: np.ndarray, truth: np.ndarray) -> np.ndarray:
    return (np.asarray(values) - truth) / truth


# ---------------------------------------------------------------------------------------
# Table 4.1
# ---------------------------------------------------------------------------------------

# The adaptive rows of this code's Table 4.1 (relative errors of omega1, omega2, zeta1,
# zeta2 at t = 10 s), as the docs print them; set by the regressor's residual, not by
# rounding.
ADAPTIVE_RELATIVE_ERRORS = {10000: (6.43e-12, -1.13e-9, -1.40e-9, 2.85e-8),
                            800: (-1.55e-7, 1.10e-5, -2.99e-5, 7.97e-4)}


def test_table_4_1_scenario(table_runs: dict[int, dict[str, object]]) -> None:
    for rate in (10000, 800):
        rows = multi_mode_study.table_4_1(rate, {m: table_runs[rate][m] for m in METHODS})
        assert [row.method for row in rows] == list(METHODS)
        for row in rows:
            _, out = table_runs[rate][row.method]
            assert row.valid == bool(out[-1, VALID])
            if row.valid:
                assert_array_equal(row.values, out[-1, MODAL])
                assert_array_equal(row.relative_error, relative(out[-1, MODAL], TRUE_MODAL))
            assert_allclose(row.published_relative_error,
                            relative(TABLE_4_1[LABELS[row.method]], TRUE_MODAL))
        adaptive = rows[0]
        assert_allclose(adaptive.relative_error, ADAPTIVE_RELATIVE_ERRORS[rate], rtol=0.01)
        # From zeros the gradient law has no valid modes at 10 s (see the docs).
        assert not rows[1].valid and rows[2].valid
    # The adaptive law settles within 0.05 % (omega) and 0.5 % (zeta) after about 4 s.
    for rate in (10000, 800):
        _, out = table_runs[rate]['adaptive']
        errors = np.abs(relative(out[:, MODAL], TRUE_MODAL))
        outside = ~((errors[:, :2] < 5e-4).all(axis=1) & (errors[:, 2:] < 5e-3).all(axis=1))
        assert 3.0 < (np.flatnonzero(outside)[-1] + 1) / rate < 5.0
    _, adaptive_out = table_runs[10000]['adaptive']
    final = adaptive_out[-1]
    assert final[VALID] == 1.0
    assert np.all(np.abs(relative(final[OMEGA], TRUE_MODAL[:2])) < 5e-4)
    assert np.all(np.abs(relative(final[ZETA], TRUE_MODAL[2:])) < 5e-3)
    # Beyond the pass mark: with an exact regressor the law lands far inside it.
    assert np.all(np.abs(relative(final[MODAL], TRUE_MODAL)) < 1e-6)
    assert_allclose(final[B_BAR], IO_MODEL_INPUT_GAIN, rtol=1e-6)
    theta = true_theta(make_preset('thesis_io_two_mode'))
    assert np.abs(relative(final[:7], theta)).max() < 1e-6


def test_output_hold_orders_at_800_hz() -> None:
    """The adaptive law at 800 Hz for each output hold (FOH = order 1)."""
    errors = {order: np.abs(values).max()
              for order, values in multi_mode_study.hold_order_errors(800).items()}
    assert errors[3] < errors[1]


# ---------------------------------------------------------------------------------------
# Regressor: exact filters and the regression identity (4.7)-(4.8)
# ---------------------------------------------------------------------------------------

def scaled_companion(n_modes: int) -> tuple[np.ndarray, np.ndarray]:
    """A second, independent realisation of the filter bank for the reference.

    xi_i = sigma^i / (sigma + 1)^(2n) v with sigma = s / lambda, so s^i / Lambda v =
    lambda^(i - 2n) xi_i; companion form in sigma, every entry at most 20 lambda.
    """
    order = 2 * n_modes
    c = np.array([math.comb(order, i) for i in range(order)], dtype=float)
    a = np.zeros((order, order))
    a[:-1, 1:] = POLE * np.eye(order - 1)
    a[-1, :] = -POLE * c
    b = np.zeros(order)
    b[-1] = POLE
    return a, b


def reference_regressors(model: LinearBeamModel, n_modes: int, rate_hz: int,
                         plant_input: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(y_k, Psi_k in (4.8) order) of plant + both filter banks, discretised jointly (ZOH u)."""
    n = model.order
    order = 2 * n_modes
    af, bf = scaled_companion(n_modes)
    size = n + 2 * order
    a = np.zeros((size, size))
    a[:n, :n] = model.a
    a[n:n + order, n:n + order] = af
    a[n + order:, n + order:] = af
    a[n + order:, :n] = np.outer(bf, model.c[0])          # y filter driven by C x
    b = np.zeros(size)
    b[:n] = model.b[:, 0]
    b[n:n + order] = bf                                  # u filter driven by u
    dt = 1.0 / rate_hz
    generator = np.zeros((size + 1, size + 1))
    generator[:size, :size] = a * dt
    generator[:size, size] = b * dt
    exponential = scipy.linalg.expm(generator)
    phi, gamma = exponential[:size, :size], exponential[:size, size]
    states = np.empty((plant_input.size, size))
    state = np.zeros(size)
    for k, value in enumerate(plant_input):
        states[k] = state
        state = phi @ state + gamma * value
    scale = POLE ** (np.arange(order) - order)
    psi_u = states[:, n:n + order] * scale
    psi_y = states[:, n + order:] * scale
    psi = np.concatenate([psi_u[:, order - 2::-1], psi_y[:, ::-1]], axis=1)
    return states[:, :n] @ model.c[0], psi


@pytest.fixture(scope='module')
def identity_data() -> dict[int, tuple[np.ndarray, ...]]:
    model = make_preset('thesis_io_two_mode')
    data = {}
    for rate in (10000, 800):
        count = int(2.0 * rate) + 1
        plant_input = square_wave(rate, count)
        y, u = simulate(model, rate, plant_input)
        y_reference, psi_reference = reference_regressors(model, 2, rate, plant_input)
        data[rate] = (y, u, y_reference, psi_reference)
    return data


def test_reference_regression_identity_is_exact(
        identity_data: dict[int, tuple[np.ndarray, ...]]) -> None:
    """With Psi from the continuous filters, y = Theta^T Psi (4.8) holds to round-off."""
    theta = true_theta(make_preset('thesis_io_two_mode'))
    for rate, (y, _, y_reference, psi_reference) in identity_data.items():
        scale = np.abs(y).max()
        assert_allclose(y_reference, y, rtol=0, atol=1e-12 * scale)
        residual = np.abs(y - psi_reference @ theta).max() / scale
        assert residual < 1e-11


def test_input_filters_are_exact(identity_data: dict[int, tuple[np.ndarray, ...]]) -> None:
    """u is piecewise constant, so the chain's ZOH discretisation reproduces the
    continuous filters s^i / Lambda u of (4.8) to round-off."""
    for rate, (y, u, _, psi_reference) in identity_data.items():
        psi = IORegressor(2, 1.0 / rate, POLE).batch(y, u)
        for column in range(3):
            scale = np.abs(psi_reference[:, column]).max()
            assert_allclose(psi[:, column], psi_reference[:, column], rtol=0,
                            atol=1e-12 * scale)


def test_regression_identity_with_sampled_output(
        identity_data: dict[int, tuple[np.ndarray, ...]]) -> None:
    """The residual y - Theta^T Psi = s^4/Lambda y + sum a_i s^i/Lambda y -
    sum b_j s^j/Lambda u of (4.7) with the regressor built from samples only."""
    theta = true_theta(make_preset('thesis_io_two_mode'))
    residuals = {}
    for rate, (y, u, _, psi_reference) in identity_data.items():
        for order in (1, 2, 3):
            psi = IORegressor(2, 1.0 / rate, POLE, output_hold_order=order).batch(y, u)
            residual = np.abs(y - psi @ theta).max() / np.abs(y).max()
            filter_error = max(
                np.abs(psi[:, c] - psi_reference[:, c]).max()
                / np.abs(psi_reference[:, c]).max() for c in range(3, 7))
            residuals[rate, order] = residual
            assert filter_error < 1e-3
    assert residuals[10000, 3] < 2e-8           # the '~1e-8' of the exact-regressor case
    assert residuals[10000, 1] < 5e-6
    assert residuals[800, 3] < 2e-5
    for rate in (10000, 800):
        assert residuals[rate, 3] < residuals[rate, 2] < residuals[rate, 1]


@pytest.mark.parametrize('order', [1, 2, 3])
@pytest.mark.parametrize('n_modes', [1, 2, 3])
def test_filters_exact_for_ramps(order: int, n_modes: int) -> None:
    """For y linear in t and u constant, every hold is exact: Psi equals the continuous
    response, computed here by one matrix exponential over [0, t_k] per sample."""
    rate = 1000
    count = 60
    t = np.arange(count) / rate
    y = 0.003 + 0.02 * t
    u = np.full(count, 0.7)
    psi = IORegressor(n_modes, 1.0 / rate, POLE, output_hold_order=order).batch(y, u)
    filter_order = 2 * n_modes
    af, bf = scaled_companion(n_modes)
    generator = np.zeros((filter_order + 2, filter_order + 2))
    generator[:filter_order, :filter_order] = af
    generator[:filter_order, filter_order] = bf          # input v0, v0' = v1, v1' = 0
    generator[filter_order, filter_order + 1] = 1.0
    scale = POLE ** (np.arange(filter_order) - filter_order)
    for k in (1, 2, 5, 17, count - 1):
        # From rest at t_0 = 0: y enters with its value and slope, u as a constant.
        propagate = scipy.linalg.expm(generator * t[k])[:filter_order, filter_order:]
        psi_y = (propagate @ np.array([y[0], 0.02])) * scale
        psi_u = (propagate @ np.array([0.7, 0.0])) * scale
        expected = np.concatenate([psi_u[filter_order - 2::-1], psi_y[::-1]])
        assert_allclose(psi[k], expected, rtol=1e-11, atol=1e-13 * np.abs(expected).max())


# ---------------------------------------------------------------------------------------
# Parameterisation and extraction (4.5)-(4.11)
# ---------------------------------------------------------------------------------------

def modal_transfer_function(omega: np.ndarray, zeta: np.ndarray, gain: np.ndarray
                            ) -> tuple[np.ndarray, np.ndarray]:
    """(4.4) from modal data with W_i(L) = 2 (-1)^i, by exact polynomial products."""
    n = omega.size
    quadratics = [np.array([1.0, 2.0 * z * w, w * w]) for w, z in zip(omega, zeta)]
    denominator = np.array([1.0])
    for quadratic in quadratics:
        denominator = np.polymul(denominator, quadratic)
    numerator = np.zeros(2 * n - 1)
    for i in range(n):
        product = np.array([1.0])
        for j in range(n):
            if j != i:
                product = np.polymul(product, quadratics[j])
        numerator = numerator + 2.0 * (-1.0) ** (i + 1) * gain[i] * product
    return numerator, denominator


@pytest.mark.parametrize('name, n_modes, gain_rtol', [
    ('thesis_one_mode', 1, 1e-14), ('thesis_io_two_mode', 2, 1e-10),
    # (4.10) for three modes has condition number 8e9 (6e7 with unit columns), so rounding
    # of Theta alone moves b_bar by about 1e-7.
    ('thesis_three_mode', 3, 1e-6)])
def test_extraction_recovers_modal_parameters(name: str, n_modes: int,
                                              gain_rtol: float) -> None:
    truth = make_preset(name).modal_parameters()
    numerator, denominator = modal_transfer_function(
        truth.natural_frequency, truth.damping_ratio, truth.input_gain)
    theta = parameters_from_transfer_function(numerator, denominator, POLE)
    estimate = extract_modal_parameters(theta, n_modes, POLE)
    assert estimate.valid
    assert_allclose(estimate.natural_frequency, truth.natural_frequency, rtol=1e-12)
    assert_allclose(estimate.damping_ratio, truth.damping_ratio, rtol=1e-10)
    assert_allclose(estimate.input_gain, truth.input_gain, rtol=gain_rtol)
    back_numerator, back_denominator = transfer_function_from_parameters(theta, n_modes, POLE)
    assert_allclose(back_numerator, numerator, rtol=1e-15)
    assert_allclose(back_denominator, denominator, rtol=1e-12)


def test_extraction_of_the_4_25_coefficients() -> None:
    """From the (4.25) coefficients of the preset (ss2tf, as (4.5)) back to (4.3)'s values."""
    theta = true_theta(make_preset('thesis_io_two_mode'))
    estimate = extract_modal_parameters(theta, 2, POLE)
    assert estimate.valid
    assert_allclose(estimate.natural_frequency, IO_MODEL_NATURAL_FREQUENCY_RAD_S, rtol=1e-10)
    assert_allclose(estimate.damping_ratio, IO_MODEL_DAMPING_RATIO, rtol=1e-10)
    assert_allclose(estimate.input_gain, IO_MODEL_INPUT_GAIN, rtol=1e-10)
    # (4.8): Theta = [b2, b1, b0, k3 - a3, k2 - a2, k1 - a1, k0 - a0], Lambda = (s + 100)^4
    assert_allclose(filter_coefficients(2, POLE), [400.0, 6e4, 4e6, 1e8])
    assert_allclose(theta[:3], [13.0186, -1177.64, -1.111277e6], rtol=1e-5)
    assert_allclose(400.0 - theta[3], 65.4174, rtol=1e-5)


def test_extraction_flags_invalid_parameters() -> None:
    k = filter_coefficients(2, POLE)
    zeros = np.zeros(7)                                   # (s + 100)^4: four real roots
    unstable = np.concatenate([[13.0, -1177.0, -1.1e6], k - [-65.42, 6.18e4, -1.95e5, 9.23e7]])
    batch = extract_modal_parameters(np.stack([zeros, unstable, true_theta(
        make_preset('thesis_io_two_mode'))]), 2, POLE)
    assert_array_equal(batch.valid, [False, False, True])
    assert np.all(np.isnan(batch.natural_frequency[:2]))
    # n complex pairs but one overdamped mode is not enough either
    overdamped = parameters_from_transfer_function(
        [0.0, 0.0, 1.0], np.polymul([1.0, 50.0, 400.0], [1.0, 2.0, 1500.0]), POLE)
    assert not extract_modal_parameters(overdamped, 2, POLE).valid


def test_estimator_publishes_finite_fallbacks(table_runs: dict[int, dict[str, object]]
                                              ) -> None:
    """Invalid extractions repeat the last valid modal values; nothing is ever non-finite."""
    estimator = MultiModeEstimator(2, 1e-3)
    initial = estimator.output
    assert np.all(np.isfinite(initial)) and initial[VALID] == 0.0
    assert_array_equal(initial[MODAL], 0.0)              # zeros before any valid extraction
    for rate in (10000, 800):
        for method in METHODS:
            _, out = table_runs[rate][method]
            assert np.all(np.isfinite(out))
            invalid = np.flatnonzero(out[1:, VALID] == 0.0) + 1
            assert_array_equal(out[invalid, 7:13], out[invalid - 1, 7:13])
    _, gradient = table_runs[10000]['gradient']


# ---------------------------------------------------------------------------------------
# Numerical soundness at the thesis gains
# ---------------------------------------------------------------------------------------

def test_thesis_gains_stay_finite(table_runs: dict[int, dict[str, object]]) -> None:
    """H(0) = 1e22..1e23 and Gamma1 up to 4e23, Gamma2(0) up to 1e24: 10 s at 10 kHz."""
    for rate in (10000, 800):
        for method in METHODS:
            estimator, out = table_runs[rate][method]
            assert np.all(np.isfinite(out)), (rate, method)
            assert estimator.rejected_updates == 0
            p, q = estimator.auxiliary_matrices
            assert np.all(np.isfinite(p)) and np.all(np.isfinite(q))
            inverse = estimator.inverse_gain
            if inverse is not None:
                assert np.all(np.isfinite(inverse)) and np.all(np.diagonal(inverse) > 0.0)
    adaptive, _ = table_runs[10000]['adaptive']
    inverse = adaptive.inverse_gain
    # H = (H^-1)^-1 would hold entries near 1e22; the estimator never forms it.


@pytest.mark.parametrize('method', METHODS)
def test_no_excitation_stays_finite(method: str) -> None:
    """u = 0 and y = 0 for 10 s: H^-1 decays by e^-1, P stays 0; nothing goes non-finite."""
    estimator = MultiModeEstimator(2, 1e-3, method=method)
    out = estimator.batch(np.zeros(10001), np.zeros(10001))
    assert np.all(np.isfinite(out))
    assert_array_equal(out[:, :7], 0.0)
    assert_array_equal(out[:, LAMBDA_P], 0.0)


def test_lambda_min_is_accurate(table_runs: dict[int, dict[str, object]]) -> None:
    """lambda_min(P) against a long-double cyclic Jacobi reference.

    cond(P) is about 1e14 at 10 s and eps ||P|| = 1.5e-26 is 3 % of lambda_min(P), so plain
    eigvalsh(P) carries no accuracy guarantee here (in this case it happens to be close).
    """
    estimator, out = table_runs[10000]['adaptive']
    p, _ = estimator.auxiliary_matrices
    reference = jacobi_lambda_min(p)
    assert_allclose(out[-1, LAMBDA_P], reference, rtol=1e-9)


def jacobi_lambda_min(matrix: np.ndarray) -> float:
    """Smallest eigenvalue by cyclic Jacobi rotations in long double (relatively accurate on
    graded positive definite matrices)."""
    a = matrix.astype(np.longdouble)
    size = a.shape[0]
    for _ in range(60):
        off = sum(float(a[i, j] ** 2 / (a[i, i] * a[j, j]))
                  for i in range(size) for j in range(i + 1, size))
        if off < 1e-40:
            break
        for i in range(size - 1):
            for j in range(i + 1, size):
                if a[i, j] == 0:
                    continue
                tau = (a[j, j] - a[i, i]) / (2 * a[i, j])
                t = np.sign(tau) / (abs(tau) + np.sqrt(1 + tau * tau)) if tau != 0 else 1
                c = 1 / np.sqrt(1 + t * t)
                s = t * c
                rotation = np.eye(size, dtype=np.longdouble)
                rotation[i, i] = rotation[j, j] = c
                rotation[i, j], rotation[j, i] = s, -s
                a = rotation.T @ a @ rotation
    return float(np.min(np.diagonal(a)))


# ---------------------------------------------------------------------------------------
# Persistent-excitation monitor and the freezing policy
# ---------------------------------------------------------------------------------------

def test_freezing_bounds_drift_without_excitation() -> None:
    """10 s of the Table 4.1 excitation, 60 s of u = 0, then 5 s of excitation again;
    measurement noise 1e-5 m (0.1 % of the response) at 1 kHz.

    Policy: a monitor E' = -E + Psi Psi^T (1 s memory) and a threshold at 5 % of its level
    at the end of the excitation. Frozen, Theta_hat and H^-1 are held, so the estimates are
    constant once the monitor drops; they move again when the excitation returns.
    """
    rate = 1000
    excited_s, quiet_s, again_s = 10.0, 60.0, 5.0
    count = int((excited_s + quiet_s + again_s) * rate) + 1
    t = np.arange(count) / rate
    plant_input = square_wave(rate, count)
    quiet = (t >= excited_s) & (t < excited_s + quiet_s)
    plant_input[quiet] = 0.0
    y, u = simulate(make_preset('thesis_io_two_mode'), rate, plant_input)
    y = y + 1e-5 * np.random.default_rng(7).standard_normal(count)
    start, stop = int(excited_s * rate), int((excited_s + quiet_s) * rate)
    for method in ('adaptive', 'ls'):
        monitor = EstimatorSettings(monitor_forgetting_rate_per_s=1.0)
        pilot = MultiModeEstimator(2, 1.0 / rate, POLE, method=method, settings=monitor)
        pilot.batch(y[:start + 1], u[:start + 1])
        threshold = 0.05 * pilot.excitation_level
        runs = {}
        for label, settings in (
                ('never frozen', monitor),
                ('frozen below 5 %', EstimatorSettings(monitor_forgetting_rate_per_s=1.0,
                                                       freeze_threshold=threshold))):
            estimator = MultiModeEstimator(2, 1.0 / rate, POLE, method=method,
                                           settings=settings)
            out = estimator.batch(y, u)
            assert np.all(np.isfinite(out))
            drift = np.abs(out[start:stop, MODAL] - out[start, MODAL]).max(axis=0) / TRUE_MODAL
            runs[label] = (estimator, out, drift)
        estimator, out, drift = runs['frozen below 5 %']
        frozen = out[start:stop, FROZEN] == 1.0
        first = start + int(np.argmax(frozen))
        assert first - start < 5 * rate                    # the monitor reacts in seconds
        assert np.all(frozen[first - start:])              # and stays frozen while quiet
        assert np.all(out[first:stop, :7] == out[first, :7])       # no drift at all
        assert np.all(drift < 5e-3)
        assert drift.max() < 0.2 * runs['never frozen'][2].max()
        assert out[-1, FROZEN] == 0.0                      # adaptation resumes
        assert np.abs(out[-1, :7] - out[stop, :7]).max() > 0.0
        if method == 'adaptive':
            # H^-1 is held while frozen instead of decaying by e^-6 = 2.5e-3
            inverse = estimator.inverse_gain
            assert np.all(np.isfinite(inverse)) and np.all(np.diagonal(inverse) > 0.0)


# ---------------------------------------------------------------------------------------
# Streaming interface: batch == step, refusals, reset, validation
# ---------------------------------------------------------------------------------------

def streaming_data(n_modes: int, rate: int = 1000, seconds: float = 1.5
                   ) -> tuple[np.ndarray, np.ndarray]:
    model = make_preset({1: 'thesis_one_mode', 2: 'thesis_io_two_mode',
                         3: 'thesis_three_mode'}[n_modes])
    count = int(seconds * rate)
    y, u = simulate(model, rate, square_wave(rate, count))
    y = y + 1e-6 * np.random.default_rng(3).standard_normal(count)
    y[200] = np.nan                                       # refused samples inside a run
    u[431] = np.inf
    return y, u


def make_estimator(method: str, n_modes: int, threshold: float = 0.0) -> MultiModeEstimator:
    gains = None
    if n_modes == 1 and method == 'gradient':
        gains = GradientGains(adaptation_gain=(1e16, 1e12, 1e18))
    if n_modes == 1 and method == 'ls':
        gains = LeastSquaresGains(initial_covariance=(1e20, 1e20, 1e22))
    if n_modes == 3:        # the thesis gives no gains for three modes
        gains = {'adaptive': AdaptiveGains(80.0, (1e22,) * 11, 0.1),
                 'gradient': GradientGains(adaptation_gain=(1e12,) * 11),
                 'ls': LeastSquaresGains(initial_covariance=(1e22,) * 11)}[method]
    settings = EstimatorSettings(monitor_forgetting_rate_per_s=5.0, freeze_threshold=threshold)
    return MultiModeEstimator(n_modes, 1e-3, POLE, method=method, gains=gains,
                              settings=settings)


@pytest.mark.parametrize('n_modes', [1, 2, 3])
@pytest.mark.parametrize('method', METHODS)
def test_batch_equals_repeated_step(method: str, n_modes: int) -> None:
    y, u = streaming_data(n_modes)
    # A threshold inside the range of the monitor, so that adaptation freezes and resumes.
    probe = make_estimator(method, n_modes)
    level, frozen_channel = (probe.channel_names.index(name)
                             for name in ('excitation_level', 'adaptation_frozen'))
    levels = probe.batch(y, u)[:, level]
    threshold = float(np.quantile(levels[levels > 0.0], 0.3))
    stepped = make_estimator(method, n_modes, threshold)
    by_step = np.array([stepped.step(a, b) for a, b in zip(y, u)])
    stepped.reset(keep_parameters=True)
    by_step_again = np.array([stepped.step(a, b) for a, b in zip(y[:300], u[:300])])
    batched = make_estimator(method, n_modes, threshold)
    chunks = [1, 5, 7, 8, 13, 200, 3, 600]
    edges = np.cumsum([0] + chunks + [y.size - sum(chunks)])
    by_batch = np.concatenate([batched.batch(y[a:b], u[a:b]) for a, b in zip(edges, edges[1:])])
    batched.reset(keep_parameters=True)
    by_batch_again = batched.batch(y[:300], u[:300])
    frozen = by_step[:, frozen_channel]
    assert 0.0 < frozen[50:].mean() < 1.0                 # both states are exercised
    assert_allclose(by_batch, by_step, rtol=1e-12, atol=0.0)
    assert_allclose(by_batch_again, by_step_again, rtol=1e-12, atol=0.0)
    assert batched.rejected_updates == stepped.rejected_updates == 3
    # One kernel runs both: equal to the bit.
    assert_array_equal(by_batch, by_step)
    assert_array_equal(by_batch_again, by_step_again)


def test_regressor_batch_equals_step() -> None:
    y, u = streaming_data(2)
    stepped = IORegressor(2, 1e-3, POLE)
    by_step = np.array([stepped.step(a, b) for a, b in zip(y, u)])
    batched = IORegressor(2, 1e-3, POLE)
    by_batch = np.concatenate([batched.batch(y[:9], u[:9]), batched.batch(y[9:], u[9:])])
    assert_array_equal(by_batch, by_step)
    assert stepped.rejected_updates == batched.rejected_updates == 2


@pytest.mark.parametrize('method', METHODS)
def test_non_finite_samples_are_refused(method: str) -> None:
    """A NaN or Inf sample changes nothing: the output repeats and the run continues as if
    the sample had never arrived."""
    y, u = streaming_data(2)
    y, u = np.nan_to_num(y, nan=0.0, posinf=0.1), np.nan_to_num(u, nan=0.0, posinf=0.1)
    clean = MultiModeEstimator(2, 1e-3, POLE, method=method)
    expected = clean.batch(y[:400], u[:400])
    estimator = MultiModeEstimator(2, 1e-3, POLE, method=method)
    first = estimator.batch(y[:250], u[:250])
    for bad in ((np.nan, 0.1), (0.01, np.nan), (np.inf, 0.1), (0.01, -np.inf)):
        assert_array_equal(estimator.step(*bad), first[-1])
    rest = estimator.batch(y[250:400], u[250:400])
    assert_array_equal(np.concatenate([first, rest]), expected)
    assert estimator.rejected_updates == 4
    # Finite but absurd samples overflow the filters: refused the same way.
    before = estimator.output
    assert_array_equal(estimator.step(1e300, 1e300), before)
    assert estimator.rejected_updates == 5
    assert np.all(np.isfinite(estimator.step(y[400], u[400])))


def test_channel_names_and_reset() -> None:
    estimator = MultiModeEstimator(2, 1e-4)
    assert estimator.channel_names == (
        'theta_b2_m_per_V_s2', 'theta_b1_m_per_V_s3', 'theta_b0_m_per_V_s4',
        'theta_k3_minus_a3_per_s', 'theta_k2_minus_a2_per_s2', 'theta_k1_minus_a1_per_s3',
        'theta_k0_minus_a0_per_s4', 'omega1_rad_per_s', 'omega2_rad_per_s', 'zeta1', 'zeta2',
        'b_bar1_m_per_s2_V', 'b_bar2_m_per_s2_V', 'lambda_min_P', 'excitation_level',
        'modal_valid', 'adaptation_frozen')
    assert parameter_names(1) == ('theta_b0_m_per_V_s2', 'theta_k1_minus_a1_per_s',
                                  'theta_k0_minus_a0_per_s2')
    assert len(MultiModeEstimator(3, 1e-4, gains=AdaptiveGains(
        80.0, tuple([1e22] * 11), 0.1)).channel_names) == 11 + 9 + 4
    assert IORegressor(2, 1e-4).channel_names == (
        'psi_u_s2', 'psi_u_s1', 'psi_u_s0', 'psi_y_s3', 'psi_y_s2', 'psi_y_s1', 'psi_y_s0')
    y, u = streaming_data(2)
    y, u = np.nan_to_num(y), np.nan_to_num(u, posinf=0.1)
    estimator = MultiModeEstimator(2, 1e-3)
    first = estimator.batch(y[:300], u[:300])
    estimator.reset()
    assert estimator.sample_index == 0
    assert_array_equal(estimator.batch(y[:300], u[:300]), first)
    theta = estimator.parameters
    estimator.reset(keep_parameters=True)
    assert_array_equal(estimator.parameters, theta)
    assert_array_equal(estimator.step(y[0], u[0])[:7], theta)


def test_one_mode_estimation_with_the_section_4_4_2_gains() -> None:
    """n = 1 is (4.28); the adaptive gains of the one-mode experiment on the (2.110) plant."""
    model = make_preset('thesis_one_mode')
    truth = model.modal_parameters()
    rate = 1000
    y, u = simulate(model, rate, square_wave(rate, int(DURATION_S * rate) + 1))
    estimator = MultiModeEstimator(1, 1.0 / rate, POLE)
    assert estimator.gains == thesis_gains('adaptive', 1)
    final = estimator.batch(y, u)[-1]
    assert_allclose(final[3:6], [truth.natural_frequency[0], truth.damping_ratio[0],
                                 truth.input_gain[0]], rtol=2e-3)


@pytest.mark.parametrize('arguments, name', [
    ({'n_modes': 4}, 'n_modes'),
    ({'n_modes': 0}, 'n_modes'),
    ({'sample_period_s': 0.0}, 'sample_period_s'),
    ({'sample_period_s': math.nan}, 'sample_period_s'),
    ({'filter_pole_rad_s': -1.0}, 'filter_pole_rad_s'),
    ({'method': 'rls'}, 'method'),
    ({'gains': GradientGains(adaptation_gain=tuple([1.0] * 7))}, 'gains'),
    ({'gains': AdaptiveGains(80.0, (1e22,) * 6, 0.1)}, 'gains.initial_gain'),
    ({'gains': AdaptiveGains((1.0, 2.0), (1e22,) * 7, 0.1)}, 'gains.adaptation_gain'),
    ({'settings': EstimatorSettings(initial_parameters=(0.0,) * 3)},
     'settings.initial_parameters'),
    ({'settings': EstimatorSettings(tip_mode_shape_values=(-2.0,))},
     'settings.tip_mode_shape_values'),
    ({'gains': LeastSquaresGains(initial_covariance=(1.0,) * 7)}, 'gains'),
])
def test_invalid_arguments_are_named(arguments: dict[str, object], name: str) -> None:
    values: dict[str, object] = {'n_modes': 2, 'sample_period_s': 1e-3}
    values.update(arguments)
    with pytest.raises(ValueError, match=name):
        MultiModeEstimator(**values)  # type: ignore[arg-type]


@pytest.mark.parametrize('factory, name', [
    (lambda: EstimatorSettings(output_hold_order=4), 'output_hold_order'),
    (lambda: EstimatorSettings(freeze_threshold=-1.0), 'freeze_threshold'),
    (lambda: EstimatorSettings(monitor_forgetting_rate_per_s=0.0),
     'monitor_forgetting_rate_per_s'),
    (lambda: EstimatorSettings(forgetting_rate_per_s=math.inf), 'forgetting_rate_per_s'),
    (lambda: AdaptiveGains(0.0, (1.0,) * 7, 0.1), 'adaptation_gain'),
    (lambda: AdaptiveGains(1.0, (1.0,) * 7, -0.1), 'gain_forgetting_rate_per_s'),
    (lambda: GradientGains(adaptation_gain=(1.0, -1.0)), 'adaptation_gain'),
    (lambda: LeastSquaresGains(initial_covariance=(math.nan,)), 'initial_covariance'),
    (lambda: thesis_gains('gradient', 1), 'gains'),
    (lambda: IORegressor(2, 1e-3, output_hold_order=0), 'output_hold_order'),
    (lambda: EstimatorSettings(initial_parameters=('x',)), 'initial_parameters'),
    (lambda: EstimatorSettings(tip_mode_shape_values=(2.0, 0.0)), 'tip_mode_shape_values'),
])
def test_invalid_settings_are_named(factory: object, name: str) -> None:
    with pytest.raises(ValueError, match=name):
        factory()  # type: ignore[operator]
