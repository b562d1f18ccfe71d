"""The controller's watchdog on an injected clock: trips when valid samples stop coming.

:class:`SampleWatchdog` sees clock readings (``step(now_ns, valid)``): a valid sample
re-arms it, and a reading ``stale_after_ns`` or more after the last valid sample trips it
once, until the next valid sample. Which clock it reads is the node's choice
(docs/control-design.md, "Watchdog"): in lockstep the plant's clock, i.e. the stamps of the
samples themselves, so that a slow lockstep never trips it; in real time the monotonic
wall clock, so that a stalled stream trips it.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

NONE, TRIPPED, RESUMED = 0, 1, 2
"""Events of :meth:`SampleWatchdog.step`: nothing, the watchdog tripped, samples are back."""

CLOCKS = ('plant', 'wall')
"""The clocks the controller node's watchdog may run on."""


def watchdog_clock(stream_mode: str | None) -> str:
    """The watchdog's clock for a stream: 'plant' for a lockstep stream, 'wall' for a
    real-time one or when the stream did not say (hardware)."""
    return 'plant' if stream_mode == 'lockstep' else 'wall'


class SampleWatchdog:
    """Stale-stream detection on clock readings [ns] supplied by the caller.

    Parameters
    ----------
    stale_after_ns : int
        Clock time without a valid sample after which it trips [ns], > 0.

    Attributes
    ----------
    tripped : bool
        Tripped and no valid sample since.
    trips : int
        Trips since the last reset.
    last_valid_ns : int or None
        Clock reading of the last valid sample (None before the first one: an unarmed
        watchdog never trips).
    """

    def __init__(self, stale_after_ns: int) -> None:
        limit = int(stale_after_ns)
        if limit <= 0:
            raise ValueError(f'stale_after_ns must be > 0, got {stale_after_ns!r}')
        self.stale_after_ns = limit
        self.reset()

    def reset(self) -> None:
        """Unarmed, not tripped, no trips counted."""
        self.tripped = False
        self.trips = 0
        self.last_valid_ns: int | None = None

    @property
    def deadline_ns(self) -> int | None:
        """The clock reading at which it trips if no valid sample comes (None: unarmed)."""
        if self.last_valid_ns is None or self.tripped:
            return None
        return self.last_valid_ns + self.stale_after_ns

    def step(self, now_ns: int, valid: bool) -> int:
        """One clock reading: a valid sample at ``now_ns`` (``valid``) or a check.

        Returns
        -------
        int
            :data:`RESUMED` for a valid sample after a trip, :data:`TRIPPED` for the reading
            that trips it, :data:`NONE` otherwise.
        """
        now = int(now_ns)
        if valid:
            event = RESUMED if self.tripped else NONE
            self.tripped = False
            self.last_valid_ns = now
            return event
        deadline = self.deadline_ns
        if deadline is not None and now >= deadline:
            self.tripped = True
            self.trips += 1
            return TRIPPED
        return NONE

    def batch(self, now_ns: ArrayLike, valid: ArrayLike) -> NDArray[np.int64]:
        """``step`` over arrays of readings (broadcast to one length); equals repeated
        ``step``."""
        times, flags = np.broadcast_arrays(np.asarray(now_ns, dtype=np.int64),
                                           np.asarray(valid, dtype=bool))
        return np.fromiter((self.step(t, v) for t, v in zip(times.tolist(), flags.tolist())),
                           np.int64, count=times.size)
