"""Velocity of a sampled displacement: Euler difference or Levant differentiator.

The thesis's real-time controllers use the backward (Euler) difference of x1; the
estimation chapters use the Levant differentiator (3.3). :class:`VelocitySource` offers
both behind one ``reset``/``step``/``batch`` interface, so estimators and controllers can
select either.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike, NDArray

from beam_estimation.batching import hold_refused
from beam_estimation.differentiator import LevantDifferentiator

VELOCITY_SOURCES = ('euler', 'levant')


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
        if method not in VELOCITY_SOURCES:
            raise ValueError(f'method must be one of {list(VELOCITY_SOURCES)}, got {method!r}')
        if not (math.isfinite(sample_period_s) and sample_period_s > 0.0):
            raise ValueError(f'sample_period_s must be > 0, got {sample_period_s}')
        self.method = method
        self.sample_period_s = float(sample_period_s)
        self._levant = (LevantDifferentiator(sample_period_s, lipschitz_bound)
                        if method == 'levant' else None)
        self.reset()

    def reset(self, keep_parameters: bool = False) -> None:
        """Forget the past samples (there are no parameters to keep)."""
        del keep_parameters
        self._previous: float | None = None
        self._last_rate = 0.0
        if self._levant is not None:
            self._levant.reset()

    def step(self, x1: float) -> NDArray[np.float64]:
        """[x1 used, x2] at sample k; a non-finite x1 is refused (previous values kept)."""
        if self._levant is not None:
            return self._levant.step(x1)
        x1 = float(x1)
        if not math.isfinite(x1):
            previous = 0.0 if self._previous is None else self._previous
            return np.array([previous, self._last_rate])
        rate = 0.0 if self._previous is None else (x1 - self._previous) / self.sample_period_s
        self._previous = x1
        self._last_rate = rate
        return np.array([x1, rate])

    def batch(self, x1: ArrayLike) -> NDArray[np.float64]:
        """``step`` over an array: (N, 2)."""
        samples = np.asarray(x1, dtype=float).reshape(-1)
        if self._levant is not None:
            return self._levant.batch(samples)
        accepted = np.isfinite(samples)
        index = np.flatnonzero(accepted)
        values = samples[index]
        previous = self._previous
        rates = np.empty(values.size)
        if values.size:
            with np.errstate(over='ignore', invalid='ignore'):  # as float arithmetic in step
                rates[1:] = (values[1:] - values[:-1]) / self.sample_period_s
            first = float(values[0])
            rates[0] = 0.0 if previous is None else (first - previous) / self.sample_period_s
        rows = np.column_stack([values, rates])
        if index.size != samples.size:
            # A refused sample repeats the previous values.
            held = np.array([0.0 if previous is None else previous, self._last_rate])
            rows = hold_refused(rows, accepted, held)
        if values.size:
            self._previous = float(values[-1])
            self._last_rate = float(rates[-1])
        return rows
