"""The vibration controllers of Chapters 5 and 6 on the one-mode model, as streaming laws.

:class:`VibrationController` runs one of :data:`~beam_control.settings.LAWS` ('none', 'pd',
'pd_classic', 'usde', 'usde_eso', 'usde_rbfnn', 'adaptive') on the tip displacement y_k
[m] and the applied voltage u_(k-1) [V] of each sample, with x1 = y / W1(L) and
z = alpha x1 + x2 (5.22)/(6.8). ``step`` and ``batch`` run the same per-sample code.
Every command passes an :class:`~beam_control.actuator.ActuatorGuard`. The coordinates,
the laws and their robustness are described in docs/control-design.md.
"""

from __future__ import annotations

from dataclasses import replace
import math
from typing import Any, Callable

from beam_estimation.unknown_dynamics import (
    ExtendedStateObserver,
    NominalModel,
    RBFNetworkEstimator,
    USDE,
)
from beam_estimation.velocity import VelocitySource
from beam_msgs_py.checks import positive_number
import numpy as np
from numpy.typing import ArrayLike, NDArray

from beam_control.actuator import ActuatorGuard
from beam_control.adaptive import AdaptiveLaw
from beam_control.filters import MeasurementLowpass
from beam_control.results import ControlBatch, ControlStep
from beam_control.settings import ControllerSettings, RUNTIME_GAINS

Row = tuple[float, float, bool, float, float, float, float, float, float, bool]
"""(command, requested, saturated, x1, x2, z, Fw_hat, Theta1, Theta2, frozen) of a sample."""


class VibrationController:
    """One of the laws on the one-mode model, sample by sample.

    Call :meth:`step` with y_k and u_(k-1) as the plant reports them; it returns the command
    for [t_k, t_(k+1)). A non-finite tip sample is rejected (0 V clipped into the limits,
    no state changes); a non-finite applied voltage is replaced by the previous command;
    anything non-finite downstream reaches the guard, which outputs 0 V clipped.

    Parameters
    ----------
    sample_period_s : float
        h [s], > 0.
    settings : ControllerSettings, optional
        Law, model and gains; default ``ControllerSettings()`` ('pd' on (2.110)).

    Attributes
    ----------
    rejected_samples : int
        Rejected tip samples since the last reset.
    rejected_adaptation_updates : int
        Refused Theta_hat updates since the last reset ('adaptive').
    guard : ActuatorGuard
        The output stage (``guard.non_finite_requests`` counts non-finite requests).
    """

    def __init__(self, sample_period_s: float,
                 settings: ControllerSettings | None = None) -> None:
        if settings is None:
            settings = ControllerSettings()
        period = positive_number('sample_period_s', sample_period_s)
        if not isinstance(settings, ControllerSettings):
            raise ValueError(
                f'settings must be a ControllerSettings, got {type(settings).__name__}')
        self.sample_period_s = period
        self._settings = settings
        self.guard = ActuatorGuard(settings.limits, period)
        self._build_components()
        self._apply_gains()
        self.reset()

    # ---- configuration ----------------------------------------------------------------

    @property
    def settings(self) -> ControllerSettings:
        """The settings in force (including runtime gain changes)."""
        return self._settings

    def _build_components(self) -> None:
        s = self._settings
        h = self.sample_period_s
        self._law = s.law
        self._inv_shape = 1.0 / s.tip_mode_shape
        self._on_tip = s.law == 'pd_classic'
        # lipschitz_bound bounds the measured tip's |y''|; on x1 = y / W1 it is |W1| smaller.
        bound = s.lipschitz_bound / (1.0 if self._on_tip else abs(s.tip_mode_shape))
        self._velocity = VelocitySource(h, s.velocity_source, bound)
        model = s.model
        self._estimator: USDE | ExtendedStateObserver | RBFNetworkEstimator | None = None
        if s.law == 'usde':
            self._estimator = USDE(h, model, filter_time_constant_s=s.filter_time_constant_s)
        elif s.law == 'usde_eso':
            self._estimator = ExtendedStateObserver(
                h, model, observer_bandwidth_rad_s=s.observer_bandwidth_rad_s)
        elif s.law == 'usde_rbfnn':
            self._estimator = RBFNetworkEstimator(
                h, model, widths=s.rbf_width, learning_gain=s.rbf_learning_gain,
                forgetting_rate_per_s=s.rbf_forgetting_rate_per_s,
                filter_time_constant_s=s.filter_time_constant_s)
        self._adaptive = AdaptiveLaw(h, s) if s.law == 'adaptive' else None
        self._take_model(model)
        self._lowpass = (MeasurementLowpass(s.measurement_lowpass_hz, h)
                         if s.measurement_lowpass_hz > 0.0 else None)
        self._step_law: Callable[[float, float, float, float, float, float],
                                 tuple[float, float, float, float, bool]] = {
            'none': self._law_none, 'pd': self._law_pd, 'pd_classic': self._law_pd_classic,
            'usde': self._law_estimator, 'usde_eso': self._law_estimator,
            'usde_rbfnn': self._law_estimator, 'adaptive': self._law_adaptive}[s.law]

    def _apply_gains(self) -> None:
        """Coefficients that depend on the runtime gains."""
        s = self._settings
        k1, c1 = self._model_parameters
        alpha, beta = s.alpha, s.beta
        self._alpha = alpha
        # (5.23): u = ((k1 - beta alpha) x1 + (c1 - beta - alpha) x2 - Fw_hat) / b1
        self._gain_x1 = (k1 - beta * alpha) * self._inv_b1
        self._gain_x2 = (c1 - beta - alpha) * self._inv_b1
        sign = 1.0 if s.tip_mode_shape * self._b1 > 0.0 else -1.0
        self._gain_y = -sign * s.kp
        self._gain_y_rate = -sign * s.kd
        if self._adaptive is not None:
            self._adaptive.set_gains(s)
        self.guard.limits = s.limits

    def set_model(self, model: NominalModel) -> None:
        """Use another model (5.3) from the next sample on.

        'none', 'pd' and 'pd_classic' keep all their state (the model enters only their
        gains); the estimator laws and 'adaptive' restart with it (their estimators are built
        from the model).
        """
        self._settings = replace(self._settings, model=model)   # validates the model
        if self._estimator is None and self._adaptive is None:
            self._take_model(model)
            self._apply_gains()
            return
        self._build_components()
        self._apply_gains()
        self.reset(keep_parameters=False)

    def _take_model(self, model: NominalModel) -> None:
        """(k1, c1), b1 and 1/b1 of the model, as the laws read them."""
        self._model_parameters = (float(model.stiffness), float(model.damping))
        self._b1 = float(model.input_gain)
        self._inv_b1 = 1.0 / self._b1

    def set_gains(self, **changes: Any) -> None:
        """Change some of :data:`~beam_control.settings.RUNTIME_GAINS` from the next sample
        on, keeping all state.

        Parameters
        ----------
        **changes
            ``alpha``, ``beta`` [1/s], ``kp`` [V/m], ``kd`` [V s/m], ``limits``
            (:class:`~beam_control.actuator.ActuatorLimits`), ``adaptation_gain`` (pair);
            validated as in :class:`~beam_control.settings.ControllerSettings`.

        Raises
        ------
        ValueError
            For another name or an invalid value (nothing is changed then).
        """
        unknown = sorted(set(changes) - set(RUNTIME_GAINS))
        if unknown:
            raise ValueError(f'set_gains cannot change {unknown}; runtime gains are '
                             f'{list(RUNTIME_GAINS)}')
        self._settings = replace(self._settings, **changes)
        self._apply_gains()

    def reset(self, keep_parameters: bool = False) -> None:
        """Start over: velocity, filters, estimators and the output stage restart.

        Parameters
        ----------
        keep_parameters : bool
            Keep Theta_hat ('adaptive') and the RBF weights ('usde_rbfnn') instead of
            restoring the initial values; their auxiliary filters P, Q restart anyway.
        """
        self._velocity.reset()
        if self._estimator is not None:
            self._estimator.reset(keep_parameters=keep_parameters)
        if self._adaptive is not None:
            self._adaptive.reset(keep_parameters=keep_parameters)
        if self._lowpass is not None:
            self._lowpass.reset()
        self.guard.reset()
        self.rejected_samples = 0
        theta1, theta2 = self.parameters
        self._last = (0.0, 0.0, 0.0, 0.0, theta1, theta2)

    @property
    def rejected_adaptation_updates(self) -> int:
        """Refused Theta_hat updates since the last reset ('adaptive'; 0 otherwise)."""
        return 0 if self._adaptive is None else self._adaptive.rejected_updates

    @property
    def parameters(self) -> tuple[float, float]:
        """Theta_hat ('adaptive') or (k1, c1) of the model."""
        if self._adaptive is not None:
            return (self._adaptive.theta1, self._adaptive.theta2)
        return self._model_parameters

    @property
    def auxiliary(self) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """(P (2, 2), Q (2,)) of (6.5) ('adaptive'; zeros otherwise)."""
        if self._adaptive is not None:
            return self._adaptive.auxiliary
        return (np.zeros((2, 2)), np.zeros(2))

    # ---- streaming --------------------------------------------------------------------

    def step(self, tip_displacement_m: float, applied_voltage_v: float) -> ControlStep:
        """Process sample k and return the command for [t_k, t_(k+1)).

        Parameters
        ----------
        tip_displacement_m : float
            y_k [m] at t_k.
        applied_voltage_v : float
            u_(k-1) [V], applied over [t_(k-1), t_k) (the plant's report).

        Returns
        -------
        ControlStep
        """
        values = self._advance(float(tip_displacement_m), float(applied_voltage_v))
        return ControlStep(values[0], values[1], values[2], values[3], values[4], values[5],
                           values[6], (values[7], values[8]), values[9])

    def batch(self, tip_displacement_m: ArrayLike,
              applied_voltage_v: ArrayLike) -> ControlBatch:
        """``step`` over arrays of samples (broadcast to one length), from the current state.

        A loop over the per-sample code of :meth:`step`: the result equals repeated
        ``step`` bit for bit.
        """
        tips, volts = np.broadcast_arrays(np.asarray(tip_displacement_m, dtype=float),
                                          np.asarray(applied_voltage_v, dtype=float))
        if tips.ndim != 1:
            raise ValueError(f'samples must be 1-D arrays, got shape {tips.shape}')
        advance = self._advance
        return ControlBatch.from_rows([advance(y, u)
                                       for y, u in zip(tips.tolist(), volts.tolist())])

    def _advance(self, y: float, u: float) -> Row:
        """One sample: (command, requested, saturated, x1, x2, z, Fw, Theta1, Theta2, frozen)."""
        x1 = y * self._inv_shape
        if not math.isfinite(x1):
            return self._reject()
        if self._lowpass is not None:
            y = self._lowpass.step(y)
            x1 = y * self._inv_shape
        if not math.isfinite(u):
            u = self.guard.last_output_v
        if self._on_tip:
            rate = float(self._velocity.step(y)[1])
            x2 = rate * self._inv_shape
        else:
            rate = 0.0
            x2 = float(self._velocity.step(x1)[1])
        z = self._alpha * x1 + x2
        requested, estimate, theta1, theta2, frozen = self._step_law(x1, x2, z, u, y, rate)
        command = self.guard.step(requested)
        self._last = (x1, x2, z, estimate, theta1, theta2)
        return (command, requested, self.guard.saturated, x1, x2, z, estimate, theta1, theta2,
                frozen)

    def _reject(self) -> Row:
        self.rejected_samples += 1
        command = self.guard.limits.rest_voltage_v
        x1, x2, z, estimate, theta1, theta2 = self._last
        return (command, 0.0, command != 0.0, x1, x2, z, estimate, theta1, theta2,
                self._adaptive is not None)

    # ---- laws: (x1, x2, z, u_(k-1), y, y') -> (requested, Fw_hat, Theta1, Theta2, frozen)

    def _law_none(self, x1: float, x2: float, z: float, u: float, y: float,
                  rate: float) -> tuple[float, float, float, float, bool]:
        k1, c1 = self._model_parameters
        return (0.0, 0.0, k1, c1, False)

    def _law_pd(self, x1: float, x2: float, z: float, u: float, y: float,
                rate: float) -> tuple[float, float, float, float, bool]:
        k1, c1 = self._model_parameters
        return (self._gain_x1 * x1 + self._gain_x2 * x2, 0.0, k1, c1, False)

    def _law_pd_classic(self, x1: float, x2: float, z: float, u: float, y: float,
                        rate: float) -> tuple[float, float, float, float, bool]:
        k1, c1 = self._model_parameters
        return (self._gain_y * y + self._gain_y_rate * rate, 0.0, k1, c1, False)

    def _law_estimator(self, x1: float, x2: float, z: float, u: float, y: float,
                       rate: float) -> tuple[float, float, float, float, bool]:
        estimate = float(self._estimator.step(x1, x2, u)[0])  # type: ignore[union-attr]
        k1, c1 = self._model_parameters
        requested = self._gain_x1 * x1 + self._gain_x2 * x2 - estimate * self._inv_b1
        return (requested, estimate, k1, c1, False)

    def _law_adaptive(self, x1: float, x2: float, z: float, u: float, y: float,
                      rate: float) -> tuple[float, float, float, float, bool]:
        requested, theta1, theta2, frozen = self._adaptive.step(  # type: ignore[union-attr]
            x1, x2, z, u, self.guard.saturated)
        return (requested, 0.0, theta1, theta2, frozen)
