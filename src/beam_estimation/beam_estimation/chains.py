"""Measured tip in, unknown-dynamics estimate out: scaling, velocity, estimator.

:class:`UnknownDynamicsChain` is what the ``unknown_dynamics_estimator`` node runs and what
offline replay reuses: the tip y [m] is divided by the tip mode shape W1(L) = -2 to give the
modal displacement x1 of (5.3), x2 comes from a :class:`~beam_estimation.velocity.
VelocitySource`, and one of USDE, ESO or RBFNN estimates F_w.
"""

from __future__ import annotations

import math
from typing import Any

from beam_msgs_py.checks import finite_number
from beam_msgs_py.thesis import ONE_MODE_MODEL
import numpy as np
from numpy.typing import ArrayLike, NDArray

from beam_estimation.multi_mode import batch_side_by_side, MultiModeEstimator
from beam_estimation.unknown_dynamics import (
    ExtendedStateObserver,
    NominalModel,
    RBFNetworkEstimator,
    USDE,
)
from beam_estimation.velocity import VelocitySource

METHODS = ('usde', 'eso', 'rbfnn')


def make_unknown_dynamics_estimator(method: str, sample_period_s: float, model: NominalModel,
                                    settings: dict[str, Any]) -> Any:
    """USDE, ESO or RBFNN with the given settings (keyword arguments of the class)."""
    if method == 'usde':
        return USDE(sample_period_s, model, **settings)
    if method == 'eso':
        return ExtendedStateObserver(sample_period_s, model, **settings)
    if method == 'rbfnn':
        return RBFNetworkEstimator(sample_period_s, model, **settings)
    raise ValueError(f'method must be one of {list(METHODS)}, got {method!r}')


def hold_refused(rows: NDArray[np.float64], accepted: NDArray[np.bool_],
                 previous: NDArray[np.float64]) -> NDArray[np.float64]:
    """Outputs of all samples from those of the accepted ones: a refused one repeats the last.

    ``rows`` has one row per True of ``accepted``; ``previous`` is the output before them.
    """
    first = np.asarray(previous, dtype=float).reshape(1, -1)
    held = np.vstack([first, rows.reshape(-1, first.shape[1])])
    return held[np.cumsum(accepted)]


class UnknownDynamicsChain:
    """y [m], u [V] -> [x1 [m], x2 [m/s], estimator outputs...] per sample.

    Parameters
    ----------
    estimator : USDE, ExtendedStateObserver or RBFNetworkEstimator
    velocity : VelocitySource
    tip_mode_shape : float
        W1(L), tip displacement per modal displacement [-], nonzero; x1 = y / W1(L).
    """

    def __init__(self, estimator: Any, velocity: VelocitySource,
                 tip_mode_shape: float = ONE_MODE_MODEL.tip_mode_shape[0]) -> None:
        self.tip_mode_shape = finite_number('tip_mode_shape', tip_mode_shape)
        if self.tip_mode_shape == 0.0:
            raise ValueError(f'tip_mode_shape must be nonzero, got {tip_mode_shape!r}')
        self.estimator = estimator
        self.velocity = velocity
        self.channel_names: tuple[str, ...] = (
            ('x1_m', 'x2_m_per_s') + tuple(estimator.channel_names))
        self.rejected_updates = 0
        self._last = np.zeros(len(self.channel_names))

    def reset(self, keep_parameters: bool = False) -> None:
        """Restart the velocity source and the estimator's filters."""
        self.velocity.reset()
        self.estimator.reset(keep_parameters=keep_parameters)
        self._last = np.zeros(len(self.channel_names))

    def step(self, y_tip_m: float, u: float) -> NDArray[np.float64]:
        """One sample; a non-finite y or u is refused and the previous output returned."""
        if not (math.isfinite(y_tip_m) and math.isfinite(u)):
            self.rejected_updates += 1
            return self._last
        x1, x2 = self.velocity.advance(float(y_tip_m) / self.tip_mode_shape)
        row = np.empty(len(self.channel_names))
        row[0] = x1
        row[1] = x2
        row[2:] = self.estimator.step(x1, x2, float(u))
        self._last = row
        return row

    def batch(self, y_tip_m: ArrayLike, u: ArrayLike) -> NDArray[np.float64]:
        """``step`` over arrays: (N, len(channel_names)).

        The velocity source and the estimator each run their own ``batch`` over the samples
        the chain accepts, which is what ``step`` does sample by sample.
        """
        ys, us = np.broadcast_arrays(np.asarray(y_tip_m, dtype=float),
                                     np.asarray(u, dtype=float))
        ys, us = ys.reshape(-1), us.reshape(-1)
        accepted = np.isfinite(ys) & np.isfinite(us)
        index = np.flatnonzero(accepted)
        with np.errstate(over='ignore', under='ignore'):  # as float arithmetic in step
            x1 = ys[index] / self.tip_mode_shape
        states = self.velocity.batch(x1).reshape(-1, 2)
        outputs = self.estimator.batch(states[:, 0], states[:, 1], us[index])
        rows = np.hstack([states, np.asarray(outputs, dtype=float).reshape(index.size, -1)])
        out = rows
        if index.size != ys.size:
            # A refused sample repeats the previous output.
            self.rejected_updates += ys.size - index.size
            out = hold_refused(rows, accepted, self._last)
        if index.size:
            self._last = rows[-1].copy()
        return out.reshape(-1, len(self.channel_names))


class SideBySide:
    """Several estimators on the same samples, outputs concatenated (method by method).

    Parameters
    ----------
    estimators : dict of str to estimator
        Each with ``step(y, u)``, ``batch``, ``reset(keep_parameters)`` and ``channel_names``;
        the published names are ``<key>/<channel>``.
    """

    def __init__(self, estimators: dict[str, Any]) -> None:
        if not estimators:
            raise ValueError('SideBySide needs at least one estimator')
        self.estimators = dict(estimators)
        # A single MultiModeEstimator returns a new array from each step: no copy needed.
        only = next(iter(self.estimators.values()))
        self._only = only if (len(self.estimators) == 1
                              and isinstance(only, MultiModeEstimator)) else None
        self.channel_names: tuple[str, ...] = tuple(
            f'{key}/{name}' for key, est in self.estimators.items()
            for name in est.channel_names)
        self._lists = [est.step_list for est in self.estimators.values()
                       if hasattr(est, 'step_list')]
        if len(self._lists) != len(self.estimators):
            self._lists = [lambda y, u, est=est: est.step(y, u).tolist()
                           for est in self.estimators.values()]

    @property
    def rejected_updates(self) -> int:
        """Refused updates over all estimators."""
        return sum(int(getattr(est, 'rejected_updates', 0)) for est in self.estimators.values())

    def reset(self, keep_parameters: bool = False) -> None:
        """Reset every estimator."""
        for est in self.estimators.values():
            est.reset(keep_parameters=keep_parameters)

    def step(self, y: float, u: float) -> NDArray[np.float64]:
        """One sample through every estimator."""
        if self._only is not None:
            return self._only.step(y, u)
        return np.concatenate([est.step(y, u) for est in self.estimators.values()])

    def step_list(self, y: float, u: float) -> list[float]:
        """:meth:`step` as a list of floats, for multi-mode estimators (which have
        ``step_list``)."""
        if self._only is not None:
            return self._only.step_list(y, u)
        row: list[float] = []
        for est in self._lists:
            row += est(y, u)
        return row

    def batch(self, y: ArrayLike, u: ArrayLike) -> NDArray[np.float64]:
        """Each estimator's batch, side by side: (N, len(channel_names)).

        Multi-mode estimators share the filters, P, Q and lambda_min(P) where their settings
        make them equal (:func:`~beam_estimation.multi_mode.batch_side_by_side`)."""
        estimators = list(self.estimators.values())
        if len(estimators) > 1 and all(isinstance(est, MultiModeEstimator)
                                       for est in estimators):
            return np.hstack(batch_side_by_side(estimators, y, u))
        return np.hstack([est.batch(y, u) for est in estimators])
