"""Settings of the one-mode estimator of Ch. 3: gains (3.5)-(3.9) and filter coefficients.

Shared by :mod:`beam_estimation.one_mode_estimator`, :mod:`beam_estimation.one_mode_chain`
and the Ch. 6 adaptive controller (which uses :func:`filter_weights`).
"""

from __future__ import annotations

from dataclasses import dataclass
import math

from beam_msgs_py.checks import (
    finite_pair,
    nonnegative_number,
    one_of,
    positive_number,
    positive_tuple,
)
from beam_msgs_py.thesis import ONE_MODE_MODEL

FILTER_METHODS = ('trapezoidal', 'first_order_hold')
"""Discretisations of the filters (3.5); see :func:`filter_weights`."""

LAWS = ('stable', 'printed')
"""'stable': Theta_hat' = -Gamma W (used); 'printed': +Gamma W as (3.9) prints it."""

TIP_MODE_SHAPE = ONE_MODE_MODEL.tip_mode_shape[0]
"""W1(L) [m per modal m]: the tip value of the first mode shape normalised as (2.107), (A.21)."""

ESTIMATE_CHANNELS = ('theta1_per_s', 'theta2_per_s2', 'omega_rad_per_s', 'zeta')
"""Published quantities of :class:`~beam_estimation.one_mode_estimator.OneModeEstimator`."""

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
        Theta_hat is frozen while lambda_min(M) is below it (M mixes units: M11 [m^2/s],
        M12 [m^2], M22 [m^2 s]), >= 0; 0 never freezes.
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
        positive_tuple('adaptation_gain', self.adaptation_gain, 2)
        positive_number('filter_time_constant_s', self.filter_time_constant_s)
        nonnegative_number('forgetting_rate_per_s', self.forgetting_rate_per_s)
        finite_pair('initial_parameters', self.initial_parameters)
        nonnegative_number('excitation_threshold', self.excitation_threshold)
        if self.warmup_s is not None:
            nonnegative_number('warmup_s', self.warmup_s)
        one_of('filter_method', self.filter_method, FILTER_METHODS)
        one_of('law', self.law, LAWS)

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
