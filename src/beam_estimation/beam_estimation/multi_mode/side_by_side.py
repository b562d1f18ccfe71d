"""Several multi-mode estimators on the same samples (the laws of one node)."""

from __future__ import annotations

from beam_msgs_py.checks import same_length
from numpy.typing import ArrayLike

from beam_estimation.multi_mode.estimator import MultiModeEstimator
from beam_estimation.multi_mode.parameterisation import FloatArray


def batch_side_by_side(estimators: list[MultiModeEstimator], y: ArrayLike, u: ArrayLike
                       ) -> list[FloatArray]:
    """``[estimator.batch(y, u) for estimator in estimators]`` on the same samples."""
    ys, us = same_length(y, u)
    return [estimator.batch(ys, us) for estimator in estimators]
