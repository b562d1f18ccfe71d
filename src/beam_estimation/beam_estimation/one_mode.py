"""One-mode adaptive parameter estimator of Ch. 3, (3.5)-(3.9), and its differentiator chain.

The model is the first Galerkin mode (3.1)-(3.2) in modal coordinates x = [eta, eta'],

    x1' = x2,   x2' = -Theta1 x2 - Theta2 x1 + b11 u,

with Theta1 = c11/m11 [1/s] (damping), Theta2 = k11/m11 = omega^2 [1/s^2] (stiffness) unknown
and b11 = z1/m11 [m/(s^2 V)] known. :class:`OneModeEstimator` takes state estimates
(x1_hat, x2_hat) and the voltage u and runs

- (3.5) the filters kf x_if' + x_if = x_i_hat, x_if(0) = 0, and the same filter on u;
- (3.6) the regression x2f' = Psi_f Theta + b11 u_f, Psi_f = [-x2f, -x1f],
  x2f' = (x2_hat - x2f) / kf;
- (3.7) the auxiliary filters M' = -l M + Psi_f^T Psi_f,
  N' = -l N + Psi_f^T ((x2_hat - x2f) / kf - b11 u_f), W = M Theta_hat - N;
- the adaptive law Theta_hat' = -Gamma W.

Decisions (see the thesis notes, 'Known inconsistencies'):

- Sign of the law. (3.9) prints Theta_hat' = +Gamma W. By Remark 3.1 W = -M Theta_tilde - zeta2
  with Theta_tilde = Theta - Theta_hat, so +Gamma W gives Theta_tilde' = +Gamma M Theta_tilde:
  the error grows whenever M > 0, and the Lyapunov derivative (3.11) only comes out negative
  with the minus sign. The stable law -Gamma W (the sign of (4.20) and of the -M term of
  (6.11)) is the default; ``law='printed'`` keeps the printed sign for the test that shows
  it diverges.
- Input term. (3.6)-(3.7) omit b11 u. Filtering x2' = ... + b11 u gives
  x2f' = Psi_f Theta + b11 u_f, so N uses (x2_hat - x2f)/kf - b11 u_f. For the free
  release of Section 3.3.1 (u = 0) this is the thesis's N.
- Discretisation of the filters, at sample period tau. x1_hat, x2_hat and u go through
  the same trapezoidal (Tustin) recursion of (3.5), u with its held value at both ends of
  the step (``filter_method='trapezoidal'``, default). Then the sampled regression
  residual r_k = (x2_k - x2f_k)/kf + Theta1 x2f_k + Theta2 x1f_k - b11 uf_k obeys
  kf (r_k - r_k-1)/tau + (r_k + r_k-1)/2 = d_k, where
  d_k = (x2_k - x2_k-1)/tau + Theta1 (x2_k + x2_k-1)/2 + Theta2 (x1_k + x1_k-1)/2 - b11 u
  is the defect of the trapezoid rule applied to (3.2) over [t_k-1, t_k], O(tau^2), and
  r_0 = x2_0 / kf (0 for a release from rest). The exact first-order-hold discretisation
  (``'first_order_hold'``, with exact ZOH for u) is exact for the interpolated signals but
  its implied derivative (x2 - x2f)/kf lags x2f by (1/2 - w_prev/(w_prev + w_now)) tau,
  which biases Theta1_hat by -Theta2 times that lag: -0.16 % at 10 kHz, -24 % at 800 Hz on
  the Ch. 3 plant, against 4e-6 and 6e-4 with the trapezoid.
- M and N integrate by the trapezoid rule with the exact forgetting factor exp(-l tau).
- The law is linear in Theta_hat for given M, N; with M and N held at their values at t_k
  it is solved exactly over the step,
  Theta_k = exp(-Gamma M tau) Theta_k-1 + tau phi1(-Gamma M tau) Gamma N, phi1(z) = (e^z - 1)/z,
  through the symmetric form S = Gamma^(1/2) M Gamma^(1/2) (positive semi-definite, closed-
  form 2 x 2 eigendecomposition). This is unconditionally stable: with the thesis gains
  Gamma = diag(1e11, 1e8) the products Gamma M tau reach 1e5 and Theta_hat then equals
  M^-1 N, where an explicit Euler step would blow up.
- Theta_hat(0) = 0 by default (the thesis gives none); with these gains the estimate does
  not depend on it after the first excited samples.
- Excitation and freezing. :attr:`OneModeEstimator.excitation_level` is lambda_min(M), the
  quantity of Theorem 3.2 (M mixes units: M11 [m^2/s], M12 [m^2], M22 [m^2 s], modal m).
  While it is below ``excitation_threshold`` Theta_hat is frozen (M and N keep filtering);
  the default 1e-10 is passed 2.5 ms after the warm-up of the Ch. 3 release
  (lambda_min(M) is 8e-8 at 0.05 s and 1e-5 at 5 s) and is not crossed again.
- Warm-up. The zero initial conditions of (3.5) are consistent only for a beam at rest:
  the filtered regression carries a residual x2_hat(0)/kf exp(-t/kf). For ``warmup_s``
  after every reset (default 20 kf) the filters run but M, N and Theta_hat are not updated,
  so a restart on a moving beam (reset(keep_parameters=True) after a data gap) does not
  bias N for the 1/l seconds it remembers.
"""

from __future__ import annotations

from dataclasses import dataclass
import math
from typing import Callable

import numpy as np
from numpy.typing import ArrayLike, NDArray

from beam_estimation.batching import (
    advance_span,
    filter_ramps,
    hold_refused,
    leading_true,
    run_in_spans,
)
from beam_estimation.differentiator import DifferentiatorSettings, LevantDifferentiator

FILTER_METHODS = ('trapezoidal', 'first_order_hold')
"""Discretisations of the filters (3.5); see :func:`filter_weights`."""

LAWS = ('stable', 'printed')
"""'stable': Theta_hat' = -Gamma W (used); 'printed': +Gamma W as (3.9) prints it."""

TIP_MODE_SHAPE = -2.0
"""W1(L) [m per modal m]: the tip value of the first mode shape normalised as (2.107), (A.21)."""

ESTIMATE_CHANNELS = ('theta1_per_s', 'theta2_per_s2', 'omega_rad_per_s', 'zeta')
"""Published quantities of :class:`OneModeEstimator`."""

WARMUP_FILTER_CONSTANTS = 20.0
"""Default warm-up after a reset, in filter time constants kf."""


@dataclass(frozen=True)
class OneModeGains:
    """Gains of the one-mode law (3.5)-(3.9), Section 3.3.1's values by default.

    Attributes
    ----------
    adaptation_gain : tuple of float
        diag(Gamma) = (Gamma1, Gamma2) for (Theta1, Theta2), > 0, in the order printed in the
        thesis: (1e11, 1e8) for the one-mode plant, (1e7, 1e10) for the FD plant. Units
        [1/m^2] and [1/(m^2 s^2)] for modal displacements in m.
    filter_time_constant_s : float
        kf of (3.5) [s], > 0.
    forgetting_rate_per_s : float
        l of (3.7) [1/s], >= 0.
    initial_parameters : tuple of float
        Theta_hat(0) = (Theta1 [1/s], Theta2 [1/s^2]); zeros by default (no prior).
    excitation_threshold : float
        Theta_hat is frozen while lambda_min(M) is below it [mixed units, see the module
        docstring], >= 0; 0 never freezes.
    warmup_s : float or None
        Time after a reset during which M, N and Theta_hat are not updated [s], >= 0;
        None: 20 kf.
    filter_method : str
        One of :data:`FILTER_METHODS`, the discretisation of (3.5).
    law : str
        One of :data:`LAWS`; only ``'stable'`` is meant for use.
    """

    adaptation_gain: tuple[float, float] = (1e11, 1e8)
    filter_time_constant_s: float = 0.001
    forgetting_rate_per_s: float = 0.1
    initial_parameters: tuple[float, float] = (0.0, 0.0)
    excitation_threshold: float = 1e-10
    warmup_s: float | None = None
    filter_method: str = 'trapezoidal'
    law: str = 'stable'

    def __post_init__(self) -> None:
        if len(self.adaptation_gain) != 2:
            raise ValueError(
                f'adaptation_gain must have 2 entries, got {len(self.adaptation_gain)}')
        for value in self.adaptation_gain:
            if not (math.isfinite(value) and value > 0.0):
                raise ValueError(f'adaptation_gain entries must be finite and > 0, got {value}')
        if not (math.isfinite(self.filter_time_constant_s) and self.filter_time_constant_s > 0):
            raise ValueError('filter_time_constant_s must be finite and > 0, got '
                             f'{self.filter_time_constant_s}')
        if not (math.isfinite(self.forgetting_rate_per_s) and self.forgetting_rate_per_s >= 0):
            raise ValueError('forgetting_rate_per_s must be finite and >= 0, got '
                             f'{self.forgetting_rate_per_s}')
        if len(self.initial_parameters) != 2 or not all(
                math.isfinite(value) for value in self.initial_parameters):
            raise ValueError(
                f'initial_parameters must be 2 finite values, got {self.initial_parameters}')
        if not (math.isfinite(self.excitation_threshold) and self.excitation_threshold >= 0):
            raise ValueError('excitation_threshold must be finite and >= 0, got '
                             f'{self.excitation_threshold}')
        if self.warmup_s is not None and not (math.isfinite(self.warmup_s)
                                               and self.warmup_s >= 0.0):
            raise ValueError(f'warmup_s must be None or finite and >= 0, got {self.warmup_s}')
        if self.filter_method not in FILTER_METHODS:
            raise ValueError(f'filter_method must be one of {list(FILTER_METHODS)}, '
                             f'got {self.filter_method!r}')
        if self.law not in LAWS:
            raise ValueError(f'law must be one of {list(LAWS)}, got {self.law!r}')

    @property
    def warmup_duration_s(self) -> float:
        """The warm-up in effect [s]: ``warmup_s`` or 20 kf."""
        if self.warmup_s is None:
            return WARMUP_FILTER_CONSTANTS * self.filter_time_constant_s
        return self.warmup_s


def filter_weights(ratio: float, method: str) -> tuple[float, float, float, float]:
    """Coefficients of the discretised filter kf x_f' + x_f = x, with ratio = tau / kf.

    Returns (a, w_prev, w_now, w_held): x_f,k = a x_f,k-1 + w_prev x_k-1 + w_now x_k for a
    sampled signal, and u_f,k = a u_f,k-1 + w_held u for a voltage u held over the step.

    - ``'trapezoidal'``: a = (1 - ratio/2) / (1 + ratio/2), w_prev = w_now = (ratio/2) /
      (1 + ratio/2), w_held = w_prev + w_now (the trapezoid rule with u at both ends);
      a < 0 (a stable but ringing pole) when tau > 2 kf.
    - ``'first_order_hold'``: exact for x linear between samples, a = e^-ratio,
      w_now = 1 - (1 - a)/ratio, w_prev = 1 - a - w_now; exact ZOH for u, w_held = 1 - a.
    """
    if method == 'trapezoidal':
        denominator = 1.0 + 0.5 * ratio
        half = 0.5 * ratio / denominator
        return (1.0 - 0.5 * ratio) / denominator, half, half, 2.0 * half
    decay = math.exp(-ratio)
    gain = -math.expm1(-ratio)
    if ratio < 1e-3:
        now = ratio * (0.5 - ratio * (1.0 / 6.0 - ratio / 24.0))
    else:
        now = 1.0 - gain / ratio
    return decay, gain - now, now, gain


_EXP_OVERFLOW = 709.0
"""math.exp raises OverflowError above about 709.78; the printed law gets there."""


def _exp(z: float) -> float:
    """e^z, inf instead of OverflowError."""
    return math.exp(z) if z < _EXP_OVERFLOW else math.inf


def _phi1(z: float) -> float:
    """(e^z - 1) / z, 1 at z = 0, inf instead of OverflowError."""
    if abs(z) < 1e-8:
        return 1.0 + 0.5 * z
    if z >= _EXP_OVERFLOW:
        return math.inf
    return math.expm1(z) / z


def _adaptation_step(theta1: float, theta2: float, m11: float, m12: float, m22: float,
                     n1: float, n2: float, g1: float, g2: float, tau: float, sign: float
                     ) -> tuple[float, float, float]:
    """Scalar core of :func:`exact_adaptation_step`; g1, g2 = Gamma^(1/2); also lambda_min(M).

    With phi = Gamma^(-1/2) Theta the law reads phi' = -sign (S phi - c), S = Gamma^(1/2) M
    Gamma^(1/2) symmetric PSD and c = Gamma^(1/2) N; in the eigenbasis of S each coordinate
    obeys psi' = -sign (lambda psi - d) and steps exactly.
    """
    a = g1 * g1 * m11
    b = g1 * g2 * m12
    d = g2 * g2 * m22
    determinant_m = m11 * m22 - m12 * m12
    half_gap = 0.5 * (a - d)
    large = 0.5 * (a + d) + math.hypot(half_gap, b)
    # the small eigenvalue from the determinant, free of the cancellation in (a+d)/2 - r
    small = max(g1 * g1 * g2 * g2 * determinant_m / large, 0.0) if large > 0.0 else 0.0
    angle = 0.5 * math.atan2(b, half_gap)      # the column (cos, sin) belongs to `large`
    cos = math.cos(angle)
    sin = math.sin(angle)
    phi1 = theta1 / g1
    phi2 = theta2 / g2
    c1 = g1 * n1
    c2 = g2 * n2
    z_large = -sign * large * tau
    z_small = -sign * small * tau
    psi_large = (_exp(z_large) * (cos * phi1 + sin * phi2)
                 + sign * tau * _phi1(z_large) * (cos * c1 + sin * c2))
    psi_small = (_exp(z_small) * (cos * phi2 - sin * phi1)
                 + sign * tau * _phi1(z_small) * (cos * c2 - sin * c1))
    new_theta1 = g1 * (cos * psi_large - sin * psi_small)
    new_theta2 = g2 * (sin * psi_large + cos * psi_small)
    # lambda_min of M itself (not of S): the excitation measure of Theorem 3.2
    m_large = 0.5 * (m11 + m22) + math.hypot(0.5 * (m11 - m22), m12)
    excitation = max(determinant_m / m_large, 0.0) if m_large > 0.0 else 0.0
    return new_theta1, new_theta2, excitation


def _adaptation_coefficients(m11: NDArray[np.float64], m12: NDArray[np.float64],
                              m22: NDArray[np.float64], n1: NDArray[np.float64],
                              n2: NDArray[np.float64], g1: float, g2: float, tau: float,
                              sign: float) -> tuple[NDArray[np.float64], ...]:
    """:func:`_adaptation_step` for arrays of M, N, up to the part linear in Theta_hat.

    Returns (cos, sin, e_large, e_small, d_large, d_small, excitation): in the eigenbasis
    (cos, sin) of S, each coordinate steps as psi = e psi_(k-1) + d; and lambda_min(M).
    The arithmetic is that of :func:`_adaptation_step`, with the functions of ``math``
    (numpy's exp, expm1, arctan2 and hypot can differ from them in the last bit, and
    Theta_hat ~ M^-1 N amplifies that by the condition of M).
    """
    a = g1 * g1 * m11
    b = g1 * g2 * m12
    d = g2 * g2 * m22
    determinant_m = m11 * m22 - m12 * m12
    half_gap = 0.5 * (a - d)
    large = 0.5 * (a + d) + _map(math.hypot, half_gap, b)
    positive = large > 0.0
    small = np.where(positive, np.maximum(
        g1 * g1 * g2 * g2 * determinant_m / np.where(positive, large, 1.0), 0.0), 0.0)
    angle = 0.5 * _map(math.atan2, b, half_gap)
    cos = _map(math.cos, angle)
    sin = _map(math.sin, angle)
    c1 = g1 * n1
    c2 = g2 * n2
    z_large = -sign * large * tau
    z_small = -sign * small * tau
    d_large = sign * tau * _phi1_array(z_large) * (cos * c1 + sin * c2)
    d_small = sign * tau * _phi1_array(z_small) * (cos * c2 - sin * c1)
    m_large = 0.5 * (m11 + m22) + _map(math.hypot, 0.5 * (m11 - m22), m12)
    positive = m_large > 0.0
    excitation = np.where(positive, np.maximum(
        determinant_m / np.where(positive, m_large, 1.0), 0.0), 0.0)
    return cos, sin, _exp_array(z_large), _exp_array(z_small), d_large, d_small, excitation


def _map(function: Callable[..., float], *arrays: NDArray[np.float64]) -> NDArray[np.float64]:
    """A scalar ``math`` function over 1-D arrays."""
    return np.fromiter(map(function, *(array.tolist() for array in arrays)), float,
                       count=arrays[0].shape[0])


def _exp_array(z: NDArray[np.float64]) -> NDArray[np.float64]:
    """:func:`_exp` elementwise."""
    return np.where(z < _EXP_OVERFLOW, _map(math.exp, np.minimum(z, _EXP_OVERFLOW)), math.inf)


def _phi1_array(z: NDArray[np.float64]) -> NDArray[np.float64]:
    """:func:`_phi1` elementwise."""
    tiny = np.abs(z) < 1e-8
    overflow = z >= _EXP_OVERFLOW
    safe = np.where(tiny | overflow, 1.0, z)
    return np.where(tiny, 1.0 + 0.5 * z,
                    np.where(overflow, math.inf, _map(math.expm1, safe) / safe))


def exact_adaptation_step(theta: ArrayLike, m: ArrayLike, n: ArrayLike, gamma: ArrayLike,
                          tau: float, law: str = 'stable') -> NDArray[np.float64]:
    """One exact step of Theta' = -Gamma (M Theta - N) (or +, ``law='printed'``), M, N held.

    Theta(tau) = exp(-Gamma M tau) Theta + tau phi1(-Gamma M tau) Gamma N, phi1(z) = (e^z - 1)/z,
    valid for singular M too.

    Parameters
    ----------
    theta : array_like, shape (2,)
        Theta_hat at the start of the step [1/s, 1/s^2].
    m : array_like, shape (2, 2)
        M, symmetric positive semi-definite (only the upper triangle is read).
    n : array_like, shape (2,)
        N.
    gamma : array_like, shape (2,)
        diag(Gamma), > 0.
    tau : float
        Step [s], > 0.
    law : str
        One of :data:`LAWS`.

    Returns
    -------
    ndarray, shape (2,)
        Theta_hat after the step.
    """
    theta = np.asarray(theta, dtype=float)
    m = np.asarray(m, dtype=float)
    n = np.asarray(n, dtype=float)
    gamma = np.asarray(gamma, dtype=float)
    if law not in LAWS:
        raise ValueError(f'law must be one of {list(LAWS)}, got {law!r}')
    sign = 1.0 if law == 'stable' else -1.0
    theta1, theta2, _ = _adaptation_step(
        float(theta[0]), float(theta[1]), float(m[0, 0]), float(m[0, 1]), float(m[1, 1]),
        float(n[0]), float(n[1]), math.sqrt(gamma[0]), math.sqrt(gamma[1]), float(tau), sign)
    return np.array([theta1, theta2])


class OneModeEstimator:
    """Adaptive estimator of the one-mode damping and stiffness, (3.5)-(3.9).

    Parameters
    ----------
    sample_period_s : float
        tau [s], > 0.
    b11 : float
        Known modal input gain z1/m11 [m/(s^2 V)] (modal m per second squared per volt).
    gains : OneModeGains
        Gamma, kf, l, Theta_hat(0), freeze threshold, warm-up and law sign.

    Attributes
    ----------
    channel_names : tuple of str
        :data:`ESTIMATE_CHANNELS`: Theta1 [1/s], Theta2 [1/s^2], omega = Theta2^(1/2)
        [rad/s] and zeta = Theta1 / (2 omega) [-]. omega and zeta are published as 0 while
        Theta2_hat <= 0.
    excitation_level : float
        lambda_min(M) after the last accepted sample (0 before any).
    frozen : bool
        Whether Theta_hat was held at the last sample (warm-up or low excitation).
    rejected_updates : int
        Samples refused because an input or the update was not finite; such a sample leaves
        every state as it was (and does not count as a sample).
    """

    def __init__(self, sample_period_s: float, b11: float,
                 gains: OneModeGains = OneModeGains()) -> None:
        self.sample_period_s = float(sample_period_s)
        if not (math.isfinite(self.sample_period_s) and self.sample_period_s > 0.0):
            raise ValueError(f'sample_period_s must be finite and > 0, got {sample_period_s}')
        self.b11 = float(b11)
        if not math.isfinite(self.b11):
            raise ValueError(f'b11 must be finite, got {b11}')
        if not isinstance(gains, OneModeGains):
            raise ValueError(f'gains must be a OneModeGains, got {type(gains).__name__}')
        self.gains = gains
        self.channel_names: tuple[str, ...] = ESTIMATE_CHANNELS
        tau = self.sample_period_s
        kf = gains.filter_time_constant_s
        self._decay, self._w_prev, self._w_now, self._u_gain = filter_weights(
            tau / kf, gains.filter_method)
        self._inv_kf = 1.0 / kf
        self._forget = math.exp(-gains.forgetting_rate_per_s * tau)
        self._half_tau = 0.5 * tau
        self._forget_half_tau = self._forget * self._half_tau
        self._sqrt_gamma1 = math.sqrt(gains.adaptation_gain[0])
        self._sqrt_gamma2 = math.sqrt(gains.adaptation_gain[1])
        self._law_sign = 1.0 if gains.law == 'stable' else -1.0
        self._warmup_samples = math.ceil(gains.warmup_duration_s / tau - 1e-9)
        self.rejected_updates = 0
        self.reset()

    def reset(self, keep_parameters: bool = False) -> None:
        """Back to the initial state: zero filters and M, N; the next sample is k = 0.

        Parameters
        ----------
        keep_parameters : bool
            Keep Theta_hat (e.g. after a long data gap) instead of restoring
            ``gains.initial_parameters``.
        """
        if not keep_parameters:
            self._theta1, self._theta2 = (float(v) for v in self.gains.initial_parameters)
        # filter states x1f, x2f, uf and the previous samples x1_hat, x2_hat
        self._x1f = self._x2f = self._uf = 0.0
        self._x1_prev = self._x2_prev = 0.0
        # M = [[m11, m12], [m12, m22]], N = [n1, n2] and the last trapezoid integrands
        self._m11 = self._m12 = self._m22 = self._n1 = self._n2 = 0.0
        self._p11 = self._p12 = self._p22 = self._q1 = self._q2 = 0.0
        self.excitation_level = 0.0
        self.frozen = True
        self.sample_index = 0

    @property
    def parameters(self) -> NDArray[np.float64]:
        """Theta_hat = [Theta1 [1/s], Theta2 [1/s^2]]."""
        return np.array([self._theta1, self._theta2])

    @property
    def auxiliary(self) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """(M (2, 2), N (2,)) of (3.7) after the last accepted sample."""
        return (np.array([[self._m11, self._m12], [self._m12, self._m22]]),
                np.array([self._n1, self._n2]))

    @property
    def filtered_states(self) -> NDArray[np.float64]:
        """[x1f [m], x2f [m/s], uf [V]] of (3.5) after the last accepted sample."""
        return np.array([self._x1f, self._x2f, self._uf])

    def _outputs(self) -> list[float]:
        theta1 = self._theta1
        theta2 = self._theta2
        omega = math.sqrt(theta2) if theta2 > 0.0 else 0.0
        zeta = theta1 / (2.0 * omega) if omega > 0.0 else 0.0
        return [theta1, theta2, omega, zeta]

    def _advance(self, x1: float, x2: float, u: float) -> None:
        """Process sample k (scalar core shared by :meth:`step` and :meth:`batch`)."""
        if not (math.isfinite(x1) and math.isfinite(x2) and math.isfinite(u)):
            self.rejected_updates += 1
            return
        k = self.sample_index
        if k == 0:
            x1f = x2f = uf = 0.0                     # (3.5): x_if(0) = 0
        else:
            decay = self._decay
            x1f = decay * self._x1f + self._w_prev * self._x1_prev + self._w_now * x1
            x2f = decay * self._x2f + self._w_prev * self._x2_prev + self._w_now * x2
            uf = decay * self._uf + self._u_gain * u
        m11, m12, m22 = self._m11, self._m12, self._m22
        n1, n2 = self._n1, self._n2
        p11 = p12 = p22 = q1 = q2 = 0.0
        theta1, theta2 = self._theta1, self._theta2
        excitation = self.excitation_level
        frozen = True
        if k >= self._warmup_samples:
            target = (x2 - x2f) * self._inv_kf - self.b11 * uf
            # Psi_f = [-x2f, -x1f]
            p11 = x2f * x2f
            p12 = x2f * x1f
            p22 = x1f * x1f
            q1 = -x2f * target
            q2 = -x1f * target
            forget = self._forget
            half_tau = self._half_tau
            if k > self._warmup_samples:             # trapezoid from the previous integrand
                # (in the operation order of scipy.signal.lfilter, which batch uses)
                forget_half_tau = self._forget_half_tau
                m11 = forget * m11 + forget_half_tau * self._p11 + half_tau * p11
                m12 = forget * m12 + forget_half_tau * self._p12 + half_tau * p12
                m22 = forget * m22 + forget_half_tau * self._p22 + half_tau * p22
                n1 = forget * n1 + forget_half_tau * self._q1 + half_tau * q1
                n2 = forget * n2 + forget_half_tau * self._q2 + half_tau * q2
            theta1, theta2, excitation = _adaptation_step(
                self._theta1, self._theta2, m11, m12, m22, n1, n2, self._sqrt_gamma1,
                self._sqrt_gamma2, self.sample_period_s, self._law_sign)
            frozen = excitation < self.gains.excitation_threshold
            if frozen:
                theta1, theta2 = self._theta1, self._theta2
        values = (x1f, x2f, uf, m11, m12, m22, n1, n2, p11, p12, p22, q1, q2,
                  theta1, theta2, excitation)
        if not all(math.isfinite(value) for value in values):
            self.rejected_updates += 1
            return
        self._x1f, self._x2f, self._uf = x1f, x2f, uf
        self._x1_prev, self._x2_prev = x1, x2
        self._m11, self._m12, self._m22, self._n1, self._n2 = m11, m12, m22, n1, n2
        self._p11, self._p12, self._p22, self._q1, self._q2 = p11, p12, p22, q1, q2
        self._theta1, self._theta2 = theta1, theta2
        self.excitation_level = excitation
        self.frozen = frozen
        self.sample_index = k + 1

    def step(self, x1_hat: float, x2_hat: float, u: float) -> NDArray[np.float64]:
        """Process sample k: advance the filters from t_k-1 to t_k, then update Theta_hat.

        Parameters
        ----------
        x1_hat : float
            Modal displacement estimate at t_k [m].
        x2_hat : float
            Modal velocity estimate at t_k [m/s].
        u : float
            Voltage held over [t_k-1, t_k) [V] (ignored at k = 0).

        Returns
        -------
        ndarray, shape (4,)
            [Theta1 [1/s], Theta2 [1/s^2], omega [rad/s], zeta [-]].
        """
        self._advance(float(x1_hat), float(x2_hat), float(u))
        return np.array(self._outputs())

    def batch(self, x1_hat: ArrayLike, x2_hat: ArrayLike, u: ArrayLike) -> NDArray[np.float64]:
        """N samples (N,) each -> (N, 4) estimates; identical to repeated :meth:`step`.

        ``u`` may be a scalar, held for every sample. The filters, M, N and the coefficients
        of the exact law run vectorised over spans of samples, Theta_hat in a scalar loop
        (see :mod:`beam_estimation.batching`).
        """
        x1 = np.asarray(x1_hat, dtype=float).reshape(-1)
        x2 = np.asarray(x2_hat, dtype=float).reshape(-1)
        voltage = np.broadcast_to(np.asarray(u, dtype=float), x1.shape)
        if x2.shape != x1.shape:
            raise ValueError(f'x1_hat and x2_hat differ in length: {x1.size}, {x2.size}')
        out = np.empty((x1.size, 4))

        def scalar(k: int) -> None:
            self._advance(float(x1[k]), float(x2[k]), float(voltage[k]))
            out[k] = self._outputs()

        def span(start: int, stop: int) -> int:
            x1_s, x2_s, u_s = x1[start:stop], x2[start:stop], voltage[start:stop]
            accepted = np.isfinite(x1_s) & np.isfinite(x2_s) & np.isfinite(u_s)
            end, done = advance_span((x1_s, x2_s, u_s), accepted, self._advance_accepted,
                                     np.array(self._outputs()), out[start:stop])
            self.rejected_updates += end - done
            return start + end

        with np.errstate(over='ignore', invalid='ignore', divide='ignore'):
            # Sample k = 0 starts the filters from zero: scalar path.
            run_in_spans(x1.size, scalar, span, lambda: self.sample_index == 0)
        return out

    def _advance_accepted(self, x1: NDArray[np.float64], x2: NDArray[np.float64],
                          u: NDArray[np.float64]) -> NDArray[np.float64]:
        """:meth:`_advance` over samples with finite inputs, k >= 1.

        Returns the outputs of the leading samples whose updates are finite and leaves the
        state after the last of them.
        """
        k0 = self.sample_index
        size = x1.shape[0]
        decay, w_prev, w_now = self._decay, self._w_prev, self._w_now
        x1f = filter_ramps(x1, self._x1f, self._x1_prev, decay, w_prev, w_now)
        x2f = filter_ramps(x2, self._x2f, self._x2_prev, decay, w_prev, w_now)
        uf = filter_ramps(u, self._uf, 0.0, decay, 0.0, self._u_gain)
        finite = np.isfinite(x1f + x2f + uf)
        # Samples head..size-1 are past the warm-up: M, N and Theta_hat are updated there.
        head = min(max(self._warmup_samples - k0, 0), size)
        auxiliary = np.array([self._m11, self._m12, self._m22, self._n1, self._n2])
        target = (x2[head:] - x2f[head:]) * self._inv_kf - self.b11 * uf[head:]
        x1f_t, x2f_t = x1f[head:], x2f[head:]
        integrands = np.column_stack([x2f_t * x2f_t, x2f_t * x1f_t, x1f_t * x1f_t,
                                      -x2f_t * target, -x1f_t * target])
        forget, forget_half_tau, half_tau = self._forget, self._forget_half_tau, self._half_tau
        if k0 + head == self._warmup_samples:
            # the first sample of the adaptation only records its integrand
            integrated = np.vstack([auxiliary[None, :], filter_ramps(
                integrands[1:], auxiliary, integrands[0], forget, forget_half_tau,
                half_tau)]) if integrands.shape[0] else integrands
        else:
            previous = np.array([self._p11, self._p12, self._p22, self._q1, self._q2])
            integrated = filter_ramps(integrands, auxiliary, previous, forget,
                                      forget_half_tau, half_tau)
        m11, m12, m22, n1, n2 = integrated.T
        g1, g2 = self._sqrt_gamma1, self._sqrt_gamma2
        cos, sin, e_large, e_small, d_large, d_small, excitation = _adaptation_coefficients(
            m11, m12, m22, n1, n2, g1, g2, self.sample_period_s, self._law_sign)
        frozen = excitation < self.gains.excitation_threshold
        finite[head:] &= np.isfinite(integrated.sum(axis=1) + integrands.sum(axis=1)
                                     + excitation)
        usable = leading_true(finite)
        t1, t2 = self._theta1, self._theta2
        adapted1: list[float] = []
        adapted2: list[float] = []
        isfinite = math.isfinite
        tail = max(usable - head, 0)
        for c, s, el, es, dl, ds, hold in zip(
                cos[:tail].tolist(), sin[:tail].tolist(), e_large[:tail].tolist(),
                e_small[:tail].tolist(), d_large[:tail].tolist(), d_small[:tail].tolist(),
                frozen[:tail].tolist()):
            if not hold:
                # _adaptation_step from its eigenbasis on, in the same arithmetic
                phi1 = t1 / g1
                phi2 = t2 / g2
                psi_large = el * (c * phi1 + s * phi2) + dl
                psi_small = es * (c * phi2 - s * phi1) + ds
                new1 = g1 * (c * psi_large - s * psi_small)
                new2 = g2 * (s * psi_large + c * psi_small)
                if not (isfinite(new1) and isfinite(new2)):
                    break
                t1, t2 = new1, new2
            adapted1.append(t1)
            adapted2.append(t2)
        done = min(usable, head) + len(adapted1)
        theta1 = np.full(done, self._theta1)
        theta2 = np.full(done, self._theta2)
        theta1[head:] = adapted1
        theta2[head:] = adapted2
        if done:
            last = done - 1
            self._x1f, self._x2f, self._uf = float(x1f[last]), float(x2f[last]), float(uf[last])
            self._x1_prev, self._x2_prev = float(x1[last]), float(x2[last])
            if last >= head:
                (self._m11, self._m12, self._m22, self._n1, self._n2) = integrated[
                    last - head].tolist()
                (self._p11, self._p12, self._p22, self._q1, self._q2) = integrands[
                    last - head].tolist()
                self.excitation_level = float(excitation[last - head])
                self.frozen = bool(frozen[last - head])
            else:
                self.frozen = True
            self._theta1, self._theta2 = float(theta1[last]), float(theta2[last])
            self.sample_index = k0 + done
        omega = np.sqrt(np.maximum(theta2, 0.0))
        zeta = np.divide(theta1, 2.0 * omega, out=np.zeros(done), where=omega > 0.0)
        return np.column_stack([theta1, theta2, omega, zeta])


class OneModeChain:
    """Levant differentiator (3.3) and :class:`OneModeEstimator`, driven by the tip signal.

    The measured tip displacement is y = c x1 with c = ``output_gain`` = W1(L) = -2 by
    default (mode shapes normalised as (2.107), so that the modal mass is rho A L and
    b11 = z1/m11 is the thesis's modal input gain). The chain differentiates y, with the
    Lipschitz bound in tip units, and divides both estimates by c: the estimator works in
    modal units, so Theta and b11 are unchanged.

    Half-sample alignment. In its sliding set the implicit differentiator returns
    x2_hat_k = (y_k - y_k-1) / (c tau), which is x2 at t_k - tau/2 to second order, while
    x1_hat_k = x1(t_k): x2_hat lags by tau/2. Fed to the regression, that lag adds
    -Theta2 tau/2 to Theta1_hat (about -10 % at 10 kHz, about -120 % at 800 Hz). With
    ``align_half_sample`` the estimator receives (x1_hat_k + x1_hat_k-1) / 2, also second-
    order accurate at t_k - tau/2, with x2_hat_k, and the mean voltage (u_k + u_k-1)/2 of
    the two held intervals; it then runs on the grid t_k - tau/2, which for constant
    parameters changes nothing else. The published x1_hat, x2_hat are the differentiator's.
    In the sliding set the pair is then exactly bilinear-consistent,
    x2_hat = (2/tau) (1 - z^-1)/(1 + z^-1) x1_in, like the trapezoidal filters, so Theta_hat
    is the bilinear (Tustin) image of the sampled mode: Theta2_hat is
    ((2/tau) tan(omega tau/2))^2 (+4.2e-4 at 800 Hz) and Theta1_hat is unbiased to O(tau^2).

    Higher modes in the tip (FD plant) are unmodelled: released from the static shape,
    modes 2 and 3 bias Theta1_hat by -14 % and Theta2_hat by +0.3 % at 5 s; a ``warmup_s``
    of 0.3 s, by which they have decayed, brings both within 0.4 %.

    Parameters
    ----------
    sample_period_s : float
        tau [s], > 0.
    b11 : float
        Known modal input gain [m/(s^2 V)].
    differentiator : DifferentiatorSettings
        Lipschitz bound on the tip acceleration [m/s^2], gains and variant.
    gains : OneModeGains
        Gains of the estimator.
    output_gain : float
        c [m of tip per modal m], nonzero.
    align_half_sample : bool
        See above. Derived for the implicit variant; it removes part of the lag of the
        explicit one too (Theta1_hat -31 % -> -21 % at 10 kHz on the Ch. 3 plant).

    Attributes
    ----------
    channel_names : tuple of str
        ``('x1_hat_m', 'x2_hat_m_per_s')`` (modal) followed by :data:`ESTIMATE_CHANNELS`.
    """

    def __init__(self, sample_period_s: float, b11: float,
                 differentiator: DifferentiatorSettings,
                 gains: OneModeGains = OneModeGains(), output_gain: float = TIP_MODE_SHAPE,
                 align_half_sample: bool = True) -> None:
        if not isinstance(differentiator, DifferentiatorSettings):
            raise ValueError('differentiator must be a DifferentiatorSettings, got '
                             f'{type(differentiator).__name__}')
        self.output_gain = float(output_gain)
        if not (math.isfinite(self.output_gain) and self.output_gain != 0.0):
            raise ValueError(f'output_gain must be finite and nonzero, got {output_gain}')
        self.differentiator = LevantDifferentiator.from_settings(sample_period_s, differentiator)
        self.estimator = OneModeEstimator(sample_period_s, b11, gains)
        self.align_half_sample = bool(align_half_sample)
        self.sample_period_s = self.estimator.sample_period_s
        self.channel_names: tuple[str, ...] = ('x1_hat_m', 'x2_hat_m_per_s') + ESTIMATE_CHANNELS
        self._refused = 0
        self.reset()

    @property
    def rejected_updates(self) -> int:
        """Samples refused by the chain, the differentiator or the estimator."""
        return (self._refused + self.differentiator.rejected_updates
                + self.estimator.rejected_updates)

    @property
    def excitation_level(self) -> float:
        """lambda_min(M) of the estimator."""
        return self.estimator.excitation_level

    def reset(self, keep_parameters: bool = False) -> None:
        """Reset differentiator and estimator; ``keep_parameters`` keeps Theta_hat."""
        self.differentiator.reset()
        self.estimator.reset(keep_parameters)
        self._x1 = self._x2 = 0.0
        self._x1_prev = 0.0
        self._u_prev = 0.0
        self._started = False

    def _advance(self, y_tip_m: float, u: float) -> None:
        if not (math.isfinite(y_tip_m) and math.isfinite(u)):
            self._refused += 1
            return
        differentiator = self.differentiator
        before = differentiator.rejected_updates
        differentiator._advance(y_tip_m)
        if differentiator.rejected_updates != before:
            return
        inverse = 1.0 / self.output_gain
        x1 = differentiator._z0 * inverse
        x2 = differentiator._z1 * inverse
        if self.align_half_sample and self._started:
            x1_in = 0.5 * (x1 + self._x1_prev)
            u_in = 0.5 * (u + self._u_prev)
        else:
            x1_in = x1
            u_in = u
        self.estimator._advance(x1_in, x2, u_in)
        self._x1, self._x2 = x1, x2
        self._x1_prev = x1
        self._u_prev = u
        self._started = True

    def step(self, y_tip_m: float, u: float) -> NDArray[np.float64]:
        """Process sample k.

        Parameters
        ----------
        y_tip_m : float
            Measured tip displacement at t_k [m].
        u : float
            Voltage held over [t_k-1, t_k) [V].

        Returns
        -------
        ndarray, shape (6,)
            [x1_hat [m], x2_hat [m/s]] (modal, at t_k), then Theta1 [1/s], Theta2 [1/s^2],
            omega [rad/s], zeta [-].
        """
        self._advance(float(y_tip_m), float(u))
        return np.array([self._x1, self._x2] + self.estimator._outputs())

    def batch(self, y_tip_m: ArrayLike, u: ArrayLike) -> NDArray[np.float64]:
        """N samples -> (N, 6); identical to repeated :meth:`step`. ``u`` may be a scalar.

        The differentiator runs in its tight loop over the samples the chain accepts, then
        the estimator's ``batch`` over those the differentiator accepts, as ``step`` does.
        """
        y = np.asarray(y_tip_m, dtype=float).reshape(-1)
        voltage = np.broadcast_to(np.asarray(u, dtype=float), y.shape)
        previous = np.array([self._x1, self._x2] + self.estimator._outputs())
        accepted = np.isfinite(y) & np.isfinite(voltage)
        index = np.flatnonzero(accepted)
        self._refused += y.size - index.size
        z0, z1, refused = self.differentiator._advance_all(y[index].tolist())
        if refused:
            accepted[index[refused]] = False
            index = np.delete(index, refused)
            z0 = np.delete(np.array(z0), refused)
            z1 = np.delete(np.array(z1), refused)
        inverse = 1.0 / self.output_gain
        u_held = voltage[index]
        with np.errstate(over='ignore', invalid='ignore'):  # as float arithmetic in step
            x1 = np.asarray(z0, dtype=float) * inverse
            x2 = np.asarray(z1, dtype=float) * inverse
            if self.align_half_sample and index.size:
                x1_in = 0.5 * (x1 + np.concatenate([[self._x1_prev], x1[:-1]]))
                u_in = 0.5 * (u_held + np.concatenate([[self._u_prev], u_held[:-1]]))
                if not self._started:
                    x1_in[0], u_in[0] = x1[0], u_held[0]
            else:
                x1_in, u_in = x1, u_held
        rows = np.column_stack([x1, x2, self.estimator.batch(x1_in, x2, u_in)])
        if index.size:
            self._x1, self._x2 = float(x1[-1]), float(x2[-1])
            self._x1_prev, self._u_prev = float(x1[-1]), float(u_held[-1])
            self._started = True
        if index.size == y.size:
            return rows
        return hold_refused(rows, accepted, previous)
