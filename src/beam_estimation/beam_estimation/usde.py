"""Unknown system dynamics estimator (USDE) of Ch. 5, (5.4)-(5.5), and its bound (5.6).

Filters kf x1f' + x1f = x1, kf x2f' + x2f = x2, kf uf' + uf = u (5.4), zero initial states,
and Fw_hat = (x2 - x2f) / kf + k1 x1f + c1 x2f - b1 uf (5.5). Each filter is advanced
exactly for its intersample input (u held, x1 and x2 linear between samples), so the term
(x2 - x2f)/kf is exactly x2f'(t_k) of the interpolant; see the docs page. One compiled
kernel, :func:`usde_step`, serves ``step`` and, in a compiled loop, ``batch``.
"""

from __future__ import annotations

import math

from beam_msgs_py.checks import nonnegative_number, positive_number
import numba
import numpy as np
from numpy.typing import ArrayLike, NDArray

from beam_estimation.unknown_dynamics_model import (
    first_order_filter_coefficients,
    NominalModel,
    REJECTED,
    SampledEstimator,
    SAMPLES,
    usde_error_bound,
)

# Slots of the state after the counters: filters and the previous samples.
X1F, X2F, UF, X1_PREV, X2_PREV = range(2, 7)
# Slots of the parameters.
DECAY, W_PREV, W_NOW, W_HELD, INV_KF, K1, C1, B1, FROM_FIRST = range(9)


@numba.njit(cache=True, error_model='numpy')
def usde_step(state: NDArray[np.float64], params: NDArray[np.float64], x1: float, x2: float,
              u: float, output: NDArray[np.float64]) -> None:
    """Sample k of (5.4)-(5.5); a refused sample leaves ``state`` and ``output`` as they were."""
    if not math.isfinite(x1 + x2 + u):
        state[REJECTED] += 1.0
        return
    if state[SAMPLES] > 0.0:
        decay, prev, now = params[DECAY], params[W_PREV], params[W_NOW]
        x1f = decay * state[X1F] + prev * state[X1_PREV] + now * x1
        x2f = decay * state[X2F] + prev * state[X2_PREV] + now * x2
        uf = decay * state[UF] + params[W_HELD] * u
    elif params[FROM_FIRST] != 0.0:
        x1f, x2f, uf = x1, x2, u
    else:
        x1f = x2f = uf = 0.0
    estimate = ((x2 - x2f) * params[INV_KF] + params[K1] * x1f + params[C1] * x2f
                - params[B1] * uf)
    if not math.isfinite(estimate + x1f + x2f + uf):
        state[REJECTED] += 1.0
        return
    state[X1F] = x1f
    state[X2F] = x2f
    state[UF] = uf
    state[X1_PREV] = x1
    state[X2_PREV] = x2
    state[SAMPLES] += 1.0
    output[0] = estimate


@numba.njit(cache=True, error_model='numpy')
def usde_batch(state: NDArray[np.float64], params: NDArray[np.float64],
               x1: NDArray[np.float64], x2: NDArray[np.float64], u: NDArray[np.float64],
               output: NDArray[np.float64], out: NDArray[np.float64]) -> None:
    """:func:`usde_step` over the samples; row k of ``out`` is the output after sample k."""
    for k in range(x1.shape[0]):
        usde_step(state, params, x1[k], x2[k], u[k], output)
        out[k, 0] = output[0]


class USDE(SampledEstimator):
    """Unknown system dynamics estimator (5.4)-(5.5).

    In continuous time Fw_hat = Fwf + x2(0) e^(-t/kf) / kf, Fwf the filtered Fw (proof of
    Lemma 5.1); the bound (5.6) is :meth:`predicted_error_bound`. kf is the only tuning.

    Parameters
    ----------
    sample_period_s : float
        h [s], > 0.
    model : NominalModel, optional
        k1, c1, b1 of (5.3); default (2.110).
    filter_time_constant_s : float
        kf [s], > 0; 0.001 in the Section 5.5 simulation, 0.002 in the Section 5.6
        experiment.
    start_from_first_sample : bool
        False (thesis): zero filter states, so Fw_hat(0) = x2(0) / kf. True: the filters
        start at the first sample, x1f = x1(0), x2f = x2(0), uf = u(0), so
        Fw_hat(0) = k1 x1(0) + c1 x2(0) - b1 u(0); useful when starting during motion.

    Attributes
    ----------
    channel_names : tuple of str
        ``('unknown_dynamics_mps2',)``: Fw_hat [m/s^2].
    rejected_updates : int
        Refused samples since the last reset.
    samples : int
        Accepted samples since the last reset.
    """

    channel_names = ('unknown_dynamics_mps2',)

    def __init__(self, sample_period_s: float, model: NominalModel | None = None, *,
                 filter_time_constant_s: float = 0.001,
                 start_from_first_sample: bool = False) -> None:
        super().__init__(sample_period_s, model)
        self.filter_time_constant_s = positive_number('filter_time_constant_s',
                                                      filter_time_constant_s)
        self.start_from_first_sample = bool(start_from_first_sample)
        decay, prev, now, held = first_order_filter_coefficients(self.filter_time_constant_s,
                                                                 self.sample_period_s)
        m = self.model
        self.kernel_params = np.array([
            decay, prev, now, held, 1.0 / self.filter_time_constant_s, m.stiffness, m.damping,
            m.input_gain, 1.0 if self.start_from_first_sample else 0.0])
        self.kernel_state = np.zeros(7)

    @property
    def filter_states(self) -> NDArray[np.float64]:
        """[x1f [m], x2f [m/s], uf [V]] of (5.4) at the last accepted sample."""
        return self.kernel_state[X1F:UF + 1].copy()

    def predicted_error_bound(self, time_s: ArrayLike, derivative_bound: float,
                              initial_error: float) -> NDArray[np.float64]:
        """Lemma 5.1 bound (5.6) with this estimator's kf; see :func:`usde_error_bound`."""
        return usde_error_bound(time_s, self.filter_time_constant_s, derivative_bound,
                                initial_error)

    def ultimate_error_bound(self, derivative_bound: float) -> float:
        """kf Fw_bar [m/s^2]: the t -> infinity limit of (5.6) for sup|dFw/dt| <= Fw_bar."""
        return self.filter_time_constant_s * nonnegative_number('derivative_bound',
                                                                derivative_bound)

    def _reset_state(self, keep_parameters: bool) -> None:
        # No adapted parameters: keep_parameters changes nothing.
        self.kernel_state[:] = 0.0

    def _run_one(self, x1: float, x2: float, u: float) -> None:
        usde_step(self.kernel_state, self.kernel_params, x1, x2, u, self.output)

    def _run_many(self, x1: NDArray[np.float64], x2: NDArray[np.float64],
                  u: NDArray[np.float64], out: NDArray[np.float64]) -> None:
        usde_batch(self.kernel_state, self.kernel_params, x1, x2, u, self.output, out)
