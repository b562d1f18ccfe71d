"""Excitation signals for identification runs: square, sine, chirp, PRBS and step.

:class:`Excitation` is a pure function of the sample time, so a recording can be
regenerated exactly offline. ``reset``/``step``/``batch`` follow the package convention
(``step`` takes the sample time t_k [s]).
"""

from __future__ import annotations

from dataclasses import dataclass
import math

import numpy as np
from numpy.typing import ArrayLike, NDArray

WAVEFORMS = ('square', 'sine', 'chirp', 'prbs', 'step')


@dataclass(frozen=True)
class Excitation:
    """u(t) = offset + amplitude * shape(t - start) for start <= t < stop, else 0.

    Attributes
    ----------
    waveform : str
        'square' (sign of a sine, +amplitude at the start; 7 Hz in the Ch. 4 runs), 'sine',
        'chirp' (linear sweep from ``frequency_hz`` to ``chirp_end_frequency_hz`` over
        ``chirp_duration_s``, then repeating), 'prbs' (a maximal-length 15-bit sequence of
        +-amplitude, one bit per 1/``frequency_hz`` s), 'step' (amplitude from ``start_s``).
    amplitude_v : float
        [V].
    frequency_hz : float
        Fundamental (square, sine, chirp start) or bit rate (prbs) [Hz], > 0.
    offset_v : float
        Added while the signal is on [V].
    start_s, stop_s : float
        The signal is on for start_s <= t < stop_s [s]; stop_s <= 0 means never off.
    chirp_end_frequency_hz, chirp_duration_s : float
        Sweep end [Hz] and length [s].
    seed : int
        PRBS register seed (1..2^15-1).
    """

    waveform: str = 'square'
    amplitude_v: float = 0.1
    frequency_hz: float = 7.0
    offset_v: float = 0.0
    start_s: float = 0.0
    stop_s: float = 0.0
    chirp_end_frequency_hz: float = 50.0
    chirp_duration_s: float = 10.0
    seed: int = 1

    def __post_init__(self) -> None:
        if self.waveform not in WAVEFORMS:
            raise ValueError(f'waveform must be one of {list(WAVEFORMS)}, got {self.waveform!r}')
        for name in ('amplitude_v', 'frequency_hz', 'offset_v', 'start_s', 'stop_s',
                     'chirp_end_frequency_hz', 'chirp_duration_s'):
            if not math.isfinite(getattr(self, name)):
                raise ValueError(f'{name} must be finite')
        if not self.frequency_hz > 0.0:
            raise ValueError(f'frequency_hz must be > 0, got {self.frequency_hz}')
        if self.waveform == 'chirp' and not (self.chirp_duration_s > 0.0
                                             and self.chirp_end_frequency_hz > 0.0):
            raise ValueError('chirp_duration_s and chirp_end_frequency_hz must be > 0')
        if not 1 <= self.seed < 2 ** 15:
            raise ValueError(f'seed must lie in 1..32767, got {self.seed}')

    def reset(self) -> None:
        """Nothing to reset: the signal is a function of time."""

    def step(self, time_s: float) -> float:
        """u(t_k) [V]."""
        return float(self.batch(np.array([time_s]))[0])

    def batch(self, time_s: ArrayLike) -> NDArray[np.float64]:
        """u at each time [V]."""
        t = np.asarray(time_s, dtype=float)
        local = t - self.start_s
        on = local >= 0.0
        if self.stop_s > 0.0:
            on &= t < self.stop_s
        if self.waveform == 'square':
            shape = np.where(np.sin(2 * np.pi * self.frequency_hz * local) >= 0.0, 1.0, -1.0)
        elif self.waveform == 'sine':
            shape = np.sin(2 * np.pi * self.frequency_hz * local)
        elif self.waveform == 'chirp':
            tau = np.mod(np.maximum(local, 0.0), self.chirp_duration_s)
            rate = (self.chirp_end_frequency_hz - self.frequency_hz) / self.chirp_duration_s
            shape = np.sin(2 * np.pi * (self.frequency_hz * tau + 0.5 * rate * tau ** 2))
        elif self.waveform == 'prbs':
            bits = prbs15(self.seed)
            index = np.floor(np.maximum(local, 0.0) * self.frequency_hz).astype(np.int64)
            shape = np.where(bits[index % bits.size], 1.0, -1.0)
        else:
            shape = np.ones_like(t)
        return np.where(on, self.offset_v + self.amplitude_v * shape, 0.0)


def prbs15(seed: int = 1) -> NDArray[np.bool_]:
    """One period (32767 bits) of the x^15 + x^14 + 1 maximal-length sequence."""
    state = int(seed)
    bits = np.empty(2 ** 15 - 1, dtype=bool)
    for i in range(bits.size):
        bit = ((state >> 14) ^ (state >> 13)) & 1
        state = ((state << 1) | bit) & 0x7FFF
        bits[i] = bool(bit)
    return bits
