"""Figures of merit of a vibration-suppression run: settling, overshoot, effort.

All take sampled records (time t_k [s], tip displacement [m], commands [V]) as the closed
loop produces them. Commands are held over [t_k, t_(k+1)) (zero-order hold), which is how
:func:`control_energy` integrates them.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike, NDArray


def _vector(name: str, values: ArrayLike) -> NDArray[np.float64]:
    array = np.asarray(values, dtype=float).reshape(-1)
    if not np.all(np.isfinite(array)):
        raise ValueError(f'{name} must be finite')
    return array


def _time_and_signal(time_s: ArrayLike, signal: ArrayLike,
                     name: str) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    t = _vector('time_s', time_s)
    x = _vector(name, signal)
    if t.shape != x.shape:
        raise ValueError(f'time_s and {name} differ in length: {t.size}, {x.size}')
    if t.size and np.any(np.diff(t) <= 0.0):
        raise ValueError('time_s must be strictly increasing')
    return t, x


def settling_time_s(time_s: ArrayLike, tip: ArrayLike, band_fraction: float = 0.02,
                    reference: float | None = None) -> float:
    """Time from the start until |tip| stays inside the band for good [s].

    The band is |tip| <= band_fraction * |reference| (reference defaults to tip[0], the
    release). With k the last sample outside the band, the settling time is
    t_(k+1) - t_0: the first sample from which the record stays inside (t_k + dt on a
    uniform grid).

    Parameters
    ----------
    time_s : array_like
        t_k [s], strictly increasing.
    tip : array_like
        Tip displacement [m] (any signal decaying to 0).
    band_fraction : float
        Half-width of the band relative to |reference|, > 0 (2 % by default).
    reference : float, optional
        Amplitude the band is relative to [m]; default tip[0].

    Returns
    -------
    float
        0 if the record never leaves the band (or is empty), inf if it is still outside
        at the last sample.
    """
    t, x = _time_and_signal(time_s, tip, 'tip')
    fraction = float(band_fraction)
    if not (math.isfinite(fraction) and fraction > 0.0):
        raise ValueError(f'band_fraction must be finite and > 0, got {band_fraction}')
    if x.size == 0:
        return 0.0
    scale = abs(float(x[0]) if reference is None else float(reference))
    if not math.isfinite(scale):
        raise ValueError(f'reference must be finite, got {reference}')
    outside = np.flatnonzero(np.abs(x) > fraction * scale)
    if outside.size == 0:
        return 0.0
    last = int(outside[-1])
    if last == x.size - 1:
        return math.inf
    return float(t[last + 1] - t[0])


def overshoot_fraction(tip: ArrayLike) -> float:
    """Largest excursion across zero, as a fraction of the release |tip[0]|.

    The release is tip[0]; the overshoot is max(0, max_k(-sign(tip[0]) tip_k)) / |tip[0]|:
    how far the tip swings to the side of zero opposite the release (0 for a monotone
    decay, about e^(-pi zeta / sqrt(1 - zeta^2)) for a free underdamped mode).

    Returns
    -------
    float
        [-]; NaN when tip[0] == 0 (no release to measure against) or the record is empty.
    """
    x = _vector('tip', tip)
    if x.size == 0 or x[0] == 0.0:
        return math.nan
    opposite = -math.copysign(1.0, float(x[0])) * x
    return max(0.0, float(opposite.max())) / abs(float(x[0]))


def peak_abs(u: ArrayLike) -> float:
    """max |u_k| (0 for an empty record), in the unit of u."""
    x = _vector('u', u)
    return float(np.max(np.abs(x))) if x.size else 0.0


def control_energy(time_s: ArrayLike, u: ArrayLike) -> float:
    """Integral of u^2 dt over the record [V^2 s], u held between samples.

    Command u_k is held over [t_k, t_(k+1)), so the integral over [t_0, t_(N-1)] is
    sum_(k < N-1) u_k^2 (t_(k+1) - t_k): on a uniform grid dt sum u_k^2 without the last
    sample (which starts an interval the record does not contain).
    """
    t, x = _time_and_signal(time_s, u, 'u')
    if x.size < 2:
        return 0.0
    return float(np.sum(x[:-1] ** 2 * np.diff(t)))


def rms(x: ArrayLike) -> float:
    """sqrt(mean(x_k^2)) (0 for an empty record), in the unit of x."""
    values = _vector('x', x)
    return float(np.sqrt(np.mean(values ** 2))) if values.size else 0.0


def summarise_closed_loop(time_s: ArrayLike, tip: ArrayLike,
                          command: ArrayLike) -> dict[str, float]:
    """The figures of one run.

    Parameters
    ----------
    time_s : array_like
        t_k [s].
    tip : array_like
        Tip displacement [m] (the true one for a simulation).
    command : array_like
        Commanded voltage held over [t_k, t_(k+1)) [V].

    Returns
    -------
    dict
        ``settling_time_s`` (2 % of the release) [s], ``overshoot`` [-],
        ``peak_command_v`` [V], ``control_energy_v2s`` [V^2 s], ``rms_tip_m`` [m].
    """
    return {
        'settling_time_s': settling_time_s(time_s, tip),
        'overshoot': overshoot_fraction(tip),
        'peak_command_v': peak_abs(command),
        'control_energy_v2s': control_energy(time_s, command),
        'rms_tip_m': rms(tip),
    }
