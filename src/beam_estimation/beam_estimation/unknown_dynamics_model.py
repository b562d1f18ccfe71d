"""What the Ch. 5 estimators of the unknown dynamics Fw share: the nominal model (5.3), the
Lemma 5.1 bound, the exact hold discretisation and the sampled-estimator interface.

The plant is (5.3), x1' = x2, x2' = -k1 x1 - c1 x2 + b1 u + Fw, y = x1, with Fw [m/s^2]
everything the nominal model misses. Sampling convention, shared by the USDE, the ESO and
the RBFNN: ``step(x1, x2, u)`` is sample k, x1 and x2 the states at t_k and u the voltage
held over [t_(k-1), t_k). A sample with a non-finite input the estimator uses, or one whose
update would be non-finite, is refused: the state stays as it was, the previous output is
returned (zeros before the first accepted sample) and ``rejected_updates`` counts it.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import dataclass

from beam_msgs_py.checks import finite_number, nonnegative_number, positive_number
from beam_msgs_py.thesis import ONE_MODE_MODEL
import numpy as np
from numpy.typing import ArrayLike, NDArray
import scipy.linalg

# Slots every estimator's kernel state starts with.
SAMPLES, REJECTED = 0, 1


@dataclass(frozen=True)
class NominalModel:
    """The known part of (5.3): x2' = -k1 x1 - c1 x2 + b1 u + Fw.

    Defaults are the one-mode Galerkin model (2.110). Any mismatch between these values and
    the real beam is part of Fw.

    Attributes
    ----------
    stiffness : float
        k1 [1/s^2] (omega_1^2).
    damping : float
        c1 [1/s] (2 zeta_1 omega_1).
    input_gain : float
        b1 [m/(s^2 V)].
    """

    stiffness: float = ONE_MODE_MODEL.stiffness_per_s2[0]
    damping: float = ONE_MODE_MODEL.damping_per_s[0]
    input_gain: float = ONE_MODE_MODEL.input_gain[0]

    def __post_init__(self) -> None:
        for name in ('stiffness', 'damping', 'input_gain'):
            finite_number(f'NominalModel.{name}', getattr(self, name))


def usde_error_bound(time_s: ArrayLike, filter_time_constant_s: float,
                     derivative_bound: float, initial_error: float) -> NDArray[np.float64]:
    """Lemma 5.1, (5.6): |Fw - Fw_hat|(t) <= sqrt(Fw_err(0)^2 e^(-t/kf) + kf^2 Fw_bar^2).

    As printed, for the continuous-time USDE on (5.3), with sup|dFw/dt| <= Fw_bar on [0, t]
    and exact k1, c1, b1 (a jump in Fw restarts the bound; the assumptions are discussed on
    the docs page).

    Parameters
    ----------
    time_s : array_like
        Time since the start of the bound, t >= 0 [s].
    filter_time_constant_s : float
        kf of (5.4) [s], > 0.
    derivative_bound : float
        Fw_bar >= sup |dFw/dt| [m/s^3].
    initial_error : float
        Fw_err(0) = Fw(0) - Fw_hat(0) [m/s^2]. With the zero filter states of (5.4),
        Fw_hat(0) = x2(0) / kf.

    Returns
    -------
    ndarray
        The bound [m/s^2], shaped like ``time_s``.

    Raises
    ------
    ValueError
        If an argument is non-finite, ``filter_time_constant_s`` <= 0, ``derivative_bound``
        < 0 or a time is negative.
    """
    kf = positive_number('filter_time_constant_s', filter_time_constant_s)
    bound = nonnegative_number('derivative_bound', derivative_bound)
    error0 = finite_number('initial_error', initial_error)
    t = np.asarray(time_s, dtype=float)
    if not np.all(np.isfinite(t)) or np.any(t < 0.0):
        raise ValueError('time_s must be finite and >= 0 s')
    return np.sqrt(error0 ** 2 * np.exp(-t / kf) + (kf * bound) ** 2)


def hold_discretisation(
    system: NDArray[np.float64], interpolated: NDArray[np.float64],
    held: NDArray[np.float64], period: float, scale: NDArray[np.float64] | None = None,
) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64],
           NDArray[np.float64]]:
    """Exact sampling of x' = F x + Gi v + Gh w, v linear and w constant over a period.

    x_k = Phi x_(k-1) + Gh_d w_k + Gp v_(k-1) + Gn v_k, from one exponential of
    [[F h, Gi h, 0, Gh h], [0, 0, I, 0], [0, 0, 0, 0], [0, 0, 0, 0]] (the third block row
    carries v_k - v_(k-1)). ``scale`` is a diagonal similarity x = diag(scale) z applied
    first, for systems with badly scaled entries.

    Returns
    -------
    tuple of ndarray
        (Phi, Gh_d, Gp, Gn).
    """
    n, ni, nh = system.shape[0], interpolated.shape[1], held.shape[1]
    d = np.ones(n) if scale is None else np.asarray(scale, dtype=float)
    block = np.zeros((n + 2 * ni + nh, n + 2 * ni + nh))
    block[:n, :n] = system * (d[None, :] / d[:, None]) * period
    block[:n, n:n + ni] = interpolated / d[:, None] * period
    block[:n, n + 2 * ni:] = held / d[:, None] * period
    block[n:n + ni, n + ni:n + 2 * ni] = np.eye(ni)
    top = scipy.linalg.expm(block)[:n]
    phi = top[:, :n] * (d[:, None] / d[None, :])
    ramp_start = top[:, n:n + ni] * d[:, None]
    ramp_slope = top[:, n + ni:n + 2 * ni] * d[:, None]
    held_d = top[:, n + 2 * ni:] * d[:, None]
    return phi, held_d, ramp_start - ramp_slope, ramp_slope


def first_order_filter_coefficients(time_constant: float,
                                    period: float) -> tuple[float, float, float, float]:
    """(a, b_prev, b_now, b_held) of T y' + y = v over one period.

    y_k = a y_(k-1) + b_prev v_(k-1) + b_now v_k for v linear over the period, and
    y_k = a y_(k-1) + b_held v for v held; a = e^(-h/T), b_held = 1 - a.
    """
    rate = np.array([[-1.0 / time_constant]])
    gain = np.array([[1.0 / time_constant]])
    phi, held, prev, now = hold_discretisation(rate, gain, gain, period)
    return float(phi[0, 0]), float(prev[0, 0]), float(now[0, 0]), float(held[0, 0])


class SampledEstimator(ABC):
    """Counters, validation, ``step`` and ``batch`` shared by the USDE, ESO and RBFNN.

    A subclass keeps its state in ``kernel_state`` (slot 0 accepted samples, slot 1 refused
    ones) and the last output in ``output``, and implements :meth:`_run` with its compiled
    kernel: one sample or many run the same per-sample code.
    """

    channel_names: tuple[str, ...] = ()
    kernel_state: NDArray[np.float64]

    def __init__(self, sample_period_s: float, model: NominalModel | None) -> None:
        self.sample_period_s = positive_number('sample_period_s', sample_period_s)
        if model is None:
            model = NominalModel()
        if not isinstance(model, NominalModel):
            raise ValueError(f'model must be a NominalModel, got {type(model).__name__}')
        self.model = model
        self.output = np.zeros(len(self.channel_names))

    @property
    def rejected_updates(self) -> int:
        """Refused samples since the last reset."""
        return int(self.kernel_state[REJECTED])

    @property
    def samples(self) -> int:
        """Accepted samples since the last reset."""
        return int(self.kernel_state[SAMPLES])

    def reset(self, keep_parameters: bool = False) -> None:
        """Start over at sample k = 0 and zero the counters.

        Parameters
        ----------
        keep_parameters : bool
            Keep the adapted parameters (the RBFNN weights); the USDE and the ESO have
            none, so for them it changes nothing. Filter and observer states always restart.
        """
        self.output[:] = 0.0
        self._reset_state(keep_parameters)

    def step(self, x1: float, x2: float, u: float) -> NDArray[np.float64]:
        """Advance to sample k and return the estimate at t_k.

        Parameters
        ----------
        x1 : float
            x1(t_k) [m].
        x2 : float
            x2(t_k) [m/s] (measured or differentiated).
        u : float
            Piezo voltage held over [t_(k-1), t_k) [V].

        Returns
        -------
        ndarray, shape (len(channel_names),)
            The estimate at t_k in the units of ``channel_names``; the previous one for a
            refused sample.
        """
        self._run_one(float(x1), float(x2), float(u))
        return self.output.copy()

    def batch(self, x1: ArrayLike, x2: ArrayLike, u: ArrayLike) -> NDArray[np.float64]:
        """``step`` over arrays of samples, continuing from the current state.

        Parameters
        ----------
        x1, x2, u : array_like
            Samples k = 0..N-1 as for :meth:`step` [m], [m/s], [V]; broadcast to one length.

        Returns
        -------
        ndarray, shape (N, len(channel_names))
            Row k is what ``step`` would return for sample k.
        """
        x1_a, x2_a, u_a = np.broadcast_arrays(np.asarray(x1, dtype=float),
                                              np.asarray(x2, dtype=float),
                                              np.asarray(u, dtype=float))
        if x1_a.ndim != 1:
            raise ValueError(f'x1, x2 and u must be 1-D sample arrays, got shape {x1_a.shape}')
        out = np.empty((x1_a.shape[0], len(self.channel_names)))
        self._run_many(np.ascontiguousarray(x1_a), np.ascontiguousarray(x2_a),
                       np.ascontiguousarray(u_a), out)
        return out

    @abstractmethod
    def _run_one(self, x1: float, x2: float, u: float) -> None:
        """The kernel's step: update ``kernel_state`` and ``output`` for one sample."""

    @abstractmethod
    def _run_many(self, x1: NDArray[np.float64], x2: NDArray[np.float64],
                  u: NDArray[np.float64], out: NDArray[np.float64]) -> None:
        """The kernel's loop over that step, ``output`` after sample k into row k."""

    @abstractmethod
    def _reset_state(self, keep_parameters: bool) -> None:
        """Restart the estimator's own state and its counters."""
