"""Actuator limits and the guard every controller command passes before it leaves.

:class:`ActuatorGuard` turns any requested voltage into one the amplifier may receive:
finite, inside [voltage_min_v, voltage_max_v] and, with a slew limit, within
slew_rate_v_per_s * h of the previous output. ``reset``/``step``/``batch`` follow the package
convention.
"""

from __future__ import annotations

from dataclasses import dataclass
import math
import numbers

import numpy as np
from numpy.typing import ArrayLike, NDArray


@dataclass(frozen=True)
class ActuatorLimits:
    """Saturation and slew limits of the piezo drive.

    The thesis quotes an amplifier rated +-100 V and a piezo range of -100..400 V; the
    Ch. 5 experiment saturates at -100 V and 250 V, hence the defaults.

    Attributes
    ----------
    voltage_min_v, voltage_max_v : float
        Output range [V], finite, min < max.
    slew_rate_v_per_s : float
        Largest change of the output per second [V/s], finite and >= 0; 0 means no slew
        limit.
    """

    voltage_min_v: float = -100.0
    voltage_max_v: float = 250.0
    slew_rate_v_per_s: float = 0.0

    def __post_init__(self) -> None:
        for name in ('voltage_min_v', 'voltage_max_v', 'slew_rate_v_per_s'):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, numbers.Real) \
                    or not math.isfinite(value):
                raise ValueError(f'ActuatorLimits.{name} must be a finite number, got {value!r}')
            object.__setattr__(self, name, float(value))
        if not self.voltage_min_v < self.voltage_max_v:
            raise ValueError(
                'ActuatorLimits.voltage_min_v must be < voltage_max_v, got '
                f'{self.voltage_min_v} and {self.voltage_max_v}')
        if self.slew_rate_v_per_s < 0.0:
            raise ValueError('ActuatorLimits.slew_rate_v_per_s must be >= 0 (0: no limit), '
                             f'got {self.slew_rate_v_per_s}')

    def clip(self, voltage_v: float) -> float:
        """``voltage_v`` clipped into [voltage_min_v, voltage_max_v] [V] (NaN stays NaN)."""
        return min(max(voltage_v, self.voltage_min_v), self.voltage_max_v)

    @property
    def rest_voltage_v(self) -> float:
        """0 V clipped into the range [V]: the output before any command and the fallback."""
        return self.clip(0.0)


class ActuatorGuard:
    """Clip, slew-limit and sanitise requested voltages, one sample at a time.

    Per sample: a non-finite request is replaced by 0 V (and counted); the value is clipped
    into [voltage_min_v, voltage_max_v]; with a slew limit it is then moved at most
    slew_rate_v_per_s * h from the previous output. The previous output starts at 0 V
    clipped into the range (the amplifier's rest), so the output is always finite and
    inside the limits, and the slew limit holds from the first sample on.

    Parameters
    ----------
    limits : ActuatorLimits
        Range and slew limit.
    sample_period_s : float
        h [s], > 0: the time between outputs, for the slew limit.

    Attributes
    ----------
    saturated : bool
        Whether the last output differs from the request: the request was outside the range,
        slew-limited, or not finite.
    non_finite_requests : int
        Non-finite requests since the last reset.
    last_output_v : float
        The last output [V] (the rest voltage after a reset).
    """

    def __init__(self, limits: ActuatorLimits, sample_period_s: float) -> None:
        if not isinstance(limits, ActuatorLimits):
            raise ValueError(f'limits must be an ActuatorLimits, got {type(limits).__name__}')
        period = float(sample_period_s)
        if not (math.isfinite(period) and period > 0.0):
            raise ValueError(f'sample_period_s must be finite and > 0, got {sample_period_s!r}')
        self.sample_period_s = period
        self._set_limits(limits)
        self.reset()

    @property
    def limits(self) -> ActuatorLimits:
        """The limits in force."""
        return self._limits

    @limits.setter
    def limits(self, limits: ActuatorLimits) -> None:
        """Change the limits from the next sample on; the previous output is kept."""
        if not isinstance(limits, ActuatorLimits):
            raise ValueError(f'limits must be an ActuatorLimits, got {type(limits).__name__}')
        self._set_limits(limits)

    def _set_limits(self, limits: ActuatorLimits) -> None:
        self._limits = limits
        self._low = limits.voltage_min_v
        self._high = limits.voltage_max_v
        self._max_change = limits.slew_rate_v_per_s * self.sample_period_s

    def reset(self) -> None:
        """Output back at rest, counters zeroed."""
        self.last_output_v = self._limits.rest_voltage_v
        self.saturated = False
        self.non_finite_requests = 0

    def step(self, requested_v: float) -> float:
        """The voltage to send for a request [V]: finite and within the limits.

        Parameters
        ----------
        requested_v : float
            The controller's request [V]; any float, NaN and inf included.

        Returns
        -------
        float
            The output [V].
        """
        requested = float(requested_v)
        value = requested
        if not math.isfinite(value):
            self.non_finite_requests += 1
            value = 0.0
        low, high = self._low, self._high
        if value < low:
            value = low
        elif value > high:
            value = high
        change = self._max_change
        if change > 0.0:
            previous = self.last_output_v
            if value > previous + change:
                value = previous + change
            elif value < previous - change:
                value = previous - change
            # previous and the clipped request both lie inside [low, high]; the rounding of
            # previous +- change must not step outside either.
            value = min(max(value, low), high)
        self.saturated = value != requested
        self.last_output_v = value
        return value

    def batch(self, requested: ArrayLike) -> NDArray[np.float64]:
        """``step`` over an array of requests [V]; equal to repeated ``step``.

        Without a slew limit the samples are independent and the clipping is vectorised.
        """
        values = np.asarray(requested, dtype=float).reshape(-1)
        if values.size == 0:
            return np.empty(0)
        if self._max_change > 0.0:
            step = self.step
            return np.fromiter((step(v) for v in values.tolist()), float, count=values.size)
        finite = np.isfinite(values)
        out = np.clip(np.where(finite, values, 0.0), self._low, self._high)
        self.non_finite_requests += int(values.size - np.count_nonzero(finite))
        self.saturated = bool(out[-1] != values[-1])
        self.last_output_v = float(out[-1])
        return out
