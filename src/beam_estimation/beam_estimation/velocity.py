"""Velocity of a sampled displacement: Euler difference or Levant differentiator.

The thesis's real-time controllers use the backward (Euler) difference of x1; the
estimation chapters use the Levant differentiator (3.3). :class:`VelocitySource` offers
both behind one ``reset``/``step``/``batch`` interface, so estimators and controllers can
select either. The Euler difference is one compiled kernel, :func:`euler_step`, as the
differentiator is.
"""

from __future__ import annotations

import math

from beam_msgs_py.checks import one_of, positive_number
import numba
import numpy as np
from numpy.typing import ArrayLike, NDArray

from beam_estimation.differentiator import levant_step, LevantDifferentiator

VELOCITY_SOURCES = ('euler', 'levant')

# Slots of the Euler state: the last accepted x1, the last rate, whether there is one.
PREVIOUS, RATE, STARTED = range(3)


@numba.njit(cache=True, error_model='numpy')
def euler_step(state: NDArray[np.float64], period: float, x1: float) -> None:
    """x2_k = (x1_k - x1_(k-1)) / tau (0 at the first sample); a non-finite x1 is refused."""
    if not math.isfinite(x1):
        return
    state[RATE] = (x1 - state[PREVIOUS]) / period if state[STARTED] != 0.0 else 0.0
    state[PREVIOUS] = x1
    state[STARTED] = 1.0


@numba.njit(cache=True, error_model='numpy')
def euler_batch(state: NDArray[np.float64], period: float, x1: NDArray[np.float64],
                out: NDArray[np.float64]) -> None:
    """:func:`euler_step` over the samples; row k of ``out`` is [x1, x2] after sample k."""
    for k in range(x1.shape[0]):
        euler_step(state, period, x1[k])
        out[k, 0] = state[PREVIOUS]
        out[k, 1] = state[RATE]


class VelocitySource:
    """x2 from samples of x1.

    Parameters
    ----------
    sample_period_s : float
        tau [s].
    method : str
        'euler': x2_k = (x1_k - x1_(k-1)) / tau, with x2_0 = 0; 'levant': the implicit
        Levant differentiator with bound ``lipschitz_bound`` on |x1''|.
    lipschitz_bound : float
        [unit of x1 / s^2], for 'levant'.
    """

    def __init__(self, sample_period_s: float, method: str = 'levant',
                 lipschitz_bound: float = 100.0) -> None:
        self.method = one_of('method', method, VELOCITY_SOURCES)
        self.sample_period_s = positive_number('sample_period_s', sample_period_s)
        self._levant = (LevantDifferentiator(sample_period_s, lipschitz_bound)
                        if method == 'levant' else None)
        self._euler = np.zeros(3)
        self.reset()

    def reset(self, keep_parameters: bool = False) -> None:
        """Forget the past samples (there are no parameters to keep)."""
        del keep_parameters
        self._euler[:] = 0.0
        if self._levant is not None:
            self._levant.reset()

    def step(self, x1: float) -> NDArray[np.float64]:
        """[x1 used, x2] at sample k; a non-finite x1 is refused (previous values kept)."""
        if self._levant is not None:
            return self._levant.step(x1)
        euler_step(self._euler, self.sample_period_s, float(x1))
        return self._euler[:2].copy()

    def advance(self, x1: float) -> list[float]:
        """:meth:`step` as a list of two floats (what a chain needs per sample)."""
        if self._levant is not None:
            levant = self._levant
            levant_step(levant.kernel_state, levant.kernel_params, x1)
            return levant.kernel_state[:2].tolist()
        euler_step(self._euler, self.sample_period_s, x1)
        return self._euler[:2].tolist()

    def batch(self, x1: ArrayLike) -> NDArray[np.float64]:
        """``step`` over an array: (N, 2)."""
        samples = np.ascontiguousarray(np.asarray(x1, dtype=float).reshape(-1))
        if self._levant is not None:
            return self._levant.batch(samples)
        out = np.empty((samples.size, 2))
        euler_batch(self._euler, self.sample_period_s, samples, out)
        return out
