"""Radial basis function network (RBFNN) estimate of the unknown dynamics, Ch. 5,
(5.13)-(5.19).

Fw_hat = Psi(uw)^T W_hat (5.17), uw = [x1, x2], Gaussian neurons (5.14), the filtered P, Q
of (5.18) and the stable weight law W_hat' = -Gamma_w (P W_hat - Q) (the sign of (5.19) as
printed makes the weights diverge; see the docs page). P and Q are advanced exactly for
linearly interpolated Psi Psi^T and Psi y; the weight law is then solved exactly over the
step with the means of P and Q over it. One compiled kernel, :func:`rbfnn_step`, serves
``step`` and, in a compiled loop, ``batch``.
"""

from __future__ import annotations

import math

from beam_msgs_py.checks import positive_number, positive_vector
import numba
import numpy as np
from numpy.typing import ArrayLike, NDArray

from beam_estimation.unknown_dynamics_model import (
    first_order_filter_coefficients,
    NominalModel,
    REJECTED,
    SampledEstimator,
    SAMPLES,
)

THESIS_RBF_CENTRES = np.array(
    [[-10.0, -10.0], [-5.0, -5.0], [0.0, 0.0], [5.0, 5.0], [10.0, 10.0]])
"""Centres mu_i of the Section 5.5 simulation, one row [x1 [m], x2 [m/s]] per neuron."""

# Slots of the scalar state after the counters; the arrays follow (see _state_views).
X2F, X2_PREV, TARGET_PREV = range(2, 5)
SCALAR_STATE = 5
# Slots of the scalar parameters; the centres, widths and gains follow.
(DECAY, W_PREV, W_NOW, INV_KF, K1, C1, B1, P_DECAY, P_PREV, P_NOW, HALF_PERIOD, FROM_FIRST,
 NEURONS) = range(13)
SCALAR_PARAMS = 13


@numba.njit(cache=True, error_model='numpy')
def _advance_weights(weights: NDArray[np.float64], p_sum: NDArray[np.float64],
                     q_sum: NDArray[np.float64], half_period: float) -> NDArray[np.float64]:
    """Exact solution of z' = -(S z - R) over one period for S = p_sum/2, R = q_sum/2 (the
    step means; the halving is folded into h/2). With S = V diag(lambda) V^T, x = lambda h:
    z_k = V (diag(e^-x) V^T z_(k-1) + diag(h (1 - e^-x)/x) V^T R)."""
    eigenvalues, vectors = np.linalg.eigh(p_sum)
    # lambda >= 0 up to round-off; phi1(x) = (1 - e^-x)/x -> 1 as x -> 0 from the clamp.
    x = np.maximum(eigenvalues * half_period, 1e-300)
    decay_minus_one = np.expm1(-x)
    modal = ((decay_minus_one + 1.0) * (weights @ vectors)
             - (half_period * decay_minus_one / x) * (q_sum @ vectors))
    return vectors @ modal


@numba.njit(cache=True, error_model='numpy')
def rbfnn_step(state: NDArray[np.float64], params: NDArray[np.float64], x1: float, x2: float,
               u: float, output: NDArray[np.float64]) -> None:
    """Sample k of (5.13)-(5.19) in the scaled state S = G P G, R = G Q, z = G^-1 W_hat.

    ``state`` holds the scalars, then z (n), S (n x n), R (n), G Psi and G Psi Psi^T G of the
    previous sample; ``params`` the scalars, then the centres' x1 and x2, -1/s_i^2 and G
    (see :func:`rbfnn_layout`). A refused sample leaves ``state`` and ``output`` as they were.
    """
    if not math.isfinite(x1 + x2 + u):
        state[REJECTED] += 1.0
        return
    n = int(params[NEURONS])
    weights, p, q, psi_prev, outer_prev = _state_views(state, n)
    at = SCALAR_PARAMS
    centre_x1 = params[at:at + n]
    centre_x2 = params[at + n:at + 2 * n]
    neg_inv_width_sq = params[at + 2 * n:at + 3 * n]
    gain_sqrt = params[at + 3 * n:at + 4 * n]
    started = state[SAMPLES] > 0.0
    if started:
        x2f = params[DECAY] * state[X2F] + params[W_PREV] * state[X2_PREV] + params[W_NOW] * x2
    elif params[FROM_FIRST] != 0.0:
        x2f = x2
    else:
        x2f = 0.0
    # y without its -b1 u term; u is held over the interval, so it enters both ends.
    target_state = (x2 - x2f) * params[INV_KF] + params[K1] * x1 + params[C1] * x2
    held = params[B1] * u
    if not math.isfinite(target_state - held):
        state[REJECTED] += 1.0
        return
    offset1 = x1 - centre_x1
    offset2 = x2 - centre_x2
    psi = gain_sqrt * np.exp((offset1 * offset1 + offset2 * offset2) * neg_inv_width_sq)
    outer = np.outer(psi, psi)
    if started:
        p_decay, p_prev, p_now = params[P_DECAY], params[P_PREV], params[P_NOW]
        new_p = (p_prev * outer_prev + p_decay * p) + p_now * outer
        new_q = p_decay * q + ((p_prev * (state[TARGET_PREV] - held)) * psi_prev
                               + (p_now * (target_state - held)) * psi)
        p_sum = p + new_p
        if not np.all(np.isfinite(p_sum)):
            state[REJECTED] += 1.0
            return
        new_weights = _advance_weights(weights, p_sum, q + new_q, params[HALF_PERIOD])
    else:
        new_p = p.copy()
        new_q = q.copy()
        new_weights = weights.copy()
    estimate = psi @ new_weights
    if not math.isfinite(estimate + x2f + np.sum(new_weights)):
        state[REJECTED] += 1.0
        return
    p[:, :] = new_p
    q[:] = new_q
    weights[:] = new_weights
    psi_prev[:] = psi
    outer_prev[:, :] = outer
    state[X2F] = x2f
    state[X2_PREV] = x2
    state[TARGET_PREV] = target_state
    state[SAMPLES] += 1.0
    output[0] = estimate


@numba.njit(cache=True, error_model='numpy')
def rbfnn_batch(state: NDArray[np.float64], params: NDArray[np.float64],
                x1: NDArray[np.float64], x2: NDArray[np.float64], u: NDArray[np.float64],
                output: NDArray[np.float64], out: NDArray[np.float64]) -> None:
    """:func:`rbfnn_step` over the samples; row k of ``out`` is the output after sample k."""
    for k in range(x1.shape[0]):
        rbfnn_step(state, params, x1[k], x2[k], u[k], output)
        out[k, 0] = output[0]


@numba.njit(cache=True)
def _state_views(state: NDArray[np.float64], n: int) -> tuple[NDArray[np.float64], ...]:
    """Views of z, S, R, G Psi_(k-1) and G Psi Psi^T G_(k-1) in the flat state."""
    at = SCALAR_STATE
    weights = state[at:at + n]
    p = state[at + n:at + n + n * n].reshape((n, n))
    at += n + n * n
    q = state[at:at + n]
    psi_prev = state[at + n:at + 2 * n]
    outer_prev = state[at + 2 * n:at + 2 * n + n * n].reshape((n, n))
    return weights, p, q, psi_prev, outer_prev


def rbfnn_state_size(n: int) -> int:
    """Length of the flat state of an n-neuron network."""
    return SCALAR_STATE + 3 * n + 2 * n * n


class RBFNetworkEstimator(SampledEstimator):
    """Radial basis function network estimate of Fw, (5.13)-(5.19).

    Fw_hat = Psi(uw)^T W_hat, Psi_i = exp(-|uw - mu_i|^2 / s_i^2), and

        P' = -l P + Psi Psi^T,
        Q' = -l Q + Psi y,   y = (x2 - x2f) / kf + k1 x1 + c1 x2 - b1 u,   (5.18)
        W_hat' = -Gamma_w (P W_hat - Q).                                  (5.19), stable sign

    Parameters
    ----------
    sample_period_s : float
        h [s], > 0.
    model : NominalModel, optional
        k1, c1, b1 of (5.3); default (2.110).
    centres : array_like, shape (n, 2)
        mu_i, one row [x1 [m], x2 [m/s]] per neuron; default :data:`THESIS_RBF_CENTRES`.
    widths : float or array_like, shape (n,)
        s_i, > 0, in the units of the norm of uw (the thesis mixes m and m/s); default 5.
    learning_gain : float or array_like, shape (n,)
        Diagonal of Gamma_w [1/s^2], > 0; default 1e4.
    forgetting_rate_per_s : float
        l [1/s], > 0; default 800.
    filter_time_constant_s : float
        kf of the x2 filter [s], > 0; default 0.001.
    start_from_first_sample : bool
        False (thesis): x2f(0) = 0. True: x2f(0) = x2(0).

    Attributes
    ----------
    channel_names : tuple of str
        ``('unknown_dynamics_mps2',)``: Fw_hat [m/s^2].
    rejected_updates, samples : int
        As for :class:`~beam_estimation.usde.USDE`.
    """

    channel_names = ('unknown_dynamics_mps2',)

    def __init__(self, sample_period_s: float, model: NominalModel | None = None, *,
                 centres: ArrayLike | None = None, widths: ArrayLike = 5.0,
                 learning_gain: ArrayLike = 1e4, forgetting_rate_per_s: float = 800.0,
                 filter_time_constant_s: float = 0.001,
                 start_from_first_sample: bool = False) -> None:
        super().__init__(sample_period_s, model)
        centre_array = np.array(THESIS_RBF_CENTRES if centres is None else centres,
                                dtype=float)
        if centre_array.ndim != 2 or centre_array.shape[1] != 2 or centre_array.shape[0] < 1:
            raise ValueError(f'centres must have shape (n, 2), got {centre_array.shape}')
        if not np.all(np.isfinite(centre_array)):
            raise ValueError('centres must be finite')
        n = centre_array.shape[0]
        self.centres = centre_array
        self.widths = positive_vector('widths', widths, n)
        self.learning_gain = positive_vector('learning_gain', learning_gain, n)
        self.forgetting_rate_per_s = positive_number('forgetting_rate_per_s',
                                                     forgetting_rate_per_s)
        self.filter_time_constant_s = positive_number('filter_time_constant_s',
                                                      filter_time_constant_s)
        self.start_from_first_sample = bool(start_from_first_sample)
        h = self.sample_period_s
        decay, prev, now, _ = first_order_filter_coefficients(self.filter_time_constant_s, h)
        # P' = -l P + v is (1/l) times the unit-gain filter of time constant 1/l.
        rate = self.forgetting_rate_per_s
        p_decay, p_prev, p_now, _ = first_order_filter_coefficients(1.0 / rate, h)
        m = self.model
        # The state is kept scaled by G = Gamma_w^(1/2): S = G P G, R = G Q, z = G^-1 W_hat,
        # so that z' = -(S z - R) has the symmetric matrix the exact step diagonalises.
        self._gain_sqrt = np.sqrt(self.learning_gain)
        self.kernel_params = np.concatenate([
            [decay, prev, now, 1.0 / self.filter_time_constant_s, m.stiffness, m.damping,
             m.input_gain, p_decay, p_prev / rate, p_now / rate, 0.5 * h,
             1.0 if self.start_from_first_sample else 0.0, n],
            centre_array[:, 0], centre_array[:, 1], -1.0 / self.widths ** 2, self._gain_sqrt])
        self.kernel_state = np.zeros(rbfnn_state_size(n))
        (self._scaled_weights, self._scaled_p, self._scaled_q, self._scaled_psi_prev,
         self._outer_prev) = _state_views(self.kernel_state, n)

    @property
    def weights(self) -> NDArray[np.float64]:
        """W_hat [m/s^2], one per neuron."""
        return self._gain_sqrt * self._scaled_weights

    @property
    def excitation_matrix(self) -> NDArray[np.float64]:
        """P of (5.18) [s], the exponentially weighted integral of Psi Psi^T."""
        g = self._gain_sqrt
        return self._scaled_p / g[:, None] / g[None, :]

    @property
    def correlation_vector(self) -> NDArray[np.float64]:
        """Q of (5.18) [m/s], the exponentially weighted integral of Psi y."""
        return self._scaled_q / self._gain_sqrt

    def regressor(self, x1: float, x2: float) -> NDArray[np.float64]:
        """Psi(uw) of (5.14) for uw = [x1 [m], x2 [m/s]]."""
        offset = np.array([x1, x2]) - self.centres
        return np.exp(-np.einsum('ij,ij->i', offset, offset) / self.widths ** 2)

    def _reset_state(self, keep_parameters: bool) -> None:
        kept = self._scaled_weights.copy()
        self.kernel_state[:] = 0.0
        if keep_parameters:
            self._scaled_weights[:] = kept

    def _run_one(self, x1: float, x2: float, u: float) -> None:
        rbfnn_step(self.kernel_state, self.kernel_params, x1, x2, u, self.output)

    def _run_many(self, x1: NDArray[np.float64], x2: NDArray[np.float64],
                  u: NDArray[np.float64], out: NDArray[np.float64]) -> None:
        rbfnn_batch(self.kernel_state, self.kernel_params, x1, x2, u, self.output, out)
