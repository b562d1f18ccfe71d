"""Per-sample latency record of the plant node: sample -> command round trips.

For each published sample k it keeps the monotonic times [ns] of the measurement going out,
of the command stamped t_k being taken, and the time the sample was due (deadline
scheduler only). Pure numpy, no rclpy.
"""

from __future__ import annotations

from collections.abc import Callable
import time

import numpy as np
from numpy.typing import NDArray

_PUBLISHED, _ARRIVED, _DUE = range(3)


class LatencyRecorder:
    """Times of each sample's publication, its answer and its due time.

    Parameters
    ----------
    sample_rate_hz : float
        f_s [Hz], to turn a command stamp back into its sample index.
    capacity : int
        Samples reserved at first; the record doubles when it runs out.
    stamp_ns : callable
        t_k [ns] of sample index k, to accept only stamps that are exact sample times.
    clock_ns : callable, optional
        Monotonic time [ns]; :func:`time.monotonic_ns` by default.
    """

    def __init__(self, sample_rate_hz: float, capacity: int, stamp_ns: Callable[[int], int],
                 clock_ns: Callable[[], int] = time.monotonic_ns) -> None:
        self.sample_rate_hz = sample_rate_hz
        self._stamp_ns = stamp_ns
        self.clock_ns = clock_ns
        self.record: NDArray[np.int64] = np.full((max(1, capacity), 3), -1, dtype=np.int64)

    def published(self, index: int, due_ns: int) -> None:
        """Sample ``index`` goes out now; it was due at ``due_ns`` (-1 = no due time)."""
        record = self.record
        if index >= record.shape[0]:
            grown = np.full((2 * record.shape[0], 3), -1, dtype=np.int64)
            grown[:record.shape[0]] = record
            self.record = record = grown
        record[index, _PUBLISHED] = self.clock_ns()
        record[index, _DUE] = due_ns

    def command(self, stamp_ns: int, arrived_ns: int) -> None:
        """A command stamped ``stamp_ns`` arrived at ``arrived_ns``; the first one counts."""
        index = int(round(stamp_ns * self.sample_rate_hz * 1e-9))
        record = self.record
        if (index < record.shape[0] and record[index, _ARRIVED] < 0
                and self._stamp_ns(index) == stamp_ns):
            record[index, _ARRIVED] = arrived_ns

    def latency_us(self, samples: int) -> NDArray[np.float64]:
        """(samples, 2): [sample -> command latency, lateness of the publication after its
        due time] [us]; NaN where unknown (no command came, or no due time)."""
        published, arrived, due = self.record[:samples].T
        latency = np.where(arrived >= 0, (arrived - published) * 1e-3, np.nan)
        lateness = np.where(due >= 0, (published - due) * 1e-3, np.nan)
        return np.column_stack([latency, lateness])

    def write(self, path: str, samples: int) -> str:
        """Save :meth:`latency_us` to ``path`` (.npy) and return its summary as text."""
        table = self.latency_us(samples)
        np.save(path, table)
        return latency_summary(table[:, 0], path)


def latency_summary(latency_us: NDArray[np.float64], path: str) -> str:
    """p50, p99, max and the count of unanswered samples (NaN) as one line."""
    answered = latency_us[np.isfinite(latency_us)]
    if answered.size == 0:
        return f'latency_us none answered ({path})'
    p50, p99 = np.percentile(answered, [50, 99])
    return (f'latency_us p50 {p50:.0f} p99 {p99:.0f} max {answered.max():.0f} '
            f'unanswered {latency_us.size - answered.size} ({path})')
