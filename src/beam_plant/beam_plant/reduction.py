"""Balanced model-order reduction, (2.90) and Fig. 2.11.

Square-root balanced truncation: the SVD Lo^T Lc = Z Sigma Y^T of the Gramian factors gives
the reduced model A_r = T_l A T_r, B_r = T_l B, C_r = C T_r, stable, with
||G - G_r||_inf <= 2 (sigma_r+1 + ... + sigma_n). The Gramians are computed exactly in real
modal coordinates (Cauchy matrices), because Lyapunov solvers on the stiff companion
matrix lose digits; see docs/plant-design.md.
"""

from __future__ import annotations

from beam_msgs_py.checks import integer_in_range
import numpy as np
from numpy.typing import NDArray
import scipy.linalg

from beam_plant.model import LinearBeamModel
from beam_plant.simulation import (
    modal_decomposition,
    MODAL_MAX_CONDITION,
    ModalDecomposition,
)


def balanced_truncation(
    model: LinearBeamModel, order: int
) -> tuple[LinearBeamModel, NDArray[np.float64]]:
    """Reduce an asymptotically stable model to ``order`` states, (2.90).

    Parameters
    ----------
    model : LinearBeamModel
        The full model (input u [V]; outputs tip [m], strain [-]).
    order : int
        r, 1..n.

    Returns
    -------
    reduced : LinearBeamModel
        ``'reduced-{r}-of-{name}'`` with balanced states ``xr1..xr{r}``; its
        ``unit_release_state`` is T_l applied to the full model's release state.
    hankel_singular_values : ndarray, shape (n,)
        All sigma_i, descending.

    Raises
    ------
    ValueError
        If ``order`` is not in 1..n or the model is not asymptotically stable.
    """
    n = model.order
    r = integer_in_range('order', order, 1, n)
    modal = modal_decomposition(model)
    if not np.all(modal.eigenvalues.real < 0.0):
        raise ValueError(
            f'model {model.name} is not asymptotically stable: max Re(lambda) = '
            f'{modal.eigenvalues.real.max():.3g}')
    real = modal.realization
    blocks = _real_modal_form(modal) if modal.condition <= MODAL_MAX_CONDITION else None
    if blocks is not None:
        a_full, b_full, c_full, controllability, observability = blocks
        release_full = _to_real_modal(modal, modal.coordinates(model.unit_release_state))
    else:
        a_full, b_full, c_full = real.a, real.b, real.c
        controllability = scipy.linalg.solve_continuous_lyapunov(a_full, -b_full @ b_full.T)
        observability = scipy.linalg.solve_continuous_lyapunov(a_full.T, -c_full.T @ c_full)
        release_full = real.from_state @ model.unit_release_state
    lc = _psd_factor(controllability)
    lo = _psd_factor(observability)
    left, hankel, right_t = scipy.linalg.svd(lo.T @ lc, lapack_driver='gesdd')
    if not hankel[r - 1] > 0.0:
        raise ValueError(f'Hankel singular value {r} of {model.name} is zero; lower the order')
    inv_sqrt = 1.0 / np.sqrt(hankel[:r])
    right_map = lc @ right_t[:r].T * inv_sqrt[None, :]          # T_r, shape (n, r)
    left_map = inv_sqrt[:, None] * (left[:, :r].T @ lo.T)       # T_l, shape (r, n)
    a_r = left_map @ a_full @ right_map
    b_r = left_map @ b_full
    c_r = c_full @ right_map
    release = left_map @ release_full
    reduced = LinearBeamModel(
        name=f'reduced-{r}-of-{model.name}', a=a_r, b=b_r, c=c_r, d=model.d.copy(),
        state_names=tuple(f'xr{i}' for i in range(1, r + 1)), unit_release_state=release,
        second_order=None,
        description=(f'balanced truncation (2.90) of {model.name} to {r} states; '
                     f'2 * sum of discarded Hankel values = {2.0 * hankel[r:].sum():.3g}'))
    return reduced, hankel


def _conjugate_pairs(eigenvalues: NDArray[np.complex128]) -> NDArray[np.int64] | None:
    """Indices i of the pairs (i, i + 1) with lambda_i+1 = conj(lambda_i), Im > 0 first.

    None if the eigenvalues are not in LAPACK's real-matrix order (real ones with zero
    imaginary part, pairs adjacent).
    """
    first = []
    i = 0
    while i < eigenvalues.size:
        if eigenvalues[i].imag == 0.0:
            i += 1
            continue
        if (i + 1 >= eigenvalues.size or not eigenvalues[i].imag > 0.0
                or eigenvalues[i + 1] != np.conj(eigenvalues[i])):
            return None
        first.append(i)
        i += 2
    return np.array(first, dtype=np.int64)


def _apply_j(matrix: NDArray[np.complex128], pairs: NDArray[np.int64]) -> NDArray[np.complex128]:
    """J @ matrix (along axis 0) for the unitary J of the real modal coordinates.

    Rows of a pair (i, i + 1) become (x_i + x_i+1) / sqrt(2) and (x_i - x_i+1) / (j sqrt(2));
    for conjugate-symmetric x these are sqrt(2) Re x_i and sqrt(2) Im x_i. Other rows stay.
    """
    result = np.array(matrix, dtype=complex, copy=True)
    upper, lower = matrix[pairs], matrix[pairs + 1]
    result[pairs] = (upper + lower) / np.sqrt(2.0)
    result[pairs + 1] = (upper - lower) / (1j * np.sqrt(2.0))
    return result


def _to_real_modal(modal: ModalDecomposition, xi: NDArray[np.complex128]) -> NDArray[np.float64]:
    """rho = J xi of modal coordinates xi (the imaginary round-off dropped)."""
    pairs = _conjugate_pairs(modal.eigenvalues)
    assert pairs is not None
    return _apply_j(xi, pairs).real


def _real_modal_form(modal: ModalDecomposition) -> tuple[NDArray[np.float64], ...] | None:
    """(A_rho, B_rho, C_rho, P_rho, Q_rho) in real modal coordinates, or None."""
    lam = modal.eigenvalues
    pairs = _conjugate_pairs(lam)
    if pairs is None:
        return None
    b_modal = modal.input
    c_modal = modal.realization.c @ modal.eigenvectors
    denominator = lam[:, None] + np.conj(lam)[None, :]
    p_modal = -np.outer(b_modal, np.conj(b_modal)) / denominator
    q_modal = -(c_modal.conj().T @ c_modal) / np.conj(denominator)

    def congruence(hermitian: NDArray[np.complex128]) -> NDArray[np.float64]:
        """J X J^H = (J (J X)^H)^H, real for the Gramians of a real system."""
        return _apply_j(_apply_j(hermitian, pairs).conj().T, pairs).conj().T.real

    a_rho = np.diag(lam.real)
    a_rho[pairs, pairs + 1] = -lam[pairs].imag
    a_rho[pairs + 1, pairs] = lam[pairs].imag
    b_rho = _apply_j(b_modal, pairs).real[:, None]
    c_rho = _apply_j(c_modal.conj().T, pairs).real.T       # C_xi J^H = (J C_xi^H)^H
    return a_rho, b_rho, c_rho, congruence(p_modal), congruence(q_modal)


def _psd_factor(gramian: NDArray[np.float64]) -> NDArray[np.float64]:
    """L with L L^T = G for a symmetric positive semidefinite G (round-off clipped)."""
    values, vectors = np.linalg.eigh(0.5 * (gramian + gramian.T))
    return vectors * np.sqrt(np.clip(values, 0.0, None))[None, :]
