"""Offline closed loop: a sampled plant and a :class:`VibrationController`, sample by sample.

The plant is duck-typed (``beam_plant.plant.PlantSimulation`` is the real one): ``sample()``
returns an object with ``stamp_ns`` (int, t_k [ns]), ``measured`` and ``true`` (arrays
[tip displacement [m], strain [-], applied voltage over [t_(k-1), t_k) [V]]), and
``advance(command_v)`` applies a command over [t_k, t_(k+1)) and returns the voltage that
reached the piezo. Per sample k, in this order (the in-process node test reproduces it)::

    s = plant.sample()
    step = controller.step(s.measured[0], s.measured[2])
    plant.advance(step.command_v)
"""

from __future__ import annotations

from dataclasses import dataclass, fields
from typing import Any, Callable

import numpy as np
from numpy.typing import NDArray

from beam_control.laws import VibrationController
from beam_control.results import ControlBatch

PROGRESS_EVERY = 1000
"""Samples between calls of the ``progress`` callback."""


@dataclass(frozen=True)
class ClosedLoopRun(ControlBatch):
    """One closed-loop run: the controller's :class:`~beam_control.results.ControlBatch`
    and what the plant reported, arrays over samples k = 0..N-1.

    Attributes
    ----------
    stamp_ns : ndarray of int64
        t_k [ns].
    time_s : ndarray
        t_k [s] (stamp_ns * 1e-9).
    tip_measured_m, tip_true_m : ndarray
        The tip displacement the controller saw, and without noise [m].
    strain_measured : ndarray
        The gauge strain reported [-].
    applied_voltage_v : ndarray
        The voltage applied over [t_(k-1), t_k) as reported at sample k [V].
    applied_command_v : ndarray
        What ``advance`` returned for the command of sample k: the voltage applied over
        [t_k, t_(k+1)) [V].
    """

    stamp_ns: NDArray[np.int64]
    time_s: NDArray[np.float64]
    tip_measured_m: NDArray[np.float64]
    tip_true_m: NDArray[np.float64]
    strain_measured: NDArray[np.float64]
    applied_voltage_v: NDArray[np.float64]
    applied_command_v: NDArray[np.float64]

    @property
    def control(self) -> ControlBatch:
        """The controller's outputs alone, as a :class:`ControlBatch`."""
        return ControlBatch(**{f.name: getattr(self, f.name) for f in fields(ControlBatch)})


def simulate_closed_loop(plant: Any, controller: VibrationController, n_samples: int,
                         progress: Callable[[int, int], None] | None = None) -> ClosedLoopRun:
    """Run ``n_samples`` samples of plant and controller from their current states.

    Parameters
    ----------
    plant : object
        ``sample()`` and ``advance(command_v)`` as described in the module docstring.
    controller : VibrationController
        Stepped once per sample with the measured tip and applied voltage.
    n_samples : int
        N >= 0.
    progress : callable, optional
        ``progress(done, n_samples)``, called every :data:`PROGRESS_EVERY` samples and
        at the end.

    Returns
    -------
    ClosedLoopRun
    """
    n = int(n_samples)
    if n < 0:
        raise ValueError(f'n_samples must be >= 0, got {n_samples}')
    stamps = np.empty(n, dtype=np.int64)
    measured = np.empty((n, 3))
    true = np.empty((n, 3))
    applied = np.empty(n)
    rows = []
    for k in range(n):
        current = plant.sample()
        stamps[k] = current.stamp_ns
        measured[k] = current.measured
        true[k] = current.true
        step = controller.step(current.measured[0], current.measured[2])
        rows.append((step.command_v, step.requested_v, step.saturated, step.x1, step.x2,
                     step.z, step.unknown_dynamics_mps2, step.parameters[0],
                     step.parameters[1], step.adaptation_frozen))
        applied[k] = plant.advance(step.command_v)
        if progress is not None and ((k + 1) % PROGRESS_EVERY == 0 or k + 1 == n):
            progress(k + 1, n)
    control = ControlBatch.from_rows(rows)
    return ClosedLoopRun(
        **{f.name: getattr(control, f.name) for f in fields(ControlBatch)},
        stamp_ns=stamps, time_s=np.asarray(stamps * 1e-9, dtype=np.float64),
        tip_measured_m=measured[:, 0].copy(), tip_true_m=true[:, 0].copy(),
        strain_measured=measured[:, 1].copy(),
        applied_voltage_v=measured[:, 2].copy(), applied_command_v=applied)
