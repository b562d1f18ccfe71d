"""Galerkin modal model (2.91)-(2.119) and the clamped-free mode shapes of Appendix A."""

import math

import numpy as np
from numpy.testing import assert_allclose
import pytest
from scipy.integrate import quad
from scipy.linalg import eigh

from beam_plant.galerkin import (
    cantilever_roots,
    collocation_release,
    galerkin_model,
    mode_shape,
    static_tip_load_shape,
)
from beam_plant.properties import BeamProperties, BeamSetup, FluidProperties, PiezoPatch

TABLE_A1 = np.array([1.875104069, 4.694091133, 7.854757438, 10.99554073, 14.13716839,
                     17.27875953])
# Half a unit in the last printed digit of Table A.1.
TABLE_A1_HALF_ULP = np.array([5e-10, 5e-10, 5e-10, 5e-9, 5e-9, 5e-9])
BEAM = BeamProperties()
L = BEAM.length


def _submerged(depth_m: float) -> BeamSetup:
    return BeamSetup(fluid=FluidProperties(submerged_length_m=depth_m))


def _off_diagonal(matrix: np.ndarray) -> np.ndarray:
    return matrix - np.diag(np.diag(matrix))


def test_roots_match_table_a1():
    roots = cantilever_roots(6)
    assert np.all(np.abs(roots - TABLE_A1) <= TABLE_A1_HALF_ULP)
    # (A.18) divided by cosh, O(1) near every root: zero to a few ulps of the root.
    assert np.all(np.abs(np.cos(roots) + 1.0 / np.cosh(roots)) < 8.0 * np.spacing(roots))
    with pytest.raises(ValueError):
        cantilever_roots(0)


@pytest.mark.parametrize('mode', range(1, 7))
def test_mode_shape_normalisation_and_boundary_conditions(mode):
    beta = cantilever_roots(mode)[-1] / L
    assert_allclose(mode_shape(mode, L, L), 2.0 * (-1.0) ** mode, rtol=1e-13)
    norm, _ = quad(lambda x: mode_shape(mode, x, L) ** 2, 0.0, L, epsabs=0.0, epsrel=1e-13,
                   limit=200)
    assert_allclose(norm, L, rtol=1e-12)
    # Clamp: W = W' = 0; free end: W'' = W''' = 0 (2.17), each relative to beta^k.
    for derivative, x in ((0, 0.0), (1, 0.0), (2, L), (3, L)):
        value = float(mode_shape(mode, x, L, derivative)) / beta ** derivative
        assert abs(value) < 1e-13, (derivative, x, value)
    xs = np.linspace(0.0, L, 101)
    assert_allclose(mode_shape(mode, xs, L, 4), beta ** 4 * mode_shape(mode, xs, L),
                    rtol=1e-12, atol=1e-12 * beta ** 4)


def test_mode_shape_matches_direct_formula_and_finite_differences():
    xs = np.linspace(0.0, L, 37)
    for mode in (1, 2, 3):
        big_b = TABLE_A1[mode - 1]
        beta = big_b / L
        sigma = (math.cos(big_b) + math.cosh(big_b)) / (math.sin(big_b) + math.sinh(big_b))
        direct = (np.cos(beta * xs) - np.cosh(beta * xs)
                  - sigma * (np.sin(beta * xs) - np.sinh(beta * xs)))
        assert_allclose(mode_shape(mode, xs, L), direct, atol=1e-8)
    step = 1e-6
    inner = np.linspace(0.01, L - 0.01, 11)
    for mode in (1, 4, 6):
        for derivative in (1, 2, 3, 4):
            central = (mode_shape(mode, inner + step, L, derivative - 1)
                       - mode_shape(mode, inner - step, L, derivative - 1)) / (2.0 * step)
            scale = (cantilever_roots(mode)[-1] / L) ** derivative
            assert_allclose(mode_shape(mode, inner, L, derivative), central,
                            atol=1e-6 * scale)


def test_mode_shapes_are_orthogonal():
    for i in range(1, 7):
        for j in range(i + 1, 7):
            value, _ = quad(lambda x, i=i, j=j: mode_shape(i, x, L) * mode_shape(j, x, L),
                            0.0, L, epsabs=1e-14, limit=200)
            assert abs(value) < 1e-12, (i, j, value)


def test_dry_frequencies_match_a19():
    model = galerkin_model(6)
    modal = model.modal_parameters()
    analytic = TABLE_A1 ** 2 * math.sqrt(BEAM.flexural_rigidity / (BEAM.mass_per_length * L ** 4))
    # |lambda| = sqrt(k/m) only for underdamped modes: all six are (zeta_6 = 0.84).
    assert modal.natural_frequency.size == 6
    assert np.all(modal.damping_ratio[3:] < 1.0)
    assert_allclose(modal.natural_frequency, analytic, rtol=1e-6)
    # The same from the undamped generalised eigenproblem K v = omega^2 M v.
    second_order = model.second_order
    undamped = np.sqrt(eigh(second_order.stiffness, second_order.mass, eigvals_only=True))
    assert_allclose(undamped, analytic, rtol=1e-6)


def test_dry_damping_is_kelvin_voigt():
    modal = galerkin_model(6).modal_parameters()
    retardation = BEAM.kelvin_voigt / BEAM.youngs_modulus
    assert_allclose(modal.damping_ratio, retardation * modal.natural_frequency / 2.0,
                    rtol=1e-9)
    assert_allclose(modal.damping_ratio[:3], [0.0099, 0.062, 0.174], rtol=0.01)


def test_dry_matrices_against_2_109():
    second_order = galerkin_model(3).second_order
    mass = np.diag(second_order.mass)
    stiffness = np.diag(second_order.stiffness)
    damping = np.diag(second_order.damping)
    assert_allclose(mass, 0.2224, rtol=1e-3)
    assert_allclose(mass, BEAM.mass_per_length * L, rtol=1e-12)
    assert_allclose(stiffness, [340.9348, 13390.0, 104978.0], rtol=1e-3)
    assert_allclose(damping, BEAM.kelvin_voigt / BEAM.youngs_modulus * stiffness, rtol=1e-12)
    for matrix in (second_order.mass, second_order.damping, second_order.stiffness):
        assert np.max(np.abs(_off_diagonal(matrix))) < 1e-12 * np.max(np.abs(matrix))


def test_partial_submersion_couples_modes_and_is_integrated_exactly():
    setup = _submerged(0.18)
    second_order = galerkin_model(3, setup).second_order
    mass, damping = second_order.mass, second_order.damping
    assert abs(mass[0, 1]) > 0.05 * mass[0, 0]
    assert abs(damping[0, 1]) > 0.01 * damping[0, 0]
    assert_allclose(mass, mass.T, rtol=1e-12)
    # Independent integration of (2.97) with adaptive quadrature, split at L - s.
    added = setup.fluid.added_mass_coefficient * setup.fluid.density * BEAM.area
    for i in range(1, 4):
        for j in range(1, 4):
            wet, _ = quad(lambda x, i=i, j=j: mode_shape(i, x, L) * mode_shape(j, x, L),
                          L - 0.18, L, epsabs=1e-14, epsrel=1e-13)
            expected = BEAM.mass_per_length * L * (i == j) + added * wet
            assert_allclose(mass[j - 1, i - 1], expected, rtol=1e-10, atol=1e-12)


@pytest.mark.parametrize('depth', [0.0, 0.36])
def test_zero_or_full_submersion_keeps_matrices_diagonal(depth):
    setup = _submerged(depth)
    second_order = galerkin_model(4, setup).second_order
    for matrix in (second_order.mass, second_order.damping, second_order.stiffness):
        assert np.max(np.abs(_off_diagonal(matrix))) < 1e-12 * np.max(np.abs(np.diag(matrix)))
    added = setup.fluid.added_mass_coefficient * setup.fluid.density * BEAM.area
    expected_mass = (BEAM.mass_per_length + (added if depth > 0.0 else 0.0)) * L
    assert_allclose(np.diag(second_order.mass), expected_mass, rtol=1e-12)


def test_first_mode_frequency_decreases_with_depth():
    depths = np.linspace(0.0, 0.36, 10)
    omega1 = np.array([galerkin_model(4, _submerged(float(d))).modal_parameters()
                       .natural_frequency[0] for d in depths])
    assert np.all(np.diff(omega1) < 0.0)
    assert omega1[0] > 2.0 * omega1[-1]


@pytest.mark.parametrize('n_modes', range(1, 7))
def test_static_release_has_unit_tip(n_modes):
    model = galerkin_model(n_modes)
    state = model.unit_release_state
    assert_allclose(model.c[0] @ state, 1.0, rtol=0.0, atol=1e-14)
    assert np.all(state[n_modes:] == 0.0)
    if n_modes == 1:
        assert_allclose(state[0], -0.5, rtol=1e-14)  # (2.111)


def test_static_release_approximates_the_tip_load_shape():
    xs = np.linspace(0.0, L, 73)
    errors = []
    for n_modes in range(1, 7):
        eta = galerkin_model(n_modes).unit_release_state[:n_modes]
        shape = sum(eta[i] * mode_shape(i + 1, xs, L) for i in range(n_modes))
        errors.append(np.max(np.abs(shape - static_tip_load_shape(xs, L))))
    assert np.all(np.diff(errors) < 0.0)
    assert errors[-1] < 2e-4
    # Still the tip-held fit when the beam is partly wet (mass weighting changes).
    wet = galerkin_model(3, _submerged(0.2))
    assert_allclose(wet.c[0] @ wet.unit_release_state, 1.0, atol=1e-14)


def test_collocation_reproduces_2_115_and_2_119():
    one = galerkin_model(1, release_shape='collocation').release_state(0.01)
    assert_allclose(one, [-0.005, 0.0], rtol=1e-14)  # (2.111)
    two = galerkin_model(2, release_shape='collocation').release_state(0.01)
    assert_allclose(np.round(two[:2], 4), [-0.0058, -0.0008], atol=1e-12)
    three = galerkin_model(3, release_shape='collocation').release_state(0.01)
    assert_allclose(np.round(three[:2], 4), [-0.0057, -0.0009], atol=1e-12)
    # Exact targets give eta_3 = -0.000251; the printed -0.0002 needs the targets rounded
    # to 0.0067 and 0.0033 as (2.117) prints them.
    assert_allclose(three[2], -0.0002, atol=6e-5)
    points = L * np.array([1.0, 2.0, 3.0]) / 3.0
    matrix = np.array([[float(mode_shape(i, x, L)) for i in (1, 2, 3)] for x in points])
    assert_allclose(matrix @ three[:3], 0.01 * points / L, rtol=1e-12)
    rounded = np.linalg.solve(matrix, [0.0033, 0.0067, 0.01])
    assert_allclose(np.round(rounded, 4), [-0.0057, -0.0009, -0.0002], atol=1e-12)
    assert_allclose(collocation_release(3, L), three[:3] / 0.01, rtol=1e-12)


def test_collocation_coefficients_of_2_114_and_2_118():
    printed = {  # (mode, x / L): value printed in (2.114) and (2.118)
        (1, 1 / 2): -0.6767, (2, 1 / 2): -1.4282,
        (1, 1 / 3): -0.3299, (2, 1 / 3): -1.1769, (3, 1 / 3): -1.4460,
        (1, 2 / 3): -1.0904, (2, 2 / 3): -0.8533, (3, 2 / 3): 1.2841,
    }
    for (mode, fraction), value in printed.items():
        exact = float(mode_shape(mode, fraction * L, L))
        grid = float(mode_shape(mode, 0.998 * fraction * L, L))
        # Exact (A.21) agrees to the third decimal; evaluated at 0.998 x (a 500-node grid
        # of length 499/500 L) it reproduces all eight printed values to four decimals.
        assert abs(exact - value) < 0.01
        assert abs(grid - value) <= 5e-5
    for mode in (1, 2, 3):
        assert_allclose(mode_shape(mode, L, L), 2.0 * (-1.0) ** mode, rtol=1e-13)


def test_input_sign_from_the_static_patch_moment():
    # EI w'' = -M_a on the patch (from (2.22) with a free tip), so
    # w(L) = -(r_a d31 E_p / EI) int_{x_a}^{x_b} (L - x) dx per volt.
    patch = PiezoPatch()
    exact = -(patch.moment_per_volt / BEAM.flexural_rigidity) * (
        L * (patch.end_m - patch.start_m) - (patch.end_m ** 2 - patch.start_m ** 2) / 2.0)
    model = galerkin_model(6)
    dc_gain = float((-model.c[0] @ np.linalg.solve(model.a, model.b))[0])
    assert exact > 0.0
    assert_allclose(dc_gain, exact, rtol=5e-3)


def test_model_layout():
    setup = BeamSetup()
    model = galerkin_model(3, setup)
    assert model.name == 'galerkin-3'
    assert model.state_names == ('eta1', 'eta2', 'eta3', 'eta1_dot', 'eta2_dot', 'eta3_dot')
    assert_allclose(model.c[0, :3], [-2.0, 2.0, -2.0], rtol=1e-13)
    curvature = np.array([float(mode_shape(i, setup.gauge.position_m, L, 2)) for i in (1, 2, 3)])
    assert_allclose(model.c[1, :3], 0.5 * BEAM.thickness * curvature, rtol=1e-13)
    assert np.all(model.c[:, 3:] == 0.0) and np.all(model.d == 0.0)
    assert_allclose(model.a[:3, 3:], np.eye(3))


@pytest.mark.parametrize('bad', [0, 7, -1, 2.5, '2', True])
def test_invalid_mode_count(bad):
    with pytest.raises(ValueError, match='n_modes'):
        galerkin_model(bad)


def test_invalid_release_shape():
    with pytest.raises(ValueError, match='release_shape'):
        galerkin_model(2, release_shape='linear')
