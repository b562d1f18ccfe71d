"""Multi-mode input/output parameter estimation of Ch. 4, (4.2)-(4.27).

The beam with n modes, (4.1)-(4.3), has the tip transfer function (4.4)

    G(s) = (b_(2n-2) s^(2n-2) + ... + b_0) / (s^(2n) + a_(2n-1) s^(2n-1) + ... + a_0),

i.e. the ODE (4.6). Filtering both sides by 1/Lambda(s), Lambda(s) = (s + lambda)^(2n) =
s^(2n) + k_(2n-1) s^(2n-1) + ... + k_0, gives the linear regression (4.7)-(4.8)

    y = Theta^T Psi,
    Theta = [b_(2n-2), ..., b_0, k_(2n-1) - a_(2n-1), ..., k_0 - a_0],
    Psi = [s^(2n-2)/Lambda u, ..., 1/Lambda u, s^(2n-1)/Lambda y, ..., 1/Lambda y].

For n = 2 this is (4.8) with seven parameters; n = 1 is (4.28); n = 3 is supported too.
:class:`IORegressor` computes Psi from the samples, and :class:`MultiModeEstimator` runs one
of three laws on it:

- ``'adaptive'``: the P/Q filters (4.12), W = P Theta_hat - Q (4.14), the time-varying gain H
  (4.16) and the law Theta_hat' = -Gamma H W (4.20);
- ``'gradient'``: Theta_hat' = Gamma1 e Psi, e = y - Theta_hat^T Psi (4.26);
- ``'ls'``: Theta_hat' = Gamma2 e Psi, Gamma2' = -Gamma2 Psi Psi^T Gamma2 (4.27).

Theta_hat is then turned into omega_i, zeta_i and b_bar_i by (4.9)-(4.11), generalised to
n modes (:func:`extract_modal_parameters`).

Decisions
---------
Time convention. At call k the filters advance exactly from t_(k-1) to t_k, with u the
voltage held over [t_(k-1), t_k) (zero-order hold); then y_k, the tip displacement [m] at
t_k, is used. Nothing is advanced at k = 0.

Filter realisation. 1/Lambda is a chain of 2n identical first-order sections of unit DC
gain, z_j = (lambda/(s + lambda))^j v, one chain for v = u and one for v = y. Every section
is well scaled. A polynomial (direct-form) realisation of (s + 100)^-4 is not: at
dt = 1e-4 s its discrete coefficients cancel to the last digits. Psi follows from the chain
exactly, by s^i/Lambda = lambda^(i-2n) sum_m C(i, m) (-1)^(i-m) (lambda/(s + lambda))^(2n-m).
The chain is discretised exactly: e^(A dt) in closed form (lower-triangular Toeplitz,
e^(-h) h^m / m!, h = lambda dt), and the input responses come from the matrix exponential
of the chain augmented with a polynomial input generator.

Output hold. u is piecewise constant, so its filters are exact (ZOH). y is not. Between
samples it is interpolated by the Lagrange polynomial through the last
``output_hold_order`` + 1 samples y_(k-m), ..., y_k, on [t_(k-1), t_k]; m = 1 is the
first-order hold, and lower orders are used until enough samples exist. The filters are
exact for that polynomial, so the y-part of Psi carries only the interpolation error. With
noise-free (4.25) data the residual y - Theta^T Psi, relative to max |y|, is:

- 1.6e-6 with the first-order hold at 10 kHz (2.5e-4 at 800 Hz);
- 5.8e-9 quadratic, 3.4e-9 cubic at 10 kHz (1.1e-5 and 4.6e-6 at 800 Hz).

The ZOH voltage makes y'' jump at every sample, which caps the order at about three. The
residual sets the bias of every law (Q - P Theta = int Psi r), so the cubic hold is the
default. It interpolates rather than extrapolates, and its noise gain is about 1.3.

Integrals. P, Q (4.13), H^-1 (4.18) and the least-squares information matrix integrate by
the trapezoid rule over the sample values of Psi, with the exact forgetting factors
e^(-l dt) and e^(-gamma dt). P and Q use the same weights: with exact data Q = P Theta holds
to the residual above, and the quadrature error moves no fixed point.

Gains at 1e22-1e24. H is never formed. Its inverse obeys the linear (4.23),
d/dt H^-1 = -gamma H^-1 + Psi Psi^T, from H^-1(0) = H(0)^-1 (1e-22, 1e-23). Likewise (4.27) is
propagated as the information matrix Gamma2^-1, with (Gamma2^-1)' = Psi Psi^T. Every linear
solve is done with symmetric diagonal (Jacobi) scaling. With the Table 4.1 data at 10 s the
scaled H^-1 and P have condition numbers of 1.5e4 and 1.8e5, the raw ones 1e13 and 1e14
(their diagonals span ten decades). The symmetric positive definite matrices (P, E,
H^-1 + Gamma dt P, Gamma2^-1) are factored by Cholesky as they are, which is the scaled
computation: Cholesky does not pivot, and each of its operations, and of the triangular
solves, commutes with a diagonal scaling by powers of two, so the result has the bits of the
solve with D^-1 A D^-1, D = diag(A)^1/2 rounded to powers of two. The non-symmetric system of
a per-parameter Gamma is scaled explicitly and solved by LU.

Update laws. Each is solved over a step exactly, or by an A-stable implicit step:

- adaptive: backward Euler of (4.20) with H, P, Q at t_k, which is linear in Theta_hat:
  (H^-1 Gamma^-1 + dt P) Theta_k = H^-1 Gamma^-1 Theta_(k-1) + dt Q. It is L-stable, which
  matters because Gamma H P reaches 800 1/s and grows when excitation fades. Its fixed point
  is exactly P^-1 Q. A scalar Gamma (the thesis's) is multiplied through:
  (H^-1 + Gamma dt P) Theta_k = H^-1 Theta_(k-1) + Gamma dt Q, symmetric positive definite.
- gradient: (4.26) with Psi and y held at their t_k values has the exact solution
  Theta_k = Theta_(k-1) + Gamma1 Psi (1 - e^(-rho dt)) / rho e_k, where rho = Psi^T Gamma1 Psi
  and e_k = y_k - Psi^T Theta_(k-1). At the thesis gains rho dt reaches about 0.6 at 10 kHz
  and 7 at 800 Hz, where explicit Euler is unstable.
- least squares: (4.27) has the closed form d/dt (Gamma2^-1 Theta_hat) = Psi y, so
  Theta_k = Gamma2^-1(t_k)^-1 [Gamma2(0)^-1 Theta_hat(0) + int Psi y]. This is the exact
  solution, with no gain windup.

Extraction (4.9)-(4.11). The roots of s^(2n) + a_(2n-1) s^(2n-1) + ... + a_0 are the
eigenvalues of the companion matrix of the polynomial in s / 2^e, e = max_i ceil(f_i / i)
from the binary exponents f_i of the a_i, so 2^e is within a factor 4 of the root size and
the rescaling is exact. They must form n complex pairs in the open left half plane with
zeta < 0.99 (:data:`MAX_DAMPING_RATIO`); a coefficient <= 0 rules that out (its roots are
not all in the open left half plane), and such a Theta_hat is rejected before the
eigenvalues are computed. Then omega_i = |p_i| and zeta_i = -Re p_i / |p_i|, sorted by
omega. For n = 2 the scaled quartic is first factored into s^2 + b_i s + c_i by Newton's
method (:func:`quartic_factors_one`, from the undamped factors of its even part), which
costs a fraction of the eigenvalues: omega_i = sqrt(c_i), Re p_i = -b_i / 2. It is accepted
once the product of the factors reproduces every coefficient to 32 rounding errors of its
terms (a backward error as small as that of a backward stable root finder; Newton converges
quadratically, and from that start one update gets there on the Table 4.1 data), and its
roots are the quartic's: two modes if both factors are (0 < b_i < 2 * 0.99 sqrt(c_i)),
otherwise no valid Theta_hat. Omega and zeta agree with the companion eigenvalues to 5e-14
relative on 60 s of the noise-free Table 4.1 excitation at 1 kHz; with the plant node's
measurement noise, to 4e-16 in zeta absolute, which is 7e-12 relative where a transient
zeta is 5e-5; the verdicts are the same. Where Newton does not converge in 7 updates (close
or multiple modes) the companion eigenvalues decide, as for n = 1 and 3. b_bar is the
Moore-Penrose solution of N(s) = sum_i W_i(L) b_bar_i prod_(j != i) (s^2 + 2 zeta_j omega_j
s + omega_j^2); for n = 2 with C_bar = [-2, 2] that is exactly (4.10)-(4.11). If the roots
fail the test, the estimator publishes the last valid modal values (zeros before the first)
and sets ``modal_valid`` to 0. The published vector is always finite.
``modal_every_n_samples`` = N > 1 runs the extraction only at every N-th sample and holds
the modal channels in between (:class:`EstimatorSettings`).

Excitation monitor and freezing. ``lambda_min_P`` is lambda_min(P) of (4.12), Lemma 4.1's
test. P mixes units, so its value depends on the units of u and y. With the Table 4.1 data
lambda_min(P) = 5e-25, while the error bound of a plain ``eigvalsh``, eps ||P||, is 1.5e-26.
It is therefore computed as 1 / lambda_max(P^-1), from the Cholesky factor of P (the scaled
computation, above): the largest eigenvalue of L^-1 L^-T, P = L L^T (LAPACK dsygv on the
pencil (I, P)). This agrees with a long-double Jacobi reference to 1e-12.

Freezing policy: adaptation is frozen at every sample where the monitored level
(``excitation_level``) is below ``freeze_threshold``. While frozen, Theta_hat is held, and
so are the memories a frozen law would otherwise wind up: H^-1 for the adaptive law (it
decays as e^(-gamma t), so H grows without bound) and the LS information. The filters, P and
Q keep running, so returning excitation is seen. The monitor is P itself by default, but P
forgets at l = 0.01 1/s and would take on the order of 100 s to notice lost excitation;
``monitor_forgetting_rate_per_s`` selects a separate matrix E' = -l_m E + Psi Psi^T with a
shorter memory. The default threshold 0 never freezes, as in the thesis. With a threshold
above 0, adaptation also waits, after a reset, until the excitation has built up.

Thesis details. The diagonal gains of Section 4.4.1 are ordered as Theta in (4.8): Gamma1_i
Psi_i^2 is then between 2 and 3e3 1/s for every i, where the reverse order would spread it
over 20 decades. Theta_hat(0) is not given. Zeros are the default, which makes Lambda's own
coefficients the first denominator estimate. From zeros the gradient law (4.26) with the
printed Gamma1 is far from converged at 10 s, because the slowest mode of
Gamma1^(1/2) Psi Psi^T Gamma1^(1/2) averages 5e-3 1/s. The LS prior
Gamma2(0)^-1 = 1e-23 diag(1, 1, 1, 0.1, ...) with Theta_hat(0) = 0 biases the poorly excited
directions. So neither baseline reproduces its Table 4.1 row, while the adaptive law comes
within 3e-8 of the true omega and zeta, closer than the thesis's own row.

Cost. A step is about 30 us for n = 2 (adaptive and LS;
``bench/bench_estimation_multi_mode.py``): two LAPACK calls, lambda_min(P) (about 4.5 us)
and the law's solve, the extraction in Python floats (about 6 us alone, a quarter of the
step in the step's loop: Newton on the quadratic factors 2.3 us, the Householder solve for
b_bar 1.4 us), and about 14 us of numpy's per-call overhead on the 8 x 7 memories, the
regressor and the checks. The regressor runs as straight-line Python generated from its
coefficients; the memories are stacked and advanced by one expression; the LAPACK routines
are called without np.linalg's wrappers; the extraction is skipped while Theta_hat is held.
:meth:`MultiModeEstimator.batch` vectorises the filters, the memories and the extraction
(Newton elementwise), and calls the same per-matrix LAPACK routines as the step, so that
batch equals repeated step bit for bit. What remains per sample in batch is those LAPACK
calls (lambda_min(P) alone is about 5 us) and the law's recursion; several laws on the same
samples (:func:`batch_side_by_side`, which ``chains.SideBySide`` uses) compute the filters,
P, Q and lambda_min(P) once.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
import math
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray
import scipy.linalg
from scipy.signal import lfilter

METHODS = ('adaptive', 'gradient', 'ls')
"""Estimation laws: (4.20), (4.26), (4.27)."""

MAX_MODES = 3
"""Largest supported n: the (s + lambda)^(2n) parameterisation degrades quickly beyond."""

HOLD_ORDERS = (1, 2, 3)
"""Supported Lagrange orders of the output hold; 1 is the first-order hold."""

_LFILTER_MIN_SAMPLES = 8
"""Recursions this long or longer use lfilter; shorter ones loop (bitwise the same)."""

MAX_DAMPING_RATIO = 0.99
"""An extracted pair with zeta >= this is not a vibration mode. This also rejects the
numerically split multiple real roots, e.g. of Lambda itself at Theta_hat = 0, which come
out as pairs with zeta = 1 - O(eps^(1/2n))."""

_COMPLEX_PAIR_TOLERANCE = math.sqrt(1.0 - MAX_DAMPING_RATIO ** 2)
"""A root counts as one of a mode pair if |Im p| > this times |p|, i.e. zeta < 0.99."""

_FACTOR_DAMPING_LIMIT = 2.0 * MAX_DAMPING_RATIO
"""A quadratic factor s^2 + b s + c is a mode if 0 < b < this times sqrt(c) (zeta < 0.99)."""

_UNSCALED_RANGE = tuple((2.0 ** (-100 * i), 2.0 ** (100 * i)) for i in (1, 2, 3, 4))
"""n = 2: coefficients a_i in (2^(-100 i), 2^(100 i)) are factored without rescaling s."""

_MAX_EXPONENT = 1000
"""A root size beyond 2^(+-1000) rad/s is no mode (and its squares would not be finite)."""

FloatArray = NDArray[np.float64]


# ----------------------------------------------------------------------------------------
# Parameterisation (4.4)-(4.8) and extraction (4.9)-(4.11)
# ----------------------------------------------------------------------------------------

def _check_modes(n_modes: object) -> int:
    if isinstance(n_modes, bool) or not isinstance(n_modes, (int, np.integer)) or not (
            1 <= int(n_modes) <= MAX_MODES):
        raise ValueError(f'n_modes must be an integer in 1..{MAX_MODES}, got {n_modes!r}')
    return int(n_modes)


def _check_positive(name: str, value: object) -> float:
    try:
        number = float(value)  # type: ignore[arg-type]
    except (TypeError, ValueError):
        raise ValueError(f'{name} must be a finite number > 0, got {value!r}') from None
    if not (math.isfinite(number) and number > 0.0):
        raise ValueError(f'{name} must be a finite number > 0, got {value!r}')
    return number


def parameter_count(n_modes: int) -> int:
    """Number of entries of Theta in (4.8): 2n - 1 numerator and 2n denominator terms."""
    return 4 * _check_modes(n_modes) - 1


def filter_coefficients(n_modes: int, filter_pole_rad_s: float) -> FloatArray:
    """[k_(2n-1), ..., k_0] of Lambda(s) = (s + lambda)^(2n) [1/s^(2n-i) for k_i].

    Parameters
    ----------
    n_modes : int
        Number of modes n.
    filter_pole_rad_s : float
        lambda [rad/s], > 0.
    """
    n = _check_modes(n_modes)
    pole = _check_positive('filter_pole_rad_s', filter_pole_rad_s)
    order = 2 * n
    return np.array([math.comb(order, i) * pole ** (order - i)
                     for i in range(order - 1, -1, -1)], dtype=float)


def default_tip_mode_shape_values(n_modes: int) -> FloatArray:
    """W_i(L) = 2 (-1)^i, i = 1..n: the tip row C_bar of (4.3) for mode shapes (2.107)."""
    n = _check_modes(n_modes)
    return np.array([2.0 * (-1.0) ** i for i in range(1, n + 1)])


def parameter_names(n_modes: int) -> tuple[str, ...]:
    """Channel names of Theta in (4.8) order, with units (u in V, y in m)."""
    n = _check_modes(n_modes)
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
    n = _check_modes(den.size // 2)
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
    n = _check_modes(n_modes)
    values = np.asarray(theta, dtype=float).reshape(-1)
    if values.size != 4 * n - 1:
        raise ValueError(f'theta must have {4 * n - 1} entries, got {values.size}')
    k = filter_coefficients(n, filter_pole_rad_s)
    return values[:2 * n - 1].copy(), np.concatenate([[1.0], k - values[2 * n - 1:]])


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


class _ModalExtractor:
    """(4.9)-(4.11) for many Theta at once (``__call__``) or for one (:meth:`one`).

    Both forms perform the same IEEE operations: the polynomial is rescaled by a power of
    two found from the binary exponents of its coefficients (exact), the roots come from the
    same LAPACK routine, |p| from ``np.abs`` and b_bar from one Householder routine, so step
    and batch agree to the bit. Invalid rows hold NaN. The caller sets ``np.errstate``.
    """

    def __init__(self, n_modes: int, filter_pole_rad_s: float,
                 tip_mode_shape_values: ArrayLike | None) -> None:
        n = self.n_modes = _check_modes(n_modes)
        shapes = (default_tip_mode_shape_values(n) if tip_mode_shape_values is None
                  else np.asarray(tip_mode_shape_values, dtype=float).reshape(-1))
        if shapes.shape != (n,) or not np.all(np.isfinite(shapes)) or np.any(shapes == 0.0):
            raise ValueError(f'tip_mode_shape_values must be {n} finite non-zero values')
        self.shapes = shapes
        self.shape_list = shapes.tolist()
        self.order = 2 * n
        self.k = filter_coefficients(n, filter_pole_rad_s)
        self.k_list = self.k.tolist()
        self.powers = np.arange(1, self.order + 1)
        self.power_list = self.powers.tolist()
        self.companion = np.eye(self.order, k=-1)
        self._invalid = (math.nan,) * (3 * n), False
        self._companion = self.companion.copy()      # reused by one(); LAPACK copies it

    def _exponents(self, a: FloatArray) -> NDArray[np.int_]:
        """e (K,) with 2^e in [b, 4 b), b = max_i |a_i|^(1/i) (the root size); 0 if a = 0.

        From the binary exponents f_i of a_i alone, e = max_i ceil(f_i / i), so that it is
        exact and the same in :meth:`one`. Rows must be finite.
        """
        mantissa, binary = np.frexp(a)
        ceiling = -((-binary) // self.powers)
        lowest = np.iinfo(ceiling.dtype).min
        exponent = np.where(mantissa != 0.0, ceiling, lowest).max(axis=1)
        return np.where(exponent == lowest, 0, exponent)

    def __call__(self, rows: FloatArray) -> tuple[FloatArray, NDArray[np.bool_]]:
        n, order = self.n_modes, self.order
        count = rows.shape[0]
        values = np.full((count, 3 * n), np.nan)
        a = self.k[None, :] - rows[:, order - 1:]
        # Roots in the open left half plane need positive coefficients (and finite ones).
        finite = ((a > 0.0) & (a < np.inf)).all(axis=1)
        exponent = self._exponents(np.where(finite[:, None], a, 0.0))
        finite &= np.abs(exponent) < _MAX_EXPONENT
        exponent = np.where(finite, exponent, 0)
        scale = np.ldexp(1.0, exponent)[:, None]
        scaled = np.ldexp(a[finite], -exponent[finite, None] * self.powers)  # exact
        omega = np.full((count, n), np.nan)
        real = np.full((count, n), np.nan)
        valid = np.zeros(count, dtype=bool)
        remaining = np.flatnonzero(finite)          # rows for the companion eigenvalues
        if n == 2 and remaining.size:
            # As _two_modes: the coefficients as they are where their range allows.
            given = a[finite]
            unscaled = np.ones(given.shape[0], dtype=bool)
            for column, (low, high) in enumerate(_UNSCALED_RANGE):
                unscaled &= (low < given[:, column]) & (given[:, column] < high)
            factored, modes, pairs = self._factored_modes(
                np.where(unscaled[:, None], given, scaled))
            used_scale = np.where(unscaled[:, None], 1.0, scale[remaining])[modes]
            rows_done = remaining[modes]
            omega[rows_done] = pairs[:, 0::2] * used_scale
            real[rows_done] = pairs[:, 1::2] * used_scale
            valid[rows_done] = True
            remaining, scaled = remaining[~factored], scaled[~factored]
        companion = np.repeat(self.companion[None], scaled.shape[0], axis=0)
        companion[:, 0, :] = -scaled
        roots = _eigenvalues(companion)                 # of the polynomial in s / 2^e
        magnitude = np.abs(roots)
        imag = roots.imag
        tolerance = _COMPLEX_PAIR_TOLERANCE * magnitude
        valid[remaining] = (((imag > tolerance).sum(axis=1) == n)
                            & ((imag < -tolerance).sum(axis=1) == n)
                            & (roots.real < 0.0).all(axis=1)
                            & np.isfinite(magnitude).all(axis=1))
        # Upper-half roots sorted by |p|: the modes in order of frequency (ties: lower index).
        key = np.where(imag > tolerance, magnitude, np.inf)
        pick = np.argsort(key, axis=1, kind='stable')[:, :n]
        omega[remaining] = np.take_along_axis(magnitude, pick, axis=1) * scale[remaining]
        real[remaining] = np.take_along_axis(roots.real, pick, axis=1) * scale[remaining]
        zeta = -real / omega
        columns = _design_columns([-2.0 * real[:, j] for j in range(n)],
                                  [omega[:, j] * omega[:, j] for j in range(n)],
                                  self.shape_list)
        gains = _householder_least_squares(columns, [rows[:, m] for m in range(order - 1)],
                                           np.sqrt, np.where)
        gain_array = np.stack(gains, axis=1)
        valid &= np.isfinite(gain_array).all(axis=1) & np.isfinite(zeta).all(axis=1)
        values[valid] = np.concatenate([omega, zeta, gain_array], axis=1)[valid]
        return values, valid

    @staticmethod
    def _factored_modes(scaled: FloatArray
                        ) -> tuple[NDArray[np.bool_], NDArray[np.bool_], FloatArray]:
        """n = 2, scaled coefficients (K, 4): where the quadratic factors converge (K,),
        where they are two modes (K,), and for those (omega_1, Re p_1, omega_2, Re p_2) in
        s / 2^e, sorted by omega (ties keep the factor order). The same operations as
        :meth:`_two_modes`."""
        b1, c1, b2, c2, factored = quartic_factors(*scaled.T)
        root_1, root_2 = np.sqrt(c1), np.sqrt(c2)
        limit = _FACTOR_DAMPING_LIMIT
        modes = factored & ((c1 > 0.0) & (c2 > 0.0) & (b1 > 0.0) & (b2 > 0.0)
                            & (b1 < limit * root_1) & (b2 < limit * root_2))
        first = np.stack([root_1, -0.5 * b1], axis=1)[modes]
        second = np.stack([root_2, -0.5 * b2], axis=1)[modes]
        swap = (second[:, 0] < first[:, 0])[:, None]
        return factored, modes, np.concatenate([np.where(swap, second, first),
                                                np.where(swap, first, second)], axis=1)

    def one(self, values: list[float]) -> tuple[tuple[float, ...], bool]:
        """:meth:`__call__` for a single Theta (4n - 1 floats), in Python floats where it can:
        ((omega, zeta, b_bar), valid), NaN where not valid."""
        n, order = self.n_modes, self.order
        if n == 2:
            return self._two_modes(values)
        a = [k - value for k, value in zip(self.k_list, values[order - 1:])]
        if not all(0.0 < coefficient < math.inf for coefficient in a):
            return self._invalid
        exponent = max(-((-math.frexp(coefficient)[1]) // power)
                       for power, coefficient in zip(self.power_list, a))
        if not -_MAX_EXPONENT < exponent < _MAX_EXPONENT:
            return self._invalid
        companion = self._companion
        companion[0] = [-math.ldexp(coefficient, -exponent * power)
                        for power, coefficient in zip(self.power_list, a)]
        roots = _eigenvalues(companion)
        scale = math.ldexp(1.0, exponent)
        upper = []
        lower = 0
        for root, size in zip(roots.tolist(), np.abs(roots).tolist()):
            if not (root.real < 0.0 and size < math.inf):
                return self._invalid
            bound = _COMPLEX_PAIR_TOLERANCE * size
            if root.imag > bound:
                upper.append((size * scale, root.real * scale))
            elif root.imag < -bound:
                lower += 1
        if len(upper) != n or lower != n:
            return self._invalid
        upper.sort(key=_first_item)               # by frequency; ties keep their order
        omega = [size for size, _ in upper]
        try:                                      # 0 / 0 is NaN in the batch form
            zeta = [-real / size for size, real in upper]
            columns = _design_columns([-2.0 * real for _, real in upper],
                                      [size * size for size in omega], self.shape_list)
            gains = _householder_least_squares(columns, values[:order - 1], math.sqrt,
                                               _choose)
        except ZeroDivisionError:
            return self._invalid
        if not (-math.inf < sum(gains) < math.inf or all(map(math.isfinite, gains))):
            return self._invalid
        return tuple(omega + zeta + gains), True

    @staticmethod
    def _scaled_two(a1: float, a2: float, a3: float, a4: float
                    ) -> tuple[float, float, float, float, float] | None:
        """n = 2: the coefficients of the polynomial in s / 2^e and 2^e (as :meth:`__call__`
        scales them), or None if 2^e is out of range."""
        frexp = math.frexp
        exponent = frexp(a1)[1]
        for power, coefficient in ((2, a2), (3, a3), (4, a4)):
            ceiling = -((-frexp(coefficient)[1]) // power)
            if ceiling > exponent:
                exponent = ceiling
        if not -_MAX_EXPONENT < exponent < _MAX_EXPONENT:
            return None
        ldexp = math.ldexp
        return (ldexp(a1, -exponent), ldexp(a2, -2 * exponent), ldexp(a3, -3 * exponent),
                ldexp(a4, -4 * exponent), ldexp(1.0, exponent))

    def _companion_modes(self, s1: float, s2: float, s3: float, s4: float, scale: float
                         ) -> list[tuple[float, float]] | None:
        """n = 2: [(omega, Re p)] of the two upper-half roots from the companion eigenvalues
        of the scaled polynomial, or None if they are not two modes."""
        companion = self._companion
        companion[0] = (-s1, -s2, -s3, -s4)
        roots = _eigenvalues(companion)
        upper = []
        lower = 0
        for root, size in zip(roots.tolist(), np.abs(roots).tolist()):
            if not (root.real < 0.0 and size < math.inf):
                return None
            bound = _COMPLEX_PAIR_TOLERANCE * size
            if root.imag > bound:
                upper.append((size * scale, root.real * scale))
            elif root.imag < -bound:
                lower += 1
        if len(upper) != 2 or lower != 2:
            return None
        return upper

    def _two_modes(self, values: list[float]) -> tuple[tuple[float, ...], bool]:
        """:meth:`one` for n = 2, written out: the same operations."""
        k1, k2, k3, k4 = self.k_list
        a1, a2, a3, a4 = k1 - values[3], k2 - values[4], k3 - values[5], k4 - values[6]
        inf = math.inf
        if not (0.0 < a1 < inf and 0.0 < a2 < inf and 0.0 < a3 < inf and 0.0 < a4 < inf):
            return self._invalid
        # Newton's method is homogeneous in the scale of s, so coefficients with a root size
        # within 2^(+-100) need no rescaling (which costs about a microsecond here).
        (low_1, high_1), (low_2, high_2), (low_3, high_3), (low_4, high_4) = _UNSCALED_RANGE
        if (low_1 < a1 < high_1 and low_2 < a2 < high_2 and low_3 < a3 < high_3
                and low_4 < a4 < high_4):
            factors = quartic_factors_one(a1, a2, a3, a4)
            scale = 1.0
            scaled = None
        else:
            scaled = self._scaled_two(a1, a2, a3, a4)
            if scaled is None:
                return self._invalid
            factors = quartic_factors_one(*scaled[:4])
            scale = scaled[4]
        if factors is not None:
            # The roots are those of the factors: two modes, or no valid Theta_hat.
            b1, c1, b2, c2 = factors
            if not (c1 > 0.0 and c2 > 0.0 and b1 > 0.0 and b2 > 0.0):
                return self._invalid
            root_1, root_2 = math.sqrt(c1), math.sqrt(c2)
            limit = _FACTOR_DAMPING_LIMIT
            if not (b1 < limit * root_1 and b2 < limit * root_2):
                return self._invalid
            if root_2 < root_1:             # by frequency; ties keep the factor order
                root_1, b1, root_2, b2 = root_2, b2, root_1, b1
            omega_1, real_1 = root_1 * scale, (-0.5 * b1) * scale
            omega_2, real_2 = root_2 * scale, (-0.5 * b2) * scale
        else:
            if scaled is None:
                scaled = self._scaled_two(a1, a2, a3, a4)
                assert scaled is not None           # the root size is within 2^(+-101)
            upper = self._companion_modes(*scaled)
            if upper is None:
                return self._invalid
            (omega_1, real_1), (omega_2, real_2) = upper
            if omega_2 < omega_1:
                omega_1, real_1, omega_2, real_2 = omega_2, real_2, omega_1, real_1
        shape_1, shape_2 = self.shape_list
        try:
            zeta_1, zeta_2 = -real_1 / omega_1, -real_2 / omega_2
            gain_1, gain_2 = _householder_two(
                [shape_1 * 1.0, shape_1 * (-2.0 * real_2), shape_1 * (omega_2 * omega_2)],
                [shape_2 * 1.0, shape_2 * (-2.0 * real_1), shape_2 * (omega_1 * omega_1)],
                values[:3], math.sqrt, _choose)
        except ZeroDivisionError:
            return self._invalid
        if not (-math.inf < gain_1 + gain_2 < math.inf
                or (math.isfinite(gain_1) and math.isfinite(gain_2))):
            return self._invalid
        return (omega_1, omega_2, zeta_1, zeta_2, gain_1, gain_2), True


def _first_item(pair: tuple[float, float]) -> float:
    return pair[0]


def _choose(test: bool, yes: float, no: float) -> float:
    """np.where for one float."""
    return yes if test else no


def _design_columns(linear: list, constant: list, shapes: list[float]) -> list[list]:
    """Columns of (4.10): W_i(L) times prod_(j != i) (s^2 + linear_j s + constant_j).

    Entries are floats or arrays of the same shape; the operations are the same for both.
    """
    n = len(shapes)
    if n == 2:
        return [[shapes[0] * 1.0, shapes[0] * linear[1], shapes[0] * constant[1]],
                [shapes[1] * 1.0, shapes[1] * linear[0], shapes[1] * constant[0]]]
    columns = []
    for i in range(n):
        product: list = [1.0]
        for j in range(n):
            if j == i:
                continue
            grown = product + [0.0, 0.0]
            for m in range(len(product) - 1, -1, -1):
                grown[m + 1] = grown[m + 1] + linear[j] * product[m]
                grown[m + 2] = grown[m + 2] + constant[j] * product[m]
            product = grown
        columns.append([shapes[i] * coefficient for coefficient in product])
    return columns


def _householder_least_squares(columns: list[list], right: list, sqrt: Callable,
                               choose: Callable) -> list:
    """Least-squares (Moore-Penrose) solution of a small full-rank system by Householder QR.

    ``columns`` are the n columns (m >= n entries each) and ``right`` the m right-hand
    sides; entries are floats, or arrays to solve many systems at once, with ``sqrt`` and
    ``choose(test, yes, no)`` to match. The columns are scaled to unit norm first, which
    leaves the solution unchanged and removes the column-size part of the condition number
    (about 40 of 6e4 for (4.10)). A rank-deficient system gives non-finite entries (floats:
    ZeroDivisionError). Each reflection sets its own column's diagonal to the exact
    -sign(a_jj) ||a_j|| and leaves the entries below unused, as LAPACK's dlarfg does.
    """
    if len(columns) == 2 and len(right) == 3:
        return _householder_two(columns[0], columns[1], right, sqrt, choose)
    norms = []
    a = []
    for column in columns:
        total = column[0] * column[0]
        for value in column[1:]:
            total = total + value * value
        norm = sqrt(total)
        norms.append(norm)
        a.append([value / norm for value in column])
    b = list(right)
    n = len(a)
    for j in range(n):
        reflected = a[j]
        head = reflected[j]
        tail = reflected[j + 1:]
        total = head * head
        for value in tail:
            total = total + value * value
        alpha = choose(head >= 0.0, -sqrt(total), sqrt(total))
        v0 = head - alpha
        vv = v0 * v0
        for value in tail:
            vv = vv + value * value
        reflected[j] = alpha
        for column in a[j + 1:] + [b]:
            dot = v0 * column[j]
            for i, value in enumerate(tail, j + 1):
                dot = dot + value * column[i]
            projection = 2.0 * dot / vv
            column[j] = column[j] - projection * v0
            for i, value in enumerate(tail, j + 1):
                column[i] = column[i] - projection * value
    solution: list = [0.0] * n
    for i in range(n - 1, -1, -1):
        value = b[i]
        for j in range(i + 1, n):
            value = value - a[j][i] * solution[j]
        solution[i] = value / a[i][i]
    return [value / norm for value, norm in zip(solution, norms)]


def _householder_two(first: list, second: list, right: list, sqrt: Callable,
                     choose: Callable) -> list:
    """:func:`_householder_least_squares` for two columns of three entries, written out."""
    norm_1 = sqrt(first[0] * first[0] + first[1] * first[1] + first[2] * first[2])
    norm_2 = sqrt(second[0] * second[0] + second[1] * second[1] + second[2] * second[2])
    a0, a1, a2 = first[0] / norm_1, first[1] / norm_1, first[2] / norm_1
    c0, c1, c2 = second[0] / norm_2, second[1] / norm_2, second[2] / norm_2
    b0, b1, b2 = right
    alpha = sqrt(a0 * a0 + a1 * a1 + a2 * a2)
    alpha = choose(a0 >= 0.0, -alpha, alpha)
    v0 = a0 - alpha
    vv = v0 * v0 + a1 * a1 + a2 * a2
    projection = 2.0 * (v0 * c0 + a1 * c1 + a2 * c2) / vv
    c0, c1, c2 = c0 - projection * v0, c1 - projection * a1, c2 - projection * a2
    projection = 2.0 * (v0 * b0 + a1 * b1 + a2 * b2) / vv
    b0, b1, b2 = b0 - projection * v0, b1 - projection * a1, b2 - projection * a2
    beta = sqrt(c1 * c1 + c2 * c2)
    beta = choose(c1 >= 0.0, -beta, beta)
    w0 = c1 - beta
    projection = 2.0 * (w0 * b1 + c2 * b2) / (w0 * w0 + c2 * c2)
    second_gain = (b1 - projection * w0) / beta
    first_gain = (b0 - c0 * second_gain) / alpha
    return [first_gain / norm_1, second_gain / norm_2]


# Quadratic factors of the n = 2 denominator. The companion eigenvalues cost about 4 us a
# polynomial (LAPACK's dgeev, in step and batch alike); Newton's method on the factors
# s^4 + a1 s^3 + a2 s^2 + a3 s + a4 = (s^2 + b1 s + c1)(s^2 + b2 s + c2) costs a fraction of
# that in floats and vectorises exactly. It starts from the factors of the even part
# (s^4 + a2 s^2 + a4, the undamped modes) and stops at factors whose product has every
# coefficient within _FACTOR_BACKWARD_ERROR of the given one, relative to the terms that
# make it up: the factors are then those of a polynomial that differs from the given one by
# a few rounding errors of its coefficients, the accuracy of a backward stable root finder.
# Where it does not get there (close or multiple modes, real roots) the caller falls back to
# the companion eigenvalues.

_FACTOR_BACKWARD_ERROR = 32.0 * np.finfo(float).eps
"""Accepted residual of each coefficient equation, relative to the sum of its terms."""

_FACTOR_ITERATIONS = 8
"""Newton updates (7) and residual tests after them (7) before the fallback: the start is
updated at once, as it is never within rounding of the factors of a damped mode."""


def _factor_residuals(a1: Any, a2: Any, a3: Any, a4: Any, b1: Any, c1: Any, b2: Any,
                      c2: Any) -> tuple[Any, Any, Any, Any, Any]:
    """Residuals (f1, f2, f3, f4) of the coefficient equations of the factors, and whether
    all are within :data:`_FACTOR_BACKWARD_ERROR` (floats, or arrays elementwise)."""
    f1 = b1 + b2 - a1
    product = b1 * b2
    f2 = c1 + c2 + product - a2
    first, second = b1 * c2, b2 * c1
    f3 = first + second - a3
    constant = c1 * c2
    f4 = constant - a4
    bound = _FACTOR_BACKWARD_ERROR
    small = ((abs(f1) <= bound * (abs(b1) + abs(b2) + abs(a1)))
             & (abs(f2) <= bound * (abs(c1) + abs(c2) + abs(product) + abs(a2)))
             & (abs(f3) <= bound * (abs(first) + abs(second) + abs(a3)))
             & (abs(f4) <= bound * (abs(constant) + abs(a4))))
    return f1, f2, f3, f4, small


def _factor_update(b1: Any, c1: Any, b2: Any, c2: Any, f1: Any, f2: Any, f3: Any, f4: Any
                   ) -> tuple[Any, Any, Any, Any]:
    """One Newton update of the factors from their residuals (floats, or arrays elementwise,
    the same operations). The Jacobian of the four equations, reduced by the first
    (b1 + b2 = a1), is the 3 x 3 system solved here by Cramer's rule; its determinant
    (:func:`_factor_determinant`) is the resultant of the two factors, zero only for a
    common root. Floats: ZeroDivisionError for a zero determinant."""
    r2 = b1 * f1 - f2
    r3 = c1 * f1 - f3
    r4 = -f4
    d = b2 - b1
    g = c2 - c1
    e = b2 * c1 - b1 * c2
    det = d * e + g * g
    step_b1 = (r2 * e + r3 * g - r4 * d) / det
    step_c1 = (d * (r3 * c1 - b1 * r4) + g * (r4 - r2 * c1)) / det
    step_c2 = (d * (b2 * r4 - r3 * c2) + g * (r2 * c2 - r4)) / det
    return b1 + step_b1, c1 + step_c1, b2 + (-f1 - step_b1), c2 + step_c2


def _factor_determinant(b1: Any, c1: Any, b2: Any, c2: Any) -> Any:
    """The determinant of :func:`_factor_update`, with its operations."""
    d = b2 - b1
    g = c2 - c1
    return d * (b2 * c1 - b1 * c2) + g * g


def _factor_start(a1: Any, a2: Any, a3: Any, a4: Any, root: Any) -> tuple[Any, Any, Any, Any]:
    """Factors (b1, c1, b2, c2) for given c1 + c2 and c1 c2 = a4, root = sqrt((c1 + c2)^2 -
    4 a4) > 0 (c1 < c2, the larger found without cancellation), b1 and b2 from the odd
    coefficients (a1 = b1 + b2, a3 = b1 c2 + b2 c1) for those c. Called with c1 + c2 = a2
    (the undamped modes of the even part s^4 + a2 s^2 + a4), then once with c1 + c2 =
    a2 - b1 b2, which leaves an error of about 1e-8 for lightly damped modes; floats:
    ZeroDivisionError for c1 = c2."""
    c2 = 0.5 * (a2 + root)
    c1 = a4 / c2
    b1 = (a3 - a1 * c1) / (c2 - c1)
    return b1, c1, a1 - b1, c2


def quartic_factors_one(a1: float, a2: float, a3: float, a4: float
                        ) -> tuple[float, float, float, float] | None:
    """(b1, c1, b2, c2) with s^4 + a1 s^3 + a2 s^2 + a3 s + a4 = (s^2 + b1 s + c1)
    (s^2 + b2 s + c2) to a backward error of :data:`_FACTOR_BACKWARD_ERROR`, by Newton's
    method in floats; None where it does not get there.

    Meant for positive coefficients of size about one (the caller scales s by a power of
    two). :func:`_factor_start` and :func:`_factor_residuals` written out (the residual
    test short-circuits here) and :func:`_factor_update` called, the functions
    :func:`quartic_factors` calls for arrays: the same operations, so the same bits.
    """
    discriminant = a2 * a2 - 4.0 * a4
    if not discriminant > 0.0:
        return None
    sqrt = math.sqrt
    try:
        c2 = 0.5 * (a2 + sqrt(discriminant))
        c1 = a4 / c2
        b1 = (a3 - a1 * c1) / (c2 - c1)
        b2 = a1 - b1
        total = a2 - b1 * b2
        discriminant = total * total - 4.0 * a4
        if not discriminant > 0.0:
            return None
        c2 = 0.5 * (total + sqrt(discriminant))
        c1 = a4 / c2
        b1 = (a3 - a1 * c1) / (c2 - c1)
        b2 = a1 - b1
        bound = _FACTOR_BACKWARD_ERROR
        last = _FACTOR_ITERATIONS - 1
        for iteration in range(_FACTOR_ITERATIONS):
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
                return b1, c1, b2, c2
            if iteration == last:
                break
            b1, c1, b2, c2 = _factor_update(b1, c1, b2, c2, f1, f2, f3, f4)
    except ZeroDivisionError:
        pass
    return None


def quartic_factors(a1: FloatArray, a2: FloatArray, a3: FloatArray, a4: FloatArray
                    ) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray,
                               NDArray[np.bool_]]:
    """:func:`quartic_factors_one` for arrays (K,): (b1, c1, b2, c2, converged), the same
    operations row by row (a row stops where the float version returns). The caller sets
    np.errstate."""
    count = a1.shape[0]
    out = [np.full(count, np.nan) for _ in range(4)]
    converged = np.zeros(count, dtype=bool)
    rows = np.arange(count)
    coefficients = (a1, a2, a3, a4)
    total = a2
    factors: list[FloatArray] = []
    for _ in range(2):                  # the start of the float version, twice
        discriminant = total * total - 4.0 * coefficients[3]
        keep = discriminant > 0.0
        rows, total, discriminant = rows[keep], total[keep], discriminant[keep]
        coefficients = tuple(values[keep] for values in coefficients)
        factors = list(_factor_start(coefficients[0], total, coefficients[2], coefficients[3],
                                     np.sqrt(discriminant)))
        # Where the float version divides by zero.
        _, c1, _, c2 = factors
        keep = (c2 != 0.0) & (c2 - c1 != 0.0)
        rows = rows[keep]
        coefficients = tuple(values[keep] for values in coefficients)
        factors = [values[keep] for values in factors]
        total = coefficients[1] - factors[0] * factors[2]
    # The float version stops at a small residual and at a zero determinant
    # (ZeroDivisionError).
    for iteration in range(_FACTOR_ITERATIONS):
        if not rows.size:
            break
        *residuals, small = _factor_residuals(*coefficients, *factors)
        if not iteration:
            small[:] = False            # the start is always updated once
        if small.any():
            finished = rows[small]
            for target, values in zip(out, factors):
                target[finished] = values[small]
            converged[finished] = True
        keep = ~small
        if iteration < _FACTOR_ITERATIONS - 1:
            keep &= _factor_determinant(*factors) != 0.0
        rows = rows[keep]
        coefficients = tuple(values[keep] for values in coefficients)
        factors = [values[keep] for values in factors]
        residuals = [values[keep] for values in residuals]
        if iteration < _FACTOR_ITERATIONS - 1:
            factors = list(_factor_update(*factors, *residuals))
    return out[0], out[1], out[2], out[3], converged


def extract_modal_parameters(theta: ArrayLike, n_modes: int, filter_pole_rad_s: float = 100.0,
                             tip_mode_shape_values: ArrayLike | None = None) -> ModalEstimate:
    """omega_i, zeta_i, b_bar_i of Theta, (4.9)-(4.11) generalised to n modes.

    The roots p of s^(2n) + a_(2n-1) s^(2n-1) + ... + a_0 must form n complex pairs with
    Re p < 0 and zeta < :data:`MAX_DAMPING_RATIO`; omega_i = |p_i| and zeta_i = -Re p_i /
    |p_i|, sorted by omega. b_bar is the Moore-Penrose (least-squares) solution of
    N(s) = sum_i W_i(L) b_bar_i prod_(j != i) (s^2 + 2 zeta_j omega_j s + omega_j^2), which is
    (4.10)-(4.11) for n = 2. That system is ill-conditioned: condition number 6e4 for the
    (4.25) modes (3e3 with unit columns), 8e9 for the three modes of (2.116), where rounding
    alone limits b_bar to about 1e-7.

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
    extractor = _ModalExtractor(n_modes, filter_pole_rad_s, tip_mode_shape_values)
    n = extractor.n_modes
    values = np.asarray(theta, dtype=float)
    if values.shape[-1:] != (4 * n - 1,):
        raise ValueError(f'theta must end in a dimension of {4 * n - 1}, got {values.shape}')
    lead = values.shape[:-1]
    with np.errstate(all='ignore'):
        modal, valid = extractor(values.reshape(-1, 4 * n - 1))
    return ModalEstimate(
        natural_frequency=modal[:, :n].reshape(lead + (n,)),
        damping_ratio=modal[:, n:2 * n].reshape(lead + (n,)),
        input_gain=modal[:, 2 * n:].reshape(lead + (n,)), valid=valid.reshape(lead))


# ----------------------------------------------------------------------------------------
# Numerical helpers. Batch and step call the same LAPACK helpers (per-matrix, so a stack of
# one gives the bits of a stack of many) and the same elementwise operations in the same
# order, so batch equals repeated step bit for bit. The caller sets np.errstate.
# ----------------------------------------------------------------------------------------

def _recursion(decay: float, increments: FloatArray, initial: FloatArray) -> FloatArray:
    """x_k = decay x_(k-1) + increments_k along axis 0, from x_(-1) = initial.

    lfilter's direct form computes increments_k + decay x_(k-1) with the same two roundings
    as the loop, so both branches give identical bits.
    """
    count = increments.shape[0]
    if count >= _LFILTER_MIN_SAMPLES:
        out, _ = lfilter([1.0], [1.0, -decay], increments, axis=0,
                         zi=(decay * initial)[None, ...])
        return np.asarray(out, dtype=float)
    out = np.empty_like(increments)
    state = initial
    for index in range(count):
        state = decay * state + increments[index]
        out[index] = state
    return out


def _held_recursion(decay: float, increments: FloatArray, initial: FloatArray,
                    hold: NDArray[np.bool_]) -> FloatArray:
    """:func:`_recursion`, except that x_k = x_(k-1) wherever ``hold`` is set."""
    if not hold.any():
        return _recursion(decay, increments, initial)
    count = increments.shape[0]
    out = np.empty_like(increments)
    state = initial
    start = 0
    edges = np.flatnonzero(np.diff(hold.astype(np.int8))) + 1
    for stop in list(edges) + [count]:
        if hold[start]:
            out[start:stop] = state
        else:
            out[start:stop] = _recursion(decay, increments[start:stop], state)
            state = out[stop - 1]
        start = stop
    return out


def _symmetric_lookup(size: int) -> tuple[NDArray[np.intp], NDArray[np.intp], NDArray[np.intp]]:
    """(rows, cols) of the upper triangle and the (size, size) map from entries to them."""
    rows, cols = np.triu_indices(size)
    lookup = np.empty((size, size), dtype=np.intp)
    lookup[rows, cols] = np.arange(rows.size)
    lookup[cols, rows] = np.arange(rows.size)
    return rows, cols, lookup


# LAPACK on 7 x 7 matrices, where the wrappers cost more than the arithmetic. The companion
# eigenvalues come from numpy.linalg's gufunc, called directly (np.linalg adds about 5 us
# of checks per call); under the caller's np.errstate(all='ignore') a matrix LAPACK rejects
# gives NaN. Each member of a stack gets the bits it would get alone, so the step (one
# matrix) and batch (a stack) agree exactly. Without the private module (a future numpy)
# the public function is used, member by member. The symmetric routines are scipy's LAPACK
# wrappers (public), called per matrix by step and batch alike.
try:
    from numpy.linalg import _umath_linalg
except ImportError:  # pragma: no cover
    _umath_linalg = None

# np.errstate(all='ignore') costs 1-3 us per step; the context variable it sets is set
# directly with a prepared value when numpy has it (numpy >= 2).
try:
    from numpy._core._ufunc_config import _extobj_contextvar, _make_extobj
    _QUIET_FLOATS = _make_extobj(all='ignore')
except (ImportError, AttributeError, TypeError):  # pragma: no cover
    _extobj_contextvar = None

_dsygv = scipy.linalg.lapack.dsygv
_dposv = scipy.linalg.lapack.dposv
_dgesv = scipy.linalg.lapack.dgesv


def _member_by_member(function: Callable, matrices: FloatArray, dtype: type) -> NDArray:
    """``function`` on each matrix of a stack (..., p, p) -> (..., p); rejected: NaN."""
    lead = matrices.shape[:-2]
    out = np.full(matrices.shape[:-1], np.nan, dtype=dtype)
    for index in np.ndindex(lead):
        try:
            out[index] = function(matrices[index])
        except np.linalg.LinAlgError:
            pass
    return out


def _eigenvalues(matrices: FloatArray) -> NDArray[np.complex128]:
    """Eigenvalues (..., p) of general (..., p, p), always complex."""
    if _umath_linalg is not None:
        return _umath_linalg.eigvals(matrices)
    return _member_by_member(np.linalg.eigvals, matrices, complex)


# Graded symmetric positive definite matrices (P, E, H^-1 + Gamma dt P, Gamma2^-1) are
# factored as they are. Cholesky has no pivoting, and every operation of the factorisation
# and of the triangular solves commutes with a diagonal scaling by powers of two, so a solve
# gives the bits of the Jacobi-scaled system D^-1 A D^-1 with D = diag(A)^1/2 rounded to
# powers of two, and the accuracy follows the condition of the scaled matrix.

def _level(matrix: FloatArray) -> float:
    """lambda_min of one symmetric positive semi-definite, strongly graded matrix (p, p).

    1 / lambda_max(P^-1), from the pencil (I, P): LAPACK's dsygv factors P = L L^T and
    takes the eigenvalues of L^-1 L^-T, which are those of P^-1. The accuracy follows the
    condition of the Jacobi-scaled P (1.8e5 for Table 4.1), not that of P (1e14), where
    eigvalsh(P) guarantees only eps ||P|| (3 % of lambda_min(P) there). 0 where P is not
    positive definite to working precision.
    """
    eigenvalues, _, info = _dsygv(_IDENTITIES[matrix.shape[0]], matrix, 1, 'N', 'L')
    if info:
        return 0.0
    largest = eigenvalues.item(-1)
    value = 1.0 / largest if largest > 0.0 else 0.0
    return value if math.isfinite(value) else 0.0


_IDENTITIES = {size: np.eye(size) for size in (3, 7, 11)}


def _spd_solve(matrix: FloatArray, right: FloatArray) -> FloatArray | None:
    """A^-1 b (p,) for symmetric positive definite A (lower triangle used), or None."""
    _, solution, info = _dposv(matrix, right, 1)            # lower triangle
    return None if info else solution


def _spd_solve_consuming(matrix: FloatArray, right: FloatArray) -> FloatArray | None:
    """:func:`_spd_solve` for an exactly symmetric C-ordered ``matrix`` and a contiguous
    ``right`` that are not needed afterwards: LAPACK factors and solves in their storage
    (``matrix.T`` is the Fortran array of the same matrix, whose lower triangle holds the
    same numbers), which saves the wrapper's copies; the bits are those of
    :func:`_spd_solve`."""
    _, solution, info = _dposv(matrix.T, right, 1, overwrite_a=1, overwrite_b=1)
    return None if info else solution


def _scaled_solve(matrix: FloatArray, right: FloatArray) -> FloatArray | None:
    """A^-1 b (p,) for a general graded A, by LU with partial pivoting after Jacobi scaling:
    A = D^-1 S D^-1, D = diag(A)^-1/2, x = D S^-1 D b. None if A is singular or its diagonal
    is not positive."""
    diagonal = np.diagonal(matrix)
    if not (diagonal > 0.0).all():
        return None
    scale = 1.0 / np.sqrt(diagonal)
    _, _, solution, info = _dgesv(matrix * (scale[:, None] * scale[None, :]), scale * right)
    return None if info else scale * solution


def _lambda_min(matrices: FloatArray, singular: NDArray[np.bool_]) -> FloatArray:
    """:func:`_level` of each matrix (K, p, p); 0 where marked ``singular`` (known to be rank
    deficient, such as P_k for k < p after a reset). The loop is :func:`_level` written out."""
    largest = np.zeros(matrices.shape[0])
    rows = np.flatnonzero(~singular)
    if rows.size:
        dsygv = _dsygv
        identity = _IDENTITIES[matrices.shape[1]]
        tops = []
        contiguous = rows[-1] - rows[0] + 1 == rows.size       # singular ones lead
        for matrix in (matrices[rows[0]:rows[-1] + 1] if contiguous else matrices[rows]):
            eigenvalues, _, info = dsygv(identity, matrix, 1, 'N', 'L')
            tops.append(0.0 if info else eigenvalues.item(-1))
        largest[rows] = tops
    with np.errstate(divide='ignore', over='ignore'):
        out = np.where(largest > 0.0, 1.0 / largest, 0.0)
    out[~np.isfinite(out)] = 0.0
    return out


def _gradient_factor(x: float) -> float:
    """(1 - e^-x) / x, 1 at x = 0: the exact gradient step is dt times this, x = rho dt."""
    return -math.expm1(-x) / x if x > 1e-8 else 1.0 - 0.5 * x


# ----------------------------------------------------------------------------------------
# The filtered regressor (4.7)-(4.8)
# ----------------------------------------------------------------------------------------

def _chain_discretisation(order: int, pole: float, dt: float,
                          hold_order: int) -> tuple[FloatArray, FloatArray]:
    """Exact discretisation of z' = lambda (S - I) z + lambda e_1 v, S the down-shift.

    Returns Phi (order, order) = e^(A dt) and G (order, hold_order + 1): over one step with
    v(t_(k-1) + sigma dt) = sum_p c_p sigma^p / p!, z_k = Phi z_(k-1) + G c.
    """
    h = pole * dt
    phi = np.zeros((order, order))
    for lag in range(order):
        value = math.exp(-h) * h ** lag / math.factorial(lag)
        phi[np.arange(lag, order), np.arange(order - lag)] = value
    size = order + hold_order + 1
    generator = np.zeros((size, size))
    generator[:order, :order] = h * (np.eye(order, k=-1) - np.eye(order))
    generator[0, order] = h
    for power in range(hold_order):
        generator[order + power, order + power + 1] = 1.0
    return phi, scipy.linalg.expm(generator)[:order, order:]


def _hold_weights(responses: FloatArray, hold_order: int, max_order: int) -> FloatArray:
    """Weights (order, max_order + 1) of y_k, y_(k-1), ... for a Lagrange hold of hold_order.

    Samples y_(k-j) sit at sigma = 1 - j; [t_(k-1), t_k] is sigma in [0, 1].
    """
    nodes = 1.0 - np.arange(hold_order + 1, dtype=float)
    factorials = np.array([math.factorial(p) for p in range(hold_order + 1)], dtype=float)
    basis = nodes[:, None] ** np.arange(hold_order + 1)[None, :] / factorials[None, :]
    weights = np.zeros((responses.shape[0], max_order + 1))
    weights[:, :hold_order + 1] = responses[:, :hold_order + 1] @ np.linalg.inv(basis)
    return weights


class IORegressor:
    """The filtered regressor Psi of (4.8) from sampled y and zero-order-hold u.

    Parameters
    ----------
    n_modes : int
        Number of modes n (1..3); Psi has 4n - 1 entries.
    sample_period_s : float
        dt [s], > 0.
    filter_pole_rad_s : float
        lambda of Lambda(s) = (s + lambda)^(2n) [rad/s], > 0.
    output_hold_order : int
        Order of the Lagrange interpolation of y between samples (1 = first-order hold);
        see the module docstring.

    Attributes
    ----------
    channel_names : tuple of str
        ``psi_u_s{i}`` = s^i/Lambda u [V s^(2n-i)] for i = 2n-2..0, then ``psi_y_s{i}`` =
        s^i/Lambda y [m s^(2n-i)] for i = 2n-1..0, as Psi in (4.8).
    filter_coefficients : ndarray
        [k_(2n-1), ..., k_0] of Lambda(s).
    rejected_updates : int
        Samples refused because y or u was not finite, or the filters would overflow;
        such a sample changes nothing and is not counted as a sample.
    sample_index : int
        Index k of the next sample.
    """

    def __init__(self, n_modes: int, sample_period_s: float, filter_pole_rad_s: float = 100.0,
                 output_hold_order: int = 3) -> None:
        self.n_modes = _check_modes(n_modes)
        self.sample_period_s = _check_positive('sample_period_s', sample_period_s)
        self.filter_pole_rad_s = _check_positive('filter_pole_rad_s', filter_pole_rad_s)
        if isinstance(output_hold_order, bool) or output_hold_order not in HOLD_ORDERS:
            raise ValueError(
                f'output_hold_order must be one of {HOLD_ORDERS}, got {output_hold_order!r}')
        self.output_hold_order = int(output_hold_order)
        n = self.n_modes
        order = 2 * n
        self.parameter_count = 4 * n - 1
        self.channel_names: tuple[str, ...] = tuple(
            f'psi_u_s{i}' for i in range(order - 2, -1, -1)) + tuple(
            f'psi_y_s{i}' for i in range(order - 1, -1, -1))
        self.filter_coefficients = filter_coefficients(n, self.filter_pole_rad_s)
        phi, responses = _chain_discretisation(
            order, self.filter_pole_rad_s, self.sample_period_s, self.output_hold_order)
        self._decay = float(phi[0, 0])
        self._coupling = [[float(phi[j, m]) for m in range(j)] for j in range(order)]
        self._input_weights = responses[:, 0].copy()        # ZOH u
        self._hold_table = np.stack(
            [np.zeros((order, self.output_hold_order + 1))]
            + [_hold_weights(responses, o, self.output_hold_order)
               for o in range(1, self.output_hold_order + 1)])
        # Psi_i = lambda^(i-2n) sum_m C(i, m) (-1)^(i-m) z_(2n-m), in (4.8) order.
        pole = self.filter_pole_rad_s
        terms: list[tuple[int, list[tuple[int, float]]]] = []
        for chain, top in ((0, order - 2), (1, order - 1)):
            for i in range(top, -1, -1):
                terms.append((chain, [
                    (order - 1 - m, math.comb(i, m) * (-1.0) ** (i - m) * pole ** (i - order))
                    for m in range(i, -1, -1)]))
        self._psi_terms = terms
        self._propagators = [self._straight_line(weights)
                             for weights in self._hold_table.tolist()]
        self.rejected_updates = 0
        self.reset()

    def reset(self) -> None:
        """Zero filters and history; the next sample is k = 0."""
        order = 2 * self.n_modes
        self._state = [[0.0] * order, [0.0] * order]        # u chain, y chain
        self._lags = [0.0] * self.output_hold_order          # y_(k-1), ..., y_(k-m)
        self._psi = np.zeros(self.parameter_count)
        self.sample_index = 0

    @property
    def regressor(self) -> FloatArray:
        """Psi at the last accepted sample (zeros before k = 1)."""
        return self._psi.copy()

    def _regressors(self, chain: FloatArray) -> FloatArray:
        """Psi (N, 4n - 1) from chain states (N, 2, 2n)."""
        out = np.empty((chain.shape[0], self.parameter_count))
        for column, (which, terms) in enumerate(self._psi_terms):
            index, coefficient = terms[0]
            value = coefficient * chain[:, which, index]
            for index, coefficient in terms[1:]:
                value = value + coefficient * chain[:, which, index]
            out[:, column] = value
        return out

    def _propagate(self, y: FloatArray, u: FloatArray) -> tuple[FloatArray, FloatArray]:
        """Chain states (N, 2, 2n) and Psi (N, p) for finite samples with index >= 1."""
        count = y.size
        hold = self.output_hold_order
        state = np.array(self._state)
        padded = np.concatenate([self._lags[::-1], y])      # y_k at padded[hold + k]
        orders = np.minimum(self.sample_index + np.arange(count), hold)
        weights = self._hold_table[orders]                    # (N, 2n, hold + 1)
        drive_y = weights[:, :, 0] * padded[hold:, None]
        for lag in range(1, hold + 1):
            drive_y = drive_y + weights[:, :, lag] * padded[hold - lag:hold - lag + count, None]
        drive_u = self._input_weights[None, :] * u[:, None]
        chain = np.empty((count, 2, 2 * self.n_modes))
        for j in range(2 * self.n_modes):
            drive = np.stack([drive_u[:, j], drive_y[:, j]], axis=1)
            if j:
                inner = None
                for m, coupling in enumerate(self._coupling[j]):
                    previous = np.concatenate([state[None, :, m], chain[:-1, :, m]])
                    term = coupling * previous
                    inner = term if inner is None else inner + term
                drive = inner + drive
            chain[:, :, j] = _recursion(self._decay, drive, state[:, j])
        return chain, self._regressors(chain)

    def _straight_line(self, weights: list[list[float]]) -> Callable:
        """:meth:`_propagate` for one sample, as straight-line Python for one hold order.

        The generated function performs exactly the floating-point operations of
        :meth:`_propagate` in the same order, with the coefficients as literals (``repr``
        of a float reads back to the same float): three times faster than a loop over the
        coefficient tables. ``f(y, u, lags, u_chain, y_chain)`` returns
        ``([u_chain, y_chain], Psi)``, all lists of floats.
        """
        order = 2 * self.n_modes
        hold = self.output_hold_order

        def number(value: float) -> str:
            return f'({float(value)!r})'

        decay = number(self._decay)
        lines = ['def propagate(y, u, lags, a, b):',
                 f'    {", ".join(f"l{i}" for i in range(1, hold + 1))}, = lags',
                 f'    {", ".join(f"a{j}" for j in range(order))}, = a',
                 f'    {", ".join(f"b{j}" for j in range(order))}, = b']
        for j in range(order):
            drive_y = f'{number(weights[j][0])} * y'
            for lag in range(1, hold + 1):
                drive_y = f'({drive_y}) + {number(weights[j][lag])} * l{lag}'
            drive_u = f'{number(self._input_weights[j])} * u'
            if j:
                inner_u = inner_y = ''
                for m, coupling in enumerate(self._coupling[j]):
                    inner_u = (f'({inner_u}) + ' if m else '') + f'{number(coupling)} * a{m}'
                    inner_y = (f'({inner_y}) + ' if m else '') + f'{number(coupling)} * b{m}'
                drive_u = f'({inner_u}) + ({drive_u})'
                drive_y = f'({inner_y}) + ({drive_y})'
            lines.append(f'    u{j} = {decay} * a{j} + ({drive_u})')
            lines.append(f'    v{j} = {decay} * b{j} + ({drive_y})')
        psi = []
        for which, terms in self._psi_terms:
            chain = 'uv'[which]
            value = ''
            for m, (index, coefficient) in enumerate(terms):
                value = (f'({value}) + ' if m else '') + f'{number(coefficient)} * {chain}{index}'
            psi.append(value)
        lines.append(f'    return [[{", ".join(f"u{j}" for j in range(order))}], '
                     f'[{", ".join(f"v{j}" for j in range(order))}]], [{", ".join(psi)}]')
        namespace: dict[str, Any] = {}
        exec('\n'.join(lines), namespace)     # generated from float literals only
        return namespace['propagate']

    def __getstate__(self) -> dict[str, Any]:
        state = self.__dict__.copy()
        del state['_propagators']                # generated code: rebuilt when unpickled
        return state

    def __setstate__(self, state: dict[str, Any]) -> None:
        self.__dict__.update(state)
        self._propagators = [self._straight_line(weights)
                             for weights in self._hold_table.tolist()]

    def _propagate_one(self, y: float, u: float) -> tuple[list[list[float]], list[float]]:
        """:meth:`_propagate` for one sample in Python floats, with the same operations.

        Returns the chain state [u chain, y chain] and Psi as lists.
        """
        propagate = self._propagators[min(self.sample_index, self.output_hold_order)]
        return propagate(y, u, self._lags, *self._state)

    def _commit(self, y: FloatArray, chain: FloatArray, psi: FloatArray) -> None:
        """Accept the samples y of a propagation, with their last chain state and Psi."""
        if y.size == 0:
            return
        hold = self.output_hold_order
        self._lags = np.concatenate([self._lags[::-1], y])[-hold:][::-1].tolist()
        self._state = chain[-1].tolist()
        self._psi = psi[-1].copy()
        self.sample_index += y.size

    def _commit_one(self, y: float, state: list[list[float]], psi: FloatArray) -> None:
        """Accept one sample of :meth:`_propagate_one`; ``psi`` is kept, not copied."""
        lags = self._lags
        lags.insert(0, y)
        lags.pop()
        self._state = state
        self._psi = psi
        self.sample_index += 1

    def _first(self, y: float) -> None:
        """Sample k = 0: nothing is advanced, y_0 enters the history."""
        self._lags.insert(0, y)
        self._lags.pop()
        self.sample_index = 1

    def step(self, y: float, u: float) -> FloatArray:
        """Psi_k (4n - 1,) for y_k [m] and the voltage u [V] held over [t_(k-1), t_k)."""
        y, u = float(y), float(u)
        if not (math.isfinite(y) and math.isfinite(u)):
            self.rejected_updates += 1
            return self._psi.copy()
        if self.sample_index == 0:
            self._first(y)
            return self._psi.copy()
        state, values = self._propagate_one(y, u)
        if not (_all_finite_floats(values) and _all_finite_floats(state[0])
                and _all_finite_floats(state[1])):
            self.rejected_updates += 1
            return self._psi.copy()
        psi = np.array(values)
        self._commit_one(y, state, psi)
        return psi.copy()

    def batch(self, y: ArrayLike, u: ArrayLike) -> FloatArray:
        """Psi (N, 4n - 1) for samples y (N,) [m] and u (N,) [V]; equal to repeated step."""
        ys, us = _pair(y, u)
        out = np.empty((ys.size, self.parameter_count))
        start = 0
        while start < ys.size:
            if not (math.isfinite(ys[start]) and math.isfinite(us[start])):
                self.rejected_updates += 1
                out[start] = self._psi
                start += 1
                continue
            if self.sample_index == 0:
                self._first(float(ys[start]))
                out[start] = self._psi
                start += 1
                continue
            stop = _finite_run_end(ys, us, start)
            with np.errstate(all='ignore'):
                chain, psi = self._propagate(ys[start:stop], us[start:stop])
            bad = ~(np.isfinite(psi).all(axis=1) & np.isfinite(chain).all(axis=(1, 2)))
            accepted = int(np.argmax(bad)) if bad.any() else stop - start
            self._commit(ys[start:start + accepted], chain[:accepted], psi[:accepted])
            out[start:start + accepted] = psi[:accepted]
            start += accepted
            if start < stop:
                self.rejected_updates += 1
                out[start] = self._psi
                start += 1
        return out


def _all_finite_floats(values: list[float]) -> bool:
    """Whether every float is finite: one sum, and the exact test only if it is not."""
    total = sum(values)
    if -math.inf < total < math.inf:
        return True
    return all(math.isfinite(value) for value in values)


def _pair(y: ArrayLike, u: ArrayLike) -> tuple[FloatArray, FloatArray]:
    """y and u as float arrays of the same length N."""
    ys = np.asarray(y, dtype=float).reshape(-1)
    us = np.asarray(u, dtype=float).reshape(-1)
    if ys.shape != us.shape:
        raise ValueError(f'y and u must have the same length, got {ys.size} and {us.size}')
    return ys, us


def _finite_run_end(ys: FloatArray, us: FloatArray, start: int) -> int:
    """End of the run of finite (y, u) samples that begins at ``start``."""
    finite = np.isfinite(ys[start:]) & np.isfinite(us[start:])
    return start + (int(np.argmin(finite)) if not np.all(finite) else finite.size)


# ----------------------------------------------------------------------------------------
# Gains and settings
# ----------------------------------------------------------------------------------------

def _positive_vector(name: str, values: object, allow_scalar: bool = False
                     ) -> tuple[float, ...]:
    if allow_scalar and isinstance(values, (int, float, np.floating, np.integer)) and not (
            isinstance(values, bool)):
        items: tuple[float, ...] = (float(values),)
    else:
        try:
            items = tuple(float(v) for v in values)  # type: ignore[union-attr]
        except (TypeError, ValueError):
            raise ValueError(f'{name} must be a sequence of finite numbers > 0, '
                             f'got {values!r}') from None
    if not items or not all(math.isfinite(v) and v > 0.0 for v in items):
        raise ValueError(f'{name} must hold finite numbers > 0, got {values!r}')
    return items


def _all_finite(values: object) -> bool:
    """Whether ``values`` is a sequence of finite numbers."""
    try:
        return all(math.isfinite(float(v)) for v in values)  # type: ignore[union-attr]
    except (TypeError, ValueError):
        return False


@dataclass(frozen=True)
class AdaptiveGains:
    """Gains of the adaptive law (4.12)-(4.20).

    Attributes
    ----------
    adaptation_gain : float or tuple of float
        Gamma of (4.20) [1/s]: a scalar or one value per parameter (diagonal), > 0.
    initial_gain : tuple of float
        diag H(0) of (4.16), one value per parameter, > 0 [inverse units of P: mixed].
    gain_forgetting_rate_per_s : float
        gamma of (4.16) [1/s], >= 0.
    """

    adaptation_gain: float | tuple[float, ...]
    initial_gain: tuple[float, ...]
    gain_forgetting_rate_per_s: float

    def __post_init__(self) -> None:
        _positive_vector('adaptation_gain', self.adaptation_gain, allow_scalar=True)
        _positive_vector('initial_gain', self.initial_gain)
        rate = self.gain_forgetting_rate_per_s
        if not (isinstance(rate, (int, float)) and math.isfinite(rate) and rate >= 0.0):
            raise ValueError(f'gain_forgetting_rate_per_s must be finite and >= 0, got {rate!r}')


@dataclass(frozen=True)
class GradientGains:
    """Gain of the gradient law (4.26).

    Attributes
    ----------
    adaptation_gain : tuple of float
        diag Gamma1, one value per parameter, > 0 [Theta_i / (m s Psi_i): mixed units].
    """

    adaptation_gain: tuple[float, ...]

    def __post_init__(self) -> None:
        _positive_vector('adaptation_gain', self.adaptation_gain)


@dataclass(frozen=True)
class LeastSquaresGains:
    """Initial covariance of the least-squares law (4.27).

    Attributes
    ----------
    initial_covariance : tuple of float
        diag Gamma2(0), one value per parameter, > 0 [mixed units].
    """

    initial_covariance: tuple[float, ...]

    def __post_init__(self) -> None:
        _positive_vector('initial_covariance', self.initial_covariance)


MethodGains = AdaptiveGains | GradientGains | LeastSquaresGains

_GAIN_TYPES: dict[str, type] = {
    'adaptive': AdaptiveGains, 'gradient': GradientGains, 'ls': LeastSquaresGains}


def thesis_gains(method: str, n_modes: int) -> MethodGains:
    """The thesis's gains: Section 4.4.1 (Table 4.1) for n = 2, Section 4.4.2 for n = 1.

    Raises
    ------
    ValueError
        For a method or number of modes the thesis gives no gains for (gradient and least
        squares with n = 1; n = 3).
    """
    if method not in METHODS:
        raise ValueError(f'method must be one of {list(METHODS)}, got {method!r}')
    n = _check_modes(n_modes)
    if n == 2 and method == 'adaptive':
        return AdaptiveGains(adaptation_gain=80.0,
                             initial_gain=tuple(1e22 * v for v in (1, 1, 10, 10, 10, 10, 10)),
                             gain_forgetting_rate_per_s=0.1)
    if n == 2 and method == 'gradient':
        return GradientGains(adaptation_gain=(2e11, 2e15, 6e19, 3e12, 2e17, 7e18, 4e23))
    if n == 2 and method == 'ls':
        return LeastSquaresGains(
            initial_covariance=tuple(1e23 * v for v in (1, 1, 1, 10, 10, 10, 10)))
    if n == 1 and method == 'adaptive':
        return AdaptiveGains(adaptation_gain=(10.0, 10.0, 100.0),
                             initial_gain=(1e21, 1e21, 1e23), gain_forgetting_rate_per_s=0.1)
    raise ValueError(f'the thesis gives no {method} gains for n_modes = {n}; pass gains')


@dataclass(frozen=True)
class EstimatorSettings:
    """Settings shared by the three laws.

    Attributes
    ----------
    forgetting_rate_per_s : float
        l of (4.12) [1/s], >= 0: the memory of P and Q (adaptive law and PE monitor).
    initial_parameters : tuple of float or None
        Theta_hat(0) in (4.8) order; None: zeros (the thesis does not give it).
    output_hold_order : int
        Lagrange order of the output interpolation, one of :data:`HOLD_ORDERS`.
    freeze_threshold : float
        Adaptation is frozen while the excitation level is below this [units of P], >= 0;
        0 never freezes.
    monitor_forgetting_rate_per_s : float or None
        None: the excitation level is lambda_min(P) (Lemma 4.1). Otherwise the forgetting
        rate [1/s], > 0, of a separate monitor matrix E' = -l_m E + Psi Psi^T.
    tip_mode_shape_values : tuple of float or None
        W_i(L) of C_bar (4.3) for the b_bar extraction; None: 2 (-1)^i.
    modal_every_n_samples : int
        N >= 1: the extraction (4.9)-(4.11) runs at the samples k = N, 2N, ... counted from
        the last reset, and in between omega, zeta, b_bar and ``modal_valid`` repeat those
        of the last extraction. 1 (the default) extracts at every sample. The extraction
        is about a quarter of the cost of a step; Theta_hat, the excitation level and the
        freezing are not affected.
    """

    forgetting_rate_per_s: float = 0.01
    initial_parameters: tuple[float, ...] | None = None
    output_hold_order: int = 3
    freeze_threshold: float = 0.0
    monitor_forgetting_rate_per_s: float | None = None
    tip_mode_shape_values: tuple[float, ...] | None = None
    modal_every_n_samples: int = 1

    def __post_init__(self) -> None:
        rate = self.forgetting_rate_per_s
        if not (isinstance(rate, (int, float)) and math.isfinite(rate) and rate >= 0.0):
            raise ValueError(f'forgetting_rate_per_s must be finite and >= 0, got {rate!r}')
        if self.initial_parameters is not None and not _all_finite(self.initial_parameters):
            raise ValueError(
                f'initial_parameters must be finite numbers, got {self.initial_parameters!r}')
        if isinstance(self.output_hold_order, bool) or (
                self.output_hold_order not in HOLD_ORDERS):
            raise ValueError(f'output_hold_order must be one of {HOLD_ORDERS}, '
                             f'got {self.output_hold_order!r}')
        threshold = self.freeze_threshold
        if not (isinstance(threshold, (int, float)) and math.isfinite(threshold)
                and threshold >= 0.0):
            raise ValueError(f'freeze_threshold must be finite and >= 0, got {threshold!r}')
        monitor = self.monitor_forgetting_rate_per_s
        if monitor is not None and not (isinstance(monitor, (int, float))
                                        and math.isfinite(monitor) and monitor > 0.0):
            raise ValueError(
                f'monitor_forgetting_rate_per_s must be None or finite and > 0, got {monitor!r}')
        shapes = self.tip_mode_shape_values
        if shapes is not None and not (_all_finite(shapes) and all(float(v) != 0.0
                                                                   for v in shapes)):
            raise ValueError(
                f'tip_mode_shape_values must be finite and non-zero, got {shapes!r}')
        every = self.modal_every_n_samples
        if isinstance(every, bool) or not isinstance(every, (int, np.integer)) or every < 1:
            raise ValueError(f'modal_every_n_samples must be an integer >= 1, got {every!r}')


# ----------------------------------------------------------------------------------------
# The estimator
# ----------------------------------------------------------------------------------------

class MultiModeEstimator:
    """Online estimate of Theta of (4.8) and of omega_i, zeta_i, b_bar_i, Ch. 4.

    Parameters
    ----------
    n_modes : int
        Number of modes n, 1..3.
    sample_period_s : float
        dt [s], > 0.
    filter_pole_rad_s : float
        lambda of Lambda(s) = (s + lambda)^(2n) [rad/s], > 0; 100 in Section 4.4.1.
    method : str
        ``'adaptive'`` (4.20), ``'gradient'`` (4.26) or ``'ls'`` (4.27).
    gains : AdaptiveGains, GradientGains or LeastSquaresGains, optional
        Of the type that matches ``method``; None: :func:`thesis_gains`.
    settings : EstimatorSettings
        l, Theta_hat(0), output hold, freezing policy, W_i(L), extraction schedule.

    Attributes
    ----------
    channel_names : tuple of str
        Theta_hat in (4.8) order (:func:`parameter_names`), then ``omega{i}_rad_per_s``,
        ``zeta{i}``, ``b_bar{i}_m_per_s2_V`` for i = 1..n, then ``lambda_min_P``
        (lambda_min(P) of (4.12), units of P), ``excitation_level`` (the monitored
        lambda_min, equal to lambda_min_P unless a separate monitor rate is set),
        ``modal_valid`` (1 or 0) and ``adaptation_frozen`` (1 or 0).
    modal_valid : bool
        Whether the last extraction succeeded; if not, the modal channels repeat the last
        valid values (zeros before the first).
    frozen : bool
        Whether adaptation was frozen at the last sample.
    lambda_min_p : float
        lambda_min(P) after the last accepted sample.
    excitation_level : float
        The monitored lambda_min after the last accepted sample.
    rejected_updates : int
        Samples refused (non-finite y or u, or filters that would overflow: nothing changes,
        the sample is dropped) plus parameter updates refused (a non-finite Theta_hat, or a
        law's system LAPACK cannot solve: the previous Theta_hat is kept). Not cleared by
        :meth:`reset`.
    """

    def __init__(self, n_modes: int, sample_period_s: float, filter_pole_rad_s: float = 100.0,
                 method: str = 'adaptive', gains: MethodGains | None = None,
                 settings: EstimatorSettings = EstimatorSettings()) -> None:
        n = _check_modes(n_modes)
        if method not in METHODS:
            raise ValueError(f'method must be one of {list(METHODS)}, got {method!r}')
        if not isinstance(settings, EstimatorSettings):
            raise ValueError(
                f'settings must be an EstimatorSettings, got {type(settings).__name__}')
        self.n_modes = n
        self.method = method
        self.settings = settings
        self.regressor = IORegressor(n, sample_period_s, filter_pole_rad_s,
                                     settings.output_hold_order)
        self.sample_period_s = self.regressor.sample_period_s
        self.filter_pole_rad_s = self.regressor.filter_pole_rad_s
        p = self.parameter_count = 4 * n - 1
        if gains is None:
            gains = thesis_gains(method, n)
        expected = _GAIN_TYPES[method]
        if not isinstance(gains, expected):
            raise ValueError(f'gains must be a {expected.__name__} for method {method!r}, '
                             f'got {type(gains).__name__}')
        self.gains = gains
        dt = self.sample_period_s
        self._initial_inverse = np.zeros(p)
        if isinstance(gains, AdaptiveGains):
            gamma = _positive_vector('gains.adaptation_gain', gains.adaptation_gain,
                                     allow_scalar=True)
            if len(gamma) not in (1, p):
                raise ValueError(
                    f'gains.adaptation_gain needs 1 or {p} entries, got {len(gamma)}')
            self._inverse_adaptation = 1.0 / np.broadcast_to(np.array(gamma), (p,)).copy()
            self._initial_inverse = 1.0 / self._vector('gains.initial_gain',
                                                       gains.initial_gain)
            self._gain_decay = math.exp(-gains.gain_forgetting_rate_per_s * dt)
        elif isinstance(gains, GradientGains):
            self._gradient_gain = self._vector('gains.adaptation_gain', gains.adaptation_gain)
            self._gradient_list = self._gradient_gain.tolist()
        else:
            self._initial_inverse = 1.0 / self._vector('gains.initial_covariance',
                                                       gains.initial_covariance)
        if settings.initial_parameters is None:
            self._initial_parameters = np.zeros(p)
        else:
            self._initial_parameters = np.array(settings.initial_parameters, dtype=float)
            if self._initial_parameters.shape != (p,):
                raise ValueError(f'settings.initial_parameters needs {p} entries, '
                                 f'got {self._initial_parameters.size}')
        shapes = settings.tip_mode_shape_values
        if shapes is not None and len(shapes) != n:
            raise ValueError(
                f'settings.tip_mode_shape_values needs {n} entries, got {len(shapes)}')
        self._extractor = _ModalExtractor(n, self.filter_pole_rad_s, shapes)
        self._forget = math.exp(-settings.forgetting_rate_per_s * dt)
        monitor = settings.monitor_forgetting_rate_per_s
        self._monitor_decay = None if monitor is None else math.exp(-monitor * dt)
        self._half_dt = 0.5 * dt
        self._rows, self._cols, self._lookup = _symmetric_lookup(p)
        # The memories, stacked as (p + 1) x p arrays, a matrix over a vector, so that one
        # expression advances them all: [P; Q^T], then [E; -] with a monitor, then
        # [H^-1; -] (adaptive) or [Gamma2^-1; (Gamma2^-1 Theta_hat)^T] (ls); '-' is unused.
        decays = [self._forget]
        if self._monitor_decay is not None:
            decays.append(self._monitor_decay)
        self._level_count = len(decays)
        self._memory: int | None = None
        # Gamma scalar: the law is solved as (H^-1 + Gamma dt P) Theta_k = H^-1 Theta_(k-1)
        # + Gamma dt Q, symmetric positive definite (Cholesky). Otherwise (H^-1 Gamma^-1 +
        # dt P) is not symmetric (LU after Jacobi scaling).
        self._adaptation: float | FloatArray = 0.0
        self._symmetric_law = True
        if method != 'gradient':
            self._memory = len(decays)
            decays.append(self._gain_decay if method == 'adaptive' else 1.0)
        if method == 'adaptive':
            inverse_gamma = self._inverse_adaptation
            self._symmetric_law = bool(np.all(inverse_gamma == inverse_gamma[0]))
            self._adaptation = gamma[0] * dt if self._symmetric_law else inverse_gamma
        self._decays = np.array(decays)[:, None, None]
        self._ones = np.ones(len(decays) * (p + 1) * p)
        self._unused_rows = list(range(1, self._level_count)) + (
            [self._memory] if method == 'adaptive' else [])
        self._law = {'adaptive': self._adaptive_law, 'gradient': self._gradient_law,
                     'ls': self._ls_law}[method]
        self._modal_every = int(settings.modal_every_n_samples)
        self._freeze_threshold = float(settings.freeze_threshold)
        self.channel_names: tuple[str, ...] = (
            parameter_names(n)
            + tuple(f'omega{i}_rad_per_s' for i in range(1, n + 1))
            + tuple(f'zeta{i}' for i in range(1, n + 1))
            + tuple(f'b_bar{i}_m_per_s2_V' for i in range(1, n + 1))
            + ('lambda_min_P', 'excitation_level', 'modal_valid', 'adaptation_frozen'))
        self.rejected_updates = 0
        self._shared: SharedPasses | None = None
        self._set_parameters(self._initial_parameters.copy())
        self._modal: tuple[float, ...] = (0.0,) * (3 * n)
        self.modal_valid = False
        self.reset()

    def _vector(self, name: str, values: tuple[float, ...]) -> FloatArray:
        items = np.array(_positive_vector(name, values))
        if items.shape != (self.parameter_count,):
            raise ValueError(f'{name} needs {self.parameter_count} entries, got {items.size}')
        return items

    # -- state ---------------------------------------------------------------------------

    def reset(self, keep_parameters: bool = False) -> None:
        """Restart at k = 0: zero filters, P = Q = 0, H^-1 = H(0)^-1, Gamma2^-1 = Gamma2(0)^-1.

        Parameters
        ----------
        keep_parameters : bool
            Keep Theta_hat and the last valid modal values instead of restoring Theta_hat(0);
            the least-squares prior is then centred on the kept Theta_hat.
        """
        p = self.parameter_count
        self.regressor.reset()
        if not keep_parameters:
            self._set_parameters(self._initial_parameters.copy())
            self._modal = (0.0,) * (3 * self.n_modes)
            self.modal_valid = False
        self._outer = np.zeros((p + 1, p))      # [Psi Psi^T; y Psi^T] at the last sample
        self._stack = np.zeros((self._decays.shape[0], p + 1, p))
        if self._memory is not None:
            memory = self._stack[self._memory]
            memory[np.arange(p), np.arange(p)] = self._initial_inverse
            if self.method == 'ls':
                memory[p] = self._initial_inverse * self._theta   # Gamma2^-1 Theta_hat
        self.lambda_min_p = 0.0
        self.excitation_level = 0.0
        self.frozen = bool(0.0 < self.settings.freeze_threshold)
        with np.errstate(all='ignore'):
            modal, valid = self._extractor(self._theta[None, :])
        if valid[0]:
            self._modal = tuple(modal[0].tolist())
            self.modal_valid = True
        # (Theta_hat, modal values, valid) of the last extraction in step(); a held
        # Theta_hat (frozen, refused update) is not extracted again.
        self._extracted: tuple[FloatArray, tuple[float, ...], bool] | None = None

    def _set_parameters(self, theta: FloatArray) -> None:
        """Theta_hat, kept as an array and as floats."""
        self._theta = theta
        self._theta_list = theta.tolist()

    @property
    def sample_index(self) -> int:
        """Index k of the next sample."""
        return self.regressor.sample_index

    @property
    def parameters(self) -> FloatArray:
        """Theta_hat (4n - 1,) in (4.8) order."""
        return self._theta.copy()

    @property
    def auxiliary_matrices(self) -> tuple[FloatArray, FloatArray]:
        """(P, Q) of (4.12) after the last accepted sample."""
        p = self.parameter_count
        return self._stack[0, :p].copy(), self._stack[0, p].copy()

    @property
    def inverse_gain(self) -> FloatArray | None:
        """H^-1 of (4.18) (adaptive), Gamma2^-1 of (4.27) (ls), None (gradient)."""
        if self._memory is None:
            return None
        return self._stack[self._memory, :self.parameter_count].copy()

    @property
    def output(self) -> FloatArray:
        """The last published vector (see :attr:`channel_names`)."""
        return self._published()

    def _published(self) -> FloatArray:
        """The published vector of the current state (a new array)."""
        return np.array(self._published_list())

    def _published_list(self) -> list[float]:
        """:meth:`_published` as a list of floats."""
        return [*self._theta_list, *self._modal, self.lambda_min_p, self.excitation_level,
                float(self.modal_valid), float(self.frozen)]

    # -- shared pieces -------------------------------------------------------------------

    def _assemble(self, theta: FloatArray, modal: FloatArray, lambda_p: FloatArray,
                  level: FloatArray, valid: NDArray[np.bool_],
                  frozen: NDArray[np.bool_]) -> FloatArray:
        return np.concatenate([theta, modal, lambda_p[:, None], level[:, None],
                               valid[:, None].astype(float), frozen[:, None].astype(float)],
                              axis=1)

    def _levels(self, p_tri: FloatArray, monitor: FloatArray | None,
                indices: NDArray[np.intp]) -> tuple[FloatArray, FloatArray]:
        """lambda_min(P) and the monitored level at samples of these indices."""
        singular = indices < self.parameter_count     # P_k sums k rank-one terms
        lambda_p = _lambda_min(p_tri[:, self._lookup], singular)
        if monitor is None:
            return lambda_p, lambda_p
        return lambda_p, _lambda_min(monitor[:, self._lookup], singular)

    def _adaptive_system(self, inverse: FloatArray, p_full: FloatArray, q_vec: FloatArray
                         ) -> tuple[FloatArray, FloatArray, FloatArray]:
        """Backward Euler of (4.20) with H, P, Q at t_k: (system, left, step_q) such that
        system Theta_k = left Theta_(k-1) + step_q.

        For a scalar Gamma that is (H^-1 + Gamma dt P, H^-1, Gamma dt Q), otherwise
        (H^-1 Gamma^-1 + dt P, H^-1 Gamma^-1, dt Q). Any leading dimensions.
        """
        if self._symmetric_law:
            step = self._adaptation
            return inverse + step * p_full, inverse, step * q_vec
        dt = self.sample_period_s
        weighted = inverse * self._adaptation
        return weighted + dt * p_full, weighted, dt * q_vec

    def _adaptive_update(self, system: FloatArray, left: FloatArray, step_q: FloatArray,
                         theta: FloatArray) -> FloatArray | None:
        """Theta_k of one sample from :meth:`_adaptive_system`; None if it cannot be solved."""
        right = left.dot(theta) + step_q
        if self._symmetric_law:
            return _spd_solve(system, right)
        return _scaled_solve(system, right)

    def _first(self, y: float) -> list[float]:
        """Sample k = 0: nothing advances."""
        self.regressor._first(y)
        return self._published_list()

    # -- one sample ----------------------------------------------------------------------

    def _adaptive_law(self, stack: FloatArray, theta: FloatArray, psi: FloatArray,
                      values: list[float], y: float) -> FloatArray | None:
        """Theta_k of (4.20) from the advanced memories (see :meth:`_adaptive_system`)."""
        p = self.parameter_count
        memory = stack[self._memory, :p]                            # H^-1
        if self._symmetric_law:
            step_pq = self._adaptation * stack[0]                   # Gamma dt [P; Q^T]
            return _spd_solve_consuming(memory + step_pq[:p], memory.dot(theta) + step_pq[p])
        weighted = memory * self._adaptation                        # H^-1 Gamma^-1
        step_pq = self.sample_period_s * stack[0]                   # dt [P; Q^T]
        return self._adaptive_update(weighted + step_pq[:p], weighted, step_pq[p], theta)

    def _gradient_law(self, stack: FloatArray, theta: FloatArray, psi: FloatArray,
                      values: list[float], y: float) -> FloatArray | None:
        """(4.26) over one step with Psi and y held, exactly (``values`` starts with Psi).

        Theta_k = Theta_(k-1) + Gamma1 Psi (1 - e^(-rho dt)) / rho e_k, rho = Psi^T Gamma1
        Psi, e_k = y_k - Psi^T Theta_(k-1), in floats.
        """
        stiffness = 0.0
        for gain, value in zip(self._gradient_list, values):
            stiffness = stiffness + gain * value * value
        dt = self.sample_period_s
        factor = _gradient_factor(stiffness * dt) * dt
        direction = self._gradient_gain * psi * factor
        return theta + direction * (y - psi.dot(theta))

    def _ls_law(self, stack: FloatArray, theta: FloatArray, psi: FloatArray,
                values: list[float], y: float) -> FloatArray | None:
        """The exact (4.27): Theta_k = (Gamma2^-1)^-1 (Gamma2^-1 Theta_hat)."""
        memory = stack[self._memory]
        return _spd_solve(memory[:self.parameter_count], memory[self.parameter_count])

    def _advance_one(self, y: float, u: float) -> list[float] | None:
        """One finite sample of index >= 1, with the operations of :meth:`_advance`.

        Returns the published vector as a list, or None if the sample is refused (nothing
        changed).
        """
        regressor = self.regressor
        index = regressor.sample_index
        chain, values = regressor._propagate_one(y, u)
        p = self.parameter_count
        values.append(y)
        augmented = np.array(values)                  # [Psi, y]
        psi = augmented[:p]
        outer = augmented[:, None] * psi              # [Psi Psi^T; y Psi^T]
        decays = self._decays
        increment = decays * self._outer              # decay (outer_prev) + outer, times dt/2
        increment += outer
        increment *= self._half_dt
        stack = decays * self._stack
        stack += increment
        levels, memory = self._level_count, self._memory
        # One sum tests everything (P is finite only if Psi is, and Psi only if all of the
        # chain is, but for the first u section); only if it is not finite are the parts
        # that must be finite (not the unused rows, nor a memory that freezing will hold)
        # examined. (The sum as a dot product with ones, the cheapest reduction here: a NaN
        # or Inf makes it non-finite, and a sum that merely overflows only costs the checks.)
        careful = not math.isfinite(chain[0][0] + stack.reshape(-1).dot(self._ones))
        if careful:
            if not (_all_finite_floats(chain[0]) and _all_finite_floats(chain[1])
                    and np.isfinite(stack[0]).all()
                    and np.isfinite(stack[:levels, :p]).all()):
                return None
            for row in self._unused_rows:
                unused = stack[row, p]
                unused[~np.isfinite(unused)] = 0.0
        # The level decides the freeze before the held memories are advanced.
        lambda_p = level = 0.0
        if index >= p:
            lambda_p = level = _level(stack[0, :p])
            if levels > 1:
                level = _level(stack[1, :p])
        frozen = level < self._freeze_threshold
        if memory is not None:
            if frozen:
                stack[memory] = self._stack[memory]
            elif careful and not np.isfinite(
                    stack[memory, :p] if self.method == 'adaptive' else stack[memory]).all():
                return None
        theta, theta_list = self._theta, self._theta_list
        if not frozen:
            candidate = self._law(stack, theta, psi, values, y)
            candidate_list = None if candidate is None else candidate.tolist()
            if candidate_list is not None and _all_finite_floats(candidate_list):
                theta, theta_list = candidate, candidate_list
            else:
                self.rejected_updates += 1
        if index % self._modal_every == 0:
            extracted = self._extracted
            if extracted is not None and extracted[0] is theta:
                _, modal, valid = extracted
            else:
                modal, valid = self._extractor.one(theta_list)
                self._extracted = (theta, modal, valid)
            if valid:
                self._modal = modal
            self.modal_valid = valid
        regressor._commit_one(y, chain, psi)
        self._outer = outer
        self._stack = stack
        self._theta, self._theta_list = theta, theta_list
        self.frozen = frozen
        self.lambda_min_p = lambda_p
        self.excitation_level = level
        return [*theta_list, *self._modal, lambda_p, level, float(self.modal_valid),
                float(frozen)]

    # -- many samples --------------------------------------------------------------------

    def _regression_pass(self, ys: FloatArray, us: FloatArray) -> tuple[Any, ...]:
        """The part of :meth:`_advance` that does not depend on the law: the filters, Psi,
        P, Q, the monitor and the levels over finite samples of index >= 1 (in order: chain,
        psi, outer, cross, outer_prev, cross_prev, p_tri, q_vec, monitor, lambda_p, level,
        finite)."""
        count = ys.size
        p = self.parameter_count
        rows, cols = self._rows, self._cols
        half, forget = self._half_dt, self._forget
        state = self._stack
        chain, psi = self.regressor._propagate(ys, us)
        outer = psi[:, rows] * psi[:, cols]
        cross = psi * ys[:, None]
        outer_prev = np.concatenate([self._outer[rows, cols][None], outer[:-1]])
        cross_prev = np.concatenate([self._outer[None, p], cross[:-1]])
        p_tri = _recursion(forget, half * (forget * outer_prev + outer), state[0][rows, cols])
        q_vec = _recursion(forget, half * (forget * cross_prev + cross), state[0, p])
        monitor = None
        if self._monitor_decay is not None:
            decay = self._monitor_decay
            monitor = _recursion(decay, half * (decay * outer_prev + outer),
                                 state[1][rows, cols])
        indices = self.sample_index + np.arange(count)
        lambda_p, level = self._levels(p_tri, monitor, indices)
        finite = (np.isfinite(psi).all(axis=1) & np.isfinite(chain).all(axis=(1, 2))
                  & np.isfinite(p_tri).all(axis=1) & np.isfinite(q_vec).all(axis=1))
        if monitor is not None:
            finite &= np.isfinite(monitor).all(axis=1)
        return (chain, psi, outer, cross, outer_prev, cross_prev, p_tri, q_vec, monitor,
                lambda_p, level, finite)

    def _shared_key(self, ys: FloatArray, us: FloatArray) -> bytes:
        """Everything :meth:`_regression_pass` depends on: settings, state and samples."""
        regressor = self.regressor
        settings = repr((self.n_modes, self.sample_period_s, self.filter_pole_rad_s,
                         regressor.output_hold_order, self._forget, self._monitor_decay,
                         regressor.sample_index, regressor._state, regressor._lags))
        layers = self._stack[:self._level_count]
        return b''.join((settings.encode(), self._outer.tobytes(), layers.tobytes(),
                         ys.tobytes(), us.tobytes()))

    def _advance(self, ys: FloatArray, us: FloatArray) -> tuple[FloatArray, int]:
        """Process finite samples of index >= 1. Returns (outputs, accepted count).

        Stops before the first sample whose filters or matrices would not be finite.
        """
        count = ys.size
        p = self.parameter_count
        rows, cols = self._rows, self._cols
        half = self._half_dt
        state, memory = self._stack, self._memory
        if self._shared is None:
            passed = self._regression_pass(ys, us)
        else:
            passed = self._shared.get(self._shared_key(ys, us),
                                      lambda: self._regression_pass(ys, us))
        (chain, psi, outer, cross, outer_prev, cross_prev, p_tri, q_vec, monitor,
         lambda_p, level, finite) = passed
        indices = self.sample_index + np.arange(count)
        frozen = level < self.settings.freeze_threshold
        inverse = ls_vector = None
        if self.method == 'adaptive':
            decay = self._gain_decay
            inverse = _held_recursion(decay, half * (decay * outer_prev + outer),
                                      state[memory][rows, cols], frozen)
        elif self.method == 'ls':
            inverse = _held_recursion(1.0, half * (outer_prev + outer),
                                      state[memory][rows, cols], frozen)
            ls_vector = _held_recursion(1.0, half * (cross_prev + cross), state[memory, p],
                                        frozen)
        for item in (inverse, ls_vector):
            if item is not None:
                finite = finite & np.isfinite(item).all(axis=1)
        accepted = int(np.argmin(finite)) if not finite.all() else count
        if accepted == 0:
            return np.empty((0, len(self.channel_names))), 0
        if accepted < count:
            cut = slice(0, accepted)
            ys, psi, chain, frozen = ys[cut], psi[cut], chain[cut], frozen[cut]
            outer, cross, p_tri, q_vec = outer[cut], cross[cut], p_tri[cut], q_vec[cut]
            lambda_p, level, indices = lambda_p[cut], level[cut], indices[cut]
            monitor = None if monitor is None else monitor[cut]
            inverse = None if inverse is None else inverse[cut]
            ls_vector = None if ls_vector is None else ls_vector[cut]
        theta = self._parameter_sequence(ys, psi, p_tri, q_vec, frozen, inverse, ls_vector)
        carried, valid = self._modal_sequence(theta, indices)
        outputs = self._assemble(theta, carried, lambda_p, level, valid, frozen)
        self.regressor._commit(ys, chain, psi)
        self._outer = np.append(psi[-1], ys[-1])[:, None] * psi[-1]
        stack = np.zeros_like(state)
        stack[0, :p] = p_tri[-1][self._lookup]
        stack[0, p] = q_vec[-1]
        if monitor is not None:
            stack[1, :p] = monitor[-1][self._lookup]
        if inverse is not None:
            stack[memory, :p] = inverse[-1][self._lookup]
        if ls_vector is not None:
            stack[memory, p] = ls_vector[-1]
        self._stack = stack
        self._set_parameters(theta[-1].copy())
        self._modal = tuple(carried[-1].tolist())
        self.modal_valid = bool(valid[-1])
        self.frozen = bool(frozen[-1])
        self.lambda_min_p = float(lambda_p[-1])
        self.excitation_level = float(level[-1])
        return outputs, accepted

    def _modal_sequence(self, theta: FloatArray, indices: NDArray[np.intp]
                        ) -> tuple[FloatArray, NDArray[np.bool_]]:
        """The published modal values and ``modal_valid`` (N, 3n), (N,) for Theta_hat (N, p).

        The extraction runs at the scheduled samples; invalid extractions, and samples in
        between, repeat the last valid values (zeros before the first).
        """
        count = theta.shape[0]
        positions = np.arange(count)
        scheduled = np.flatnonzero(indices % self._modal_every == 0)
        modal = np.full((count, 3 * self.n_modes), np.nan)
        valid = np.zeros(count, dtype=bool)
        if scheduled.size:
            modal[scheduled], valid[scheduled] = self._extractor(theta[scheduled])
        extracted = np.zeros(count, dtype=bool)
        extracted[scheduled] = True
        last_extraction = np.maximum.accumulate(np.where(extracted, positions, -1))
        published = np.where(last_extraction >= 0, valid[np.maximum(last_extraction, 0)],
                             self.modal_valid)
        last = np.maximum.accumulate(np.where(valid, positions, -1))
        carried = np.where((last >= 0)[:, None], modal[np.maximum(last, 0)],
                           np.array(self._modal)[None])
        return carried, published

    def _parameter_sequence(self, ys: FloatArray, psi: FloatArray, p_tri: FloatArray,
                            q_vec: FloatArray, frozen: NDArray[np.bool_],
                            inverse: FloatArray | None,
                            ls_vector: FloatArray | None) -> FloatArray:
        """Theta_hat at every sample (N, p); refused updates keep the previous value.

        Each update is the step's, on the same matrices (so the same bits): the loops below
        are :meth:`_gradient_law`, :meth:`_adaptive_law` and :meth:`_ls_law` written out
        over the samples that are not frozen (those hold Theta_hat).
        """
        active = np.flatnonzero(~frozen)
        current = self._theta
        updates: list[FloatArray] = []        # Theta_hat after each active sample
        refused = 0
        inf = math.inf
        if self.method == 'gradient':
            gain = self._gradient_gain
            stiffness = np.zeros(psi.shape[0])
            for i in range(psi.shape[1]):
                stiffness = stiffness + gain[i] * psi[:, i] * psi[:, i]
            dt = self.sample_period_s
            factor = np.array([_gradient_factor(x) for x in (stiffness * dt).tolist()]) * dt
            direction = gain[None, :] * psi * factor[:, None]
            for y, towards, regressor in zip(ys[active].tolist(), direction[active],
                                             psi[active]):
                candidate = current + towards * (y - regressor.dot(current))
                values = candidate.tolist()
                total = sum(values)
                if -inf < total < inf or all(map(math.isfinite, values)):
                    current = candidate
                else:
                    refused += 1
                updates.append(current)
        elif self.method == 'adaptive' and self._symmetric_law:
            assert inverse is not None
            left = inverse[active][:, self._lookup]
            step = self._adaptation
            system = left + step * p_tri[active][:, self._lookup]
            step_q = step * q_vec[active]
            dposv = _dposv
            for matrix, memory, drive in zip(system, left, step_q):
                # _spd_solve_consuming: the rows of ``system`` are used once.
                _, candidate, info = dposv(matrix.T, memory.dot(current) + drive, 1,
                                           overwrite_a=1, overwrite_b=1)
                values = candidate.tolist()
                total = sum(values)
                if not info and (-inf < total < inf or all(map(math.isfinite, values))):
                    current = candidate
                else:
                    refused += 1
                updates.append(current)
        elif self.method == 'adaptive':
            assert inverse is not None
            system, left, step_q = self._adaptive_system(
                inverse[active][:, self._lookup], p_tri[active][:, self._lookup],
                q_vec[active])
            for matrix, memory, drive in zip(system, left, step_q):
                solution = self._adaptive_update(matrix, memory, drive, current)
                if solution is not None and _all_finite_floats(solution.tolist()):
                    current = solution
                else:
                    refused += 1
                updates.append(current)
        else:
            assert inverse is not None and ls_vector is not None
            dposv = _dposv
            # _spd_solve_consuming: the rows of these copies are used once.
            for matrix, right in zip(inverse[active][:, self._lookup], ls_vector[active]):
                _, candidate, info = dposv(matrix.T, right, 1, overwrite_a=1, overwrite_b=1)
                values = candidate.tolist()
                total = sum(values)
                if not info and (-inf < total < inf or all(map(math.isfinite, values))):
                    current = candidate
                else:
                    refused += 1
                updates.append(current)
        self.rejected_updates += refused
        p = psi.shape[1]
        rows = np.array(updates).reshape(len(updates), p)
        if active.size == frozen.shape[0]:
            return rows
        held = np.vstack([self._theta[None], rows])     # a frozen sample repeats the last
        return held[np.cumsum(~frozen)]

    # -- public streaming interface ------------------------------------------------------

    def step(self, y: float, u: float) -> FloatArray:
        """Process sample k and return the published vector (see :attr:`channel_names`).

        Parameters
        ----------
        y : float
            Tip displacement y_k [m] at t_k.
        u : float
            Piezo voltage [V] held over [t_(k-1), t_k) (unused at k = 0).
        """
        return np.array(self.step_list(y, u))

    def step_list(self, y: float, u: float) -> list[float]:
        """:meth:`step` with the published vector as a new list of floats (for a node, which
        packs the floats into its messages: no array in between)."""
        y, u = float(y), float(u)
        if not (-math.inf < y < math.inf and -math.inf < u < math.inf):
            self.rejected_updates += 1
            return self._published_list()
        if self.regressor.sample_index == 0:
            return self._first(y)
        if _extobj_contextvar is None:
            with np.errstate(all='ignore'):
                output = self._advance_one(y, u)
        else:
            token = _extobj_contextvar.set(_QUIET_FLOATS)     # np.errstate(all='ignore')
            try:
                output = self._advance_one(y, u)
            finally:
                _extobj_contextvar.reset(token)
        if output is None:
            self.rejected_updates += 1
            return self._published_list()
        return output

    def batch(self, y: ArrayLike, u: ArrayLike) -> FloatArray:
        """Outputs (N, len(channel_names)) for samples y (N,) [m], u (N,) [V].

        Equal to calling :meth:`step` on each sample in turn.
        """
        ys, us = _pair(y, u)
        out = np.empty((ys.size, len(self.channel_names)))
        start = 0
        while start < ys.size:
            if not (math.isfinite(ys[start]) and math.isfinite(us[start])):
                self.rejected_updates += 1
                out[start] = self._published()
                start += 1
                continue
            if self.sample_index == 0:
                out[start] = self._first(float(ys[start]))
                start += 1
                continue
            stop = _finite_run_end(ys, us, start)
            with np.errstate(all='ignore'):
                outputs, accepted = self._advance(ys[start:stop], us[start:stop])
            out[start:start + accepted] = outputs
            start += accepted
            if start < stop:
                self.rejected_updates += 1
                out[start] = self._published()
                start += 1
        return out


class SharedPasses:
    """The law-independent part of :meth:`MultiModeEstimator.batch`, computed once for
    several estimators that run on the same samples (see :func:`batch_side_by_side`).

    An entry is keyed by everything the filters, P, Q and the levels depend on: settings,
    state and samples, so that an estimator whose state has diverged (a refused update that
    the others accepted) computes its own, and a shared entry is what it would compute.
    """

    def __init__(self, users: int) -> None:
        self._users = users
        self._entries: dict[bytes, list[Any]] = {}

    def get(self, key: bytes, compute: Callable[[], tuple[Any, ...]]) -> tuple[Any, ...]:
        """The pass for ``key``, computed by ``compute`` the first time."""
        entry = self._entries.get(key)
        if entry is None:
            entry = self._entries[key] = [compute(), 0]
        entry[1] += 1
        if entry[1] >= self._users:
            del self._entries[key]                  # every estimator has had it
        return entry[0]


def batch_side_by_side(estimators: list[MultiModeEstimator], y: ArrayLike, u: ArrayLike
                       ) -> list[FloatArray]:
    """``[estimator.batch(y, u) for estimator in estimators]``, with the filters, P, Q and
    lambda_min(P) computed once for estimators whose settings and state make them equal
    (e.g. the three laws of one node): the same outputs, bit for bit, in less time. A
    shared pass is kept until the last estimator has taken it: about 1 kB per sample for
    n = 2 (the arrays one estimator's batch builds anyway)."""
    ys, us = _pair(y, u)
    shared = SharedPasses(len(estimators))
    for estimator in estimators:
        estimator._shared = shared
    try:
        return [estimator.batch(ys, us) for estimator in estimators]
    finally:
        for estimator in estimators:
            estimator._shared = None
