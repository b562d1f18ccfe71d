"""The filtered parameterisation (4.4)-(4.8) of the n-mode tip transfer function.

G(s) = N(s) / D(s) (4.4), filtered by 1/Lambda(s), Lambda = (s + lambda)^(2n), is the linear
regression y = Theta^T Psi (4.7) with Theta = [b_(2n-2), ..., b_0, k_(2n-1) - a_(2n-1), ...,
k_0 - a_0] (4.8). n = 2 is (4.8), n = 1 is (4.28).
"""

from __future__ import annotations

import math

from beam_msgs_py.checks import integer_in_range, positive_number
import numpy as np
from numpy.typing import ArrayLike, NDArray

FloatArray = NDArray[np.float64]

METHODS = ('adaptive', 'gradient', 'ls')
"""Estimation laws: (4.20), (4.26), (4.27)."""

MAX_MODES = 3
"""Largest supported n: the (s + lambda)^(2n) parameterisation degrades quickly beyond."""


def check_modes(n_modes: object) -> int:
    """``n_modes`` as an int in 1..:data:`MAX_MODES`."""
    if isinstance(n_modes, np.integer):
        n_modes = int(n_modes)
    return integer_in_range('n_modes', n_modes, 1, MAX_MODES)


def parameter_count(n_modes: int) -> int:
    """Number of entries of Theta in (4.8): 2n - 1 numerator and 2n denominator terms."""
    return 4 * check_modes(n_modes) - 1


def filter_coefficients(n_modes: int, filter_pole_rad_s: float) -> FloatArray:
    """[k_(2n-1), ..., k_0] of Lambda(s) = (s + lambda)^(2n) [1/s^(2n-i) for k_i].

    Parameters
    ----------
    n_modes : int
        Number of modes n.
    filter_pole_rad_s : float
        lambda [rad/s], > 0.
    """
    n = check_modes(n_modes)
    pole = positive_number('filter_pole_rad_s', filter_pole_rad_s)
    order = 2 * n
    return np.array([math.comb(order, i) * pole ** (order - i)
                     for i in range(order - 1, -1, -1)], dtype=float)


def default_tip_mode_shape_values(n_modes: int) -> FloatArray:
    """W_i(L) = 2 (-1)^i, i = 1..n: the tip row C_bar of (4.3) for mode shapes (2.107)."""
    n = check_modes(n_modes)
    return np.array([2.0 * (-1.0) ** i for i in range(1, n + 1)])


def parameter_names(n_modes: int) -> tuple[str, ...]:
    """Channel names of Theta in (4.8) order, with units (u in V, y in m)."""
    n = check_modes(n_modes)
    order = 2 * n

    def per_s(power: int) -> str:
        return 'per_s' if power == 1 else f'per_s{power}'

    numerator = tuple(f'theta_b{j}_m_per_V_s{order - j}' for j in range(order - 2, -1, -1))
    denominator = tuple(f'theta_k{i}_minus_a{i}_{per_s(order - i)}'
                        for i in range(order - 1, -1, -1))
    return numerator + denominator


def parameters_from_transfer_function(numerator: ArrayLike, denominator: ArrayLike,
                                      filter_pole_rad_s: float) -> FloatArray:
    """Theta of (4.8) from the tip transfer function (4.4).

    Parameters
    ----------
    numerator : array_like, shape (2n - 1,)
        [b_(2n-2), ..., b_0] [m/(V s^(2n-j))].
    denominator : array_like, shape (2n + 1,)
        Monic [1, a_(2n-1), ..., a_0] [1/s^(2n-i)].
    filter_pole_rad_s : float
        lambda of Lambda(s) = (s + lambda)^(2n) [rad/s].

    Returns
    -------
    ndarray, shape (4n - 1,)
        [b_(2n-2), ..., b_0, k_(2n-1) - a_(2n-1), ..., k_0 - a_0].
    """
    num = np.asarray(numerator, dtype=float).reshape(-1)
    den = np.asarray(denominator, dtype=float).reshape(-1)
    if den.size % 2 != 1 or den.size < 3:
        raise ValueError(f'denominator must have 2n + 1 entries, got {den.size}')
    n = check_modes(den.size // 2)
    if num.size != 2 * n - 1:
        raise ValueError(f'numerator must have {2 * n - 1} entries for n = {n}, got {num.size}')
    if den[0] != 1.0:
        raise ValueError(f'denominator must be monic, got leading coefficient {den[0]}')
    k = filter_coefficients(n, filter_pole_rad_s)
    return np.concatenate([num, k - den[1:]])


def transfer_function_from_parameters(theta: ArrayLike, n_modes: int,
                                      filter_pole_rad_s: float
                                      ) -> tuple[FloatArray, FloatArray]:
    """(numerator [b_(2n-2), ..., b_0], monic denominator [1, a_(2n-1), ..., a_0]) of Theta."""
    n = check_modes(n_modes)
    values = np.asarray(theta, dtype=float).reshape(-1)
    if values.size != 4 * n - 1:
        raise ValueError(f'theta must have {4 * n - 1} entries, got {values.size}')
    k = filter_coefficients(n, filter_pole_rad_s)
    return values[:2 * n - 1].copy(), np.concatenate([[1.0], k - values[2 * n - 1:]])
