"""Several multi-mode laws on the same samples (the ``method:=adaptive,gradient,ls`` node).

Laws whose filters and P, Q settings are equal run in one kernel call, which computes the
filters, P, Q and lambda_min(P) once for those in the same state: the outputs of each
estimator's own ``step``/``batch``, bit for bit, in less time.
"""

from __future__ import annotations

from typing import Any

from beam_msgs_py.checks import same_length
import numpy as np
from numpy.typing import ArrayLike

from beam_estimation.multi_mode.estimator import MultiModeEstimator
from beam_estimation.multi_mode.laws import run_samples
from beam_estimation.multi_mode.parameterisation import FloatArray


def _groups(estimators: list[MultiModeEstimator]) -> list[list[int]]:
    """Indices of estimators that can share a kernel call, in order."""
    groups: list[list[int]] = []
    for index, estimator in enumerate(estimators):
        for group in groups:
            if estimators[group[0]].shares_filters_with(estimator):
                group.append(index)
                break
        else:
            groups.append([index])
    return groups


def batch_side_by_side(estimators: list[MultiModeEstimator], y: ArrayLike, u: ArrayLike
                       ) -> list[FloatArray]:
    """``[estimator.batch(y, u) for estimator in estimators]``, the law-independent work
    shared where settings and state allow."""
    ys, us = same_length(y, u)
    outs = [np.empty((ys.size, len(estimator.channel_names))) for estimator in estimators]
    for group in _groups(estimators):
        arrays = [estimators[index].kernel_arrays() for index in group]
        run_samples(tuple(a[0] for a in arrays), tuple(a[1] for a in arrays),
                    tuple(a[2] for a in arrays), ys, us, tuple(outs[i] for i in group))
    return outs


class MultiModeSideBySide:
    """Multi-mode estimators on the same samples, outputs concatenated (law by law).

    Parameters
    ----------
    estimators : dict of str to MultiModeEstimator
        The published names are ``<key>/<channel>``.
    """

    def __init__(self, estimators: dict[str, MultiModeEstimator]) -> None:
        if not estimators:
            raise ValueError('MultiModeSideBySide needs at least one estimator')
        self.estimators = dict(estimators)
        members = list(self.estimators.values())
        self.channel_names: tuple[str, ...] = tuple(
            f'{key}/{name}' for key, est in self.estimators.items()
            for name in est.channel_names)
        self._y, self._u = np.empty(1), np.empty(1)
        self._rows = [np.empty((1, len(est.channel_names))) for est in members]
        self._calls: list[tuple[tuple[Any, ...], ...]] = []
        for group in _groups(members):
            arrays = [members[index].kernel_arrays() for index in group]
            self._calls.append((tuple(a[0] for a in arrays), tuple(a[1] for a in arrays),
                                tuple(a[2] for a in arrays),
                                tuple(self._rows[i] for i in group)))

    @property
    def rejected_updates(self) -> int:
        """Refused samples and updates over all estimators."""
        return sum(est.rejected_updates for est in self.estimators.values())

    def reset(self, keep_parameters: bool = False) -> None:
        """Reset every estimator."""
        for est in self.estimators.values():
            est.reset(keep_parameters=keep_parameters)

    def _step(self, y: float, u: float) -> None:
        self._y[0], self._u[0] = y, u
        for ints, config, state, rows in self._calls:
            run_samples(ints, config, state, self._y, self._u, rows)

    def step(self, y: float, u: float) -> FloatArray:
        """One sample through every estimator: the outputs concatenated."""
        self._step(y, u)
        return np.concatenate([row[0] for row in self._rows])

    def step_list(self, y: float, u: float) -> list[float]:
        """:meth:`step` as a list of floats (for the node)."""
        self._step(y, u)
        values: list[float] = []
        for row in self._rows:
            values += row[0].tolist()
        return values

    def batch(self, y: ArrayLike, u: ArrayLike) -> FloatArray:
        """Each estimator's batch, side by side: (N, len(channel_names))."""
        return np.hstack(batch_side_by_side(list(self.estimators.values()), y, u))
