"""The filtered regressor Psi of (4.7)-(4.8): exact filters 1/Lambda(s) of sampled y and u.

1/Lambda is a chain of 2n first-order sections lambda/(s + lambda) for u and one for y,
discretised exactly (u held, y a Lagrange interpolant of the last samples); Psi is a fixed
combination of the chain states. See docs/estimation-multi-mode.md.
"""

from __future__ import annotations

import math

from beam_msgs_py.checks import positive_number, same_length
import numba
import numpy as np
from numpy.typing import ArrayLike, NDArray
import scipy.linalg

from beam_estimation.multi_mode import layout as at
from beam_estimation.multi_mode.layout import Packer
from beam_estimation.multi_mode.parameterisation import (
    check_modes,
    filter_coefficients,
    FloatArray,
)

HOLD_ORDERS = (1, 2, 3)
"""Supported Lagrange orders of the output hold; 1 is the first-order hold."""


def chain_discretisation(order: int, pole: float, dt: float,
                         hold_order: int) -> tuple[FloatArray, FloatArray]:
    """Exact discretisation of z' = lambda (S - I) z + lambda e_1 v, S the down-shift.

    Returns Phi (order, order) = e^(A dt) and G (order, hold_order + 1): over one step with
    v(t_(k-1) + sigma dt) = sum_p c_p sigma^p / p!, z_k = Phi z_(k-1) + G c.
    """
    h = pole * dt
    phi = np.zeros((order, order))
    for lag in range(order):
        value = math.exp(-h) * h ** lag / math.factorial(lag)
        phi[np.arange(lag, order), np.arange(order - lag)] = value
    size = order + hold_order + 1
    generator = np.zeros((size, size))
    generator[:order, :order] = h * (np.eye(order, k=-1) - np.eye(order))
    generator[0, order] = h
    for power in range(hold_order):
        generator[order + power, order + power + 1] = 1.0
    return phi, scipy.linalg.expm(generator)[:order, order:]


def hold_weights(responses: FloatArray, hold_order: int, max_order: int) -> FloatArray:
    """Weights (order, max_order + 1) of y_k, y_(k-1), ... for a Lagrange hold of hold_order.

    Samples y_(k-j) sit at sigma = 1 - j; [t_(k-1), t_k] is sigma in [0, 1].
    """
    nodes = 1.0 - np.arange(hold_order + 1, dtype=float)
    factorials = np.array([math.factorial(p) for p in range(hold_order + 1)], dtype=float)
    basis = nodes[:, None] ** np.arange(hold_order + 1)[None, :] / factorials[None, :]
    weights = np.zeros((responses.shape[0], max_order + 1))
    weights[:, :hold_order + 1] = responses[:, :hold_order + 1] @ np.linalg.inv(basis)
    return weights


def check_hold_order(value: object) -> int:
    """``value`` as one of :data:`HOLD_ORDERS`."""
    if isinstance(value, bool) or value not in HOLD_ORDERS:
        raise ValueError(f'output_hold_order must be one of {HOLD_ORDERS}, got {value!r}')
    return int(value)  # type: ignore[call-overload]


def pack_regressor(n_modes: int, sample_period_s: float, filter_pole_rad_s: float,
                   hold_order: int, ints: Packer, config: Packer, state: Packer
                   ) -> tuple[dict[int, int], float]:
    """Append the regressor's coefficients and state; returns the ``ints`` entries to set
    (sizes and offsets) and ``config[F_DECAY]``, e^(-lambda dt)."""
    order = 2 * n_modes
    p = 4 * n_modes - 1
    phi, responses = chain_discretisation(order, filter_pole_rad_s, sample_period_s,
                                          hold_order)
    coupling = np.tril(phi, -1)
    table = np.stack([np.zeros((order, hold_order + 1))]
                     + [hold_weights(responses, o, hold_order)
                        for o in range(1, hold_order + 1)])
    # Psi_i = lambda^(i-2n) sum_m C(i, m) (-1)^(i-m) z_(2n-m), in (4.8) order.
    index = np.full((p, order), -1, dtype=np.int64)
    coefficient = np.zeros((p, order))
    column = 0
    for chain, top in ((0, order - 2), (1, order - 1)):
        for i in range(top, -1, -1):
            for t, m in enumerate(range(i, -1, -1)):
                index[column, t] = chain * order + order - 1 - m
                coefficient[column, t] = (math.comb(i, m) * (-1.0) ** (i - m)
                                          * filter_pole_rad_s ** (i - order))
            column += 1
    entries = {at.N: n_modes, at.P: p, at.ORDER: order, at.HOLD: hold_order,
            at.O_COUPLING: config.add(coupling), at.O_INPUT: config.add(responses[:, 0]),
            at.O_HOLD_TABLE: config.add(table), at.O_PSI_COEF: config.add(coefficient),
            at.O_PSI_INDEX: ints.add(index), at.O_CHAIN: state.add(np.zeros(2 * order)),
            at.O_LAGS: state.add(np.zeros(hold_order)),
            at.O_PSI: state.add(np.zeros(p))}
    return entries, float(phi[0, 0])


@numba.njit(cache=True, error_model='numpy')
def propagate(ints: NDArray[np.int64], config: FloatArray, state: FloatArray, y: float,
              u: float, chain: FloatArray, psi: FloatArray) -> bool:
    """The chain states (2, 2n) and Psi (4n - 1,) at sample k >= 1 from those at k - 1,
    y_k [m] and u [V] held over [t_(k-1), t_k); whether all are finite."""
    order, hold, p = ints[at.ORDER], ints[at.HOLD], ints[at.P]
    previous = state[ints[at.O_CHAIN]:ints[at.O_CHAIN] + 2 * order].reshape((2, order))
    lags = state[ints[at.O_LAGS]:ints[at.O_LAGS] + hold]
    used = min(ints[at.SAMPLE], hold)
    width = hold + 1
    start = ints[at.O_HOLD_TABLE] + used * order * width
    weights = config[start:start + order * width].reshape((order, width))
    coupling = config[ints[at.O_COUPLING]:ints[at.O_COUPLING] + order * order].reshape(
        (order, order))
    inputs = config[ints[at.O_INPUT]:ints[at.O_INPUT] + order]
    decay = config[at.F_DECAY]
    finite = True
    for j in range(order):
        drive_y = weights[j, 0] * y
        for lag in range(1, width):
            drive_y = drive_y + weights[j, lag] * lags[lag - 1]
        drive_u = inputs[j] * u
        if j:
            inner_u = coupling[j, 0] * previous[0, 0]
            inner_y = coupling[j, 0] * previous[1, 0]
            for m in range(1, j):
                inner_u = inner_u + coupling[j, m] * previous[0, m]
                inner_y = inner_y + coupling[j, m] * previous[1, m]
            drive_u = inner_u + drive_u
            drive_y = inner_y + drive_y
        chain[0, j] = decay * previous[0, j] + drive_u
        chain[1, j] = decay * previous[1, j] + drive_y
        finite = finite and math.isfinite(chain[0, j]) and math.isfinite(chain[1, j])
    flat = chain.reshape(2 * order)
    for column in range(p):
        base = ints[at.O_PSI_INDEX] + column * order
        value = config[ints[at.O_PSI_COEF] + column * order] * flat[ints[base]]
        for t in range(1, order):
            index = ints[base + t]
            if index < 0:
                break
            value = value + config[ints[at.O_PSI_COEF] + column * order + t] * flat[index]
        psi[column] = value
        finite = finite and math.isfinite(value)
    return finite


@numba.njit(cache=True)
def accept_sample(ints: NDArray[np.int64], state: FloatArray, y: float, chain: FloatArray,
                  psi: FloatArray) -> None:
    """Commit sample k: y_k enters the output history; chain and Psi (if k >= 1)."""
    hold = ints[at.HOLD]
    lags = state[ints[at.O_LAGS]:ints[at.O_LAGS] + hold]
    for lag in range(hold - 1, 0, -1):
        lags[lag] = lags[lag - 1]
    lags[0] = y
    if ints[at.SAMPLE] > 0:
        order = ints[at.ORDER]
        state[ints[at.O_CHAIN]:ints[at.O_CHAIN] + 2 * order] = chain.reshape(2 * order)
        state[ints[at.O_PSI]:ints[at.O_PSI] + ints[at.P]] = psi
    ints[at.SAMPLE] += 1


@numba.njit(cache=True, error_model='numpy')
def _regressor_batch(ints: NDArray[np.int64], config: FloatArray, state: FloatArray,
                     ys: FloatArray, us: FloatArray, out: FloatArray) -> None:
    order, p = ints[at.ORDER], ints[at.P]
    chain = np.empty((2, order))
    psi = np.empty(p)
    current = state[ints[at.O_PSI]:ints[at.O_PSI] + p]
    for k in range(ys.shape[0]):
        y, u = ys[k], us[k]
        if not (math.isfinite(y) and math.isfinite(u)):
            ints[at.REJECTED] += 1
        elif ints[at.SAMPLE] == 0:
            accept_sample(ints, state, y, chain, psi)
        elif propagate(ints, config, state, y, u, chain, psi):
            accept_sample(ints, state, y, chain, psi)
        else:
            ints[at.REJECTED] += 1
        out[k] = current


class IORegressor:
    """The filtered regressor Psi of (4.8) from sampled y and zero-order-hold u.

    Parameters
    ----------
    n_modes : int
        Number of modes n (1..3); Psi has 4n - 1 entries.
    sample_period_s : float
        dt [s], > 0.
    filter_pole_rad_s : float
        lambda of Lambda(s) = (s + lambda)^(2n) [rad/s], > 0.
    output_hold_order : int
        Order of the Lagrange interpolation of y between samples (1 = first-order hold).

    Attributes
    ----------
    channel_names : tuple of str
        ``psi_u_s{i}`` = s^i/Lambda u [V s^(2n-i)] for i = 2n-2..0, then ``psi_y_s{i}`` =
        s^i/Lambda y [m s^(2n-i)] for i = 2n-1..0, as Psi in (4.8).
    filter_coefficients : ndarray
        [k_(2n-1), ..., k_0] of Lambda(s).
    """

    def __init__(self, n_modes: int, sample_period_s: float, filter_pole_rad_s: float = 100.0,
                 output_hold_order: int = 3) -> None:
        self.n_modes = check_modes(n_modes)
        self.sample_period_s = positive_number('sample_period_s', sample_period_s)
        self.filter_pole_rad_s = positive_number('filter_pole_rad_s', filter_pole_rad_s)
        self.output_hold_order = check_hold_order(output_hold_order)
        n = self.n_modes
        order = 2 * n
        self.parameter_count = 4 * n - 1
        self.channel_names: tuple[str, ...] = tuple(
            f'psi_u_s{i}' for i in range(order - 2, -1, -1)) + tuple(
            f'psi_y_s{i}' for i in range(order - 1, -1, -1))
        self.filter_coefficients = filter_coefficients(n, self.filter_pole_rad_s)
        ints = Packer(at.INT_HEADER, np.int64)
        config = Packer(at.CONFIG_HEADER)
        state = Packer(at.STATE_HEADER)
        entries, decay = pack_regressor(n, self.sample_period_s, self.filter_pole_rad_s,
                                        self.output_hold_order, ints, config, state)
        self._ints, self._config = ints.array(), config.array()
        self._config[at.F_DECAY] = decay
        for key, value in entries.items():
            self._ints[key] = value
        self._initial = state.array()
        self._state = self._initial.copy()

    def reset(self) -> None:
        """Zero filters and history; the next sample is k = 0."""
        self._state[:] = self._initial
        self._ints[at.SAMPLE] = 0

    @property
    def sample_index(self) -> int:
        """Index k of the next sample."""
        return int(self._ints[at.SAMPLE])

    @property
    def rejected_updates(self) -> int:
        """Samples refused (y or u not finite, or filters that would overflow); such a
        sample changes nothing and is not counted as a sample."""
        return int(self._ints[at.REJECTED])

    @property
    def regressor(self) -> FloatArray:
        """Psi at the last accepted sample (zeros before k = 1)."""
        start = self._ints[at.O_PSI]
        return self._state[start:start + self.parameter_count].copy()

    def step(self, y: float, u: float) -> FloatArray:
        """Psi_k (4n - 1,) for y_k [m] and the voltage u [V] held over [t_(k-1), t_k)."""
        return self.batch([y], [u])[0]

    def batch(self, y: ArrayLike, u: ArrayLike) -> FloatArray:
        """Psi (N, 4n - 1) for samples y (N,) [m] and u (N,) [V]; equal to repeated step."""
        ys, us = (np.ascontiguousarray(values) for values in same_length(y, u))
        out = np.empty((ys.size, self.parameter_count))
        _regressor_batch(self._ints, self._config, self._state, ys, us, out)
        return out

