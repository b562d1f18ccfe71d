"""Gains of the three laws and the settings they share; the thesis's gains (Sec. 4.4)."""

from __future__ import annotations

from dataclasses import dataclass

from beam_msgs_py.checks import (
    finite_tuple,
    integer_in_range,
    nonnegative_number,
    one_of,
    positive_number,
    positive_tuple,
)

from beam_estimation.multi_mode.parameterisation import check_modes, METHODS
from beam_estimation.multi_mode.regressor import check_hold_order

MAX_MODAL_EVERY = 1_000_000
"""Largest ``modal_every_n_samples``."""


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
        positive_tuple('adaptation_gain', self.adaptation_gain)
        positive_tuple('initial_gain', self.initial_gain)
        nonnegative_number('gain_forgetting_rate_per_s', self.gain_forgetting_rate_per_s)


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
        positive_tuple('adaptation_gain', self.adaptation_gain)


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
        positive_tuple('initial_covariance', self.initial_covariance)


MethodGains = AdaptiveGains | GradientGains | LeastSquaresGains

GAIN_TYPES: dict[str, type] = {
    'adaptive': AdaptiveGains, 'gradient': GradientGains, 'ls': LeastSquaresGains}


def thesis_gains(method: str, n_modes: int) -> MethodGains:
    """The thesis's gains: Section 4.4.1 (Table 4.1) for n = 2, Section 4.4.2 for n = 1.

    The diagonal gains are ordered as Theta in (4.8).

    Raises
    ------
    ValueError
        For a method or number of modes the thesis gives no gains for (gradient and least
        squares with n = 1; n = 3).
    """
    one_of('method', method, METHODS)
    n = check_modes(n_modes)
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
        Lagrange order of the output interpolation, one of ``HOLD_ORDERS``.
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
        of the last extraction. Theta_hat, the excitation level and freezing are unaffected.
    """

    forgetting_rate_per_s: float = 0.01
    initial_parameters: tuple[float, ...] | None = None
    output_hold_order: int = 3
    freeze_threshold: float = 0.0
    monitor_forgetting_rate_per_s: float | None = None
    tip_mode_shape_values: tuple[float, ...] | None = None
    modal_every_n_samples: int = 1

    def __post_init__(self) -> None:
        nonnegative_number('forgetting_rate_per_s', self.forgetting_rate_per_s)
        if self.initial_parameters is not None:
            finite_tuple('initial_parameters', self.initial_parameters)
        check_hold_order(self.output_hold_order)
        nonnegative_number('freeze_threshold', self.freeze_threshold)
        if self.monitor_forgetting_rate_per_s is not None:
            positive_number('monitor_forgetting_rate_per_s',
                            self.monitor_forgetting_rate_per_s)
        shapes = self.tip_mode_shape_values
        if shapes is not None and any(
                value == 0.0 for value in finite_tuple('tip_mode_shape_values', shapes)):
            raise ValueError(f'tip_mode_shape_values must be non-zero, got {shapes!r}')
        integer_in_range('modal_every_n_samples', self.modal_every_n_samples, 1,
                         MAX_MODAL_EVERY)
