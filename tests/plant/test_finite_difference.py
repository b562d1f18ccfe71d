"""Finite-difference model (2.70)-(2.85): matrices, convergence to (A.19), inputs, outputs."""

import math

from beam_bringup.plant_study import fd_convergence, omega1_versus_depth
import numpy as np
from numpy.testing import assert_allclose, assert_array_equal
import pytest
import scipy.linalg

from beam_plant.finite_difference import (
    curvature_matrix,
    energy_factor,
    fd_natural_frequencies,
    fd_second_order,
    finite_difference_model,
    fourth_difference_matrix,
    patch_coverage,
)
from beam_plant.properties import BeamSetup, FluidProperties, PiezoPatch, StrainGauge

BETA_L = (1.875104069, 4.694091133, 7.854757438)  # Table A.1


def _analytic_frequencies(setup: BeamSetup, mass_per_length: float | None = None) -> np.ndarray:
    """(A.19): omega_i = (beta_i L)^2 sqrt(EI / (rho A L^4)) [rad/s]."""
    beam = setup.beam
    mass = beam.mass_per_length if mass_per_length is None else mass_per_length
    return np.array(BETA_L) ** 2 * math.sqrt(beam.flexural_rigidity / (mass * beam.length ** 4))


def _static_tip_per_volt(setup: BeamSetup) -> float:
    """EI w'' = -M_a on the patch: w(L) = -(r_a d31 E_p / EI) int_xa^xb (L - x) dx [m/V]."""
    length, patch = setup.beam.length, setup.piezo
    integral = 0.5 * ((length - patch.start_m) ** 2 - (length - patch.end_m) ** 2)
    return -patch.moment_per_volt / setup.beam.flexural_rigidity * integral


def test_fourth_difference_matrix_is_2_83():
    assert_array_equal(fourth_difference_matrix(4), [
        [7, -4, 1, 0],
        [-4, 6, -4, 1],
        [1, -4, 5, -2],
        [0, 2, -4, 2]])
    assert_array_equal(fourth_difference_matrix(7), [
        [7, -4, 1, 0, 0, 0, 0],
        [-4, 6, -4, 1, 0, 0, 0],
        [1, -4, 6, -4, 1, 0, 0],
        [0, 1, -4, 6, -4, 1, 0],
        [0, 0, 1, -4, 6, -4, 1],
        [0, 0, 0, 1, -4, 5, -2],
        [0, 0, 0, 0, 2, -4, 2]])


@pytest.mark.parametrize('n_nodes', [4, 5, 9, 40])
def test_symmetric_form_is_the_bending_energy(n_nodes):
    weights = np.ones(n_nodes)
    weights[-1] = 0.5
    symmetric = weights[:, None] * fourth_difference_matrix(n_nodes)
    assert not np.array_equal(fourth_difference_matrix(n_nodes),
                              fourth_difference_matrix(n_nodes).T)
    assert_array_equal(symmetric, symmetric.T)
    factor = energy_factor(n_nodes)
    assert_allclose(factor.T @ factor, symmetric, rtol=0, atol=1e-13)
    assert np.linalg.eigvalsh(symmetric).min() > 0.0


@pytest.mark.parametrize('bad', [3, 0, -2, 4.5])
def test_too_few_nodes_is_rejected(bad):
    with pytest.raises(ValueError, match='n_nodes'):
        finite_difference_model(bad)
    with pytest.raises(ValueError, match='n_nodes'):
        fd_natural_frequencies(bad)


def test_unknown_release_shape_is_rejected():
    with pytest.raises(ValueError, match='release_shape'):
        finite_difference_model(10, release_shape='thesis')


def test_frequencies_converge_at_second_order_to_a19():
    convergence = fd_convergence((50, 100, 200))
    assert_allclose(convergence.exact, _analytic_frequencies(BeamSetup())[0], rtol=1e-9)
    errors = dict(zip(convergence.nodes, convergence.relative_error))
    assert_allclose(convergence.observed_order,
                    [math.log2(errors[50] / errors[100]), math.log2(errors[100] / errors[200])],
                    rtol=1e-12)
    assert errors[100] < 1e-4
    assert_allclose(math.log2(errors[50] / errors[100]), 2.0, atol=0.2)
    assert_allclose(math.log2(errors[100] / errors[200]), 2.0, atol=0.2)


def test_higher_modes_converge_too():
    setup = BeamSetup()
    omega = fd_natural_frequencies(200, setup, count=3)
    error = np.abs(omega / _analytic_frequencies(setup) - 1.0)
    assert np.all(error < 3e-4)
    assert np.all(np.diff(error) > 0.0)  # the error constant grows with the wavenumber


@pytest.mark.parametrize('n_nodes', [20, 60])
def test_frequencies_agree_with_eigh_of_the_pencil(n_nodes):
    mech = fd_second_order(n_nodes)
    reference = np.sqrt(scipy.linalg.eigh(mech.stiffness, mech.mass, eigvals_only=True))
    assert_allclose(fd_natural_frequencies(n_nodes, count=n_nodes), reference, rtol=1e-8)


def test_frequencies_stay_accurate_at_500_nodes():
    # The SVD of the energy factor resolves omega_1 where eigh of the pencil loses digits.
    setup = BeamSetup()
    omega = fd_natural_frequencies(500, setup, count=2)
    error = omega / _analytic_frequencies(setup)[:2] - 1.0
    # Second order from K = 100: 8.46e-5 * (100 / 500)^2 = 3.38e-6.
    assert_allclose(error[0], -8.4606e-5 / 25.0, rtol=2e-3)


def test_fully_submerged_beam_has_uniform_added_mass():
    setup = BeamSetup(fluid=FluidProperties(submerged_length_m=0.36))
    mass = setup.beam.mass_per_length + setup.fluid.added_mass_coefficient * 1000.0 * 8.0e-5
    omega = fd_natural_frequencies(100, setup, count=1)[0]
    assert abs(omega / _analytic_frequencies(setup, mass)[0] - 1.0) < 1e-4


def test_first_frequency_falls_strictly_with_depth():
    depths, omega = omega1_versus_depth(np.linspace(0.0, 0.36, 37), nodes=50)
    assert np.all(np.diff(omega) < 0.0)


def test_dry_mechanics_and_kelvin_voigt_proportionality():
    setup = BeamSetup()
    mech = fd_second_order(12, setup)
    weights = np.ones(12)
    weights[-1] = 0.5
    assert_allclose(np.diag(mech.mass), setup.beam.mass_per_length * weights, rtol=1e-15)
    assert np.count_nonzero(mech.mass - np.diag(np.diag(mech.mass))) == 0
    retardation = setup.beam.kelvin_voigt / setup.beam.youngs_modulus
    assert_allclose(mech.damping, retardation * mech.stiffness, rtol=1e-14, atol=0)


def test_wet_terms_follow_the_cell_coverage():
    # Cells of width 0.036 m; 0.036 m wets the last (half) cell and half of the one before.
    setup = BeamSetup(fluid=FluidProperties(submerged_length_m=0.036))
    mech = fd_second_order(10, setup)
    dry = fd_second_order(10)
    m_a = setup.fluid.added_mass_coefficient * 1000.0 * 8.0e-5
    extra_mass = np.diag(mech.mass - dry.mass)
    assert_allclose(extra_mass[:8], 0.0, atol=0)
    assert_allclose(extra_mass[8:], [0.5 * m_a, 0.5 * m_a], rtol=1e-12)  # s_K = 1/2
    extra_damping = np.diag(mech.damping - dry.damping)
    assert extra_damping[8] > 0.0 and extra_damping[7] == 0.0


def test_patch_coverage_is_fractional_and_sums_to_patch_length():
    setup = BeamSetup(piezo=PiezoPatch(start_m=0.010, end_m=0.071))
    n_nodes = 36
    dx = setup.beam.length / n_nodes
    chi = patch_coverage(n_nodes, setup)
    widths = np.full(n_nodes + 2, dx)
    widths[0] = widths[-2] = 0.5 * dx
    widths[-1] = 0.0
    assert_allclose(chi @ widths, 0.061, rtol=1e-12)
    assert 0.0 < chi.min(initial=1.0, where=chi > 0) < 1.0


def test_input_is_the_second_difference_of_2_79_for_an_interior_patch():
    setup = BeamSetup()
    n_nodes = 40
    dx = setup.beam.length / n_nodes
    moment = setup.piezo.moment_per_volt * patch_coverage(n_nodes, setup)  # M_0..M_K+1
    second_difference = moment[2:] - 2.0 * moment[1:-1] + moment[:-2]
    weights = np.ones(n_nodes)
    weights[-1] = 0.5
    expected = -weights * second_difference / dx ** 2
    mech = fd_second_order(n_nodes, setup)
    assert_allclose(mech.input_vector, expected, rtol=0, atol=1e-12 * np.abs(expected).max())
    model = finite_difference_model(n_nodes, setup)
    # In state space it is r_u (M_k+1 - 2 M_k + M_k-1), not -3 r_u M_k as (2.84) prints.
    assert_allclose(model.b[n_nodes:, 0],
                    -second_difference / (setup.beam.mass_per_length * dx ** 2), rtol=1e-12,
                    atol=1e-12 * np.abs(model.b).max())


@pytest.mark.parametrize('patch', [(0.010, 0.071), (0.0, 0.061), (0.30, 0.36), (0.2, 0.3537)])
def test_static_piezo_deflection_converges_at_second_order(patch):
    setup = BeamSetup(piezo=PiezoPatch(start_m=patch[0], end_m=patch[1]))
    exact = _static_tip_per_volt(setup)
    errors = []
    for n_nodes in (60, 120, 240):
        mech = fd_second_order(n_nodes, setup)
        tip = np.linalg.solve(mech.stiffness, mech.input_vector)[-1]
        errors.append(abs(tip / exact - 1.0))
    assert errors[-1] < 5e-5
    assert errors[-1] <= errors[0] / 3.0 or errors[0] < 1e-5


def test_static_gain_varies_smoothly_with_patch_position():
    starts = np.linspace(0.010, 0.012, 21)  # edges cross a node (dx = 0.0072 m at K = 50)
    gains = []
    for start in starts:
        setup = BeamSetup(piezo=PiezoPatch(start_m=start, end_m=start + 0.061))
        mech = fd_second_order(50, setup)
        gains.append(np.linalg.solve(mech.stiffness, mech.input_vector)[-1])
    gains = np.array(gains)
    exact = np.array([_static_tip_per_volt(
        BeamSetup(piezo=PiezoPatch(start_m=s, end_m=s + 0.061))) for s in starts])
    steps = np.diff(gains)
    assert_allclose(gains, exact, rtol=2e-3)
    assert np.all(steps < 0.0)  # the patch moves towards the tip: less lever
    assert np.abs(steps).max() < 1.5 * np.abs(steps).min()


def test_release_shapes_and_state_names():
    setup = BeamSetup()
    n_nodes = 8
    nodes = setup.beam.length / n_nodes * np.arange(1, n_nodes + 1)
    static = finite_difference_model(n_nodes, setup)
    length = setup.beam.length
    assert_allclose(static.unit_release_state[:n_nodes],
                    (3 * length * nodes ** 2 - nodes ** 3) / (2 * length ** 3), rtol=1e-14)
    assert_allclose(static.unit_release_state[n_nodes:], 0.0, atol=0)
    assert static.c[0] @ static.unit_release_state == 1.0
    linear = finite_difference_model(n_nodes, setup, release_shape='linear')
    assert_allclose(linear.unit_release_state[:n_nodes], nodes / length, rtol=1e-14)
    assert linear.c[0] @ linear.unit_release_state == 1.0
    assert static.state_names[:2] == ('w1', 'w2')
    assert static.state_names[n_nodes - 1:n_nodes + 1] == ('w8', 'w1_dot')
    assert static.state_names[-1] == 'w8_dot'
    assert static.name == 'fd-8'
    assert static.order == 16


@pytest.mark.parametrize('gauge_m', [0.09, 0.1234, 0.2])
def test_strain_output_inverts_2_27_for_the_static_shape(gauge_m):
    # Second differences of the cubic static shape are exact away from the clamp cell.
    setup = BeamSetup(gauge=StrainGauge(position_m=gauge_m))
    model = finite_difference_model(30, setup)
    strain = model.c[1] @ model.unit_release_state
    length, thickness = setup.beam.length, setup.beam.thickness
    lever = length - gauge_m
    assert_allclose(strain, 0.5 * thickness * 3.0 * lever / length ** 3, rtol=1e-10)
    assert_allclose(2 * length ** 3 * strain / (3 * lever * thickness), 1.0, rtol=1e-10)


def test_curvature_rows_use_the_ghost_points():
    g = curvature_matrix(5)
    assert_array_equal(g[0], [2, 0, 0, 0, 0])
    assert_array_equal(g[1], [-2, 1, 0, 0, 0])
    assert_array_equal(g[3], [0, 1, -2, 1, 0])
    assert_array_equal(g[5], [0, 0, 0, 0, 0])
