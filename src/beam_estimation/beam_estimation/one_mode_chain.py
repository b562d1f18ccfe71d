"""Tip displacement in, one-mode estimates out: Levant differentiator (3.3) + (3.5)-(3.9).

:class:`OneModeChain` is what the ``one_mode_estimator`` node runs and what offline replay
reuses. The tip y is divided by the tip mode shape W1(L), differentiated, and fed with the
voltage to :class:`~beam_estimation.one_mode_estimator.OneModeEstimator`; with
``align_half_sample`` the displacement and voltage are averaged over the last two samples so
that they sit on the differentiator's half-sample grid (why: the docs page
docs/estimation-one-mode-and-unknown-dynamics.md). One compiled kernel,
:func:`one_mode_chain_step`, serves ``step`` and, in a compiled loop, ``batch``.
"""

from __future__ import annotations

import math

from beam_msgs_py.checks import finite_number
import numba
import numpy as np
from numpy.typing import ArrayLike, NDArray

from beam_estimation.differentiator import (
    DifferentiatorSettings,
    levant_step,
    LevantDifferentiator,
)
from beam_estimation.differentiator import Z0 as DIFF_Z0
from beam_estimation.differentiator import Z1 as DIFF_Z1
from beam_estimation.one_mode_estimator import one_mode_outputs, one_mode_step, OneModeEstimator
from beam_estimation.one_mode_gains import ESTIMATE_CHANNELS, OneModeGains, TIP_MODE_SHAPE

# Slots of the chain's own state: modal x1_hat, x2_hat at t_k, x1_hat and u of the last
# accepted sample, started (0/1), samples the chain refused.
X1, X2, X1_PREV, U_PREV, STARTED, REFUSED = range(6)
# Slots of its parameters: 1 / W1(L), align (0/1).
INVERSE_SHAPE, ALIGN = range(2)


@numba.njit(cache=True, error_model='numpy')
def one_mode_chain_step(chain: NDArray[np.float64], chain_params: NDArray[np.float64],
                        levant: NDArray[np.float64], levant_params: NDArray[np.float64],
                        estimator: NDArray[np.float64], estimator_params: NDArray[np.float64],
                        y: float, u: float, out: NDArray[np.float64]) -> None:
    """Sample k of the chain; ``out`` (6,) = [x1_hat, x2_hat, Theta1, Theta2, omega, zeta]."""
    if not (math.isfinite(y) and math.isfinite(u)):
        chain[REFUSED] += 1.0
    elif levant_step(levant, levant_params, y):
        inverse = chain_params[INVERSE_SHAPE]
        x1 = levant[DIFF_Z0] * inverse
        x2 = levant[DIFF_Z1] * inverse
        if chain_params[ALIGN] != 0.0 and chain[STARTED] != 0.0:
            x1_in = 0.5 * (x1 + chain[X1_PREV])
            u_in = 0.5 * (u + chain[U_PREV])
        else:
            x1_in = x1
            u_in = u
        one_mode_step(estimator, estimator_params, x1_in, x2, u_in)
        chain[X1] = x1
        chain[X2] = x2
        chain[X1_PREV] = x1
        chain[U_PREV] = u
        chain[STARTED] = 1.0
    out[0] = chain[X1]
    out[1] = chain[X2]
    one_mode_outputs(estimator, out[2:])


@numba.njit(cache=True, error_model='numpy')
def one_mode_chain_batch(chain: NDArray[np.float64], chain_params: NDArray[np.float64],
                         levant: NDArray[np.float64], levant_params: NDArray[np.float64],
                         estimator: NDArray[np.float64],
                         estimator_params: NDArray[np.float64], y: NDArray[np.float64],
                         u: NDArray[np.float64], out: NDArray[np.float64]) -> None:
    """:func:`one_mode_chain_step` over the samples, row k of ``out`` for sample k."""
    for k in range(y.shape[0]):
        one_mode_chain_step(chain, chain_params, levant, levant_params, estimator,
                            estimator_params, y[k], u[k], out[k])


class OneModeChain:
    """Levant differentiator (3.3) and :class:`OneModeEstimator`, driven by the tip signal.

    The measured tip displacement is y = W1(L) x1, W1(L) = ``tip_mode_shape`` = -2 by
    default (mode shapes normalised as (2.107), so that b11 = z1/m11 is the thesis's modal
    input gain). The chain differentiates y, with the Lipschitz bound in tip units, and
    divides both estimates by W1(L): the estimator works in modal units.

    Parameters
    ----------
    sample_period_s : float
        tau [s], > 0.
    model_input_gain : float
        Known modal input gain b11 [m/(s^2 V)].
    differentiator : DifferentiatorSettings
        Lipschitz bound on the tip acceleration [m/s^2], gains and variant.
    gains : OneModeGains
        Gains of the estimator.
    tip_mode_shape : float
        W1(L) [m of tip per modal m], nonzero.
    align_half_sample : bool
        Feed the estimator (x1_hat_k + x1_hat_k-1)/2 and (u_k + u_k-1)/2 with x2_hat_k, all on
        the grid t_k - tau/2 (derived for the implicit variant; it helps the explicit too).

    Attributes
    ----------
    channel_names : tuple of str
        ``('x1_hat_m', 'x2_hat_m_per_s')`` (modal) followed by
        :data:`~beam_estimation.one_mode_gains.ESTIMATE_CHANNELS`.
    """

    def __init__(self, sample_period_s: float, model_input_gain: float,
                 differentiator: DifferentiatorSettings,
                 gains: OneModeGains = OneModeGains(),
                 tip_mode_shape: float = TIP_MODE_SHAPE,
                 align_half_sample: bool = True) -> None:
        if not isinstance(differentiator, DifferentiatorSettings):
            raise ValueError('differentiator must be a DifferentiatorSettings, got '
                             f'{type(differentiator).__name__}')
        self.tip_mode_shape = finite_number('tip_mode_shape', tip_mode_shape)
        if self.tip_mode_shape == 0.0:
            raise ValueError(f'tip_mode_shape must be nonzero, got {tip_mode_shape!r}')
        self.differentiator = LevantDifferentiator.from_settings(sample_period_s, differentiator)
        self.estimator = OneModeEstimator(sample_period_s, model_input_gain, gains)
        self.align_half_sample = bool(align_half_sample)
        self.sample_period_s = self.estimator.sample_period_s
        self.channel_names: tuple[str, ...] = ('x1_hat_m', 'x2_hat_m_per_s') + ESTIMATE_CHANNELS
        self.kernel_params = np.array([1.0 / self.tip_mode_shape,
                                       1.0 if self.align_half_sample else 0.0])
        self.kernel_state = np.zeros(6)
        self.reset()

    @property
    def rejected_updates(self) -> int:
        """Samples refused by the chain, the differentiator or the estimator."""
        return (int(self.kernel_state[REFUSED]) + self.differentiator.rejected_updates
                + self.estimator.rejected_updates)

    @property
    def excitation_level(self) -> float:
        """lambda_min(M) of the estimator."""
        return self.estimator.excitation_level

    def reset(self, keep_parameters: bool = False) -> None:
        """Reset differentiator and estimator; ``keep_parameters`` keeps Theta_hat."""
        self.differentiator.reset()
        self.estimator.reset(keep_parameters)
        self.kernel_state[:REFUSED] = 0.0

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
        out = np.empty(6)
        d, e = self.differentiator, self.estimator
        one_mode_chain_step(self.kernel_state, self.kernel_params, d.kernel_state,
                            d.kernel_params, e.kernel_state, e.kernel_params, float(y_tip_m),
                            float(u), out)
        return out

    def batch(self, y_tip_m: ArrayLike, u: ArrayLike) -> NDArray[np.float64]:
        """N samples -> (N, 6): :meth:`step` repeated, in one kernel. ``u`` may be a scalar."""
        y = np.ascontiguousarray(np.asarray(y_tip_m, dtype=float).reshape(-1))
        voltage = np.ascontiguousarray(np.broadcast_to(np.asarray(u, dtype=float), y.shape))
        out = np.empty((y.size, 6))
        d, e = self.differentiator, self.estimator
        one_mode_chain_batch(self.kernel_state, self.kernel_params, d.kernel_state,
                             d.kernel_params, e.kernel_state, e.kernel_params, y, voltage, out)
        return out
