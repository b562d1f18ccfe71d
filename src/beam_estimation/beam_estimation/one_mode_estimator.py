"""Adaptive estimator of the one-mode damping and stiffness of Ch. 3, (3.5)-(3.9).

Model x1' = x2, x2' = -Theta1 x2 - Theta2 x1 + b11 u with Theta1 [1/s], Theta2 [1/s^2]
unknown and the modal input gain b11 [m/(s^2 V)] known. Filters (3.5), regression (3.6),
auxiliary filters M, N (3.7) and the stable adaptive law Theta_hat' = -Gamma (M Theta_hat - N),
solved exactly over each step. The choices where the thesis is inconsistent (the sign of
(3.9), the input term, the discretisation, warm-up and freezing) are explained in
docs/estimation-one-mode-and-unknown-dynamics.md.

The per-sample law is one compiled kernel, :func:`one_mode_step`: ``step`` calls it once,
``batch`` in a compiled loop, and :mod:`beam_estimation.one_mode_chain` from its own loop.
"""

from __future__ import annotations

import math

from beam_msgs_py.checks import finite_number, one_of, positive_number
import numba
import numpy as np
from numpy.typing import ArrayLike, NDArray

from beam_estimation import exact_kernels, exact_steps
from beam_estimation.one_mode_gains import (
    ESTIMATE_CHANNELS,
    filter_weights,
    LAWS,
    OneModeGains,
)

# Slots of the state array.
(X1F, X2F, UF, X1_PREV, X2_PREV, M11, M12, M22, N1, N2, P11, P12, P22, Q1, Q2, THETA1, THETA2,
 EXCITATION, FROZEN, INDEX, REJECTED) = range(21)
STATE_SIZE = 21
# Slots of the parameter array.
(DECAY, W_PREV, W_NOW, U_GAIN, INV_KF, FORGET, HALF_TAU, FORGET_HALF_TAU, G1, G2, TAU, SIGN,
 WARMUP, INPUT_GAIN, THRESHOLD) = range(15)

_adaptation_step_2x2 = exact_kernels.adaptation_step_2x2
_lambda_min_2x2 = exact_kernels.lambda_min_2x2
_forgetting_trapezoid = exact_kernels.forgetting_trapezoid


@numba.njit(cache=True, error_model='numpy')
def one_mode_outputs(state: NDArray[np.float64], out: NDArray[np.float64]) -> None:
    """[Theta1, Theta2, omega, zeta] of ``state`` into ``out`` (omega, zeta 0 if Theta2 <= 0)."""
    theta1 = state[THETA1]
    theta2 = state[THETA2]
    omega = math.sqrt(theta2) if theta2 > 0.0 else 0.0
    out[0] = theta1
    out[1] = theta2
    out[2] = omega
    out[3] = theta1 / (2.0 * omega) if omega > 0.0 else 0.0


@numba.njit(cache=True, error_model='numpy')
def one_mode_step(state: NDArray[np.float64], params: NDArray[np.float64], x1: float,
                  x2: float, u: float) -> bool:
    """Sample k: advance the filters from t_k-1 to t_k, then M, N and Theta_hat.

    Returns False, leaving ``state`` as it was (but for the refusal count), if an input or
    the update is not finite.
    """
    if not (math.isfinite(x1) and math.isfinite(x2) and math.isfinite(u)):
        state[REJECTED] += 1.0
        return False
    k = state[INDEX]
    if k == 0.0:
        x1f = x2f = uf = 0.0                     # (3.5): x_if(0) = 0
    else:
        decay = params[DECAY]
        x1f = decay * state[X1F] + params[W_PREV] * state[X1_PREV] + params[W_NOW] * x1
        x2f = decay * state[X2F] + params[W_PREV] * state[X2_PREV] + params[W_NOW] * x2
        uf = decay * state[UF] + params[U_GAIN] * u
    m11, m12, m22 = state[M11], state[M12], state[M22]
    n1, n2 = state[N1], state[N2]
    p11 = p12 = p22 = q1 = q2 = 0.0
    theta1, theta2 = state[THETA1], state[THETA2]
    excitation = state[EXCITATION]
    frozen = True
    warmup = params[WARMUP]
    if k >= warmup:
        target = (x2 - x2f) * params[INV_KF] - params[INPUT_GAIN] * uf
        # Psi_f = [-x2f, -x1f]
        p11 = x2f * x2f
        p12 = x2f * x1f
        p22 = x1f * x1f
        q1 = -x2f * target
        q2 = -x1f * target
        if k > warmup:                           # trapezoid from the previous integrand
            forget = params[FORGET]
            old = params[FORGET_HALF_TAU]
            new = params[HALF_TAU]
            m11 = _forgetting_trapezoid(m11, state[P11], p11, forget, old, new)
            m12 = _forgetting_trapezoid(m12, state[P12], p12, forget, old, new)
            m22 = _forgetting_trapezoid(m22, state[P22], p22, forget, old, new)
            n1 = _forgetting_trapezoid(n1, state[Q1], q1, forget, old, new)
            n2 = _forgetting_trapezoid(n2, state[Q2], q2, forget, old, new)
        excitation = _lambda_min_2x2(m11, m12, m22)
        frozen = excitation < params[THRESHOLD]
        if not frozen:
            theta1, theta2 = _adaptation_step_2x2(
                theta1, theta2, m11, m12, m22, n1, n2, params[G1], params[G2], params[TAU],
                params[SIGN])
    if not (math.isfinite(x1f) and math.isfinite(x2f) and math.isfinite(uf)
            and math.isfinite(m11) and math.isfinite(m12) and math.isfinite(m22)
            and math.isfinite(n1) and math.isfinite(n2) and math.isfinite(p11)
            and math.isfinite(p12) and math.isfinite(p22) and math.isfinite(q1)
            and math.isfinite(q2) and math.isfinite(theta1) and math.isfinite(theta2)
            and math.isfinite(excitation)):
        state[REJECTED] += 1.0
        return False
    state[X1F], state[X2F], state[UF] = x1f, x2f, uf
    state[X1_PREV], state[X2_PREV] = x1, x2
    state[M11], state[M12], state[M22], state[N1], state[N2] = m11, m12, m22, n1, n2
    state[P11], state[P12], state[P22], state[Q1], state[Q2] = p11, p12, p22, q1, q2
    state[THETA1], state[THETA2] = theta1, theta2
    state[EXCITATION] = excitation
    state[FROZEN] = 1.0 if frozen else 0.0
    state[INDEX] = k + 1.0
    return True


@numba.njit(cache=True, error_model='numpy')
def one_mode_batch(state: NDArray[np.float64], params: NDArray[np.float64],
                   x1: NDArray[np.float64], x2: NDArray[np.float64], u: NDArray[np.float64],
                   out: NDArray[np.float64]) -> None:
    """:func:`one_mode_step` over the samples; row k of ``out`` the outputs after sample k."""
    for k in range(x1.shape[0]):
        one_mode_step(state, params, x1[k], x2[k], u[k])
        one_mode_outputs(state, out[k])


def exact_adaptation_step(theta: ArrayLike, m: ArrayLike, n: ArrayLike, gamma: ArrayLike,
                          tau: float, law: str = 'stable') -> NDArray[np.float64]:
    """One exact step of Theta' = -Gamma (M Theta - N) (or +, ``law='printed'``), M, N held.

    Theta(tau) = exp(-Gamma M tau) Theta + tau phi1(-Gamma M tau) Gamma N, phi1(z) = (e^z - 1)/z,
    valid for singular M too (:func:`beam_estimation.exact_steps.adaptation_step_2x2`).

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
        One of :data:`~beam_estimation.one_mode_gains.LAWS`.

    Returns
    -------
    ndarray, shape (2,)
        Theta_hat after the step.
    """
    theta = np.asarray(theta, dtype=float)
    m = np.asarray(m, dtype=float)
    n = np.asarray(n, dtype=float)
    gamma = np.asarray(gamma, dtype=float)
    sign = 1.0 if one_of('law', law, LAWS) == 'stable' else -1.0
    return np.array(exact_steps.adaptation_step_2x2(
        float(theta[0]), float(theta[1]), float(m[0, 0]), float(m[0, 1]), float(m[1, 1]),
        float(n[0]), float(n[1]), math.sqrt(gamma[0]), math.sqrt(gamma[1]), float(tau), sign))


class OneModeEstimator:
    """Adaptive estimator of the one-mode damping and stiffness, (3.5)-(3.9).

    Parameters
    ----------
    sample_period_s : float
        tau [s], > 0.
    model_input_gain : float
        Known modal input gain b11 = z1/m11 [m/(s^2 V)] (modal m per second squared per volt).
    gains : OneModeGains
        Gamma, kf, l, Theta_hat(0), freeze threshold, warm-up and law sign.

    Attributes
    ----------
    channel_names : tuple of str
        :data:`~beam_estimation.one_mode_gains.ESTIMATE_CHANNELS`: Theta1 [1/s],
        Theta2 [1/s^2], omega = Theta2^(1/2) [rad/s] and zeta = Theta1 / (2 omega) [-].
        omega and zeta are published as 0 while Theta2_hat <= 0.
    kernel_state, kernel_params : ndarray
        The state and the constants :func:`one_mode_step` works on (slots named above).
    """

    def __init__(self, sample_period_s: float, model_input_gain: float,
                 gains: OneModeGains = OneModeGains()) -> None:
        self.sample_period_s = positive_number('sample_period_s', sample_period_s)
        self.model_input_gain = finite_number('model_input_gain', model_input_gain)
        if not isinstance(gains, OneModeGains):
            raise ValueError(f'gains must be a OneModeGains, got {type(gains).__name__}')
        self.gains = gains
        self.channel_names: tuple[str, ...] = ESTIMATE_CHANNELS
        tau = self.sample_period_s
        kf = gains.filter_time_constant_s
        decay, w_prev, w_now, u_gain = filter_weights(tau / kf, gains.filter_method)
        forget = math.exp(-gains.forgetting_rate_per_s * tau)
        params = np.zeros(15)
        params[[DECAY, W_PREV, W_NOW, U_GAIN]] = decay, w_prev, w_now, u_gain
        params[INV_KF] = 1.0 / kf
        params[FORGET] = forget
        params[HALF_TAU] = 0.5 * tau
        params[FORGET_HALF_TAU] = forget * (0.5 * tau)
        params[G1] = math.sqrt(gains.adaptation_gain[0])
        params[G2] = math.sqrt(gains.adaptation_gain[1])
        params[TAU] = tau
        params[SIGN] = 1.0 if gains.law == 'stable' else -1.0
        params[WARMUP] = math.ceil(gains.warmup_duration_s / tau - 1e-9)
        params[INPUT_GAIN] = self.model_input_gain
        params[THRESHOLD] = gains.excitation_threshold
        self.kernel_params = params
        self.kernel_state = np.zeros(STATE_SIZE)
        self.reset()

    def reset(self, keep_parameters: bool = False) -> None:
        """Back to the initial state: zero filters and M, N; the next sample is k = 0.

        Parameters
        ----------
        keep_parameters : bool
            Keep Theta_hat (e.g. after a long data gap) instead of restoring
            ``gains.initial_parameters``.
        """
        state = self.kernel_state
        kept = state[[THETA1, THETA2, REJECTED]]
        state[:] = 0.0
        if keep_parameters:
            state[THETA1], state[THETA2] = kept[0], kept[1]
        else:
            state[THETA1], state[THETA2] = self.gains.initial_parameters
        state[REJECTED] = kept[2]
        state[FROZEN] = 1.0

    @property
    def rejected_updates(self) -> int:
        """Samples refused because an input or the update was not finite; such a sample
        leaves every state as it was (and does not count as a sample)."""
        return int(self.kernel_state[REJECTED])

    @property
    def sample_index(self) -> int:
        """Accepted samples since the last reset."""
        return int(self.kernel_state[INDEX])

    @property
    def excitation_level(self) -> float:
        """lambda_min(M) after the last accepted sample (0 before any)."""
        return float(self.kernel_state[EXCITATION])

    @property
    def frozen(self) -> bool:
        """Whether Theta_hat was held at the last sample (warm-up or low excitation)."""
        return bool(self.kernel_state[FROZEN])

    @property
    def parameters(self) -> NDArray[np.float64]:
        """Theta_hat = [Theta1 [1/s], Theta2 [1/s^2]]."""
        return self.kernel_state[[THETA1, THETA2]]

    @property
    def auxiliary(self) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """(M (2, 2), N (2,)) of (3.7) after the last accepted sample."""
        s = self.kernel_state
        return np.array([[s[M11], s[M12]], [s[M12], s[M22]]]), s[[N1, N2]]

    @property
    def filtered_states(self) -> NDArray[np.float64]:
        """[x1f [m], x2f [m/s], uf [V]] of (3.5) after the last accepted sample."""
        return self.kernel_state[[X1F, X2F, UF]]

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
        one_mode_step(self.kernel_state, self.kernel_params, float(x1_hat), float(x2_hat),
                      float(u))
        out = np.empty(4)
        one_mode_outputs(self.kernel_state, out)
        return out

    def batch(self, x1_hat: ArrayLike, x2_hat: ArrayLike, u: ArrayLike) -> NDArray[np.float64]:
        """N samples (N,) each -> (N, 4) estimates: :meth:`step` repeated, in one kernel.

        ``u`` may be a scalar, held for every sample.
        """
        x1 = np.asarray(x1_hat, dtype=float).reshape(-1)
        x2 = np.asarray(x2_hat, dtype=float).reshape(-1)
        if x2.shape != x1.shape:
            raise ValueError(f'x1_hat and x2_hat differ in length: {x1.size}, {x2.size}')
        voltage = np.ascontiguousarray(np.broadcast_to(np.asarray(u, dtype=float), x1.shape))
        out = np.empty((x1.size, 4))
        one_mode_batch(self.kernel_state, self.kernel_params, np.ascontiguousarray(x1),
                       np.ascontiguousarray(x2), voltage, out)
        return out
