"""Admission of incoming samples: rejection of bad input and the data-gap policy.

Every estimator node passes each sample through a :class:`SampleGate` before the algorithm
sees it. The gate is pure Python, so the policy is tested without ROS.

Policy
------
- A sample with a NaN or Inf value is rejected and counted; it never reaches the state.
- A sample whose stamp is not later than the last accepted one (a stamp that goes
  backwards, or a duplicate) is rejected and counted.
- The sample period is taken from the stream (the first positive stamp difference), unless
  it is given. Later differences must be whole multiples of it (within ``tolerance`` of a
  period); a difference that is not is accepted but counted as ``irregular``.
- A gap of ``m`` missing samples (difference ``(m + 1)`` periods) with ``m <=
  max_gap_samples`` is bridged: the caller steps the algorithm ``m`` times with the last
  accepted sample held (a zero-order hold of the data), so filters stay on the time grid.
- A longer gap restarts the signal filters: the caller resets the algorithm but keeps its
  parameter estimates (``reset(keep_parameters=True)``), then goes on from the new sample.
"""

from __future__ import annotations

from dataclasses import dataclass, field
import math
from typing import Sequence

ACCEPT = 'accept'
REJECT_NON_FINITE = 'non_finite'
REJECT_NOT_LATER = 'not_later'


@dataclass(frozen=True)
class Admission:
    """What to do with one sample.

    Attributes
    ----------
    verdict : str
        ``'accept'``, ``'non_finite'`` or ``'not_later'``.
    fill : int
        Number of missing samples to bridge (hold the previous sample) before this one.
    restart : bool
        The gap was too long: reset the algorithm's signal state (keep its parameters).
    first : bool
        The first accepted sample of the stream.
    """

    verdict: str
    fill: int = 0
    restart: bool = False
    first: bool = False

    @property
    def accepted(self) -> bool:
        """True when the sample may enter the algorithm."""
        return self.verdict == ACCEPT


ACCEPTED = Admission(ACCEPT)
"""A sample one period after the last: step the algorithm with it."""
FIRST = Admission(ACCEPT, first=True)
RESTART = Admission(ACCEPT, restart=True)
NON_FINITE = Admission(REJECT_NON_FINITE)
NOT_LATER = Admission(REJECT_NOT_LATER)


@dataclass
class SampleGate:
    """Checks stamps and values of a stream (see the module docstring).

    Attributes
    ----------
    sample_period_ns : int or None
        Expected period [ns]; None = learn it from the stream.
    max_gap_samples : int
        Longest gap (missing samples) that is bridged by holding the last sample.
    tolerance : float
        Allowed deviation of a stamp difference from a whole number of periods [periods].
    """

    sample_period_ns: int | None = None
    max_gap_samples: int = 10
    tolerance: float = 0.25
    counts: dict[str, int] = field(default_factory=lambda: {
        'accepted': 0, 'non_finite': 0, 'not_later': 0, 'bridged_samples': 0, 'restarts': 0,
        'irregular': 0})
    last_stamp_ns: int | None = None

    def __post_init__(self) -> None:
        if self.sample_period_ns is not None and self.sample_period_ns <= 0:
            raise ValueError(f'sample_period_ns must be > 0, got {self.sample_period_ns}')
        if self.max_gap_samples < 0:
            raise ValueError(f'max_gap_samples must be >= 0, got {self.max_gap_samples}')
        if not 0.0 < self.tolerance < 0.5:
            raise ValueError(f'tolerance must lie in (0, 0.5), got {self.tolerance}')

    def admit(self, stamp_ns: int, values: Sequence[float]) -> Admission:
        """Judge one sample and update the gate's state when it is accepted.

        The verdicts without a gap are shared instances (:data:`ACCEPTED`, ...): an
        estimator node admits every sample, and building an Admission costs more than the
        checks."""
        counts = self.counts
        for value in values:
            if not math.isfinite(value):
                counts[REJECT_NON_FINITE] += 1
                return NON_FINITE
        stamp_ns = int(stamp_ns)
        last = self.last_stamp_ns
        if last is None:
            self.last_stamp_ns = stamp_ns
            counts['accepted'] += 1
            return FIRST
        delta = stamp_ns - last
        if delta <= 0:
            counts[REJECT_NOT_LATER] += 1
            return NOT_LATER
        period = self.sample_period_ns
        if period is None:
            period = self.sample_period_ns = delta
        self.last_stamp_ns = stamp_ns
        counts['accepted'] += 1
        if delta == period:
            return ACCEPTED
        periods = delta / period
        whole = max(1, int(round(periods)))
        if abs(periods - whole) > self.tolerance:
            counts['irregular'] += 1
        missing = whole - 1
        if missing > self.max_gap_samples:
            counts['restarts'] += 1
            return RESTART
        if not missing:
            return ACCEPTED
        counts['bridged_samples'] += missing
        return Admission(ACCEPT, fill=missing)

    @property
    def sample_period_s(self) -> float | None:
        """The (given or learned) period [s]."""
        return None if self.sample_period_ns is None else self.sample_period_ns * 1e-9
