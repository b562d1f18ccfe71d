"""Vectorised ``batch`` over spans of samples, with the scalar ``step`` where it must decide.

A streaming estimator's ``batch`` must equal its ``step`` repeated, including the refusal of
a sample whose input or update is not finite (the state stays as it was and the previous
output is returned). The estimators of this package run ``batch`` as vectorised passes
over spans of samples: samples with a non-finite input are dropped from the recursion and
repeat the previous output (:func:`advance_span`); a span ends before the first sample whose
update would not be finite, and that sample goes through the scalar path, which refuses it
(or, at the edge of overflow, accepts it) exactly as ``step`` would (:func:`run_in_spans`).

Where they can, the vectorised passes perform ``step``'s floating-point operations exactly,
so that batch and step agree to the bit rather than only to a tolerance: first-order filters
through :func:`scipy.signal.lfilter`, whose operation order ``step`` follows
(:func:`filter_ramps`); ``math`` functions where numpy's can differ in the last bit; stacked
matmul (which rounds as the single products do) instead of einsum. The estimators whose
recursions are ill-conditioned (the high-gain observer, Theta_hat ~ M^-1 N, the nearly
singular RBF excitation matrix) would otherwise turn round-off differences into visible ones.
"""

from __future__ import annotations

from typing import Callable, Sequence

import numpy as np
from numpy.typing import ArrayLike, NDArray
import scipy.signal

FIRST_SPAN = 64
"""Samples in the first vectorised span, and in the first one after a scalar stretch."""

MAX_SPAN = 8192
"""Spans double up to this many samples (bounded work per pass and bounded memory)."""

SCALAR_AFTER_LEFTOVER = 16
"""Samples taken by the scalar path after one it had to decide; runs of refused updates
(a diverging law) then cost little more than ``step``."""


def run_in_spans(total: int, scalar: Callable[[int], None], span: Callable[[int, int], int],
                 scalar_needed: Callable[[], bool]) -> None:
    """Process samples 0..total-1 by vectorised spans and, where needed, one by one.

    Parameters
    ----------
    total : int
        Number of samples.
    scalar : callable
        ``scalar(k)`` processes sample k as ``step`` does and stores its output.
    span : callable
        ``span(start, stop)`` processes samples start..stop-1 vectorised, stores their outputs
        and returns where it stopped: ``stop``, or the first sample it leaves to ``scalar``.
    scalar_needed : callable
        True while the next sample must take the scalar path (e.g. the first one after a
        reset, which sets the initial states).
    """
    start = 0
    size = FIRST_SPAN
    scalar_left = 0
    while start < total:
        if scalar_left or scalar_needed():
            scalar(start)
            start += 1
            scalar_left = max(scalar_left - 1, 0)
            continue
        stop = min(total, start + size)
        end = span(start, stop)
        if end < stop:
            scalar(end)
            start, size, scalar_left = end + 1, FIRST_SPAN, SCALAR_AFTER_LEFTOVER
        else:
            start, size = stop, min(2 * size, MAX_SPAN)


def advance_span(columns: Sequence[NDArray[np.float64]], accepted: NDArray[np.bool_],
                 advance: Callable[..., NDArray[np.float64]], previous: NDArray[np.float64],
                 out: NDArray[np.float64]) -> tuple[int, int]:
    """One span: the accepted samples through ``advance``, the refused ones held.

    Parameters
    ----------
    columns : sequence of ndarray, each shape (m,)
        The span's input signals.
    accepted : ndarray of bool, shape (m,)
        Samples whose inputs ``step`` accepts.
    advance : callable
        ``advance(*accepted_columns)`` advances the state over the accepted samples and
        returns the outputs (one row each) of the leading ones whose updates are finite,
        leaving the state after the last of them.
    previous : ndarray
        The output before the span, repeated by refused samples that precede any accepted.
    out : ndarray, shape (m, channels)
        Receives the outputs.

    Returns
    -------
    tuple of int
        (end, done): samples 0..end-1 are processed, done of them accepted; sample ``end``,
        if < m, is the one whose update was not finite.
    """
    index = np.flatnonzero(accepted)
    if index.size:
        rows = advance(*(column[index] for column in columns))
    else:
        rows = np.empty((0, out.shape[1]))
    done = rows.shape[0]
    end = accepted.shape[0] if done == index.size else int(index[done])
    out[:end] = rows if done == end else hold_refused(rows, accepted[:end], previous)
    return end, done


def hold_refused(rows: NDArray[np.float64], accepted: NDArray[np.bool_],
                 previous: NDArray[np.float64]) -> NDArray[np.float64]:
    """Outputs of all samples from those of the accepted ones: a refused one repeats the last.

    ``rows`` has one row per True of ``accepted``; ``previous`` is the output before them.
    """
    first = np.asarray(previous, dtype=float).reshape(1, -1)
    held = np.vstack([first, rows.reshape(-1, first.shape[1])])
    return held[np.cumsum(accepted)]


def leading_true(flags: NDArray[np.bool_]) -> int:
    """The number of leading True entries of a 1-D array."""
    false = np.flatnonzero(~flags)
    return int(false[0]) if false.size else flags.shape[0]


def filter_ramps(values: NDArray[np.float64], state: ArrayLike, previous: ArrayLike,
                 decay: float, weight_prev: float, weight_now: float) -> NDArray[np.float64]:
    """y_k = decay y_(k-1) + weight_prev v_(k-1) + weight_now v_k along axis 0.

    From y_(-1) = ``state`` and v_(-1) = ``previous``, each shaped like one sample of
    ``values``: a first-order filter of a linearly interpolated input, or of a held one with
    ``weight_prev`` = 0. It is :func:`scipy.signal.lfilter`, which forms
    (weight_prev v_(k-1) + decay y_(k-1)) + weight_now v_k; a scalar ``step`` that adds in
    that order (addition commutes) gets the same bits.
    """
    initial = (decay * np.asarray(state, dtype=float)
               + weight_prev * np.asarray(previous, dtype=float))
    return scipy.signal.lfilter([weight_now, weight_prev], [1.0, -decay], values, axis=0,
                                zi=initial[None, ...])[0]
