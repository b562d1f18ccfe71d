"""Balanced truncation (2.90): the K = 500 FD model to 4 states, and exact small cases."""

from beam_bringup.plant_study import (
    fd_truncation,
    frequency_response,
    modal_frequency_response,
    truncation_grid,
)
import numpy as np
from numpy.testing import assert_allclose
import pytest
import scipy.linalg

from beam_plant.finite_difference import fd_natural_frequencies, finite_difference_model
from beam_plant.galerkin import galerkin_model
from beam_plant.model import LinearBeamModel
from beam_plant.reduction import balanced_truncation
from beam_plant.simulation import ExactSimulator

DT = 1.0 / 800.0


def _banded_frequency_response(model: LinearBeamModel, omega: np.ndarray) -> np.ndarray:
    """G(j omega) from (K - omega^2 M + j omega C) q = z with pentadiagonal solves."""
    mech = model.second_order
    size = mech.mass.shape[0]

    def bands(matrix: np.ndarray) -> np.ndarray:
        packed = np.zeros((5, size))
        for offset in range(-2, 3):
            diagonal = np.diag(matrix, offset)
            if offset >= 0:
                packed[2 - offset, offset:] = diagonal
            else:
                packed[2 - offset, :offset] = diagonal
        return packed

    stiffness, mass, damping = bands(mech.stiffness), bands(mech.mass), bands(mech.damping)
    out = np.empty((omega.size, 2), dtype=complex)
    for i, w in enumerate(omega):
        q = scipy.linalg.solve_banded((2, 2), stiffness - w * w * mass + 1j * w * damping,
                                      mech.input_vector.astype(complex))
        out[i] = mech.output_matrix @ q
    return out


@pytest.fixture(scope='module')
def fd500_reduced():
    check = fd_truncation(500, 4)
    return check.full, check.reduced, check.hankel


def test_reduced_model_keeps_the_first_two_modes(fd500_reduced):
    full, reduced, hankel = fd500_reduced
    full_omega = fd_natural_frequencies(500, count=2)
    reduced_omega = np.sort(np.abs(np.linalg.eigvals(reduced.a)))[::2]
    assert_allclose(reduced_omega, full_omega, rtol=0.01)
    assert reduced.name == 'reduced-4-of-fd-500'
    assert reduced.state_names == ('xr1', 'xr2', 'xr3', 'xr4')
    assert reduced.second_order is None
    assert hankel.shape == (1000,)
    assert np.all(np.diff(hankel) <= 0.0) and hankel[-1] >= 0.0
    assert np.all(np.linalg.eigvals(reduced.a).real < 0.0)


def test_frequency_response_error_is_within_the_hankel_bound(fd500_reduced):
    full, reduced, hankel = fd500_reduced
    omega = truncation_grid()    # 1..1e5 rad/s, dense around omega_1 and omega_2
    reduced_response = frequency_response(reduced, omega)
    bound = 2.0 * hankel[4:].sum()
    for label, full_response in (('modal', modal_frequency_response(full, omega)),
                                 ('banded solve', _banded_frequency_response(full, omega))):
        # G is 2 x 1: its largest singular value is the 2-norm of the column.
        error = np.linalg.norm(full_response - reduced_response, axis=1)
        assert error.max() < bound


def test_reduced_release_follows_the_full_model(fd500_reduced):
    full, reduced, _ = fd500_reduced
    responses = []
    for model in (full, reduced):
        sim = ExactSimulator(model, DT)
        sim.reset(model.release_state(0.01))
        responses.append(sim.batch(np.zeros(1600)))
    rms_error = np.sqrt(np.mean((responses[0] - responses[1]) ** 2, axis=0))
    rms = np.sqrt(np.mean(responses[0] ** 2, axis=0))
    assert rms_error[0] < 1e-3 * rms[0]
    assert rms_error[1] < 0.1 * rms[1]  # the strain carries more of the discarded modes


def test_full_order_truncation_is_exact():
    model = galerkin_model(3)
    reduced, hankel = balanced_truncation(model, model.order)
    omega = np.logspace(0, 4, 300)
    assert_allclose(frequency_response(reduced, omega), frequency_response(model, omega),
                    rtol=1e-9, atol=0)
    x0 = model.release_state(0.01)
    outputs = []
    for m, state in ((model, x0), (reduced, reduced.release_state(0.01))):
        sim = ExactSimulator(m, DT, method='dense')
        sim.reset(state)
        outputs.append(sim.batch(np.ones(400)))
    assert_allclose(outputs[1], outputs[0], rtol=0, atol=1e-10 * np.abs(outputs[0]).max())


def _symmetric_root(gramian: np.ndarray) -> np.ndarray:
    """L with L L^T = gramian, from its symmetric eigendecomposition (tiny negative
    eigenvalues of round-off clipped to zero)."""
    values, vectors = np.linalg.eigh(0.5 * (gramian + gramian.T))
    return vectors * np.sqrt(np.clip(values, 0.0, None))


def test_hankel_values_match_lyapunov_gramians_and_reduced_model_is_balanced():
    model = finite_difference_model(12)
    reduced, hankel = balanced_truncation(model, 6)
    gram_c = scipy.linalg.solve_continuous_lyapunov(model.a, -model.b @ model.b.T)
    gram_o = scipy.linalg.solve_continuous_lyapunov(model.a.T, -model.c.T @ model.c)
    # Square-root form: sigma_i = singular values of L_o^T L_c with P = L_c L_c^T and
    # Q = L_o L_o^T. (eigvals of P Q squares the spread of the values and lost the 8th to
    # 4e-7 relative on this machine, so it was no reference at 1e-7.)
    reference = scipy.linalg.svd(_symmetric_root(gram_o).T @ _symmetric_root(gram_c),
                                 compute_uv=False)
    assert_allclose(hankel[:8], reference[:8], rtol=1e-7)
    reduced_c = scipy.linalg.solve_continuous_lyapunov(reduced.a, -reduced.b @ reduced.b.T)
    reduced_o = scipy.linalg.solve_continuous_lyapunov(reduced.a.T, -reduced.c.T @ reduced.c)
    assert_allclose(reduced_c, np.diag(hankel[:6]), rtol=0, atol=1e-9 * hankel[0])
    assert_allclose(reduced_o, np.diag(hankel[:6]), rtol=0, atol=1e-9 * hankel[0])


@pytest.mark.parametrize('order', [0, 41, 2.5])
def test_bad_order_is_rejected(order):
    with pytest.raises(ValueError, match='order'):
        balanced_truncation(finite_difference_model(20), order)


def test_unstable_model_is_rejected():
    stable = galerkin_model(1)
    unstable = LinearBeamModel(
        name='unstable', a=-stable.a, b=stable.b, c=stable.c, d=stable.d,
        state_names=stable.state_names, unit_release_state=stable.unit_release_state)
    with pytest.raises(ValueError, match='stable'):
        balanced_truncation(unstable, 1)
