"""Galerkin modal model of the submerged piezo-actuated cantilever, (2.91)-(2.119), App. A.

The deflection is expanded in the clamped-free mode shapes (2.92), W_i of (2.107)/(A.21),
and the PDE (2.69) is projected on each of them, giving M eta'' + C eta' + K eta = z u
(2.106) with the integrals (2.97)-(2.100) evaluated by Gauss-Legendre quadrature split at
the wet boundary L - s. Partial submersion couples the modes (M and C full).
Where the thesis is inconsistent (Kelvin-Voigt term, c_ii and z_i of (2.109), the input
sign, the collocation release) the choices are set out in docs/plant-design.md.
"""

from __future__ import annotations

from functools import cache
import math
import operator

from beam_msgs_py.checks import integer_in_range
import numpy as np
from numpy.typing import ArrayLike, NDArray

from beam_plant.fluid import (
    added_mass_per_length,
    squeeze_film_damping_per_length,
    wet_fraction,
)
from beam_plant.model import LinearBeamModel, SecondOrderModel
from beam_plant.properties import BeamSetup

MAX_MODES = 6
RELEASE_SHAPES = ('static', 'collocation')
DEFAULT_SETUP = BeamSetup()
"""The default beam of Tables 1.1 and 1.2 (immutable, shared as a default argument)."""
QUADRATURE_POINTS = 64
"""Gauss-Legendre points per quadrature segment (exact to rounding for six modes)."""

_GAUSS_NODES, _GAUSS_WEIGHTS = np.polynomial.legendre.leggauss(QUADRATURE_POINTS)


def _frequency_function(x: float) -> float:
    """cos x + 1 / cosh x, zero where cos x cosh x + 1 = 0 (A.18), bounded for large x."""
    return math.cos(x) + 1.0 / math.cosh(x)


@cache
def _root(i: int) -> float:
    """beta_i L, the i-th root of (A.18)."""
    # Imported here: scipy.optimize takes 0.3 s to import, a third of a node's start-up,
    # and most nodes never need a root.
    from scipy.optimize import brentq

    lo = (i - 1) * math.pi
    hi = i * math.pi
    return float(brentq(_frequency_function, lo, hi, xtol=1e-15, rtol=4.0 * np.finfo(float).eps,
                        maxiter=200))


def cantilever_roots(n: int) -> NDArray[np.float64]:
    """The first n roots beta_i L of the clamped-free frequency equation (A.18).

    cos(beta L) cosh(beta L) + 1 = 0 is solved in the well-conditioned form
    cos x + 1 / cosh x = 0 by Brent's method; root i lies in [(i - 1) pi, i pi], near
    (2 i - 1) pi / 2.

    Parameters
    ----------
    n : int
        Number of roots, >= 1.

    Returns
    -------
    ndarray, shape (n,)
        beta_i L [-] (Table A.1: 1.875104069, 4.694091133, 7.854757438, ...).
    """
    count = operator.index(n)
    if count < 1:
        raise ValueError(f'n must be >= 1, got {n}')
    return np.array([_root(i) for i in range(1, count + 1)])


@cache
def _shape_constants(i: int) -> tuple[float, float, float, float]:
    """beta_i L, sigma_i, 1 + sigma_i and the growing-exponential weight of mode i.

    sigma = (cos B + cosh B) / (sin B + sinh B) tends to 1 for the higher modes, and
    cosh y - sigma sinh y then cancels catastrophically. Written with e = exp(-B),
    1 - sigma = 2 e (sin B - cos B - e) / (1 + 2 e sin B - e^2) without cancellation, and
    (1 - sigma) e^y / 2 = e^(y - B) (sin B - cos B - e) / (1 + 2 e sin B - e^2).
    """
    big_b = _root(i)
    e = math.exp(-big_b)
    denominator = 1.0 + 2.0 * e * math.sin(big_b) - e * e
    sigma = (1.0 + 2.0 * e * math.cos(big_b) + e * e) / denominator
    growing = (math.sin(big_b) - math.cos(big_b) - e) / denominator
    return big_b, sigma, 1.0 + sigma, growing


def mode_shape(i: int, x: ArrayLike, length: float, derivative: int = 0) -> NDArray[np.float64]:
    """Clamped-free mode shape W_i of (2.107)/(A.21) with C_i = 1, or a derivative of it.

    W_i(x) = (cos bx - cosh bx) - sigma_i (sin bx - sinh bx), b = beta_i, with
    sigma_i = (cos beta_i L + cosh beta_i L) / (sin beta_i L + sinh beta_i L). The hyperbolic
    part is evaluated as -(1 - sigma) e^y / 2 - (1 + sigma) e^(-y) / 2 with 1 - sigma in
    closed form, so the higher modes keep full precision. With this normalisation
    W_i(L) = 2 (-1)^i and int_0^L W_i^2 dx = L.

    Parameters
    ----------
    i : int
        Mode number, >= 1.
    x : array_like
        Positions from the clamp [m].
    length : float
        Beam length L [m].
    derivative : int
        Order k of d^k W_i / dx^k, 0..4 (units 1/m^k).

    Returns
    -------
    ndarray
        W_i^(k)(x), same shape as x.
    """
    mode = operator.index(i)
    if mode < 1:
        raise ValueError(f'mode number i must be >= 1, got {i}')
    order = operator.index(derivative)
    if not 0 <= order <= 4:
        raise ValueError(f'derivative must be 0..4, got {derivative}')
    if not length > 0.0:
        raise ValueError(f'length must be > 0, got {length}')
    big_b, sigma, one_plus_sigma, growing = _shape_constants(mode)
    beta = big_b / length
    y = beta * np.asarray(x, dtype=float)
    cos_y = np.cos(y)
    sin_y = np.sin(y)
    # d^k/dy^k of cos y and sin y, by quarter turns.
    trig_cos, trig_sin = {
        0: (cos_y, sin_y),
        1: (-sin_y, cos_y),
        2: (-cos_y, -sin_y),
        3: (sin_y, -cos_y),
        4: (cos_y, sin_y),
    }[order]
    hyperbolic = (-growing * np.exp(y - big_b)
                  - (-1.0) ** order * 0.5 * one_plus_sigma * np.exp(-y))
    return beta ** order * (trig_cos - sigma * trig_sin + hyperbolic)


def static_tip_load_shape(x: ArrayLike, length: float, derivative: int = 0
                          ) -> NDArray[np.float64]:
    """Static deflection under a tip load, normalised to a unit tip: (3 L x^2 - x^3) / (2 L^3).

    Parameters
    ----------
    x : array_like
        Positions from the clamp [m].
    length : float
        L [m].
    derivative : int
        Order 0..3 of d^k / dx^k (units 1/m^k per metre of tip deflection).

    Returns
    -------
    ndarray
        w0^(k)(x) per metre of tip deflection.
    """
    xs = np.asarray(x, dtype=float)
    scale = 1.0 / (2.0 * length ** 3)
    if derivative == 0:
        return scale * (3.0 * length * xs ** 2 - xs ** 3)
    if derivative == 1:
        return scale * (6.0 * length * xs - 3.0 * xs ** 2)
    if derivative == 2:
        return scale * (6.0 * length - 6.0 * xs)
    if derivative == 3:
        return np.full(xs.shape, -6.0 * scale)
    raise ValueError(f'derivative must be 0..3, got {derivative}')


def _shapes(n: int, x: NDArray[np.float64], length: float, derivative: int
            ) -> NDArray[np.float64]:
    """Rows W_1^(k)(x), ..., W_n^(k)(x), shape (n, x.size)."""
    return np.array([mode_shape(i, x, length, derivative) for i in range(1, n + 1)])


def _segments(setup: BeamSetup) -> list[tuple[float, float]]:
    """Quadrature segments of [0, L], split at the wet-region boundary L - s."""
    length = setup.beam.length
    submerged = setup.fluid.submerged_length_m
    if 0.0 < submerged < length:
        return [(0.0, length - submerged), (length - submerged, length)]
    return [(0.0, length)]


def galerkin_second_order(n_modes: int, setup: BeamSetup = DEFAULT_SETUP) -> SecondOrderModel:
    """M, C, K, z of (2.97)-(2.100) and the output rows, by Gauss-Legendre quadrature.

    Parameters
    ----------
    n_modes : int
        Number of modes n, 1..6.
    setup : BeamSetup
        Beam, patch, gauge and fluid data.

    Returns
    -------
    SecondOrderModel
        In the modal coordinates eta [m]: M [kg], C [N s/m], K [N/m], z [N/V]; output rows
        W_i(L) (tip [m per unit eta]) and (h/2) W_i''(x_gauge) (surface strain [-]).
    """
    n = integer_in_range('n_modes', n_modes, 1, MAX_MODES)
    beam = setup.beam
    length = beam.length
    mass_dry = beam.mass_per_length
    added_mass = added_mass_per_length(setup)
    squeeze = squeeze_film_damping_per_length(setup)
    mass = np.zeros((n, n))
    damping = np.zeros((n, n))
    stiffness = np.zeros((n, n))
    for lo, hi in _segments(setup):
        half = 0.5 * (hi - lo)
        x = lo + half * (_GAUSS_NODES + 1.0)
        weights = half * _GAUSS_WEIGHTS
        wet = float(wet_fraction(lo, hi, setup))
        shapes = _shapes(n, x, length, 0)
        fourth = _shapes(n, x, length, 4)
        weighted = shapes * weights
        # Row j is the test function W_j of (2.94), column i the trial function W_i.
        gram = weighted @ shapes.T
        bending = weighted @ fourth.T
        mass += (mass_dry + added_mass * wet) * gram
        damping += beam.damping_rigidity * bending + squeeze * wet * gram
        stiffness += beam.flexural_rigidity * bending
    piezo = setup.piezo
    slope_a = _shapes(n, np.array([piezo.start_m]), length, 1)[:, 0]
    slope_b = _shapes(n, np.array([piezo.end_m]), length, 1)[:, 0]
    input_vector = piezo.moment_per_volt * (slope_a - slope_b)
    tip_row = _shapes(n, np.array([length]), length, 0)[:, 0]
    curvature = _shapes(n, np.array([setup.gauge.position_m]), length, 2)[:, 0]
    strain_row = 0.5 * beam.thickness * curvature
    return SecondOrderModel(
        mass=mass, damping=damping, stiffness=stiffness, input_vector=input_vector,
        output_matrix=np.vstack([tip_row, strain_row]))


def _static_release(n: int, setup: BeamSetup, mass: NDArray[np.float64]) -> NDArray[np.float64]:
    """Mass-weighted least-squares fit of the static tip-load shape, tip held at 1 m.

    Minimises int mu(x) (sum_i W_i eta_i - w0)^2 dx subject to sum_i W_i(L) eta_i = 1, with
    mu = rho A + m_a chi the model's mass per length; the KKT system is
    [[M, t], [t^T, 0]] [eta, lambda] = [g, 1], g_j = int mu W_j w0 dx, t_i = W_i(L).
    """
    length = setup.beam.length
    mass_dry = setup.beam.mass_per_length
    added_mass = added_mass_per_length(setup)
    projection = np.zeros(n)
    for lo, hi in _segments(setup):
        half = 0.5 * (hi - lo)
        x = lo + half * (_GAUSS_NODES + 1.0)
        weights = half * _GAUSS_WEIGHTS
        density = mass_dry + added_mass * float(wet_fraction(lo, hi, setup))
        projection += density * (_shapes(n, x, length, 0) * weights) @ static_tip_load_shape(
            x, length)
    tip = _shapes(n, np.array([length]), length, 0)[:, 0]
    kkt = np.zeros((n + 1, n + 1))
    kkt[:n, :n] = mass
    kkt[:n, n] = tip
    kkt[n, :n] = tip
    rhs = np.append(projection, 1.0)
    return np.linalg.solve(kkt, rhs)[:n]


def collocation_release(n_modes: int, length: float) -> NDArray[np.float64]:
    """Modal coordinates of the thesis's release (2.113)/(2.117), per metre of tip release.

    Solves sum_i W_i(x_j) eta_i = x_j / L at x_j = j L / n, j = 1..n: the deflection
    matches the straight line from the clamp to a unit tip at n points (j = n is the tip).
    For n = 1 this is (2.111), eta_1 = 1 / W_1(L) = -1/2.

    Parameters
    ----------
    n_modes : int
        n, 1..6.
    length : float
        L [m].

    Returns
    -------
    ndarray, shape (n,)
        eta(0) [m per m of tip release].
    """
    n = integer_in_range('n_modes', n_modes, 1, MAX_MODES)
    points = length * np.arange(1, n + 1) / n
    matrix = _shapes(n, points, length, 0).T
    return np.asarray(np.linalg.solve(matrix, points / length), dtype=np.float64)


def galerkin_model(n_modes: int, setup: BeamSetup = DEFAULT_SETUP,
                   release_shape: str = 'static') -> LinearBeamModel:
    """The n-mode Galerkin model (2.106) as a :class:`LinearBeamModel`.

    State x = [eta_1, ..., eta_n, eta_1', ..., eta_n'] (modal coordinates [m] and their
    rates [m/s]); input u = piezo voltage [V]; outputs tip displacement
    w(L) = sum_i W_i(L) eta_i [m] and gauge strain (h/2) sum_i W_i''(x_gauge) eta_i [-].
    The matrices are (2.97)-(2.100); the sign of z is discussed in docs/plant-design.md.

    Parameters
    ----------
    n_modes : int
        Number of modes n, 1..6.
    setup : BeamSetup
        Beam, patch, gauge and fluid data.
    release_shape : str
        Initial shape of ``unit_release_state`` (tip released from rest at +1 m):

        - ``'static'``: the static tip-load deflection (3 L x^2 - x^3) / (2 L^3),
          projected onto the modes by mass-weighted least squares subject to the tip being
          exactly 1 (for n = 1, eta_1 = -1/2 as (2.111));
        - ``'collocation'``: the thesis's (2.113)/(2.117), w(j L / n) = j / n, j = 1..n
          (see :func:`collocation_release`).

    Returns
    -------
    LinearBeamModel
        Named ``f'galerkin-{n}'``, with ``second_order`` set.

    Raises
    ------
    ValueError
        If ``n_modes`` is outside 1..6 or ``release_shape`` is unknown.
    """
    n = integer_in_range('n_modes', n_modes, 1, MAX_MODES)
    if release_shape not in RELEASE_SHAPES:
        raise ValueError(
            f'release_shape must be one of {list(RELEASE_SHAPES)}, got {release_shape!r}')
    second_order = galerkin_second_order(n, setup)
    a, b, c = second_order.state_space()
    if release_shape == 'static':
        eta0 = _static_release(n, setup, second_order.mass)
    else:
        eta0 = collocation_release(n, setup.beam.length)
    names = tuple(f'eta{i}' for i in range(1, n + 1)) + tuple(
        f'eta{i}_dot' for i in range(1, n + 1))
    submerged = setup.fluid.submerged_length_m
    return LinearBeamModel(
        name=f'galerkin-{n}', a=a, b=b, c=c, d=np.zeros((2, 1)), state_names=names,
        unit_release_state=np.concatenate([eta0, np.zeros(n)]), second_order=second_order,
        description=(f'Galerkin modal model (2.106), {n} mode(s), submerged {submerged:g} m, '
                     f'{release_shape} release'))
