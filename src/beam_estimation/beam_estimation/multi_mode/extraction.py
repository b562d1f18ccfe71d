"""Modal parameters from Theta, (4.9)-(4.11) generalised to n modes, as numba kernels.

The denominator's roots come from the companion eigenvalues of the polynomial in s / 2^e
(an exact rescaling), or for n = 2 from its quadratic factors (Newton's method,
:func:`quartic_factors_one`), which cost a fraction of the eigenvalues. b_bar is the
least-squares solution of (4.10) with unit columns (LAPACK's Householder QR). See
docs/estimation-multi-mode.md.
"""

from __future__ import annotations

from dataclasses import dataclass
import math

import numba
import numpy as np
from numpy.typing import ArrayLike, NDArray

from beam_estimation.multi_mode.lapack import eigenvalues, least_squares
from beam_estimation.multi_mode.parameterisation import (
    check_modes,
    default_tip_mode_shape_values,
    filter_coefficients,
    FloatArray,
)

MAX_DAMPING_RATIO = 0.99
"""An extracted pair with zeta >= this is not a vibration mode. This also rejects the
numerically split multiple real roots, e.g. of Lambda itself at Theta_hat = 0."""

_PAIR_TOLERANCE = math.sqrt(1.0 - MAX_DAMPING_RATIO ** 2)
"""A root counts as one of a mode pair if |Im p| > this times |p|, i.e. zeta < 0.99."""

_FACTOR_DAMPING_LIMIT = 2.0 * MAX_DAMPING_RATIO
"""A quadratic factor s^2 + b s + c is a mode if 0 < b < this times sqrt(c) (zeta < 0.99)."""

_UNSCALED_EXPONENT = 100
"""n = 2: coefficients a_i in (2^(-100 i), 2^(100 i)) are factored without rescaling s."""

_MAX_EXPONENT = 1000
"""A root size beyond 2^(+-1000) rad/s is no mode (and its squares would not be finite)."""

FACTOR_BACKWARD_ERROR = 32.0 * float(np.finfo(float).eps)
"""Accepted residual of each coefficient equation of the factors, relative to its terms."""

FACTOR_ITERATIONS = 8
"""Newton updates (7) and residual tests after them (7) before the eigenvalue fallback."""


@numba.njit(cache=True, error_model='numpy')
def quartic_factors_kernel(a1: float, a2: float, a3: float, a4: float
                           ) -> tuple[float, float, float, float, bool]:
    """(b1, c1, b2, c2, converged): s^4 + a1 s^3 + a2 s^2 + a3 s + a4 =
    (s^2 + b1 s + c1)(s^2 + b2 s + c2) to :data:`FACTOR_BACKWARD_ERROR`, by Newton's method
    from the factors of the even part (the undamped modes), refined once."""
    nan = math.nan
    total = a2
    b1 = c1 = b2 = c2 = nan
    for _ in range(2):
        discriminant = total * total - 4.0 * a4
        if not discriminant > 0.0:
            return nan, nan, nan, nan, False
        c2 = 0.5 * (total + math.sqrt(discriminant))
        if c2 == 0.0:
            return nan, nan, nan, nan, False
        c1 = a4 / c2
        if c2 - c1 == 0.0:
            return nan, nan, nan, nan, False
        b1 = (a3 - a1 * c1) / (c2 - c1)
        b2 = a1 - b1
        total = a2 - b1 * b2
    bound = FACTOR_BACKWARD_ERROR
    for iteration in range(FACTOR_ITERATIONS):
        f1 = b1 + b2 - a1
        product = b1 * b2
        f2 = c1 + c2 + product - a2
        first, second = b1 * c2, b2 * c1
        f3 = first + second - a3
        constant = c1 * c2
        f4 = constant - a4
        if iteration and (abs(f1) <= bound * (abs(b1) + abs(b2) + abs(a1))
                          and abs(f2) <= bound * (abs(c1) + abs(c2) + abs(product) + abs(a2))
                          and abs(f3) <= bound * (abs(first) + abs(second) + abs(a3))
                          and abs(f4) <= bound * (abs(constant) + abs(a4))):
            return b1, c1, b2, c2, True
        if iteration == FACTOR_ITERATIONS - 1:
            break
        # The Jacobian reduced by b1 + b2 = a1, by Cramer's rule; det is the resultant.
        r2 = b1 * f1 - f2
        r3 = c1 * f1 - f3
        r4 = -f4
        d = b2 - b1
        g = c2 - c1
        e = b2 * c1 - b1 * c2
        det = d * e + g * g
        if det == 0.0:
            break
        step_b1 = (r2 * e + r3 * g - r4 * d) / det
        step_c1 = (d * (r3 * c1 - b1 * r4) + g * (r4 - r2 * c1)) / det
        step_c2 = (d * (b2 * r4 - r3 * c2) + g * (r2 * c2 - r4)) / det
        b1, c1, b2, c2 = b1 + step_b1, c1 + step_c1, b2 + (-f1 - step_b1), c2 + step_c2
    return nan, nan, nan, nan, False


@numba.njit(cache=True, error_model='numpy')
def _scale_exponent(a: NDArray[np.float64]) -> int:
    """e = max_i ceil(f_i / i) from the binary exponents f_i of a_i > 0: 2^e is within a
    factor 4 of the root size, and the rescaling by it is exact."""
    exponent = -(1 << 30)
    for i in range(a.shape[0]):
        power = i + 1
        ceiling = -((-math.frexp(a[i])[1]) // power)
        if ceiling > exponent:
            exponent = ceiling
    return exponent


@numba.njit(cache=True, error_model='numpy')
def _companion_modes(scaled: NDArray[np.float64], scale: float, n: int,
                     omega: NDArray[np.float64], real: NDArray[np.float64]) -> bool:
    """The n upper-half roots (omega, Re p) of the polynomial with coefficients ``scaled``
    (in s / scale) from its companion eigenvalues, sorted by omega; False if they are not n
    complex pairs in the open left half plane with zeta < MAX_DAMPING_RATIO."""
    order = scaled.shape[0]
    companion = np.zeros((order, order))
    for i in range(order):
        companion[0, i] = -scaled[i]
        if i:
            companion[i, i - 1] = 1.0
    real_parts, imaginary_parts, info = eigenvalues(companion)
    if info != 0:
        return False
    upper = 0
    lower = 0
    for index in range(order):
        part, imaginary = real_parts[index], imaginary_parts[index]
        size = math.hypot(part, imaginary)
        if not (part < 0.0 and size < math.inf):
            return False
        bound = _PAIR_TOLERANCE * size
        if imaginary > bound:
            if upper == n:
                return False
            # Insertion by frequency; ties keep their order.
            position = upper
            while position > 0 and omega[position - 1] > size * scale:
                omega[position] = omega[position - 1]
                real[position] = real[position - 1]
                position -= 1
            omega[position] = size * scale
            real[position] = part * scale
            upper += 1
        elif imaginary < -bound:
            lower += 1
    return upper == n and lower == n


@numba.njit(cache=True, error_model='numpy')
def _two_modes(a: NDArray[np.float64], omega: NDArray[np.float64],
               real: NDArray[np.float64]) -> bool:
    """n = 2: the modes from the quadratic factors, the companion eigenvalues where Newton
    does not converge. Coefficients with a root size within 2^(+-100) are not rescaled
    (Newton is homogeneous in the scale of s)."""
    unscaled = True
    for i in range(4):
        limit = math.ldexp(1.0, _UNSCALED_EXPONENT * (i + 1))
        unscaled = unscaled and 1.0 / limit < a[i] < limit
    exponent = 0
    scaled = a.copy()
    if not unscaled:
        exponent = _scale_exponent(a)
        if not -_MAX_EXPONENT < exponent < _MAX_EXPONENT:
            return False
        for i in range(4):
            scaled[i] = math.ldexp(a[i], -exponent * (i + 1))
    scale = math.ldexp(1.0, exponent)
    b1, c1, b2, c2, converged = quartic_factors_kernel(scaled[0], scaled[1], scaled[2],
                                                       scaled[3])
    if not converged:
        if unscaled:
            exponent = _scale_exponent(a)
            for i in range(4):
                scaled[i] = math.ldexp(a[i], -exponent * (i + 1))
            scale = math.ldexp(1.0, exponent)
        return _companion_modes(scaled, scale, 2, omega, real)
    # The roots are those of the factors: two modes, or no valid Theta_hat.
    if not (c1 > 0.0 and c2 > 0.0 and b1 > 0.0 and b2 > 0.0):
        return False
    root_1, root_2 = math.sqrt(c1), math.sqrt(c2)
    if not (b1 < _FACTOR_DAMPING_LIMIT * root_1 and b2 < _FACTOR_DAMPING_LIMIT * root_2):
        return False
    if root_2 < root_1:                 # by frequency; ties keep the factor order
        root_1, b1, root_2, b2 = root_2, b2, root_1, b1
    omega[0], real[0] = root_1 * scale, (-0.5 * b1) * scale
    omega[1], real[1] = root_2 * scale, (-0.5 * b2) * scale
    return True


@numba.njit(cache=True, error_model='numpy')
def _input_gains(theta: NDArray[np.float64], omega: NDArray[np.float64],
                 real: NDArray[np.float64], shapes: NDArray[np.float64],
                 gains: NDArray[np.float64]) -> bool:
    """b_bar: least squares of N(s) = sum_i W_i(L) b_bar_i prod_(j != i) (s^2 - 2 Re p_j s
    + omega_j^2) (4.10) with unit columns; False if rank deficient or not finite."""
    n = shapes.shape[0]
    rows = 2 * n - 1
    design = np.zeros((rows, n))
    for i in range(n):
        product = np.zeros(rows)
        product[0] = 1.0
        length = 1
        for j in range(n):
            if j == i:
                continue
            for m in range(length - 1, -1, -1):
                product[m + 2] += omega[j] * omega[j] * product[m]
                product[m + 1] += -2.0 * real[j] * product[m]
            length += 2
        norm = 0.0
        for m in range(rows):
            design[m, i] = shapes[i] * product[m]
            norm += design[m, i] * design[m, i]
        norm = math.sqrt(norm)
        if not (norm > 0.0 and norm < math.inf):
            return False
        for m in range(rows):
            design[m, i] /= norm
        gains[i] = norm
    solution, info = least_squares(design, theta[:rows])
    if info != 0:
        return False
    for i in range(n):
        gains[i] = solution[i] / gains[i]
        if not math.isfinite(gains[i]):
            return False
    return True


@numba.njit(cache=True, error_model='numpy')
def extract_kernel(theta: NDArray[np.float64], k: NDArray[np.float64],
                   shapes: NDArray[np.float64], modal: NDArray[np.float64]) -> bool:
    """(4.9)-(4.11) of one Theta (4n - 1,): modal = [omega, zeta, b_bar] (3n,) and True,
    or NaN and False if the denominator's roots are not n modes."""
    n = shapes.shape[0]
    order = 2 * n
    modal[:] = math.nan
    a = np.empty(order)
    for i in range(order):
        a[i] = k[i] - theta[order - 1 + i]
        # Roots in the open left half plane need positive (finite) coefficients.
        if not 0.0 < a[i] < math.inf:
            return False
    omega = np.empty(n)
    real = np.empty(n)
    if n == 2:
        found = _two_modes(a, omega, real)
    else:
        exponent = _scale_exponent(a)
        if not -_MAX_EXPONENT < exponent < _MAX_EXPONENT:
            return False
        scaled = np.empty(order)
        for i in range(order):
            scaled[i] = math.ldexp(a[i], -exponent * (i + 1))
        found = _companion_modes(scaled, math.ldexp(1.0, exponent), n, omega, real)
    if not found:
        return False
    gains = np.empty(n)
    for i in range(n):
        if not (omega[i] > 0.0 and math.isfinite(-real[i] / omega[i])):
            return False
    if not _input_gains(theta, omega, real, shapes, gains):
        return False
    for i in range(n):
        modal[i] = omega[i]
        modal[n + i] = -real[i] / omega[i]
        modal[2 * n + i] = gains[i]
    return True


@numba.njit(cache=True, error_model='numpy')
def _extract_rows(thetas: NDArray[np.float64], k: NDArray[np.float64],
                  shapes: NDArray[np.float64], modal: NDArray[np.float64],
                  valid: NDArray[np.bool_]) -> None:
    for row in range(thetas.shape[0]):
        valid[row] = extract_kernel(thetas[row], k, shapes, modal[row])


@numba.njit(cache=True, error_model='numpy')
def _factor_rows(a: NDArray[np.float64], out: NDArray[np.float64],
                 converged: NDArray[np.bool_]) -> None:
    for row in range(a.shape[0]):
        b1, c1, b2, c2, ok = quartic_factors_kernel(a[row, 0], a[row, 1], a[row, 2],
                                                    a[row, 3])
        out[row, 0], out[row, 1], out[row, 2], out[row, 3] = b1, c1, b2, c2
        converged[row] = ok


def quartic_factors_one(a1: float, a2: float, a3: float, a4: float
                        ) -> tuple[float, float, float, float] | None:
    """(b1, c1, b2, c2) of s^4 + a1 s^3 + a2 s^2 + a3 s + a4 = (s^2 + b1 s + c1)
    (s^2 + b2 s + c2) by Newton's method, or None where it does not converge. Meant for
    positive coefficients of size about one."""
    b1, c1, b2, c2, ok = quartic_factors_kernel(float(a1), float(a2), float(a3), float(a4))
    return (b1, c1, b2, c2) if ok else None


def quartic_factors(a1: ArrayLike, a2: ArrayLike, a3: ArrayLike, a4: ArrayLike
                    ) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray,
                               NDArray[np.bool_]]:
    """:func:`quartic_factors_one` row by row of arrays (K,): (b1, c1, b2, c2, converged),
    NaN where not converged."""
    a = np.ascontiguousarray(np.stack([np.asarray(v, dtype=float).reshape(-1)
                                       for v in (a1, a2, a3, a4)], axis=1))
    out = np.empty((a.shape[0], 4))
    converged = np.zeros(a.shape[0], dtype=bool)
    _factor_rows(a, out, converged)
    return out[:, 0], out[:, 1], out[:, 2], out[:, 3], converged


@dataclass(frozen=True, eq=False)
class ModalEstimate:
    """Modal parameters extracted from Theta by (4.9)-(4.11), sorted by frequency.

    Attributes
    ----------
    natural_frequency : ndarray, shape (..., n)
        omega_i [rad/s]; NaN where ``valid`` is False.
    damping_ratio : ndarray, shape (..., n)
        zeta_i [-]; NaN where ``valid`` is False.
    input_gain : ndarray, shape (..., n)
        b_bar_i [m/(s^2 V)] for W_i(L) as given; NaN where ``valid`` is False.
    valid : ndarray of bool, shape (...)
        The denominator has n complex pairs in the open left half plane with zeta below
        :data:`MAX_DAMPING_RATIO`, and b_bar is finite.
    """

    natural_frequency: FloatArray
    damping_ratio: FloatArray
    input_gain: FloatArray
    valid: NDArray[np.bool_]


class ModalExtractor:
    """(4.9)-(4.11) for one filter pole and W_i(L): :meth:`one` for a Theta, ``__call__``
    for rows of them (the same kernel)."""

    def __init__(self, n_modes: int, filter_pole_rad_s: float,
                 tip_mode_shape_values: ArrayLike | None) -> None:
        n = self.n_modes = check_modes(n_modes)
        shapes = (default_tip_mode_shape_values(n) if tip_mode_shape_values is None
                  else np.asarray(tip_mode_shape_values, dtype=float).reshape(-1))
        if shapes.shape != (n,) or not np.all(np.isfinite(shapes)) or np.any(shapes == 0.0):
            raise ValueError(f'tip_mode_shape_values must be {n} finite non-zero values')
        self.shapes = np.ascontiguousarray(shapes)
        self.k = filter_coefficients(n, filter_pole_rad_s)

    def __call__(self, rows: ArrayLike) -> tuple[FloatArray, NDArray[np.bool_]]:
        """(values (K, 3n) = [omega, zeta, b_bar], valid (K,)) for Theta rows (K, 4n - 1)."""
        thetas = np.ascontiguousarray(rows, dtype=float).reshape(-1, 4 * self.n_modes - 1)
        modal = np.empty((thetas.shape[0], 3 * self.n_modes))
        valid = np.zeros(thetas.shape[0], dtype=bool)
        _extract_rows(thetas, self.k, self.shapes, modal, valid)
        return modal, valid

    def one(self, theta: ArrayLike) -> tuple[tuple[float, ...], bool]:
        """((omega, zeta, b_bar), valid) of one Theta; NaN where not valid."""
        modal = np.empty(3 * self.n_modes)
        valid = extract_kernel(np.ascontiguousarray(theta, dtype=float), self.k,
                               self.shapes, modal)
        return tuple(modal.tolist()), bool(valid)


def extract_modal_parameters(theta: ArrayLike, n_modes: int, filter_pole_rad_s: float = 100.0,
                             tip_mode_shape_values: ArrayLike | None = None) -> ModalEstimate:
    """omega_i, zeta_i, b_bar_i of Theta, (4.9)-(4.11) generalised to n modes.

    The roots p of s^(2n) + a_(2n-1) s^(2n-1) + ... + a_0 must form n complex pairs with
    Re p < 0 and zeta < :data:`MAX_DAMPING_RATIO`; omega_i = |p_i| and zeta_i = -Re p_i /
    |p_i|, sorted by omega. b_bar is the least-squares solution of (4.10), which is
    (4.10)-(4.11) for n = 2; that system is ill-conditioned (condition number 6e4 for the
    (4.25) modes, 8e9 for the three modes of (2.116)).

    Parameters
    ----------
    theta : array_like, shape (..., 4n - 1)
        Parameter vectors in (4.8) order.
    n_modes : int
        Number of modes n.
    filter_pole_rad_s : float
        lambda of Lambda(s) [rad/s].
    tip_mode_shape_values : array_like, shape (n,), optional
        W_i(L), the tip row C_bar of (4.3) [m per modal m]; default 2 (-1)^i.

    Returns
    -------
    ModalEstimate
        With the leading shape of ``theta``; NaN where not valid.
    """
    extractor = ModalExtractor(n_modes, filter_pole_rad_s, tip_mode_shape_values)
    n = extractor.n_modes
    values = np.asarray(theta, dtype=float)
    if values.shape[-1:] != (4 * n - 1,):
        raise ValueError(f'theta must end in a dimension of {4 * n - 1}, got {values.shape}')
    lead = values.shape[:-1]
    modal, valid = extractor(values.reshape(-1, 4 * n - 1))
    return ModalEstimate(
        natural_frequency=modal[:, :n].reshape(lead + (n,)),
        damping_ratio=modal[:, n:2 * n].reshape(lead + (n,)),
        input_gain=modal[:, 2 * n:].reshape(lead + (n,)), valid=valid.reshape(lead))
