"""Several multi-mode laws on the same samples (the ``method:=adaptive,gradient,ls`` node).

Laws whose filters and P, Q settings are equal keep their kernel arrays as rows of common
arrays and run in one kernel call, which computes the filters, P, Q and lambda_min(P)
once for those in the same state: the outputs of each estimator's own ``step``/``batch``,
bit for bit, in less time.
"""

from __future__ import annotations

from beam_msgs_py.checks import same_length
import numpy as np
from numpy.typing import ArrayLike

from beam_estimation.multi_mode.estimator import MultiModeEstimator
from beam_estimation.multi_mode.laws import run_samples
from beam_estimation.multi_mode.parameterisation import FloatArray


class _Group:
    """Estimators of equal filter settings whose arrays are rows of common arrays."""

    def __init__(self, members: list[MultiModeEstimator]) -> None:
        self.members = members
        arrays = [member.kernel_arrays() for member in members]
        stacked = []
        for kind, dtype in enumerate((np.int64, np.float64, np.float64)):
            width = max(a[kind].size for a in arrays)
            rows = np.zeros((len(members), width), dtype=dtype)
            for row, a in zip(rows, arrays):
                row[:a[kind].size] = a[kind]
            stacked.append(rows)
        self.ints, self.config, self.state = stacked
        for index, member in enumerate(members):
            member.bind(*(rows[index:index + 1] for rows in stacked))
        self.channels = len(members[0].channel_names)
        self._y, self._u = np.empty(1), np.empty(1)
        self.row = np.empty((len(members), 1, self.channels))
        self._flat = self.row.reshape(-1)         # a view: the members' rows one after another

    def step(self, y: float, u: float) -> FloatArray:
        """One sample: the rows (members, 1, channels)."""
        self._y[0], self._u[0] = y, u
        run_samples(self.ints, self.config, self.state, self._y, self._u, self.row)
        return self.row

    def step_list(self, y: float, u: float) -> list[float]:
        """One sample: the members' rows concatenated, as a list of floats."""
        self._y[0], self._u[0] = y, u
        run_samples(self.ints, self.config, self.state, self._y, self._u, self.row)
        return self._flat.tolist()

    def batch(self, ys: FloatArray, us: FloatArray) -> FloatArray:
        """Samples: (members, N, channels)."""
        out = np.empty((len(self.members), ys.size, self.channels))
        run_samples(self.ints, self.config, self.state, ys, us, out)
        return out


def _groups(estimators: list[MultiModeEstimator]) -> list[list[int]]:
    """Indices of estimators that can share a kernel call, in order of the first."""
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
    ys, us = (np.ascontiguousarray(values) for values in same_length(y, u))
    outs: list[FloatArray] = [np.empty(0)] * len(estimators)
    for indices in _groups(estimators):
        result = _Group([estimators[i] for i in indices]).batch(ys, us)
        for position, index in enumerate(indices):
            outs[index] = result[position]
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
        self._indices = _groups(members)
        self._groups = [_Group([members[i] for i in indices]) for indices in self._indices]
        self._order = np.argsort(np.concatenate(self._indices), kind='stable')
        # One group holds the members in estimator order: its rows need no reordering.
        self._single = self._groups[0] if len(self._groups) == 1 else None

    @property
    def rejected_updates(self) -> int:
        """Refused samples and updates over all estimators."""
        return sum(est.rejected_updates for est in self.estimators.values())

    def reset(self, keep_parameters: bool = False) -> None:
        """Reset every estimator."""
        for est in self.estimators.values():
            est.reset(keep_parameters=keep_parameters)

    def _rows(self, y: float, u: float) -> FloatArray:
        """The members' rows in estimator order, (members, channels)."""
        if self._single is not None:
            return self._single.step(y, u)[:, 0]
        rows = np.concatenate([group.step(y, u)[:, 0] for group in self._groups])
        return rows[self._order]

    def step(self, y: float, u: float) -> FloatArray:
        """One sample through every estimator: the outputs concatenated."""
        return self._rows(y, u).reshape(-1).copy()

    def step_list(self, y: float, u: float) -> list[float]:
        """:meth:`step` as a list of floats (for the node)."""
        if self._single is not None:
            return self._single.step_list(y, u)
        return self._rows(y, u).reshape(-1).tolist()

    def batch(self, y: ArrayLike, u: ArrayLike) -> FloatArray:
        """Each estimator's batch, side by side: (N, len(channel_names))."""
        ys, us = (np.ascontiguousarray(values) for values in same_length(y, u))
        parts = [group.batch(ys, us) for group in self._groups]
        rows = [part[i] for part in parts for i in range(part.shape[0])]
        ordered = [rows[i] for i in self._order]
        return np.hstack(ordered)
