"""The controller's model from an estimator's modal estimate, taken only when it can be trusted.

An estimate (omega_1, zeta_1, b_bar_1) of the first mode becomes the controller model (5.3)
only while the estimator reports enough excitation and the estimate has stayed steady for a
set time; an accepted update then moves omega, zeta and b by at most a set fraction each, and
never flips the sign of the input gain. The rules are in docs/control.md ("Model from the
estimator").
"""

from __future__ import annotations

from dataclasses import dataclass
import math

from beam_estimation.unknown_dynamics import NominalModel
from beam_msgs_py.checks import nonnegative_number, positive_number
import numpy as np
from numpy.typing import ArrayLike

from beam_control.settings import one_mode_model_from_modal


@dataclass(frozen=True)
class ModelUpdateSettings:
    """When an estimate is taken, and how far one update may move the model.

    Attributes
    ----------
    excitation_threshold : float
        The estimator's excitation level must stay above this over the steady time [-].
    steady_time_s : float
        The estimate must stay within ``steady_tolerance`` of where the steady stretch
        began for this long [s], > 0.
    steady_tolerance : float
        Largest relative deviation of omega, zeta and b over the steady stretch [-], > 0.
    max_relative_change : float
        Largest |new / old - 1| of omega, zeta and b in one update [-], > 0.
    min_interval_s : float
        Least time between two accepted updates [s], >= 0.
    """

    excitation_threshold: float = 0.0
    steady_time_s: float = 1.0
    steady_tolerance: float = 0.02
    max_relative_change: float = 0.5
    min_interval_s: float = 1.0

    def __post_init__(self) -> None:
        nonnegative_number('excitation_threshold', self.excitation_threshold)
        positive_number('steady_time_s', self.steady_time_s)
        positive_number('steady_tolerance', self.steady_tolerance)
        positive_number('max_relative_change', self.max_relative_change)
        nonnegative_number('min_interval_s', self.min_interval_s)


@dataclass(frozen=True)
class ModalModel:
    """omega_1 [rad/s], zeta_1 [-], b_bar_1 [m/(s^2 V)] of the controller's model."""

    natural_frequency_rad_s: float
    damping_ratio: float
    input_gain: float

    @classmethod
    def from_nominal(cls, model: NominalModel) -> ModalModel:
        """omega = sqrt(k1), zeta = c1 / (2 omega), b_bar = b1 of a model (5.3), k1 > 0."""
        omega = math.sqrt(positive_number('stiffness', model.stiffness))
        return cls(omega, model.damping / (2.0 * omega), model.input_gain)

    def nominal(self) -> NominalModel:
        """The model (5.3): k1 = omega^2, c1 = 2 zeta omega, b1 = b_bar."""
        return one_mode_model_from_modal(self.natural_frequency_rad_s, self.damping_ratio,
                                         self.input_gain)


def _toward(old: float, new: float, fraction: float) -> float:
    """``new`` limited to old (1 +- fraction) (for |old| > 0)."""
    low, high = sorted((old * (1.0 - fraction), old * (1.0 + fraction)))
    return min(max(new, low), high)


class ModelUpdateGate:
    """Streams estimates, returns the updates of the controller's model it accepts.

    Parameters
    ----------
    settings : ModelUpdateSettings
    initial : ModalModel or None
        The model in force at the start; None: the controller knows no model yet, and the
        first steady estimate is taken as it is.
    """

    def __init__(self, settings: ModelUpdateSettings | None = None,
                 initial: ModalModel | None = None) -> None:
        self.settings = settings if settings is not None else ModelUpdateSettings()
        self.initial = initial
        self.reset()

    def reset(self) -> None:
        """Back to the initial model, no steady stretch, no counts."""
        self.model = self.initial
        self.updates = 0
        self.sign_conflicts = 0
        self._anchor: tuple[float, float, float, float] | None = None
        self._last_update_s = -math.inf

    def _steady(self, time_s: float, values: tuple[float, float, float]) -> bool:
        """Whether ``values`` have stayed near the anchor for the steady time (re-anchors
        when they leave it)."""
        anchor = self._anchor
        tolerance = self.settings.steady_tolerance
        if anchor is None or any(abs(v - a) > tolerance * abs(a)
                                 for v, a in zip(values, anchor[1:])):
            self._anchor = (time_s,) + values
            return False
        return time_s - anchor[0] >= self.settings.steady_time_s

    def step(self, time_s: float, natural_frequency_rad_s: float, damping_ratio: float,
             input_gain: float, excitation: float, valid: bool = True) -> ModalModel | None:
        """One estimate at ``time_s`` [s]; the new model if this estimate updates it."""
        values = (float(natural_frequency_rad_s), float(damping_ratio), float(input_gain))
        usable = (valid and all(math.isfinite(v) for v in values) and values[0] > 0.0
                  and values[2] != 0.0 and excitation > self.settings.excitation_threshold)
        if not usable:
            self._anchor = None
            return None
        if not self._steady(time_s, values):
            return None
        if time_s - self._last_update_s < self.settings.min_interval_s:
            return None
        omega, zeta, gain = values
        old = self.model
        if old is not None:
            if (gain > 0.0) != (old.input_gain > 0.0):
                self.sign_conflicts += 1
                self._anchor = None
                return None
            fraction = self.settings.max_relative_change
            omega = _toward(old.natural_frequency_rad_s, omega, fraction)
            gain = _toward(old.input_gain, gain, fraction)
            if old.damping_ratio != 0.0:
                zeta = _toward(old.damping_ratio, zeta, fraction)
            tolerance = self.settings.steady_tolerance
            if all(abs(new - was) <= tolerance * abs(was) for new, was in zip(
                    (omega, zeta, gain), (old.natural_frequency_rad_s, old.damping_ratio,
                                          old.input_gain))):
                self._anchor = None         # the model already agrees: nothing to update
                return None
        self.model = ModalModel(omega, zeta, gain)
        self.updates += 1
        self._last_update_s = time_s
        self._anchor = None                     # the next update needs a new steady stretch
        return self.model

    def batch(self, time_s: ArrayLike, natural_frequency_rad_s: ArrayLike,
              damping_ratio: ArrayLike, input_gain: ArrayLike, excitation: ArrayLike,
              valid: ArrayLike | None = None) -> list[tuple[int, ModalModel]]:
        """:meth:`step` over arrays (broadcast to one length): (index, model) of each
        accepted update."""
        columns = np.broadcast_arrays(*(np.asarray(a, dtype=float) for a in (
            time_s, natural_frequency_rad_s, damping_ratio, input_gain, excitation)))
        flags = (np.ones(columns[0].shape, dtype=bool) if valid is None
                 else np.broadcast_to(np.asarray(valid, dtype=bool), columns[0].shape))
        updates = []
        for index, row in enumerate(zip(*(c.tolist() for c in columns), flags.tolist())):
            accepted = self.step(*row)
            if accepted is not None:
                updates.append((index, accepted))
        return updates
