"""What the vibration controllers return: one sample (:class:`ControlStep`) or many
(:class:`ControlBatch`)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray


@dataclass(frozen=True, slots=True)
class ControlStep:
    """What :meth:`VibrationController.step` returns for one sample.

    Attributes
    ----------
    command_v : float
        The voltage to apply over [t_k, t_(k+1)) [V], after the actuator guard: always
        finite and inside the limits.
    requested_v : float
        The law's output before the guard [V] (may be far outside the limits; finite unless
        the inputs broke the arithmetic).
    saturated : bool
        command_v != requested_v (clipped, slew-limited or non-finite request).
    x1 : float
        Modal displacement y / W1 [m].
    x2 : float
        Modal velocity [m/s].
    z : float
        alpha x1 + x2 [m/s].
    unknown_dynamics_mps2 : float
        Fw_hat [m/s^2] for the 'usde*' laws, else 0.
    parameters : tuple of float
        Theta_hat = (Theta1 [1/s^2], Theta2 [1/s]) used in the command for 'adaptive';
        (k1, c1) of the model otherwise.
    adaptation_frozen : bool
        'adaptive' only: Theta_hat was not advanced at this sample (the warm-up after a
        reset, anti-windup, a refused update or a rejected sample).
    """

    command_v: float
    requested_v: float
    saturated: bool
    x1: float
    x2: float
    z: float
    unknown_dynamics_mps2: float
    parameters: tuple[float, float]
    adaptation_frozen: bool


@dataclass(frozen=True)
class ControlBatch:
    """:class:`ControlStep` fields over N samples, as arrays (N,) ((N, 2) for parameters)."""

    command_v: NDArray[np.float64]
    requested_v: NDArray[np.float64]
    saturated: NDArray[np.bool_]
    x1: NDArray[np.float64]
    x2: NDArray[np.float64]
    z: NDArray[np.float64]
    unknown_dynamics_mps2: NDArray[np.float64]
    parameters: NDArray[np.float64]
    adaptation_frozen: NDArray[np.bool_]

    @classmethod
    def from_rows(cls, rows: list[tuple[Any, ...]]) -> ControlBatch:
        """From the flat value tuples of :meth:`VibrationController._advance`."""
        table = np.array(rows, dtype=float).reshape(len(rows), 10)
        return cls(
            command_v=table[:, 0].copy(), requested_v=table[:, 1].copy(),
            saturated=table[:, 2] != 0.0, x1=table[:, 3].copy(), x2=table[:, 4].copy(),
            z=table[:, 5].copy(), unknown_dynamics_mps2=table[:, 6].copy(),
            parameters=table[:, 7:9].copy(), adaptation_frozen=table[:, 9] != 0.0)

    def __len__(self) -> int:
        return int(self.command_v.shape[0])

    def row(self, k: int) -> ControlStep:
        """Sample k as a :class:`ControlStep`."""
        return ControlStep(
            float(self.command_v[k]), float(self.requested_v[k]), bool(self.saturated[k]),
            float(self.x1[k]), float(self.x2[k]), float(self.z[k]),
            float(self.unknown_dynamics_mps2[k]),
            (float(self.parameters[k, 0]), float(self.parameters[k, 1])),
            bool(self.adaptation_frozen[k]))

