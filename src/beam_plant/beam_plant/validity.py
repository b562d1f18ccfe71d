"""Validity guard of the linear beam model: counts samples outside its range.

The plant's models are linear (small deflections, a linear gauge). :class:`LinearRangeGuard`
counts the samples whose true tip |y| exceeds a fraction of L, and those whose true strain
exceeds the gauge's range. It costs two comparisons per sample and allocates nothing; the
plant node reads the counts into its diagnostics and logs (docs/models.md, "Validity
guard").
"""

from __future__ import annotations

from beam_msgs_py.checks import positive_number
import numpy as np
from numpy.typing import ArrayLike, NDArray


class LinearRangeGuard:
    """Counts of samples beyond the linear range.

    Parameters
    ----------
    max_tip_m : float
        Largest |tip displacement| of the linear range [m] (a fraction of L).
    max_strain : float
        Largest |strain| the gauge reads linearly [-].
    """

    def __init__(self, max_tip_m: float, max_strain: float) -> None:
        self.max_tip_m = positive_number('max_tip_m', max_tip_m)
        self.max_strain = positive_number('max_strain', max_strain)
        self.reset()

    def reset(self) -> None:
        """Zero the counts."""
        self.out_of_linear_range_samples = 0
        self.strain_over_range_samples = 0

    def step(self, tip_m: float, strain: float) -> bool:
        """Count one sample; True if it is beyond either limit."""
        beyond = False
        if abs(tip_m) > self.max_tip_m:
            self.out_of_linear_range_samples += 1
            beyond = True
        if abs(strain) > self.max_strain:
            self.strain_over_range_samples += 1
            beyond = True
        return beyond

    def batch(self, tip_m: ArrayLike, strain: ArrayLike) -> NDArray[np.bool_]:
        """:meth:`step` over arrays (N,); returns which samples were beyond a limit."""
        tip = np.abs(np.asarray(tip_m, dtype=float))
        gauge = np.abs(np.asarray(strain, dtype=float))
        over_tip = tip > self.max_tip_m
        over_strain = gauge > self.max_strain
        self.out_of_linear_range_samples += int(np.count_nonzero(over_tip))
        self.strain_over_range_samples += int(np.count_nonzero(over_strain))
        return np.asarray(over_tip | over_strain)

    def counts(self) -> dict[str, int]:
        """The counts under their diagnostics keys."""
        return {'out_of_linear_range_samples': self.out_of_linear_range_samples,
                'strain_over_range_samples': self.strain_over_range_samples}

    @property
    def total(self) -> int:
        """Both counts added."""
        return self.out_of_linear_range_samples + self.strain_over_range_samples
