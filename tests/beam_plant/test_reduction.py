"""Balanced truncation (2.90): the K = 500 FD model to 4 states, and exact small cases."""

import time

import numpy as np
from numpy.testing import assert_allclose
import pytest
import scipy.linalg

from beam_plant.finite_difference import fd_natural_frequencies, finite_difference_model
from beam_plant.galerkin import galerkin_model
from beam_plant.model import LinearBeamModel
from beam_plant.reduction import balanced_truncation
from beam_plant.simulation import ExactSimulator, modal_decomposition

DT = 1.0 / 800.0


def _frequency_response(model: LinearBeamModel, omega: np.ndarray) -> np.ndarray:
    """G(j omega), shape (N, 2), by direct solves (for small models)."""
    eye = np.eye(model.order)
    return np.array([model.c @ np.linalg.solve(1j * w * eye - model.a, model.b[:, 0])
                     + model.d[:, 0] for w in omega])


def _modal_frequency_response(model: LinearBeamModel, omega: np.ndarray) -> np.ndarray:
    """G(j omega) of a large model from its modal decomposition, shape (N, 2)."""
    modal = modal_decomposition(model)
    residues = modal.output * modal.input[None, :]
    return (1.0 / (1j * omega[:, None] - modal.eigenvalues[None, :])) @ residues.T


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
    full = finite_difference_model(500)
    start = time.perf_counter()
    reduced, hankel = balanced_truncation(full, 4)
    build_s = time.perf_counter() - start
    print(f'\nbalanced truncation of FD K = 500 (1000 states) to 4: {build_s:.2f} s')
    return full, reduced, hankel


def test_reduced_model_keeps_the_first_two_modes(fd500_reduced):
    full, reduced, hankel = fd500_reduced
    full_omega = fd_natural_frequencies(500, count=2)
    reduced_omega = np.sort(np.abs(np.linalg.eigvals(reduced.a)))[::2]
    print('\nHankel singular values 1..8:', np.array2string(hankel[:8], precision=4))
    print('omega full   :', full_omega)
    print('omega reduced:', reduced_omega, 'rel. diff', reduced_omega / full_omega - 1.0)
    assert_allclose(reduced_omega, full_omega, rtol=0.01)
    assert reduced.name == 'reduced-4-of-fd-500'
    assert reduced.state_names == ('xr1', 'xr2', 'xr3', 'xr4')
    assert reduced.second_order is None
    assert hankel.shape == (1000,)
    assert np.all(np.diff(hankel) <= 0.0) and hankel[-1] >= 0.0
    assert np.all(np.linalg.eigvals(reduced.a).real < 0.0)


def test_frequency_response_error_is_within_the_hankel_bound(fd500_reduced):
    full, reduced, hankel = fd500_reduced
    omega = np.unique(np.concatenate([
        np.logspace(0.0, 5.0, 3000),
        np.linspace(37.0, 41.0, 801),      # around omega_1 = 39.16 rad/s
        np.linspace(235.0, 255.0, 801),    # around omega_2 = 245.4 rad/s
    ]))
    reduced_response = _frequency_response(reduced, omega)
    bound = 2.0 * hankel[4:].sum()
    for label, full_response in (('modal', _modal_frequency_response(full, omega)),
                                 ('banded solve', _banded_frequency_response(full, omega))):
        # G is 2 x 1: its largest singular value is the 2-norm of the column.
        error = np.linalg.norm(full_response - reduced_response, axis=1)
        worst = int(np.argmax(error))
        print(f'\n{label}: max sigma(G - G_r) = {error[worst]:.4e} at {omega[worst]:.1f} rad/s; '
              f'2 * sum of discarded Hankel values = {bound:.4e}; '
              f'max |G| = {np.linalg.norm(full_response, axis=1).max():.4e}')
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
    print(f'\n2 s release, reduced vs full: RMS error {rms_error} against RMS {rms}; '
          f'reduced release tip {reduced.c[0] @ reduced.unit_release_state:.5f}')
    assert rms_error[0] < 1e-3 * rms[0]
    assert rms_error[1] < 0.1 * rms[1]  # the strain carries more of the discarded modes


def test_full_order_truncation_is_exact():
    model = galerkin_model(3)
    reduced, hankel = balanced_truncation(model, model.order)
    omega = np.logspace(0, 4, 300)
    assert_allclose(_frequency_response(reduced, omega), _frequency_response(model, omega),
                    rtol=1e-9, atol=0)
    x0 = model.release_state(0.01)
    outputs = []
    for m, state in ((model, x0), (reduced, reduced.release_state(0.01))):
        sim = ExactSimulator(m, DT, method='dense')
        sim.reset(state)
        outputs.append(sim.batch(np.ones(400)))
    assert_allclose(outputs[1], outputs[0], rtol=0, atol=1e-10 * np.abs(outputs[0]).max())


def test_hankel_values_match_lyapunov_gramians_and_reduced_model_is_balanced():
    model = finite_difference_model(12)
    reduced, hankel = balanced_truncation(model, 6)
    gram_c = scipy.linalg.solve_continuous_lyapunov(model.a, -model.b @ model.b.T)
    gram_o = scipy.linalg.solve_continuous_lyapunov(model.a.T, -model.c.T @ model.c)
    # Reference: singular values of Fo^T Fc with W = F F^T from each Gramian's symmetric
    # eigendecomposition. (The eigenvalues of the non-symmetric product Wc Wo lose about
    # eps sigma_1^2 / sigma_i: 3.6e-7 relative at sigma_8 on an AMD EPYC's OpenBLAS.)
    def factor(gram: np.ndarray) -> np.ndarray:
        values, vectors = np.linalg.eigh(0.5 * (gram + gram.T))
        return vectors * np.sqrt(np.clip(values, 0.0, None))

    reference = np.linalg.svd(factor(gram_o).T @ factor(gram_c), compute_uv=False)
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
