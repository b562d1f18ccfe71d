"""The quadratic factors of the n = 2 denominator (Newton's method, quartic_factors_one and
quartic_factors) against exact cases and against the companion eigenvalues: the same modes,
the same verdict (factors that are not two modes mean that the roots are not), and the
fallback to the eigenvalues where Newton does not converge."""

import math

import numpy as np
from numpy.testing import assert_allclose, assert_array_equal
import pytest

from beam_estimation import multi_mode
from beam_estimation.multi_mode import (
    extract_modal_parameters,
    MAX_DAMPING_RATIO,
    parameters_from_transfer_function,
    quartic_factors,
    quartic_factors_one,
)

POLE = 100.0


def coefficients(b1: float, c1: float, b2: float, c2: float) -> tuple[float, ...]:
    """[a1, a2, a3, a4] of (s^2 + b1 s + c1)(s^2 + b2 s + c2)."""
    return b1 + b2, c1 + c2 + b1 * b2, b1 * c2 + b2 * c1, c1 * c2


def theta_of_modes(omega: tuple[float, float], zeta: tuple[float, float],
                   gains: tuple[float, float] = (9.64, 16.1493)) -> np.ndarray:
    """Theta of (4.8) for two modes with W(L) = (-2, 2), from the polynomial products."""
    first = np.array([1.0, 2 * zeta[0] * omega[0], omega[0] ** 2])
    second = np.array([1.0, 2 * zeta[1] * omega[1], omega[1] ** 2])
    numerator = -2.0 * gains[0] * second + 2.0 * gains[1] * first
    return parameters_from_transfer_function(numerator, np.convolve(first, second), POLE)


def companion_modes(theta: np.ndarray) -> np.ndarray:
    """(omega1, omega2, zeta1, zeta2) from np.roots, sorted by omega."""
    _, denominator = multi_mode.transfer_function_from_parameters(theta, 2, POLE)
    roots = np.roots(denominator)
    upper = sorted((abs(r), -r.real / abs(r)) for r in roots if r.imag > 0)
    return np.array([upper[0][0], upper[1][0], upper[0][1], upper[1][1]])


# Factors whose products are exact in binary: the quartic's coefficients are exact, so the
# exact factors are known to the last bit.
EXACT_CASES = [
    (0.0625, 0.25, 0.125, 1.0),             # lightly damped, an octave apart
    (0.015625, 0.0390625, 0.25, 1.0),       # zeta ~ 0.04 and 0.125, five times apart
    (0.5, 0.5, 0.75, 1.5),                  # damped, close
    (1.0, 4.0, 0.001953125, 0.0625),        # the lower mode second, very light damping
]


@pytest.mark.parametrize('factors', EXACT_CASES)
def test_factors_of_an_exact_quartic(factors: tuple[float, float, float, float]) -> None:
    a = coefficients(*factors)
    found = quartic_factors_one(*a)
    assert found is not None
    # The pairing may come out either way round; both pairs of the exact factors.
    (b1, c1, b2, c2) = factors
    pairs = sorted([(c1, b1), (c2, b2)])
    got = sorted([(found[1], found[0]), (found[3], found[2])])
    assert_allclose(np.array(got), np.array(pairs), rtol=4 * np.finfo(float).eps, atol=0.0)
    vector = quartic_factors(*(np.array([value]) for value in a))
    assert vector[4][0]
    assert [v[0] for v in vector[:4]] == list(found)


@pytest.mark.parametrize('factors', EXACT_CASES[:2])
def test_exact_quartic_is_as_accurate_as_its_companion_eigenvalues(
        factors: tuple[float, float, float, float]) -> None:
    """omega = sqrt(c), zeta = b / (2 sqrt(c)) of the factors within a few ulps of the exact
    values; the companion eigenvalues are no closer."""
    b1, c1, b2, c2 = factors
    exact = np.array(sorted([(math.sqrt(c1), b1 / (2 * math.sqrt(c1))),
                             (math.sqrt(c2), b2 / (2 * math.sqrt(c2)))]))
    found = quartic_factors_one(*coefficients(*factors))
    assert found is not None
    ours = np.array(sorted([(math.sqrt(found[1]), found[0] / (2 * math.sqrt(found[1]))),
                            (math.sqrt(found[3]), found[2] / (2 * math.sqrt(found[3])))]))
    roots = np.roots(np.concatenate([[1.0], coefficients(*factors)]))
    eig = np.array(sorted((abs(r), -r.real / abs(r)) for r in roots if r.imag > 0))
    our_error = np.abs(ours / exact - 1.0).max()
    eig_error = np.abs(eig / exact - 1.0).max()
    assert our_error <= 8 * np.finfo(float).eps
    assert our_error <= max(eig_error, 8 * np.finfo(float).eps)


def test_extraction_agrees_with_the_companion_eigenvalues() -> None:
    """Random lightly to moderately damped, separated modes: omega and zeta within 1e-12 of
    np.roots, and the array form gives the bits of the float form."""
    rng = np.random.default_rng(5)
    thetas = []
    for _ in range(300):
        low = rng.uniform(5.0, 300.0)
        omega = (low, low * rng.uniform(1.5, 8.0))
        zeta = tuple(rng.uniform(1e-3, 0.5, 2))
        thetas.append(theta_of_modes(omega, zeta))
    thetas = np.array(thetas)
    estimate = extract_modal_parameters(thetas, 2, POLE)
    assert estimate.valid.all()
    got = np.concatenate([estimate.natural_frequency, estimate.damping_ratio], axis=1)
    reference = np.array([companion_modes(theta) for theta in thetas])
    assert_allclose(got, reference, rtol=1e-12)
    extractor = multi_mode.ModalExtractor(2, POLE, None)
    with np.errstate(all='ignore'):
        rows, valid = extractor(thetas)
    ones = [extractor.one(theta.tolist()) for theta in thetas]
    assert_array_equal(rows, np.array([values for values, _ in ones]))
    assert_array_equal(valid, [flag for _, flag in ones])


@pytest.mark.parametrize('case', ['close modes', 'real roots', 'overdamped pair',
                                  'multiple root', 'nearly undamped', 'nan'])
def test_fallbacks(case: str) -> None:
    """Where Newton does not converge the companion eigenvalues decide; converged factors that
    are not two modes are invalid: the verdict of the eigenvalues, in float and array form
    alike."""
    if case == 'close modes':        # even part with complex roots: no start
        theta = theta_of_modes((100.0, 101.0), (0.3, 0.3))
    elif case == 'real roots':
        theta = parameters_from_transfer_function(
            [0.0, 1.0, 1.0], np.poly([-10.0, -20.0, -30.0, -40.0]), POLE)
    elif case == 'overdamped pair':
        theta = theta_of_modes((40.0, 250.0), (0.02, MAX_DAMPING_RATIO + 0.005))
    elif case == 'multiple root':    # Lambda itself, Theta = 0
        theta = np.zeros(7)
    elif case == 'nearly undamped':  # converges, or falls back: either way the same values
        theta = theta_of_modes((40.0, 250.0), (1e-9, 1e-9))
    else:
        theta = np.full(7, np.nan)
    extractor = multi_mode.ModalExtractor(2, POLE, None)
    values, valid = extractor.one(theta.tolist())
    with np.errstate(all='ignore'):
        rows, valids = extractor(theta[None])
    assert_array_equal(rows[0], values)
    assert valids[0] == valid
    if case == 'close modes':
        a = extractor.k - theta[3:]
        assert quartic_factors_one(*a / np.array([250.0 ** p for p in (1, 2, 3, 4)])) is None
        assert valid
        assert_allclose(np.array(values)[:4], companion_modes(theta), rtol=1e-12)
    elif case == 'nearly undamped':
        assert valid
        assert_allclose(np.array(values)[:2], [40.0, 250.0], rtol=1e-12)
    else:
        assert not valid
        assert np.isnan(values).all()


def test_array_form_stops_where_the_float_form_does() -> None:
    """Coefficients that converge, that never start, that meet a zero determinant, that run
    out of iterations: row by row the array form gives the float form's result."""
    rng = np.random.default_rng(2)
    rows = [coefficients(*EXACT_CASES[0]), (2.0, 2.0, 2.0, 1.0),   # (s^2 + s + 1)^2
            (4.0, 6.0, 4.0, 1.0),                                 # (s + 1)^4
            (1.0, -1.0, 1.0, 1.0), (0.0, 0.0, 0.0, 0.0), (math.inf, 1.0, 1.0, 1.0)]
    rows += [tuple(rng.uniform(0.0, 3.0, 4)) for _ in range(200)]
    a = np.array(rows)
    with np.errstate(all='ignore'):
        *factors, converged = quartic_factors(*a.T)
    for index, row in enumerate(rows):
        expected = quartic_factors_one(*row)
        assert converged[index] == (expected is not None), row
        if expected is not None:
            assert [f[index] for f in factors] == list(expected), row
    assert converged.any() and not converged.all()


def test_verdict_agrees_with_the_companion_eigenvalues() -> None:
    """Random quartics with positive coefficients (complex pairs and real roots, light to
    heavy damping): valid exactly where np.roots finds two pairs with zeta < 0.99, away from
    the boundary, and the same omega and zeta there."""
    rng = np.random.default_rng(8)
    extractor = multi_mode.ModalExtractor(2, POLE, None)
    checked = {True: 0, False: 0}
    for _ in range(400):
        kind = rng.integers(3)
        if kind == 0:          # two pairs, any damping up to 1.2
            roots = []
            for _ in range(2):
                omega, zeta = rng.uniform(5.0, 400.0), rng.uniform(0.0, 1.2)
                if zeta < 1.0:
                    pair = omega * (-zeta + 1j * math.sqrt(1.0 - zeta ** 2))
                    roots += [pair, pair.conjugate()]
                else:
                    roots += list(np.roots([1.0, 2 * zeta * omega, omega ** 2]))
        elif kind == 1:        # one pair and two real roots
            omega, zeta = rng.uniform(5.0, 400.0), rng.uniform(0.01, 0.9)
            pair = omega * (-zeta + 1j * math.sqrt(1.0 - zeta ** 2))
            roots = [pair, pair.conjugate(), -rng.uniform(5.0, 400.0), -rng.uniform(5.0, 400.0)]
        else:                  # four real roots
            roots = list(-rng.uniform(5.0, 400.0, 4))
        denominator = np.real(np.poly(roots))
        theta = parameters_from_transfer_function([1.0, 2.0, 3.0], denominator, POLE)
        reference = np.roots(denominator)
        upper = sorted((abs(r), -r.real / abs(r)) for r in reference if r.imag > 0)
        zetas = [z for _, z in upper]
        expected = len(upper) == 2 and max(zetas) < MAX_DAMPING_RATIO
        if any(abs(z - MAX_DAMPING_RATIO) < 1e-6 for z in zetas) or any(
                0.0 < abs(r.imag) < 1e-6 * abs(r) for r in reference):
            continue           # too close to the boundary of the test to compare
        values, valid = extractor.one(theta.tolist())
        assert valid == expected, roots
        if valid:
            assert_allclose(values[:4], [upper[0][0], upper[1][0], zetas[0], zetas[1]],
                            rtol=1e-9)
        checked[valid] += 1
    assert checked[True] > 50 and checked[False] > 50


@pytest.mark.parametrize('exponent', [-130, -90, 90, 130])
def test_rescaled_and_unscaled_coefficients_agree(exponent: int) -> None:
    """Root sizes beyond 2^(+-100) take the polynomial in s / 2^e, those within take it as it
    is: the same modes either way (s scaled by 2^exponent), in float and array form alike."""
    scale = 2.0 ** exponent
    pole = POLE * scale
    first = np.array([1.0, 2 * 0.02 * 40.0 * scale, (40.0 * scale) ** 2])
    second = np.array([1.0, 2 * 0.1 * 250.0 * scale, (250.0 * scale) ** 2])
    numerator = -2.0 * 9.64 * second + 2.0 * 16.1493 * first
    theta = parameters_from_transfer_function(numerator, np.convolve(first, second), pole)
    extractor = multi_mode.ModalExtractor(2, pole, None)
    values, valid = extractor.one(theta.tolist())
    with np.errstate(all='ignore'):
        rows, valids = extractor(theta[None])
    assert valid and valids[0]
    assert_array_equal(rows[0], values)
    assert_allclose(np.array(values[:4]) / [scale, scale, 1.0, 1.0], [40.0, 250.0, 0.02, 0.1],
                    rtol=1e-12)
