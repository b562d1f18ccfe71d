"""Semi-discrete finite-difference model of the submerged beam, (2.70)-(2.85).

K cells of width dx = L / K, nodes x_k = k dx, the clamp node eliminated; the fourth
difference (2.73) with the ghost points (2.81) gives A_f of (2.83). The model is kept in
the symmetric second-order form M q'' + C q' + K q = z u obtained by weighting the free-end
node with 1/2 (same dynamics as (2.79)). Patch and wet region enter through the covered
fraction of each node's cell. The two misprints resolved here ((2.79), (2.84)) and the
derivation of the symmetric form are in docs/plant-design.md.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray
import scipy.linalg

from beam_plant.fluid import (
    added_mass_per_length,
    squeeze_film_damping_per_length,
    wet_fraction,
)
from beam_plant.model import LinearBeamModel, SecondOrderModel
from beam_plant.properties import BeamSetup

RELEASE_SHAPES = ('static', 'linear')


def fourth_difference_matrix(n_nodes: int) -> NDArray[np.float64]:
    """A_f of (2.83): the fourth difference (2.73) with the ghost points (2.81) eliminated.

    Rows are 7, -4, 1 / -4, 6, -4, 1 / 1, -4, 6, -4, 1 / ... / 1, -4, 5, -2 / 2, -4, 2.

    Parameters
    ----------
    n_nodes : int
        K >= 4.

    Returns
    -------
    ndarray, shape (K, K)
        Dimensionless; A_f w / dx^4 approximates w'''' at x_1..x_K.
    """
    k = _check_nodes(n_nodes)
    # Columns of the extended vector [w_-1, w_0, w_1, ..., w_K, w_K+1, w_K+2] in terms of
    # w_1..w_K, from (2.81).
    ghost = np.zeros((k + 4, k))
    ghost[0, 0] = 1.0                                   # w_-1 = w_1
    ghost[2:k + 2, :] = np.eye(k)                       # w_0 = 0 (row 1 stays zero)
    ghost[k + 2, [k - 2, k - 1]] = (-1.0, 2.0)          # w_K+1 = 2 w_K - w_K-1
    ghost[k + 3, [k - 3, k - 2, k - 1]] = (1.0, -4.0, 4.0)  # w_K+2 = 4w_K - 4w_K-1 + w_K-2
    stencil = np.zeros((k, k + 4))
    for row in range(k):
        stencil[row, row:row + 5] = (1.0, -4.0, 6.0, -4.0, 1.0)
    return stencil @ ghost


def curvature_matrix(n_nodes: int) -> NDArray[np.float64]:
    """Second differences at x_0..x_K: ``G w / dx^2`` approximates w'' at the nodes.

    Row 0 uses w_-1 = w_1 and w_0 = 0 (2.81), so it is 2 w_1; row K uses
    w_K+1 = 2 w_K - w_K-1 and is identically zero (free end, w''(L) = 0).

    Returns
    -------
    ndarray, shape (K + 1, K)
        Dimensionless.
    """
    k = _check_nodes(n_nodes)
    g = np.zeros((k + 1, k))
    g[0, 0] = 2.0
    for row in range(1, k):
        g[row, row - 1] = -2.0
        g[row, row] = 1.0
        if row >= 2:
            g[row, row - 2] = 1.0
    return g


def cell_bounds(n_nodes: int, length_m: float) -> tuple[NDArray[np.float64],
                                                         NDArray[np.float64]]:
    """Cells [x_k - dx/2, x_k + dx/2] clipped to [0, L] for k = 0..K+1 [m].

    The ghost node K+1 lies past the free end and gets the empty cell [L, L].
    """
    k = _check_nodes(n_nodes)
    dx = length_m / k
    centres = dx * np.arange(k + 2)
    lower = np.clip(centres - 0.5 * dx, 0.0, length_m)
    upper = np.clip(centres + 0.5 * dx, 0.0, length_m)
    return lower, upper


def patch_coverage(n_nodes: int, setup: BeamSetup) -> NDArray[np.float64]:
    """chi_k: fraction of each clipped cell covered by the piezo patch, k = 0..K+1 [-]."""
    lower, upper = cell_bounds(n_nodes, setup.beam.length)
    overlap = np.clip(np.minimum(upper, setup.piezo.end_m)
                      - np.maximum(lower, setup.piezo.start_m), 0.0, None)
    width = upper - lower
    return np.divide(overlap, width, out=np.zeros_like(overlap), where=width > 0.0)


def finite_difference_model(
    n_nodes: int, setup: BeamSetup = BeamSetup(), release_shape: str = 'static'
) -> LinearBeamModel:
    """The 2K-state model (2.84)/(2.85) with the fluid terms of (2.78).

    Parameters
    ----------
    n_nodes : int
        Number of nodes K >= 4 (dx = L / K [m]).
    setup : BeamSetup
        Beam, patch, gauge and fluid data.
    release_shape : str
        Initial deflection for a unit tip release, at rest: ``'static'`` the static
        tip-load shape w_k = (3 L x_k^2 - x_k^3) / (2 L^3); ``'linear'`` w_k = x_k / L,
        the profile of (2.113).

    Returns
    -------
    LinearBeamModel
        States w_1..w_K [m] then w_1'..w_K' [m/s]; input u [V]; outputs tip displacement
        w_K [m] and gauge strain (h/2) w''(x_gauge) [-], the nodal second differences
        interpolated linearly to x_gauge.
    """
    k = _check_nodes(n_nodes)
    if release_shape not in RELEASE_SHAPES:
        raise ValueError(
            f'release_shape must be one of {list(RELEASE_SHAPES)}, got {release_shape!r}')
    mechanics = fd_second_order(k, setup)
    a, b, c = mechanics.state_space()
    beam = setup.beam
    relative = np.arange(1, k + 1) / k                       # x_k / L, exactly 1 at the tip
    if release_shape == 'static':
        shape = 0.5 * (3.0 * relative ** 2 - relative ** 3)  # (3 L x^2 - x^3) / (2 L^3)
    else:
        shape = relative
    release = np.concatenate([shape, np.zeros(k)])
    names = tuple(f'w{i}' for i in range(1, k + 1)) + tuple(
        f'w{i}_dot' for i in range(1, k + 1))
    depth = setup.fluid.submerged_length_m
    return LinearBeamModel(
        name=f'fd-{k}', a=a, b=b, c=c, d=np.zeros((2, 1)), state_names=names,
        unit_release_state=release, second_order=mechanics,
        description=(f'finite differences (2.84), K = {k} nodes, dx = {beam.length / k:.4g} m,'
                     f' submerged {depth:.3g} m, {release_shape} release'))


def fd_second_order(n_nodes: int, setup: BeamSetup = BeamSetup()) -> SecondOrderModel:
    """The symmetric mechanical form M q'' + C q' + K q = z u of the FD model, q = w_1..w_K.

    All matrices are per unit length (the nodal equations of (2.79) times s_k): M [kg/m],
    C [N s/m^2], K [N/m^2], z [N/(m V)].
    """
    k = _check_nodes(n_nodes)
    beam = setup.beam
    dx = beam.length / k
    weights = np.ones(k)
    weights[-1] = 0.5
    stiffness_pattern = weights[:, None] * fourth_difference_matrix(k)
    stiffness_pattern = 0.5 * (stiffness_pattern + stiffness_pattern.T)  # exact already
    lower, upper = cell_bounds(k, beam.length)
    wet = wet_fraction(lower[1:k + 1], upper[1:k + 1], setup)
    added_mass = added_mass_per_length(setup) * wet
    squeeze_damping = squeeze_film_damping_per_length(setup) * wet
    mass = np.diag((beam.mass_per_length + added_mass) * weights)
    stiffness = beam.flexural_rigidity / dx ** 4 * stiffness_pattern
    damping = (beam.damping_rigidity / dx ** 4 * stiffness_pattern
               + np.diag(squeeze_damping * weights))
    # z = -G^T W M / dx^2: the virtual work of the piezo moment, int M_a dw'' dx, by the
    # trapezoid rule; S times the second difference of (2.79) if x_b <= L - 1.5 dx.
    moment = setup.piezo.moment_per_volt * patch_coverage(k, setup)[:k]  # M_0..M_K-1 [N m/V]
    input_vector = -energy_factor(k).T @ (np.sqrt(_trapezoid(k)) * moment) / dx ** 2
    output = np.zeros((2, k))
    output[0, -1] = 1.0
    output[1] = 0.5 * beam.thickness * _gauge_row(k, setup) @ curvature_matrix(k) / dx ** 2
    return SecondOrderModel(mass=mass, damping=damping, stiffness=stiffness,
                            input_vector=input_vector, output_matrix=output)


def fd_natural_frequencies(
    n_nodes: int, setup: BeamSetup = BeamSetup(), count: int = 6
) -> NDArray[np.float64]:
    """The ``count`` lowest undamped natural frequencies of the FD model [rad/s].

    They solve the symmetric generalised problem K v = omega^2 M v. Rather than handing
    K, M to ``eigh`` (absolute error about eps ||K||, i.e. a relative error of
    eps cond(K) ~ 1e-6 on omega_1^2 at K = 500, where cond(K) ~ 1e10), this uses
    K = EI/dx^4 (W^1/2 G)^T (W^1/2 G): omega_i = sqrt(EI)/dx^2 sigma_i, with sigma_i the
    singular values of W^1/2 G M^-1/2. The SVD resolves sigma_min to eps sigma_max, i.e.
    omega_1 to about eps sqrt(cond(K)) ~ 1e-11 relative.

    Parameters
    ----------
    n_nodes : int
        K >= 4.
    setup : BeamSetup
        Beam and fluid data (the fluid adds mass; damping is ignored).
    count : int
        How many frequencies, 1..K.

    Returns
    -------
    ndarray, shape (count,)
        omega_1 < omega_2 < ... [rad/s].
    """
    k = _check_nodes(n_nodes)
    if not 1 <= count <= k:
        raise ValueError(f'count must be 1..n_nodes = {k}, got {count}')
    mechanics = fd_second_order(k, setup)
    dx = setup.beam.length / k
    factor = energy_factor(k)
    scaled = factor / np.sqrt(np.diag(mechanics.mass))[None, :]
    sigma = scipy.linalg.svd(scaled, compute_uv=False, lapack_driver='gesvd')
    return np.sort(sigma)[:count] * np.sqrt(setup.beam.flexural_rigidity) / dx ** 2


def energy_factor(n_nodes: int) -> NDArray[np.float64]:
    """W^1/2 G, shape (K, K), with (W^1/2 G)^T (W^1/2 G) = S A_f exactly.

    G holds the curvature rows x_0..x_K-1 of :func:`curvature_matrix`; W = diag(1/2, 1,
    ..., 1) are the trapezoid weights (the row at x_K is zero).
    """
    k = _check_nodes(n_nodes)
    return np.sqrt(_trapezoid(k))[:, None] * curvature_matrix(k)[:k]


def _trapezoid(n_nodes: int) -> NDArray[np.float64]:
    """Trapezoid weights W of the curvature nodes x_0..x_K-1 (per dx)."""
    weights = np.ones(n_nodes)
    weights[0] = 0.5
    return weights


def _gauge_row(n_nodes: int, setup: BeamSetup) -> NDArray[np.float64]:
    """Weights on x_0..x_K that interpolate nodal values linearly to the gauge."""
    k = n_nodes
    position = setup.gauge.position_m / (setup.beam.length / k)
    left = min(int(np.floor(position)), k - 1)
    frac = position - left
    row = np.zeros(k + 1)
    row[left] = 1.0 - frac
    row[left + 1] = frac
    return row


def _check_nodes(n_nodes: int) -> int:
    if isinstance(n_nodes, bool) or int(n_nodes) != n_nodes or n_nodes < 4:
        raise ValueError(f'n_nodes must be an integer >= 4, got {n_nodes!r}')
    return int(n_nodes)
