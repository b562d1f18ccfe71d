"""Third-order extended state observer (ESO) of Ch. 5, (5.20)-(5.21).

With x3 = Fw as an extra state (5.20), the observer estimates [x1, x2, x3] from x1 and u
(and, in the form printed as (5.21), the measured x2), its error poles all at -omega_o.
It is LTI in its inputs and is advanced exactly, u held and x1 (x2) linear between samples.
One compiled kernel, :func:`eso_step`, serves ``step`` and, in a compiled loop, ``batch``.
"""

from __future__ import annotations

import math

from beam_msgs_py.checks import nonnegative_number, positive_number
import numba
import numpy as np
from numpy.typing import NDArray

from beam_estimation.unknown_dynamics_model import (
    hold_discretisation,
    NominalModel,
    REJECTED,
    SampledEstimator,
    SAMPLES,
)

# Slots of the state after the counters: x_hat (3), then the previous measured x1 (and x2).
STATE, MEASURED_PREV = 2, 5
# Slots of the parameters.
MEASURED_VELOCITY, FROM_FIRST = range(2)


@numba.njit(cache=True, error_model='numpy')
def eso_step(state: NDArray[np.float64], params: NDArray[np.float64],
             update: NDArray[np.float64], x1: float, x2: float, u: float,
             output: NDArray[np.float64]) -> None:
    """Sample k: x_hat_k = update @ [x_hat_(k-1), measured_(k-1), measured_k, u].

    ``output`` = [x3_hat, x1_hat, x2_hat]; a refused sample leaves state and output as they
    were.
    """
    measured_velocity = params[MEASURED_VELOCITY] != 0.0
    if not math.isfinite(x1 + u) or (measured_velocity and not math.isfinite(x2)):
        state[REJECTED] += 1.0
        return
    count = 2 if measured_velocity else 1
    if state[SAMPLES] > 0.0:
        stacked = np.empty(4 + 2 * count)
        stacked[:3] = state[STATE:STATE + 3]
        stacked[3:3 + count] = state[MEASURED_PREV:MEASURED_PREV + count]
        stacked[3 + count] = x1
        if measured_velocity:
            stacked[6] = x2
        stacked[3 + 2 * count] = u
        new = update @ stacked
        s0, s1, s2 = new[0], new[1], new[2]
    elif params[FROM_FIRST] != 0.0:
        s0, s1, s2 = x1, (x2 if measured_velocity else 0.0), 0.0
    else:
        s0 = s1 = s2 = 0.0
    if not math.isfinite(s2 + s0 + s1):
        state[REJECTED] += 1.0
        return
    state[STATE] = s0
    state[STATE + 1] = s1
    state[STATE + 2] = s2
    state[MEASURED_PREV] = x1
    if measured_velocity:
        state[MEASURED_PREV + 1] = x2
    state[SAMPLES] += 1.0
    output[0] = s2
    output[1] = s0
    output[2] = s1


@numba.njit(cache=True, error_model='numpy')
def eso_batch(state: NDArray[np.float64], params: NDArray[np.float64],
              update: NDArray[np.float64], x1: NDArray[np.float64], x2: NDArray[np.float64],
              u: NDArray[np.float64], output: NDArray[np.float64],
              out: NDArray[np.float64]) -> None:
    """:func:`eso_step` over the samples; row k of ``out`` is the output after sample k."""
    for k in range(x1.shape[0]):
        eso_step(state, params, update, x1[k], x2[k], u[k], output)
        out[k, :] = output


class ExtendedStateObserver(SampledEstimator):
    """Third-order high-gain extended state observer (5.20)-(5.21).

    Bandwidth parameterisation: the error dynamics have the characteristic polynomial
    (s + omega_o)^3; Section 5.5 uses (s + 1000)^3.

    - ``use_measured_velocity=False`` (default): x_hat' = A x_hat + B u + L (x1 - x1_hat)
      with A, B of (5.20); the x2 argument of :meth:`step` is ignored (it may be NaN).
      L = [3 w - c1, 3 w^2 - k1 - c1 (3 w - c1), w^3] puts the error poles at -omega_o.
    - ``use_measured_velocity=True``: (5.21) as printed, whose model term uses the measured
      x1 and x2; then la = 3 w, lb = 3 w^2, lc = w^3, as the thesis states.

    Parameters
    ----------
    sample_period_s : float
        h [s], > 0.
    model : NominalModel, optional
        k1, c1, b1 of (5.3); default (2.110).
    observer_bandwidth_rad_s : float
        omega_o [rad/s], > 0.
    use_measured_velocity : bool
        See above.
    start_from_first_sample : bool
        False (default): x_hat(0) = 0, which gives the peaking of Figs 5.4-5.5 when x1(0) is
        not 0. True: x1_hat(0) = x1(0) (and x2_hat(0) = x2(0) with the measured velocity).

    Attributes
    ----------
    channel_names : tuple of str
        ``('unknown_dynamics_mps2', 'displacement_m', 'velocity_mps')``: x3_hat = Fw_hat
        [m/s^2], x1_hat [m], x2_hat [m/s].
    gains : ndarray, shape (3,)
        The output-injection gains [1/s, 1/s^2, 1/s^3] (L, or la, lb, lc of (5.21)).
    rejected_updates, samples : int
        As for :class:`~beam_estimation.usde.USDE`.
    """

    channel_names = ('unknown_dynamics_mps2', 'displacement_m', 'velocity_mps')

    def __init__(self, sample_period_s: float, model: NominalModel | None = None, *,
                 observer_bandwidth_rad_s: float = 1000.0, use_measured_velocity: bool = False,
                 start_from_first_sample: bool = False) -> None:
        super().__init__(sample_period_s, model)
        w = positive_number('observer_bandwidth_rad_s', observer_bandwidth_rad_s)
        self.observer_bandwidth_rad_s = w
        self.use_measured_velocity = bool(use_measured_velocity)
        self.start_from_first_sample = bool(start_from_first_sample)
        k1, c1, b1 = self.model.stiffness, self.model.damping, self.model.input_gain
        if self.use_measured_velocity:
            gains = np.array([3.0 * w, 3.0 * w ** 2, w ** 3])
            system = np.array([[-gains[0], 1.0, 0.0], [-gains[1], 0.0, 1.0],
                               [-gains[2], 0.0, 0.0]])
            # Columns: x1, x2 (both interpolated), u (held).
            inputs = np.array([[gains[0], 0.0, 0.0], [gains[1] - k1, -c1, b1],
                               [gains[2], 0.0, 0.0]])
        else:
            first = 3.0 * w - c1
            gains = np.array([first, 3.0 * w ** 2 - k1 - c1 * first, w ** 3])
            system = np.array([[0.0, 1.0, 0.0], [-k1, -c1, 1.0], [0.0, 0.0, 0.0]])
            system[:, 0] -= gains
            inputs = np.array([[gains[0], 0.0], [gains[1], b1], [gains[2], 0.0]])
        self.gains = gains
        self.continuous_matrices = (system, inputs)
        n_interp = 2 if self.use_measured_velocity else 1
        # scaled coordinates [x1, x2 / w, x3 / w^2]: the raw matrix has entries up to w^3
        scale = np.array([1.0, w, w * w])
        phi, held, prev, now = hold_discretisation(
            system, inputs[:, :n_interp], inputs[:, n_interp:], self.sample_period_s, scale)
        self.transition = phi
        self.kernel_update = np.ascontiguousarray(np.hstack([phi, prev, now, held]))
        self.kernel_params = np.array([1.0 if self.use_measured_velocity else 0.0,
                                       1.0 if self.start_from_first_sample else 0.0])
        self.kernel_state = np.zeros(7)

    @property
    def state_estimate(self) -> NDArray[np.float64]:
        """[x1_hat [m], x2_hat [m/s], x3_hat = Fw_hat [m/s^2]] at the last accepted sample."""
        return self.kernel_state[STATE:STATE + 3].copy()

    def ultimate_error_bound(self, derivative_bound: float) -> float:
        """3 Fw_bar / omega_o [m/s^2]: sup of the x3 error once the transient has decayed.

        For exact k1, c1, b1 and sup|dFw/dt| <= Fw_bar (continuous time); the L1 norm of the
        impulse response from dFw/dt to the x3 error.
        """
        return 3.0 * nonnegative_number('derivative_bound',
                                        derivative_bound) / self.observer_bandwidth_rad_s

    def _reset_state(self, keep_parameters: bool) -> None:
        # No adapted parameters: keep_parameters changes nothing.
        self.kernel_state[:] = 0.0

    def _run_one(self, x1: float, x2: float, u: float) -> None:
        eso_step(self.kernel_state, self.kernel_params, self.kernel_update, x1, x2, u,
                 self.output)

    def _run_many(self, x1: NDArray[np.float64], x2: NDArray[np.float64],
                  u: NDArray[np.float64], out: NDArray[np.float64]) -> None:
        eso_batch(self.kernel_state, self.kernel_params, self.kernel_update, x1, x2, u,
                  self.output, out)
