"""Estimators of the lumped unknown dynamics Fw of the one-mode beam model, Chapter 5.

The plant is (5.3),

    x1' = x2,   x2' = -k1 x1 - c1 x2 + b1 u + Fw,   y = x1,

with x1 [m], x2 [m/s], u [V] and Fw [m/s^2] everything the nominal model (k1 [1/s^2],
c1 [1/s], b1 [m/(s^2 V)]) misses. Three estimators of Fw share one sampled interface:

- :class:`USDE`, the unknown system dynamics estimator (5.4)-(5.5), with the error bound
  of Lemma 5.1, (5.6), in :func:`usde_error_bound`;
- :class:`ExtendedStateObserver`, the third-order high-gain observer (5.20)-(5.21);
- :class:`RBFNetworkEstimator`, the radial basis function network (5.13)-(5.19).

Sampling convention, shared by all three: ``step(x1, x2, u)`` is sample k, x1 and x2 the
states at t_k and u the voltage held over [t_(k-1), t_k). At call k the continuous-time
filters are first advanced exactly from t_(k-1) to t_k (nothing is advanced at k = 0), under
u held (zero-order hold, exact: the DAQ holds it) and with x1, x2 interpolated linearly
between their samples (first-order hold: exact for piecewise-linear signals, O(h^2)
otherwise). Then the output is formed from the states at t_k. Using the same hold for every
measured signal is what keeps the term (x2 - x2f)/kf of (5.5) consistent; see :class:`USDE`.

A sample with a non-finite input the estimator uses, or one whose update would be non-finite,
is refused: the state stays as it was, the previous output is returned (zeros before the
first accepted sample) and ``rejected_updates`` counts it. The estimator's clock does not
advance on a refused sample, so the next accepted one is treated as one sample period after
the last accepted one.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import dataclass
import math
import numbers
import operator

import numpy as np
from numpy.typing import ArrayLike, NDArray
import scipy.linalg
from scipy.linalg import lapack

from beam_estimation.batching import advance_span, filter_ramps, leading_true, run_in_spans

THESIS_RBF_CENTRES = np.array(
    [[-10.0, -10.0], [-5.0, -5.0], [0.0, 0.0], [5.0, 5.0], [10.0, 10.0]])
"""Centres mu_i of the Section 5.5 simulation, one row [x1 [m], x2 [m/s]] per neuron."""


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

    stiffness: float = 1532.98
    damping: float = 1.62
    input_gain: float = 9.64

    def __post_init__(self) -> None:
        for name in ('stiffness', 'damping', 'input_gain'):
            value = getattr(self, name)
            if not isinstance(value, numbers.Real) or not math.isfinite(value):
                raise ValueError(f'NominalModel.{name} must be a finite number, got {value!r}')


def usde_error_bound(time_s: ArrayLike, filter_time_constant_s: float,
                     derivative_bound: float, initial_error: float) -> NDArray[np.float64]:
    """Lemma 5.1, (5.6): |Fw - Fw_hat|(t) <= sqrt(Fw_err(0)^2 e^(-t/kf) + kf^2 Fw_bar^2).

    What the lemma states, for the continuous-time USDE (5.4)-(5.5) on (5.3), is implemented
    as printed. Its assumptions, which the caller must meet:

    - Fw is differentiable with sup_t |dFw/dt| <= Fw_bar on [0, t]. A jump in Fw (a step)
      violates this; restart the bound at the jump with the error just after it (the
      error dynamics (5.9) are time-invariant, so the lemma holds from any start time).
    - k1, c1, b1 of the USDE are those of (5.3); a model mismatch counts as part of Fw, and
      so of the bound on its derivative.
    - x1, x2 and u are exact continuous-time signals. The sampled :class:`USDE` adds a
      discretisation error of at most h^2/8 ((1/kf + c1) max|x2''| + k1 max|x2'|) with its
      first-order hold, which this bound does not contain.

    The proof, V' <= -V/kf + kf Fw_bar^2 / 2 with V = Fw_err^2 / 2 (5.12), gives
    Fw_err^2 <= Fw_err(0)^2 e^(-t/kf) + kf^2 Fw_bar^2 (1 - e^(-t/kf)); (5.6) drops the last
    factor. The envelope is conservative: integrating (5.9) directly gives
    |Fw_err| <= |Fw_err(0)| e^(-t/kf) + kf Fw_bar (1 - e^(-t/kf)), which decays with kf, not
    2 kf. Both end at kf Fw_bar, which a sinusoid Fw attains to within (omega kf)^2 / 2.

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
    kf = _positive('filter_time_constant_s', filter_time_constant_s)
    bound = float(derivative_bound)
    if not (math.isfinite(bound) and bound >= 0.0):
        raise ValueError(f'derivative_bound must be finite and >= 0 m/s^3, got {bound}')
    error0 = float(initial_error)
    if not math.isfinite(error0):
        raise ValueError(f'initial_error must be finite, got {error0}')
    t = np.asarray(time_s, dtype=float)
    if not np.all(np.isfinite(t)) or np.any(t < 0.0):
        raise ValueError('time_s must be finite and >= 0 s')
    return np.sqrt(error0 ** 2 * np.exp(-t / kf) + (kf * bound) ** 2)


class _SampledEstimator(ABC):
    """Counters, validation and ``batch`` shared by the estimators of this module."""

    channel_names: tuple[str, ...] = ()

    def __init__(self, sample_period_s: float, model: NominalModel | None) -> None:
        self.sample_period_s = _positive('sample_period_s', sample_period_s)
        if model is None:
            model = NominalModel()
        if not isinstance(model, NominalModel):
            raise ValueError(f'model must be a NominalModel, got {type(model).__name__}')
        self.model = model
        self.rejected_updates = 0
        self.samples = 0
        self._output: tuple[float, ...] = (0.0,) * len(self.channel_names)

    def reset(self, keep_parameters: bool = False) -> None:
        """Start over at sample k = 0 and zero the counters.

        Parameters
        ----------
        keep_parameters : bool
            Keep the adapted parameters (the RBFNN weights); the USDE and the ESO have
            none, so for them it changes nothing. Filter and observer states always restart.
        """
        self.rejected_updates = 0
        self.samples = 0
        self._output = (0.0,) * len(self.channel_names)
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
        return np.array(self._step(float(x1), float(x2), float(u)))

    def batch(self, x1: ArrayLike, x2: ArrayLike, u: ArrayLike) -> NDArray[np.float64]:
        """``step`` over arrays of samples, continuing from the current state.

        The recursions run vectorised over spans of samples (see
        :mod:`beam_estimation.batching`); a sample whose update would not be finite, and the
        first sample after a reset, take :meth:`step`'s scalar path.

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

        def scalar(k: int) -> None:
            out[k] = self._step(float(x1_a[k]), float(x2_a[k]), float(u_a[k]))

        def span(start: int, stop: int) -> int:
            x1_s, x2_s, u_s = x1_a[start:stop], x2_a[start:stop], u_a[start:stop]
            end, done = advance_span((x1_s, x2_s, u_s), self._finite_inputs(x1_s, x2_s, u_s),
                                     self._advance_accepted, np.array(self._output),
                                     out[start:stop])
            self.rejected_updates += end - done
            if done:
                self.samples += done
                self._output = tuple(out[start + end - 1].tolist())
            return start + end

        with np.errstate(over='ignore', invalid='ignore'):
            # The first accepted sample after a reset sets the initial states: scalar path.
            run_in_spans(x1_a.shape[0], scalar, span, lambda: not self.samples)
        return out

    def _finite_inputs(self, x1: NDArray[np.float64], x2: NDArray[np.float64],
                       u: NDArray[np.float64]) -> NDArray[np.bool_]:
        """The samples :meth:`step` does not refuse for a non-finite input."""
        return np.isfinite(x1 + x2 + u)

    @abstractmethod
    def _advance_accepted(self, x1: NDArray[np.float64], x2: NDArray[np.float64],
                          u: NDArray[np.float64]) -> NDArray[np.float64]:
        """Advance over samples with finite inputs (not the first after a reset).

        Returns the outputs of the leading samples whose updates are finite, one row each,
        and leaves the state after the last of them (the counters are the caller's).
        """

    def _refuse(self) -> tuple[float, ...]:
        self.rejected_updates += 1
        return self._output

    @abstractmethod
    def _step(self, x1: float, x2: float, u: float) -> tuple[float, ...]:
        """One accepted or refused sample (the estimator's own update)."""

    @abstractmethod
    def _reset_state(self, keep_parameters: bool) -> None:
        """Restart the estimator's own state."""


class USDE(_SampledEstimator):
    """Unknown system dynamics estimator (5.4)-(5.5).

    Filters kf x1f' + x1f = x1, kf x2f' + x2f = x2, kf uf' + uf = u (5.4), zero initial
    states, and

        Fw_hat = (x2 - x2f) / kf + k1 x1f + c1 x2f - b1 uf.   (5.5)

    In continuous time Fw_hat = Fwf + x2(0) e^(-t/kf) / kf, Fwf the filtered Fw (proof of
    Lemma 5.1), and the error Fw - Fw_hat obeys (5.9) from any initial filter state; the
    bound (5.6) is :meth:`predicted_error_bound`. kf is the only tuning.

    Discretisation. Each filter is advanced over [t_(k-1), t_k] exactly for its assumed
    intersample input: u held, x1 and x2 interpolated linearly (first-order hold). x2f is
    therefore the exact filtered value of the same interpolant whose end value x2_k enters
    (x2 - x2f)/kf, so that term is exactly x2f'(t_k), (5.8), and the output is (5.5) of the
    interpolated signals: exact when x1 and x2 are piecewise linear, and in general within
    h^2/8 ((1/kf + c1) max|x2''| + k1 max|x2'|) of the continuous-time USDE. Holding x2 at its
    old sample instead would make x2f lag by h/2 and bias (5.5) by about x2' h / (2 kf).

    Parameters
    ----------
    sample_period_s : float
        h [s], > 0.
    model : NominalModel, optional
        k1, c1, b1 of (5.3); default (2.110).
    filter_time_constant_s : float
        kf [s], > 0; 0.001 in the Section 5.5 simulation, 0.002 in the Section 5.6
        experiment.
    start_from_first_sample : bool
        False (thesis): zero filter states, so Fw_hat(0) = x2(0) / kf. True: the filters
        start at the first sample, x1f = x1(0), x2f = x2(0), uf = u(0), so
        Fw_hat(0) = k1 x1(0) + c1 x2(0) - b1 u(0); useful when starting during motion.

    Attributes
    ----------
    channel_names : tuple of str
        ``('unknown_dynamics_mps2',)``: Fw_hat [m/s^2].
    rejected_updates : int
        Refused samples since the last reset.
    samples : int
        Accepted samples since the last reset.
    """

    channel_names = ('unknown_dynamics_mps2',)

    def __init__(self, sample_period_s: float, model: NominalModel | None = None, *,
                 filter_time_constant_s: float = 0.001,
                 start_from_first_sample: bool = False) -> None:
        super().__init__(sample_period_s, model)
        self.filter_time_constant_s = _positive('filter_time_constant_s',
                                                filter_time_constant_s)
        self.start_from_first_sample = bool(start_from_first_sample)
        self._inv_kf = 1.0 / self.filter_time_constant_s
        self._decay, self._weight_prev, self._weight_now, self._weight_held = (
            _first_order_filter_coefficients(self.filter_time_constant_s,
                                             self.sample_period_s))
        self._reset_state(False)

    @property
    def filter_states(self) -> NDArray[np.float64]:
        """[x1f [m], x2f [m/s], uf [V]] of (5.4) at the last accepted sample."""
        return np.array([self._x1f, self._x2f, self._uf])

    def predicted_error_bound(self, time_s: ArrayLike, derivative_bound: float,
                              initial_error: float) -> NDArray[np.float64]:
        """Lemma 5.1 bound (5.6) with this estimator's kf; see :func:`usde_error_bound`."""
        return usde_error_bound(time_s, self.filter_time_constant_s, derivative_bound,
                                initial_error)

    def ultimate_error_bound(self, derivative_bound: float) -> float:
        """kf Fw_bar [m/s^2]: the t -> infinity limit of (5.6) for sup|dFw/dt| <= Fw_bar."""
        bound = float(derivative_bound)
        if not (math.isfinite(bound) and bound >= 0.0):
            raise ValueError(f'derivative_bound must be finite and >= 0 m/s^3, got {bound}')
        return self.filter_time_constant_s * bound

    def _reset_state(self, keep_parameters: bool) -> None:
        # No adapted parameters: keep_parameters changes nothing.
        self._x1f = self._x2f = self._uf = 0.0
        self._x1_prev = self._x2_prev = 0.0

    def _step(self, x1: float, x2: float, u: float) -> tuple[float, ...]:
        if not math.isfinite(x1 + x2 + u):
            return self._refuse()
        if self.samples:
            decay, prev, now = self._decay, self._weight_prev, self._weight_now
            x1f = decay * self._x1f + prev * self._x1_prev + now * x1
            x2f = decay * self._x2f + prev * self._x2_prev + now * x2
            uf = decay * self._uf + self._weight_held * u
        elif self.start_from_first_sample:
            x1f, x2f, uf = x1, x2, u
        else:
            x1f = x2f = uf = 0.0
        model = self.model
        estimate = ((x2 - x2f) * self._inv_kf + model.stiffness * x1f + model.damping * x2f
                    - model.input_gain * uf)
        if not math.isfinite(estimate + x1f + x2f + uf):
            return self._refuse()
        self._x1f, self._x2f, self._uf = x1f, x2f, uf
        self._x1_prev, self._x2_prev = x1, x2
        self.samples += 1
        self._output = (estimate,)
        return self._output

    def _advance_accepted(self, x1: NDArray[np.float64], x2: NDArray[np.float64],
                          u: NDArray[np.float64]) -> NDArray[np.float64]:
        decay, prev, now = self._decay, self._weight_prev, self._weight_now
        x1f = filter_ramps(x1, self._x1f, self._x1_prev, decay, prev, now)
        x2f = filter_ramps(x2, self._x2f, self._x2_prev, decay, prev, now)
        uf = filter_ramps(u, self._uf, 0.0, decay, 0.0, self._weight_held)
        model = self.model
        estimate = ((x2 - x2f) * self._inv_kf + model.stiffness * x1f + model.damping * x2f
                    - model.input_gain * uf)
        done = leading_true(np.isfinite(estimate + x1f + x2f + uf))
        if done:
            last = done - 1
            self._x1f, self._x2f, self._uf = float(x1f[last]), float(x2f[last]), float(uf[last])
            self._x1_prev, self._x2_prev = float(x1[last]), float(x2[last])
        return estimate[:done, None]


class ExtendedStateObserver(_SampledEstimator):
    """Third-order high-gain extended state observer (5.20)-(5.21).

    With x3 = Fw as an extra state (5.20), the observer estimates [x1, x2, x3] from x1 and u.
    Bandwidth parameterisation: the error dynamics have the characteristic polynomial
    (s + omega_o)^3; Section 5.5 uses (s + 1000)^3.

    Two forms of the model term:

    - ``use_measured_velocity=False`` (default): x_hat' = A x_hat + B u + L (x1 - x1_hat)
      with A, B of (5.20), so only x1 and u are used and the x2 argument of :meth:`step` is
      ignored (it may be NaN). L = [3 w - c1, 3 w^2 - k1 - c1 (3 w - c1), w^3] places the
      error poles exactly at -omega_o.
    - ``use_measured_velocity=True``: (5.21) as printed, whose model term
      -k1 x1 - c1 x2 + b1 u uses the measured x1 and x2; then s^3 + la s^2 + lb s + lc =
      (s + w)^3 gives la = 3 w, lb = 3 w^2, lc = w^3, as the thesis states.

    In both, the x3 error from a varying Fw is e3 = -(s^2 + 3 w s + 3 w^2) / (s + w)^3
    applied to dFw/dt, whose impulse response is sign-definite, so sup|x3 error| after the
    transient is at most 3 Fw_bar / w (:meth:`ultimate_error_bound`).

    Discretisation: the observer is LTI in its inputs, so it is advanced exactly, u held and
    x1 (and x2) interpolated linearly over [t_(k-1), t_k], the matrices from one matrix
    exponential in the scaled coordinates [x1, x2 / w, x3 / w^2] (the raw system matrix has
    entries up to w^3).

    Parameters
    ----------
    sample_period_s : float
        h [s], > 0.
    model : NominalModel, optional
        k1, c1, b1 of (5.3); default (2.110).
    observer_bandwidth_rad_s : float
        omega_o [rad/s], > 0.
    use_measured_velocity : bool
        See above.
    start_from_first_sample : bool
        False (default): x_hat(0) = 0, which gives the peaking of Figs 5.4-5.5 when x1(0) is
        not 0. True: x1_hat(0) = x1(0) (and x2_hat(0) = x2(0) with the measured velocity).

    Attributes
    ----------
    channel_names : tuple of str
        ``('unknown_dynamics_mps2', 'displacement_m', 'velocity_mps')``: x3_hat = Fw_hat
        [m/s^2], x1_hat [m], x2_hat [m/s].
    gains : ndarray, shape (3,)
        The output-injection gains [1/s, 1/s^2, 1/s^3] (L, or la, lb, lc of (5.21)).
    rejected_updates, samples : int
        As for :class:`USDE`.
    """

    channel_names = ('unknown_dynamics_mps2', 'displacement_m', 'velocity_mps')

    def __init__(self, sample_period_s: float, model: NominalModel | None = None, *,
                 observer_bandwidth_rad_s: float = 1000.0, use_measured_velocity: bool = False,
                 start_from_first_sample: bool = False) -> None:
        super().__init__(sample_period_s, model)
        w = _positive('observer_bandwidth_rad_s', observer_bandwidth_rad_s)
        self.observer_bandwidth_rad_s = w
        self.use_measured_velocity = bool(use_measured_velocity)
        self.start_from_first_sample = bool(start_from_first_sample)
        k1, c1, b1 = self.model.stiffness, self.model.damping, self.model.input_gain
        if self.use_measured_velocity:
            gains = np.array([3.0 * w, 3.0 * w ** 2, w ** 3])
            system = np.array([[-gains[0], 1.0, 0.0], [-gains[1], 0.0, 1.0],
                               [-gains[2], 0.0, 0.0]])
            # Columns: x1, x2 (both interpolated), u (held).
            inputs = np.array([[gains[0], 0.0, 0.0], [gains[1] - k1, -c1, b1],
                               [gains[2], 0.0, 0.0]])
        else:
            first = 3.0 * w - c1
            gains = np.array([first, 3.0 * w ** 2 - k1 - c1 * first, w ** 3])
            system = np.array([[0.0, 1.0, 0.0], [-k1, -c1, 1.0], [0.0, 0.0, 0.0]])
            system[:, 0] -= gains
            inputs = np.array([[gains[0], 0.0], [gains[1], b1], [gains[2], 0.0]])
        self.gains = gains
        self.continuous_matrices = (system, inputs)
        n_interp = 2 if self.use_measured_velocity else 1
        scale = np.array([1.0, w, w * w])
        phi, held, prev, now = _hold_discretisation(
            system, inputs[:, :n_interp], inputs[:, n_interp:], self.sample_period_s, scale)
        self.transition = phi
        # x_hat_k = rows @ [x_hat_(k-1), measured_(k-1), measured_k, u], in plain floats:
        # three short dot products cost less than one numpy call.
        update = np.hstack([phi, prev, now, held])
        self._rows = tuple(tuple(row) for row in update.tolist())
        self._reset_state(False)

    @property
    def state_estimate(self) -> NDArray[np.float64]:
        """[x1_hat [m], x2_hat [m/s], x3_hat = Fw_hat [m/s^2]] at the last accepted sample."""
        return np.array(self._state)

    def ultimate_error_bound(self, derivative_bound: float) -> float:
        """3 Fw_bar / omega_o [m/s^2]: sup of the x3 error once the transient has decayed.

        For exact k1, c1, b1 and sup|dFw/dt| <= Fw_bar (continuous time); the L1 norm of the
        impulse response from dFw/dt to the x3 error.
        """
        bound = float(derivative_bound)
        if not (math.isfinite(bound) and bound >= 0.0):
            raise ValueError(f'derivative_bound must be finite and >= 0 m/s^3, got {bound}')
        return 3.0 * bound / self.observer_bandwidth_rad_s

    def _reset_state(self, keep_parameters: bool) -> None:
        # No adapted parameters: keep_parameters changes nothing.
        self._state: tuple[float, ...] = (0.0, 0.0, 0.0)
        self._measured_prev: tuple[float, ...] = (0.0,) * (
            2 if self.use_measured_velocity else 1)

    def _step(self, x1: float, x2: float, u: float) -> tuple[float, ...]:
        if self.use_measured_velocity:
            if not math.isfinite(x1 + x2 + u):
                return self._refuse()
            measured: tuple[float, ...] = (x1, x2)
        else:
            if not math.isfinite(x1 + u):
                return self._refuse()
            measured = (x1,)
        if self.samples:
            stacked = self._state + self._measured_prev + measured + (u,)
            state = tuple(sum(map(operator.mul, row, stacked)) for row in self._rows)
        elif self.start_from_first_sample:
            state = measured + (0.0,) * (3 - len(measured))
        else:
            state = (0.0, 0.0, 0.0)
        output = (state[2], state[0], state[1])
        if not math.isfinite(output[0] + output[1] + output[2]):
            return self._refuse()
        self._state = state
        self._measured_prev = measured
        self.samples += 1
        self._output = output
        return output

    def _finite_inputs(self, x1: NDArray[np.float64], x2: NDArray[np.float64],
                       u: NDArray[np.float64]) -> NDArray[np.bool_]:
        if self.use_measured_velocity:
            return np.isfinite(x1 + x2 + u)
        return np.isfinite(x1 + u)

    def _advance_accepted(self, x1: NDArray[np.float64], x2: NDArray[np.float64],
                          u: NDArray[np.float64]) -> NDArray[np.float64]:
        # The high-gain observer amplifies round-off in x1_hat by about omega_o^2 into
        # x3_hat, so this loop repeats the arithmetic of _step exactly (same products, summed
        # in the same order) rather than reordering it into vectorised blocks.
        isfinite = math.isfinite
        x1_list, u_list = x1.tolist(), u.tolist()
        s0, s1, s2 = self._state
        rows: list[tuple[float, float, float]] = []
        append = rows.append
        if self.use_measured_velocity:
            (a0, a1, a2, a3, a4, a5, a6, a7), (b0, b1, b2, b3, b4, b5, b6, b7), (
                c0, c1, c2, c3, c4, c5, c6, c7) = self._rows
            p1, p2 = self._measured_prev
            for m1, m2, v in zip(x1_list, x2.tolist(), u_list):
                n0 = a0 * s0 + a1 * s1 + a2 * s2 + a3 * p1 + a4 * p2 + a5 * m1 + a6 * m2 + a7 * v
                n1 = b0 * s0 + b1 * s1 + b2 * s2 + b3 * p1 + b4 * p2 + b5 * m1 + b6 * m2 + b7 * v
                n2 = c0 * s0 + c1 * s1 + c2 * s2 + c3 * p1 + c4 * p2 + c5 * m1 + c6 * m2 + c7 * v
                if not isfinite(n2 + n0 + n1):
                    break
                s0, s1, s2, p1, p2 = n0, n1, n2, m1, m2
                append((n2, n0, n1))
            measured_prev: tuple[float, ...] = (p1, p2)
        else:
            (a0, a1, a2, a3, a4, a5), (b0, b1, b2, b3, b4, b5), (
                c0, c1, c2, c3, c4, c5) = self._rows
            (p1,) = self._measured_prev
            for m1, v in zip(x1_list, u_list):
                n0 = a0 * s0 + a1 * s1 + a2 * s2 + a3 * p1 + a4 * m1 + a5 * v
                n1 = b0 * s0 + b1 * s1 + b2 * s2 + b3 * p1 + b4 * m1 + b5 * v
                n2 = c0 * s0 + c1 * s1 + c2 * s2 + c3 * p1 + c4 * m1 + c5 * v
                if not isfinite(n2 + n0 + n1):
                    break
                s0, s1, s2, p1 = n0, n1, n2, m1
                append((n2, n0, n1))
            measured_prev = (p1,)
        if rows:
            self._state = (s0, s1, s2)
            self._measured_prev = measured_prev
        return np.array(rows, dtype=float).reshape(len(rows), 3)


class RBFNetworkEstimator(_SampledEstimator):
    """Radial basis function network estimate of Fw, (5.13)-(5.19).

    Fw_hat = Psi(uw)^T W_hat (5.17), uw = [x1, x2] (Section 5.5), with Gaussian neurons
    Psi_i = exp(-|uw - mu_i|^2 / s_i^2) (5.14), and

        P' = -l P + Psi Psi^T,
        Q' = -l Q + Psi y,   y = (x2 - x2f) / kf + k1 x1 + c1 x2 - b1 u,   (5.18)
        M = P W_hat - Q,
        W_hat' = -Gamma_w M.                                              (5.19)

    Choices where the thesis is inconsistent:

    - (5.18) prints Psi^T Psi, a scalar; the n x n matrix Psi Psi^T is what makes M = P W - Q
      an n-vector.
    - (5.19) prints W_hat' = +Gamma_w M. With y = Psi^T W*, M = P (W_hat - W*) and the
      printed sign makes the weight error grow; the stable sign -Gamma_w M is used (the
      same sign issue as the one-mode law (3.9), and the sign of the leakage in (6.11)).
    - The thesis gives l = diag(800, ...); with equal entries it is the scalar l here
      (a diagonal l with unequal entries would make P unsymmetric).
    - y is as printed: the filtered derivative (x2 - x2f)/kf, x2f from (5.4), plus the
      unfiltered k1 x1 + c1 x2 - b1 u (an estimate of Fw with a kf lag in the acceleration
      only).

    With the Section 5.5 centres (-10..10 in both [m] and [m/s]) and width 5 the regressor is
    nearly constant over beam-sized states (|x1| of mm, |x2| of 0.1 m/s), so the network acts
    almost as one adaptive constant, tracked at the rate Gamma_w |Psi|^2 / l (about 13 1/s
    for the thesis settings).

    Discretisation. x2f as in :class:`USDE`. P and Q are advanced exactly for linearly
    interpolated Psi Psi^T and Psi y (u held inside y). The weight law, linear in W_hat, is
    then solved exactly over the step with P and Q replaced by their means over the step,
    (P_(k-1) + P_k)/2 and (Q_(k-1) + Q_k)/2 (the first Magnus term by the trapezoidal
    rule): with S = G P G, G = Gamma_w^(1/2), S = V diag(lambda) V^T, each coordinate of
    V^T G^-1 W_hat decays as e^(-lambda h) towards its target. This is unconditionally
    stable (for any Gamma_w h, lambda >= 0), keeps W_hat fixed where P W_hat = Q, and is
    second order in h (freezing P, Q at t_k instead would be first order).

    Parameters
    ----------
    sample_period_s : float
        h [s], > 0.
    model : NominalModel, optional
        k1, c1, b1 of (5.3); default (2.110).
    centres : array_like, shape (n, 2)
        mu_i, one row [x1 [m], x2 [m/s]] per neuron; default :data:`THESIS_RBF_CENTRES`.
    widths : float or array_like, shape (n,)
        s_i, > 0, in the units of the norm of uw (the thesis mixes m and m/s); default 5.
    learning_gain : float or array_like, shape (n,)
        Diagonal of Gamma_w [1/s^2], > 0; default 1e4.
    forgetting_rate_1ps : float
        l [1/s], > 0; default 800.
    filter_time_constant_s : float
        kf of the x2 filter [s], > 0; default 0.001.
    start_from_first_sample : bool
        False (thesis): x2f(0) = 0. True: x2f(0) = x2(0).

    Attributes
    ----------
    channel_names : tuple of str
        ``('unknown_dynamics_mps2',)``: Fw_hat [m/s^2].
    rejected_updates, samples : int
        As for :class:`USDE`.
    """

    channel_names = ('unknown_dynamics_mps2',)

    def __init__(self, sample_period_s: float, model: NominalModel | None = None, *,
                 centres: ArrayLike | None = None, widths: ArrayLike = 5.0,
                 learning_gain: ArrayLike = 1e4, forgetting_rate_1ps: float = 800.0,
                 filter_time_constant_s: float = 0.001,
                 start_from_first_sample: bool = False) -> None:
        super().__init__(sample_period_s, model)
        centre_array = np.array(THESIS_RBF_CENTRES if centres is None else centres,
                                dtype=float)
        if centre_array.ndim != 2 or centre_array.shape[1] != 2 or centre_array.shape[0] < 1:
            raise ValueError(f'centres must have shape (n, 2), got {centre_array.shape}')
        if not np.all(np.isfinite(centre_array)):
            raise ValueError('centres must be finite')
        n = centre_array.shape[0]
        self.centres = centre_array
        self.widths = _positive_vector('widths', widths, n)
        self.learning_gain = _positive_vector('learning_gain', learning_gain, n)
        self.forgetting_rate_1ps = _positive('forgetting_rate_1ps', forgetting_rate_1ps)
        self.filter_time_constant_s = _positive('filter_time_constant_s',
                                                filter_time_constant_s)
        self.start_from_first_sample = bool(start_from_first_sample)
        h = self.sample_period_s
        self._inv_kf = 1.0 / self.filter_time_constant_s
        self._decay, self._weight_prev, self._weight_now, _ = (
            _first_order_filter_coefficients(self.filter_time_constant_s, h))
        # P' = -l P + v is (1/l) times the unit-gain filter of time constant 1/l.
        rate = self.forgetting_rate_1ps
        decay, prev, now, _ = _first_order_filter_coefficients(1.0 / rate, h)
        self._p_decay, self._p_prev, self._p_now = decay, prev / rate, now / rate
        self._inv_width_sq = 1.0 / self.widths ** 2
        self._neg_inv_width_sq = -self._inv_width_sq
        self._centre_x1 = centre_array[:, 0].copy()
        self._centre_x2 = centre_array[:, 1].copy()
        self._half_period = 0.5 * h
        # The state is kept scaled by G = Gamma_w^(1/2): S = G P G, R = G Q, z = G^-1 W_hat,
        # so that z' = -(S z - R) has the symmetric matrix the exact step diagonalises.
        self._gain_sqrt = np.sqrt(self.learning_gain)
        self._scaled_weights = np.zeros(n)
        self._reset_state(False)

    @property
    def weights(self) -> NDArray[np.float64]:
        """W_hat [m/s^2], one per neuron."""
        return self._gain_sqrt * self._scaled_weights

    @property
    def excitation_matrix(self) -> NDArray[np.float64]:
        """P of (5.18) [s], the exponentially weighted integral of Psi Psi^T."""
        g = self._gain_sqrt
        return self._scaled_p / g[:, None] / g[None, :]

    @property
    def correlation_vector(self) -> NDArray[np.float64]:
        """Q of (5.18) [m/s], the exponentially weighted integral of Psi y."""
        return self._scaled_q / self._gain_sqrt

    def regressor(self, x1: float, x2: float) -> NDArray[np.float64]:
        """Psi(uw) of (5.14) for uw = [x1 [m], x2 [m/s]]."""
        offset = np.array([x1, x2]) - self.centres
        return np.exp(-np.einsum('ij,ij->i', offset, offset) * self._inv_width_sq)

    def _reset_state(self, keep_parameters: bool) -> None:
        n = self.centres.shape[0]
        if not keep_parameters:
            self._scaled_weights = np.zeros(n)
        self._scaled_p = np.zeros((n, n))
        self._scaled_q = np.zeros(n)
        self._x2f = 0.0
        self._x2_prev = 0.0
        self._scaled_psi_prev = np.zeros(n)
        self._outer_prev = np.zeros((n, n))
        self._target_state_prev = 0.0

    def _scaled_regressor(self, x1: ArrayLike, x2: ArrayLike) -> NDArray[np.float64]:
        """G Psi(uw): for one sample (floats) (n,); for columns of samples (m, 1) (m, n)."""
        offset1 = x1 - self._centre_x1
        offset2 = x2 - self._centre_x2
        return self._gain_sqrt * np.exp((offset1 * offset1 + offset2 * offset2)
                                        * self._neg_inv_width_sq)

    def _step(self, x1: float, x2: float, u: float) -> tuple[float, ...]:
        if not math.isfinite(x1 + x2 + u):
            return self._refuse()
        model = self.model
        if self.samples:
            x2f = self._decay * self._x2f + self._weight_prev * self._x2_prev \
                + self._weight_now * x2
        elif self.start_from_first_sample:
            x2f = x2
        else:
            x2f = 0.0
        # y without its -b1 u term; u is held over the interval, so it enters both ends.
        target_state = (x2 - x2f) * self._inv_kf + model.stiffness * x1 + model.damping * x2
        held = model.input_gain * u
        if not math.isfinite(target_state - held):
            return self._refuse()
        if abs(x1) + abs(x2) < 1e150:
            psi = self._scaled_regressor(x1, x2)
        else:
            with np.errstate(over='ignore'):  # |uw - mu|^2 = inf: Psi = 0
                psi = self._scaled_regressor(x1, x2)
        outer = psi[:, None] * psi
        weights = self._scaled_weights
        p, q = self._scaled_p, self._scaled_q
        if self.samples:
            # (P in the operation order of scipy.signal.lfilter, which batch uses)
            p_decay = self._p_decay
            p = (self._p_prev * self._outer_prev + p_decay * p) + self._p_now * outer
            q = p_decay * q + ((self._p_prev * (self._target_state_prev - held))
                               * self._scaled_psi_prev
                               + (self._p_now * (target_state - held)) * psi)
            weights = self._advance_weights(weights, self._scaled_p + p, self._scaled_q + q)
        estimate = float(psi @ weights)
        if not math.isfinite(estimate + x2f + float(weights.sum())):
            return self._refuse()
        self._scaled_p, self._scaled_q, self._scaled_weights = p, q, weights
        self._x2f, self._x2_prev = x2f, x2
        self._scaled_psi_prev, self._outer_prev = psi, outer
        self._target_state_prev = target_state
        self.samples += 1
        self._output = (estimate,)
        return self._output

    def _advance_weights(self, weights: NDArray[np.float64], p_sum: NDArray[np.float64],
                         q_sum: NDArray[np.float64]) -> NDArray[np.float64]:
        """Exact solution of z' = -(S z - R) over one period for constant S, R (scaled).

        S = p_sum / 2 and R = q_sum / 2, the means over the step; the halving is folded
        into h / 2 (exact in binary). With S = V diag(lambda) V^T and x = lambda h,
        z_k = V diag(e^-x) V^T z_(k-1) + V diag(h (1 - e^-x)/x) V^T R.
        """
        # The lower triangle, as numpy.linalg.eigh in batch reads it.
        eigenvalues, vectors, info = lapack.dsyevd(p_sum, lower=1)
        if info != 0:
            return np.full_like(weights, np.nan)
        # C order, as numpy.linalg.eigh returns them: the products then round alike.
        vectors = np.ascontiguousarray(vectors)
        # lambda >= 0 up to round-off; phi1(x) = (1 - e^-x)/x -> 1 as x -> 0 from the clamp.
        half_period = self._half_period
        x = np.maximum(eigenvalues * half_period, 1e-300)
        decay_minus_one = np.expm1(-x)
        transition = (vectors * (decay_minus_one + 1.0)) @ vectors.T
        offset = vectors @ ((half_period * decay_minus_one / x) * (q_sum @ vectors))
        return transition @ weights - offset

    def _advance_accepted(self, x1: NDArray[np.float64], x2: NDArray[np.float64],
                          u: NDArray[np.float64]) -> NDArray[np.float64]:
        # Everything but the weights is an explicit function of the samples or a linear
        # filter of them, stacked; the weights, linear in themselves, step in a short loop.
        model = self.model
        x2f = filter_ramps(x2, self._x2f, self._x2_prev, self._decay, self._weight_prev,
                           self._weight_now)
        target_state = (x2 - x2f) * self._inv_kf + model.stiffness * x1 + model.damping * x2
        held = model.input_gain * u
        m = leading_true(np.isfinite(target_state - held))
        x1, x2, x2f, target_state, held = x1[:m], x2[:m], x2f[:m], target_state[:m], held[:m]
        psi = self._scaled_regressor(x1[:, None], x2[:, None])
        outer = psi[:, :, None] * psi[:, None, :]
        p_decay = self._p_decay
        p = filter_ramps(outer, self._scaled_p, self._outer_prev, p_decay, self._p_prev,
                         self._p_now)
        psi_prev = np.vstack([self._scaled_psi_prev[None, :], psi[:-1]])
        target_prev = np.concatenate([[self._target_state_prev], target_state[:-1]])
        q_forcing = ((self._p_prev * (target_prev - held))[:, None] * psi_prev
                     + (self._p_now * (target_state - held))[:, None] * psi)
        q = filter_ramps(q_forcing, self._scaled_q, 0.0, p_decay, 0.0, 1.0)
        p_sum = np.concatenate([self._scaled_p[None], p[:-1]]) + p
        q_sum = np.vstack([self._scaled_q[None, :], q[:-1]]) + q
        try:
            eigenvalues, vectors = np.linalg.eigh(p_sum)
        except np.linalg.LinAlgError:
            return np.empty((0, 1))
        # _advance_weights, all but its last line stacked. Stacked matmul gives the bits of
        # the single products (einsum would not): batch repeats step exactly, even where
        # the nearly singular S of the thesis centres amplifies round-off.
        half_period = self._half_period
        x = np.maximum(eigenvalues * half_period, 1e-300)
        decay_minus_one = np.expm1(-x)
        transitions = (vectors * (decay_minus_one + 1.0)[:, None, :]) @ np.swapaxes(
            vectors, 1, 2)
        gains = (half_period * decay_minus_one / x) * (q_sum[:, None, :] @ vectors)[:, 0]
        offsets = (vectors @ gains[:, :, None])[..., 0]
        weights = np.empty_like(offsets)
        z = self._scaled_weights
        matmul = np.matmul
        for transition, offset, row in zip(transitions, offsets, weights):
            matmul(transition, z, out=row)
            row -= offset
            z = row
        estimate = (psi[:, None, :] @ weights[:, :, None])[:, 0, 0]
        # Conservative: a sum of a few terms below 1e300 cannot overflow in any order, so
        # step's check (summed in its own order) passes too; the rest take the scalar path.
        finite = (np.isfinite(estimate + x2f + weights.sum(axis=1))
                  & (np.abs(weights).max(axis=1) < 1e300) & (np.abs(estimate) < 1e300)
                  & (np.abs(x2f) < 1e300))
        done = leading_true(finite)
        if done:
            last = done - 1
            self._scaled_p, self._scaled_q = p[last].copy(), q[last].copy()
            self._scaled_weights = weights[last].copy()
            self._x2f, self._x2_prev = float(x2f[last]), float(x2[last])
            self._scaled_psi_prev, self._outer_prev = psi[last].copy(), outer[last].copy()
            self._target_state_prev = float(target_state[last])
        return estimate[:done, None]


def _positive(name: str, value: float) -> float:
    number = float(value)
    if not (math.isfinite(number) and number > 0.0):
        raise ValueError(f'{name} must be finite and > 0, got {value!r}')
    return number


def _positive_vector(name: str, value: ArrayLike, size: int) -> NDArray[np.float64]:
    array = np.array(value, dtype=float)
    if array.ndim == 0:
        array = np.full(size, float(array))
    if array.shape != (size,):
        raise ValueError(f'{name} must be a scalar or have shape ({size},), got {array.shape}')
    if not np.all(np.isfinite(array) & (array > 0.0)):
        raise ValueError(f'{name} must be finite and > 0, got {array.tolist()}')
    return array


def _hold_discretisation(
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


def _first_order_filter_coefficients(time_constant: float,
                                     period: float) -> tuple[float, float, float, float]:
    """(a, b_prev, b_now, b_held) of T y' + y = v over one period.

    y_k = a y_(k-1) + b_prev v_(k-1) + b_now v_k for v linear over the period, and
    y_k = a y_(k-1) + b_held v for v held; a = e^(-h/T), b_held = 1 - a.
    """
    rate = np.array([[-1.0 / time_constant]])
    gain = np.array([[1.0 / time_constant]])
    phi, held, prev, now = _hold_discretisation(rate, gain, gain, period)
    return float(phi[0, 0]), float(prev[0, 0]), float(now[0, 0]), float(held[0, 0])
