"""Vibration controllers of Chapters 5 and 6 on the one-mode model, as streaming algorithms.

The controller model is the first Galerkin mode (5.3)/(6.1) in modal coordinates,

    x1' = x2,   x2' = -k1 x1 - c1 x2 + b1 u + Fw,

with x1 [m] the modal displacement, x2 = x1' [m/s], u [V] and the nominal k1 [1/s^2],
c1 [1/s], b1 [m/(s^2 V)] given as a :class:`~beam_estimation.unknown_dynamics.NominalModel`
(:func:`one_mode_model_from_modal` builds it from a plant's first mode).

Measurement and model coordinate. Sample k carries the tip displacement y_k [m] at t_k and
the voltage u_(k-1) [V] the plant applied over [t_(k-1), t_k) (what the plant reports).
The first mode puts W1(L) x1 at the tip, so the controller works with

    x1 = y / W1,   W1 = ``tip_mode_shape`` (-2.0 by default: (2.107) normalisation, (A.21)),

which is exact on the one-mode plant (2.110) (y = -2 x1) and the first-mode part of y on a
richer one. x2 comes from a :class:`~beam_estimation.velocity.VelocitySource` on x1:
'euler' (x2_k = (x1_k - x1_(k-1)) / h, x2_0 = 0; the thesis's real-time choice) or
'levant' (implicit Levant differentiator, bound ``lipschitz_bound`` on |x1''|).

Laws (:data:`LAWS`), with z = alpha x1 + x2 (5.22)/(6.8):

- 'none': u = 0.
- 'pd' (Section 5.5's PD): (5.23) with Fw_hat = 0,
  u = (-beta z + k1 x1 + c1 x2 - alpha x2) / b1. On the exact model it makes z' = -beta z.
- 'pd_classic' (Section 5.6's PD): u = -s (kp y + kd y'), on the tip displacement y itself,
  y' from a velocity source of the same kind on y (for 'levant' with the bound scaled by
  |W1|), and s = sign(W1 b1). y'' gets W1 b1 u, so with s the loop adds
  |W1 b1| (kp y + kd y') to the restoring force: positive gains oppose the motion whatever
  the sign conventions of the actuator and of the mode shape.
- 'usde': (5.23), u = (-beta z + k1 x1 + c1 x2 - alpha x2 - Fw_hat) / b1 with Fw_hat from
  :class:`~beam_estimation.unknown_dynamics.USDE` (kf = ``filter_time_constant_s``).
- 'usde_eso', 'usde_rbfnn': the same law and the same x1, x2, with Fw_hat from the
  :class:`~beam_estimation.unknown_dynamics.ExtendedStateObserver` ((s + omega_o)^3, x1 and
  u only) or the :class:`~beam_estimation.unknown_dynamics.RBFNetworkEstimator` (thesis
  centres, ``rbf_*`` settings), so the three estimators are compared under one control law.
  Every estimator runs on (x1_k, x2_k, u_(k-1)) and gives Fw_hat at t_k.
- 'adaptive' (6.2)-(6.11): see :class:`VibrationController`.

Every command passes an :class:`~beam_control.actuator.ActuatorGuard`: the output is always
finite and inside the limits, whatever the inputs.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
import math
import numbers
from typing import Any, Callable

from beam_estimation.one_mode import filter_weights
from beam_estimation.unknown_dynamics import (
    ExtendedStateObserver,
    NominalModel,
    RBFNetworkEstimator,
    USDE,
)
from beam_estimation.velocity import VELOCITY_SOURCES, VelocitySource
import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.signal import butter

from beam_control.actuator import ActuatorGuard, ActuatorLimits

LAWS = ('none', 'pd', 'pd_classic', 'usde', 'usde_eso', 'usde_rbfnn', 'adaptive')
"""The control laws :class:`VibrationController` implements."""

ESTIMATOR_LAWS = ('usde', 'usde_eso', 'usde_rbfnn')
"""Laws of the form (5.23) with an estimate of Fw."""

RUNTIME_GAINS = ('alpha', 'beta', 'kp', 'kd', 'limits', 'adaptation_gain')
"""Settings :meth:`VibrationController.set_gains` may change without a reset."""

MAX_SURFACE_GAIN = 1e6
"""Upper limit of alpha and beta [1/s]; the thesis uses at most 1500."""

ADAPTIVE_WARMUP_FILTER_CONSTANTS = 20.0
"""'adaptive': after a reset P, Q and Theta_hat wait this many kf while the filters settle."""

MAX_ADAPTATION_GAIN = 1e30
"""Upper limit of the entries of Gamma; the exact step is well posed far beyond 1e11."""


def one_mode_model_from_modal(natural_frequency_rad_s: float, damping_ratio: float,
                              input_gain: float) -> NominalModel:
    """The controller model (5.3) of one mode: k1 = omega^2, c1 = 2 zeta omega, b1 = b_bar.

    Parameters
    ----------
    natural_frequency_rad_s : float
        omega_1 [rad/s], > 0.
    damping_ratio : float
        zeta_1 [-], finite.
    input_gain : float
        b_bar_1 [m/(s^2 V)], finite and non-zero, in the normalisation W_i(L) = 2 (-1)^i of
        the plant's ``LinearBeamModel.modal_parameters()`` (so use ``tip_mode_shape`` =
        -2 with it).

    Returns
    -------
    NominalModel
    """
    omega = _finite('natural_frequency_rad_s', natural_frequency_rad_s)
    if omega <= 0.0:
        raise ValueError(f'natural_frequency_rad_s must be > 0, got {omega}')
    zeta = _finite('damping_ratio', damping_ratio)
    gain = _finite('input_gain', input_gain)
    if gain == 0.0:
        raise ValueError('input_gain must be non-zero')
    return NominalModel(stiffness=omega * omega, damping=2.0 * zeta * omega, input_gain=gain)


@dataclass(frozen=True)
class ControllerSettings:
    """Everything that configures a :class:`VibrationController` apart from the period.

    Attributes
    ----------
    law : str
        One of :data:`LAWS`.
    model : NominalModel
        k1 [1/s^2], c1 [1/s], b1 [m/(s^2 V)] of (5.3); b1 != 0. Default (2.110).
    tip_mode_shape : float
        W1(L) [m of tip per m of x1], finite, non-zero; x1 = y / W1.
    velocity_source : str
        'euler' or 'levant', see :class:`~beam_estimation.velocity.VelocitySource`.
    lipschitz_bound : float
        Bound on |x1''| for 'levant' [m/s^2], > 0.
    alpha : float
        z = alpha x1 + x2, alpha2 of (5.22) / alpha1 of (6.8) [1/s], in (0, 1e6].
    beta : float
        beta2 of (5.23) / beta1 of (6.10) [1/s], in (0, 1e6].
    kp : float
        'pd_classic' proportional gain [V/m], >= 0 (2e5 in Section 5.6).
    kd : float
        'pd_classic' derivative gain [V s/m], >= 0 (0.15 in Section 5.6).
    filter_time_constant_s : float
        kf of (5.4)/(6.2) [s], > 0: the USDE, the RBFNN's x2 filter and the adaptive law.
    observer_bandwidth_rad_s : float
        omega_o of the ESO, poles (s + omega_o)^3 [rad/s], > 0.
    rbf_learning_gain : float
        Gamma_w of (5.19) [1/s^2], > 0.
    rbf_forgetting_rate_1ps : float
        l of (5.18) [1/s], > 0.
    rbf_width : float
        Gaussian width of (5.14) [units of |(x1, x2)|], > 0.
    adaptation_gain : tuple of float
        diag(Gamma) of (6.11) on (Theta1 ~ k1, Theta2 ~ c1), each in (0, 1e30].
    forgetting_rate_1ps : float
        l of (6.5) [1/s], >= 0.
    initial_parameters : tuple of float or None
        Theta_hat(0) = (Theta1 [1/s^2], Theta2 [1/s]); None: (model.stiffness,
        model.damping). Must lie inside ``parameter_bounds`` (checked for 'adaptive' when
        taken from the model).
    parameter_bounds : tuple of two (low, high) pairs
        The box Theta_hat is projected onto every sample, ((Theta1 low, high),
        (Theta2 low, high)); finite, low < high.
    limits : ActuatorLimits
        Output range and slew limit.
    measurement_lowpass_hz : float
        Cut-off of a second-order Butterworth low-pass on the measured tip before the law
        [Hz], 0 = none (the thesis has none). Against spillover: with the tip measured and
        the patch at the root, mode 2 enters x1 with W2/W1 = -1 while b2/b1 > 0, so velocity
        feedback on x1 takes damping from mode 2 (see the README). Discretised by the
        bilinear transform with the cut-off prewarped (scipy.signal.butter), started at
        steady state on the first sample after a reset; must lie below the Nyquist rate.
    """

    law: str = 'pd'
    model: NominalModel = NominalModel()
    tip_mode_shape: float = -2.0
    velocity_source: str = 'euler'
    lipschitz_bound: float = 100.0
    alpha: float = 20.0
    beta: float = 100.0
    kp: float = 2e5
    kd: float = 0.15
    filter_time_constant_s: float = 0.001
    observer_bandwidth_rad_s: float = 1000.0
    rbf_learning_gain: float = 1e4
    rbf_forgetting_rate_1ps: float = 800.0
    rbf_width: float = 5.0
    adaptation_gain: tuple[float, float] = (1e11, 1e8)
    forgetting_rate_1ps: float = 0.1
    initial_parameters: tuple[float, float] | None = None
    parameter_bounds: tuple[tuple[float, float], tuple[float, float]] = (
        (0.0, 1e6), (-1e3, 1e3))
    limits: ActuatorLimits = ActuatorLimits()
    measurement_lowpass_hz: float = 0.0

    def __post_init__(self) -> None:
        if self.law not in LAWS:
            raise ValueError(f'law must be one of {list(LAWS)}, got {self.law!r}')
        if not isinstance(self.model, NominalModel):
            raise ValueError(f'model must be a NominalModel, got {type(self.model).__name__}')
        if self.model.input_gain == 0.0:
            raise ValueError('model.input_gain (b1) must be non-zero')
        shape = _finite('tip_mode_shape', self.tip_mode_shape)
        if shape == 0.0:
            raise ValueError('tip_mode_shape (W1(L)) must be non-zero')
        self._set('tip_mode_shape', shape)
        if self.velocity_source not in VELOCITY_SOURCES:
            raise ValueError(f'velocity_source must be one of {list(VELOCITY_SOURCES)}, '
                             f'got {self.velocity_source!r}')
        for name in ('lipschitz_bound', 'filter_time_constant_s', 'observer_bandwidth_rad_s',
                     'rbf_learning_gain', 'rbf_forgetting_rate_1ps', 'rbf_width'):
            self._set(name, _positive(name, getattr(self, name)))
        for name in ('alpha', 'beta'):
            value = _positive(name, getattr(self, name))
            if value > MAX_SURFACE_GAIN:
                raise ValueError(f'{name} must be <= {MAX_SURFACE_GAIN:g} 1/s, got {value}')
            self._set(name, value)
        for name in ('kp', 'kd', 'forgetting_rate_1ps'):
            value = _finite(name, getattr(self, name))
            if value < 0.0:
                raise ValueError(f'{name} must be >= 0, got {value}')
            self._set(name, value)
        gains = _pair('adaptation_gain', self.adaptation_gain)
        for value in gains:
            if not 0.0 < value <= MAX_ADAPTATION_GAIN:
                raise ValueError(f'adaptation_gain entries must lie in (0, '
                                 f'{MAX_ADAPTATION_GAIN:g}], got {list(gains)}')
        self._set('adaptation_gain', gains)
        try:
            bounds = tuple(_pair('parameter_bounds', pair) for pair in self.parameter_bounds)
        except TypeError:
            raise ValueError('parameter_bounds must be two (low, high) pairs, got '
                             f'{self.parameter_bounds!r}') from None
        if len(bounds) != 2 or not all(low < high for low, high in bounds):
            raise ValueError('parameter_bounds must be two (low, high) pairs with low < high, '
                             f'got {self.parameter_bounds!r}')
        self._set('parameter_bounds', bounds)
        if self.initial_parameters is not None:
            initial = _pair('initial_parameters', self.initial_parameters)
            self._set('initial_parameters', initial)
            _check_inside('initial_parameters', initial, bounds)
        elif self.law == 'adaptive':
            _check_inside('initial_parameters (from model)',
                          (self.model.stiffness, self.model.damping), bounds)
        if not isinstance(self.limits, ActuatorLimits):
            raise ValueError(f'limits must be an ActuatorLimits, got {type(self.limits).__name__}')
        cutoff = _finite('measurement_lowpass_hz', self.measurement_lowpass_hz)
        if cutoff < 0.0:
            raise ValueError(f'measurement_lowpass_hz must be >= 0 (0 = off), got {cutoff}')
        self._set('measurement_lowpass_hz', cutoff)

    def _set(self, name: str, value: object) -> None:
        object.__setattr__(self, name, value)

    @property
    def start_parameters(self) -> tuple[float, float]:
        """Theta_hat(0) in effect: ``initial_parameters`` or (k1, c1) of the model."""
        if self.initial_parameters is not None:
            return self.initial_parameters
        return (float(self.model.stiffness), float(self.model.damping))

    def replace(self, **changes: object) -> ControllerSettings:
        """A validated copy with some settings changed."""
        return replace(self, **changes)


@dataclass(frozen=True, slots=True)
class ControlStep:
    """What :meth:`VibrationController.step` returns for one sample.

    Attributes
    ----------
    command_v : float
        The voltage to apply over [t_k, t_(k+1)) [V], after the actuator guard: always
        finite and inside the limits.
    requested_v : float
        The law's output before the guard [V] (may be far outside the limits; finite unless
        the inputs broke the arithmetic).
    saturated : bool
        command_v != requested_v (clipped, slew-limited or non-finite request).
    x1 : float
        Modal displacement y / W1 [m].
    x2 : float
        Modal velocity [m/s].
    z : float
        alpha x1 + x2 [m/s].
    unknown_dynamics_mps2 : float
        Fw_hat [m/s^2] for the 'usde*' laws, else 0.
    parameters : tuple of float
        Theta_hat = (Theta1 [1/s^2], Theta2 [1/s]) used in the command for 'adaptive';
        (k1, c1) of the model otherwise.
    adaptation_frozen : bool
        'adaptive' only: Theta_hat was not advanced at this sample (the warm-up after a
        reset, anti-windup, a refused update or a rejected sample).
    """

    command_v: float
    requested_v: float
    saturated: bool
    x1: float
    x2: float
    z: float
    unknown_dynamics_mps2: float
    parameters: tuple[float, float]
    adaptation_frozen: bool


@dataclass(frozen=True)
class ControlBatch:
    """:class:`ControlStep` fields over N samples, as arrays (N,) ((N, 2) for parameters)."""

    command_v: NDArray[np.float64]
    requested_v: NDArray[np.float64]
    saturated: NDArray[np.bool_]
    x1: NDArray[np.float64]
    x2: NDArray[np.float64]
    z: NDArray[np.float64]
    unknown_dynamics_mps2: NDArray[np.float64]
    parameters: NDArray[np.float64]
    adaptation_frozen: NDArray[np.bool_]

    @classmethod
    def from_rows(cls, rows: list[tuple[Any, ...]]) -> ControlBatch:
        """From the flat value tuples of :meth:`VibrationController._advance`."""
        table = np.array(rows, dtype=float).reshape(len(rows), 10)
        return cls(
            command_v=table[:, 0].copy(), requested_v=table[:, 1].copy(),
            saturated=table[:, 2] != 0.0, x1=table[:, 3].copy(), x2=table[:, 4].copy(),
            z=table[:, 5].copy(), unknown_dynamics_mps2=table[:, 6].copy(),
            parameters=table[:, 7:9].copy(), adaptation_frozen=table[:, 9] != 0.0)

    def __len__(self) -> int:
        return int(self.command_v.shape[0])

    def row(self, k: int) -> ControlStep:
        """Sample k as a :class:`ControlStep`."""
        return ControlStep(
            float(self.command_v[k]), float(self.requested_v[k]), bool(self.saturated[k]),
            float(self.x1[k]), float(self.x2[k]), float(self.z[k]),
            float(self.unknown_dynamics_mps2[k]),
            (float(self.parameters[k, 0]), float(self.parameters[k, 1])),
            bool(self.adaptation_frozen[k]))


class VibrationController:
    """One of the :data:`LAWS` on the one-mode model, sample by sample.

    Call :meth:`step` with y_k and u_(k-1) as the plant reports them; it returns the command
    for [t_k, t_(k+1)). See the module docstring for the coordinates and the laws.

    Robustness:

    - A non-finite tip sample (or one whose y / W1 overflows) is rejected: the command is
      0 V clipped into the limits (the fallback does not pass the slew limiter), no state
      changes (filters, velocity source, Theta_hat, guard), ``rejected_samples`` counts it,
      and the returned step repeats the last x1, x2, z, Fw_hat and parameters with
      requested_v = 0 and adaptation_frozen = True.
    - A non-finite applied_voltage_v is replaced by the controller's own previous command
      (the guard's last output; the rest voltage after a reset).
    - Anything non-finite downstream (an overflowing estimate, a huge velocity) reaches the
      guard, which outputs 0 V clipped and slew-limited; estimators refuse such updates.

    The adaptive law (6.2)-(6.11). With Phi = [-x1, -x2], (6.1) and (6.10) give
    z' = -beta z + Phi^T Theta_tilde, Theta_tilde = Theta - Theta_hat, and M = P Theta_hat - Q
    = -P Theta_tilde (6.7), so (6.11) Theta_hat' = Gamma (Phi z - M) yields
    Theta_tilde' = -Gamma Phi z - Gamma P Theta_tilde and, with V1 of (6.12),
    V1' = -beta z^2 - Theta_tilde^T P Theta_tilde: the law as printed is the stable one.
    Discretisation at period h:

    - Filters (6.2), zero initial states, by the trapezoid rule (u held over the step), and P,
      Q of (6.5) by the trapezoid rule with the exact forgetting factor e^(-l h), as
      :class:`beam_estimation.one_mode.OneModeEstimator` does. The sampled regression
      residual then obeys the trapezoid rule applied to (6.1), O(h^2).
    - Half-sample alignment of the regression (not of the control law). A backward
      difference x2_k is the velocity at t_(k-1/2); paired with x1_k it makes the regression
      see the damping c1 - k1 h / 2 (c1 = 1.62 becomes 0.66 at 800 Hz on (2.110)). The
      filters (6.2) are therefore fed x1 at the same instant, (x1_k + x1_(k-1)) / 2, and the
      voltage over the shifted interval [t_(k-3/2), t_(k-1/2)], (u_(k-1) + u_(k-2)) / 2, so
      that the residual is the O(h^2) central second difference of (6.1). The Levant
      differentiator equals the backward difference in its sliding set, so the same
      alignment is used for it.
    - Theta_hat: over [t_(k-1), t_k] the law Theta_hat' = -Gamma (P Theta_hat - Q - Phi z) is
      linear in Theta_hat; with P, Q and Phi z held at their values at t_k it is solved
      exactly via the eigen-decomposition of S = Gamma^(1/2) P Gamma^(1/2) (closed form,
      2 x 2) with phi1(x) = (1 - e^-x)/x for near-zero eigenvalues: unconditionally stable
      for any Gamma h (the thesis's 1e11 h P reaches 1e5). Nothing is advanced at the first
      sample after a reset.
    - Warm-up: for 20 kf after every reset (:data:`ADAPTIVE_WARMUP_FILTER_CONSTANTS`;
      16 samples at 800 Hz with kf = 1 ms) the filters run but P, Q and Theta_hat are not
      updated, as in :class:`~beam_estimation.one_mode.OneModeEstimator`. The zero initial
      states of (6.2) leave a residual x2(0) e^(-t/kf) / kf, and the aligned regression
      reaches half a sample before t_0, where a released beam was still held; both decay
      as e^(-t/kf). On (2.110) at 800 Hz with k1, c1 20 % high, Theta_hat ends at
      (1536.0, 1.78) with warm-up and alignment, at (1271, -11.8) with the alignment alone,
      and without the alignment Theta1 ends on its lower bound 0.
    - Projection: Theta_hat is clipped into ``parameter_bounds`` every sample.
    - Anti-windup: if the previous command was saturated (clipped, slew-limited or a
      non-finite request), the interval just ended ran with u != (6.10) and the z-term of
      (6.11) has no meaning there, so Theta_hat is held over it (P and Q keep filtering the
      applied voltage). ``adaptation_frozen`` reports it.
    - An update that would not be finite is refused (the adaptive state stays as it was;
      ``rejected_adaptation_updates`` counts it).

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
        period = float(sample_period_s)
        if not (math.isfinite(period) and period > 0.0):
            raise ValueError(f'sample_period_s must be finite and > 0, got {sample_period_s!r}')
        if not isinstance(settings, ControllerSettings):
            raise ValueError(
                f'settings must be a ControllerSettings, got {type(settings).__name__}')
        self.sample_period_s = period
        self._settings = settings
        self.guard = ActuatorGuard(settings.limits, period)
        self._build_components()
        self._apply_gains()
        self._theta1, self._theta2 = settings.start_parameters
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
        self._shape = s.tip_mode_shape
        self._on_tip = s.law == 'pd_classic'
        bound = s.lipschitz_bound * (abs(s.tip_mode_shape) if self._on_tip else 1.0)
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
                forgetting_rate_per_s=s.rbf_forgetting_rate_1ps,
                filter_time_constant_s=s.filter_time_constant_s)
        self._model_parameters = (float(model.stiffness), float(model.damping))
        self._b1 = float(model.input_gain)
        self._inv_b1 = 1.0 / self._b1
        # adaptive: trapezoidal filters (6.2) and the forgetting of (6.5)
        decay, w_prev, w_now, w_held = filter_weights(h / s.filter_time_constant_s,
                                                      'trapezoidal')
        self._f_decay, self._f_prev, self._f_now, self._f_held = decay, w_prev, w_now, w_held
        self._inv_kf = 1.0 / s.filter_time_constant_s
        self._forget = math.exp(-s.forgetting_rate_1ps * h)
        self._half_h = 0.5 * h
        self._forget_half_h = self._forget * self._half_h
        self._warmup_samples = math.ceil(
            ADAPTIVE_WARMUP_FILTER_CONSTANTS * s.filter_time_constant_s / h - 1e-9)
        (self._low1, self._high1), (self._low2, self._high2) = s.parameter_bounds
        self._lowpass: tuple[float, ...] | None = None
        if s.measurement_lowpass_hz > 0.0:
            if s.measurement_lowpass_hz >= 0.5 / h:
                raise ValueError(f'measurement_lowpass_hz = {s.measurement_lowpass_hz} Hz must '
                                 f'lie below the Nyquist rate {0.5 / h:g} Hz')
            numerator, denominator = butter(2, s.measurement_lowpass_hz, fs=1.0 / h)
            b0, b1, b2 = (float(v) for v in numerator / denominator[0])
            _, a1, a2 = (float(v) for v in denominator / denominator[0])
            self._lowpass = (b0, b1, b2, a1, a2)
        self._step_law: Callable[..., tuple[Any, ...]] = {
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
        self._beta_alpha = beta * alpha
        self._beta_plus_alpha = beta + alpha
        sign = 1.0 if s.tip_mode_shape * self._b1 > 0.0 else -1.0
        self._gain_y = -sign * s.kp
        self._gain_y_rate = -sign * s.kd
        self._sqrt_gamma1 = math.sqrt(s.adaptation_gain[0])
        self._sqrt_gamma2 = math.sqrt(s.adaptation_gain[1])
        self.guard.limits = s.limits

    def set_gains(self, **changes: Any) -> None:
        """Change some of :data:`RUNTIME_GAINS` from the next sample on, keeping all state.

        Parameters
        ----------
        **changes
            ``alpha``, ``beta`` [1/s], ``kp`` [V/m], ``kd`` [V s/m], ``limits``
            (:class:`ActuatorLimits`), ``adaptation_gain`` (pair); validated as in
            :class:`ControllerSettings`.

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
        if not keep_parameters:
            self._theta1, self._theta2 = self._settings.start_parameters
        self._adaptive_samples = 0
        self._x1f = self._x2f = self._uf = 0.0
        self._x1_prev = self._reg_x1_prev = self._reg_x2_prev = self._u_prev = 0.0
        self._p11 = self._p12 = self._p22 = self._q1 = self._q2 = 0.0
        self._i11 = self._i12 = self._i22 = self._j1 = self._j2 = 0.0
        self.guard.reset()
        self._lowpass_state: tuple[float, float] | None = None
        self.rejected_samples = 0
        self.rejected_adaptation_updates = 0
        parameters = (self._theta1, self._theta2) if self._law == 'adaptive' \
            else self._model_parameters
        self._last = (0.0, 0.0, 0.0, 0.0, parameters[0], parameters[1])

    @property
    def parameters(self) -> tuple[float, float]:
        """Theta_hat ('adaptive') or (k1, c1) of the model."""
        if self._law == 'adaptive':
            return (self._theta1, self._theta2)
        return self._model_parameters

    @property
    def auxiliary(self) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """(P (2, 2), Q (2,)) of (6.5) ('adaptive'; zeros otherwise)."""
        return (np.array([[self._p11, self._p12], [self._p12, self._p22]]),
                np.array([self._q1, self._q2]))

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

        The per-sample arithmetic is that of :meth:`step` (a loop over the same core), so
        the result equals repeated ``step`` bit for bit.
        """
        tips, volts = np.broadcast_arrays(np.asarray(tip_displacement_m, dtype=float),
                                          np.asarray(applied_voltage_v, dtype=float))
        if tips.ndim != 1:
            raise ValueError(f'samples must be 1-D arrays, got shape {tips.shape}')
        advance = self._advance
        rows = [advance(y, u) for y, u in zip(tips.tolist(), volts.tolist())]
        return ControlBatch.from_rows(rows)

    def _advance(self, y: float, u: float) -> tuple[Any, ...]:
        """One sample: (command, requested, saturated, x1, x2, z, Fw, Theta1, Theta2, frozen)."""
        x1 = y * self._inv_shape
        if not math.isfinite(x1):
            return self._reject()
        if self._lowpass is not None:
            y = self._filter_measurement(y)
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

    def _filter_measurement(self, y: float) -> float:
        """Second-order low-pass, transposed direct form II; steady state at the start."""
        b0, b1, b2, a1, a2 = self._lowpass  # type: ignore[misc]
        state = self._lowpass_state
        if state is None:
            # y_f = y for a constant input: the DC gain is 1
            state = ((1.0 - b0) * y, (b2 - a2) * y)
        filtered = b0 * y + state[0]
        self._lowpass_state = (b1 * y - a1 * filtered + state[1], b2 * y - a2 * filtered)
        return filtered

    def _reject(self) -> tuple[Any, ...]:
        self.rejected_samples += 1
        command = self.guard.limits.rest_voltage_v
        x1, x2, z, estimate, theta1, theta2 = self._last
        return (command, 0.0, command != 0.0, x1, x2, z, estimate, theta1, theta2,
                self._law == 'adaptive')

    # ---- laws: (x1, x2, z, u_(k-1), y, y') -> (requested, Fw_hat, Theta1, Theta2, frozen)

    def _law_none(self, x1: float, x2: float, z: float, u: float, y: float,
                  rate: float) -> tuple[Any, ...]:
        k1, c1 = self._model_parameters
        return (0.0, 0.0, k1, c1, False)

    def _law_pd(self, x1: float, x2: float, z: float, u: float, y: float,
                rate: float) -> tuple[Any, ...]:
        k1, c1 = self._model_parameters
        return (self._gain_x1 * x1 + self._gain_x2 * x2, 0.0, k1, c1, False)

    def _law_pd_classic(self, x1: float, x2: float, z: float, u: float, y: float,
                        rate: float) -> tuple[Any, ...]:
        k1, c1 = self._model_parameters
        return (self._gain_y * y + self._gain_y_rate * rate, 0.0, k1, c1, False)

    def _law_estimator(self, x1: float, x2: float, z: float, u: float, y: float,
                       rate: float) -> tuple[Any, ...]:
        estimate = float(self._estimator.step(x1, x2, u)[0])  # type: ignore[union-attr]
        k1, c1 = self._model_parameters
        requested = self._gain_x1 * x1 + self._gain_x2 * x2 - estimate * self._inv_b1
        return (requested, estimate, k1, c1, False)

    def _law_adaptive(self, x1: float, x2: float, z: float, u: float, y: float,
                      rate: float) -> tuple[Any, ...]:
        theta1, theta2 = self._theta1, self._theta2
        k = self._adaptive_samples
        frozen = True
        if k == 0:
            # (6.2): zero filter states; nothing is advanced at the first sample
            x1f = x2f = uf = 0.0
            reg_x1 = x1
        else:
            # regression signals at t_(k-1/2), see the class docstring
            reg_x1 = 0.5 * (x1 + self._x1_prev)
            held_u = 0.5 * (u + self._u_prev)
            decay, w_prev, w_now = self._f_decay, self._f_prev, self._f_now
            x1f = decay * self._x1f + w_prev * self._reg_x1_prev + w_now * reg_x1
            x2f = decay * self._x2f + w_prev * self._reg_x2_prev + w_now * x2
            uf = decay * self._uf + self._f_held * held_u
        target = (x2 - x2f) * self._inv_kf - self._b1 * uf
        # Phi_f = [-x1f, -x2f]: integrands Phi_f Phi_f^T and Phi_f target
        i11 = x1f * x1f
        i12 = x1f * x2f
        i22 = x2f * x2f
        j1 = -x1f * target
        j2 = -x2f * target
        p11, p12, p22, q1, q2 = self._p11, self._p12, self._p22, self._q1, self._q2
        warmup = self._warmup_samples
        if k > warmup:
            forget, forget_half_h, half_h = self._forget, self._forget_half_h, self._half_h
            p11 = forget * p11 + forget_half_h * self._i11 + half_h * i11
            p12 = forget * p12 + forget_half_h * self._i12 + half_h * i12
            p22 = forget * p22 + forget_half_h * self._i22 + half_h * i22
            q1 = forget * q1 + forget_half_h * self._j1 + half_h * j1
            q2 = forget * q2 + forget_half_h * self._j2 + half_h * j2
        if k and k >= warmup and not self.guard.saturated:
            # Theta_hat' = -Gamma (P Theta_hat - N), N = Q + Phi z, Phi = [-x1, -x2]
            theta1, theta2 = exact_parameter_step(
                theta1, theta2, p11, p12, p22, q1 - x1 * z, q2 - x2 * z,
                self._sqrt_gamma1, self._sqrt_gamma2, self.sample_period_s)
            # projection onto the box (NaN stays NaN and is refused below)
            theta1 = min(max(theta1, self._low1), self._high1)
            theta2 = min(max(theta2, self._low2), self._high2)
            frozen = False
        if math.isfinite(x1f + x2f + uf + p11 + p12 + p22 + q1 + q2 + i11 + i12 + i22 + j1 + j2
                         + theta1 + theta2 + reg_x1 + x2 + u):
            self._x1f, self._x2f, self._uf = x1f, x2f, uf
            self._x1_prev, self._reg_x1_prev, self._reg_x2_prev, self._u_prev = (
                x1, reg_x1, x2, u)
            self._p11, self._p12, self._p22, self._q1, self._q2 = p11, p12, p22, q1, q2
            self._i11, self._i12, self._i22, self._j1, self._j2 = i11, i12, i22, j1, j2
            self._theta1, self._theta2 = theta1, theta2
            self._adaptive_samples = k + 1
        else:
            self.rejected_adaptation_updates += 1
            theta1, theta2 = self._theta1, self._theta2
            frozen = True
        # (6.10): u = (-beta z + Theta1 x1 + Theta2 x2 - alpha x2) / b1
        requested = ((theta1 - self._beta_alpha) * x1
                     + (theta2 - self._beta_plus_alpha) * x2) * self._inv_b1
        return (requested, 0.0, theta1, theta2, frozen)


def exact_parameter_step(theta1: float, theta2: float, p11: float, p12: float, p22: float,
                         n1: float, n2: float, sqrt_gamma1: float, sqrt_gamma2: float,
                         period_s: float) -> tuple[float, float]:
    """Theta(h) for Theta' = -Gamma (P Theta - N) with P, N constant, Gamma = diag(g^2).

    With phi = Gamma^(-1/2) Theta, phi' = -(S phi - c), S = Gamma^(1/2) P Gamma^(1/2)
    (symmetric positive semi-definite) and c = Gamma^(1/2) N. In the eigenbasis of S
    (closed form for 2 x 2) each coordinate obeys psi' = -lambda psi + d and steps exactly,
    psi(h) = e^(-lambda h) psi(0) + h phi1(lambda h) d, phi1(x) = (1 - e^-x) / x (-> 1 as
    x -> 0, so a singular P is handled: Theta moves by h Gamma N along its null space).

    Parameters
    ----------
    theta1, theta2 : float
        Theta at the start of the step.
    p11, p12, p22 : float
        P (symmetric).
    n1, n2 : float
        N.
    sqrt_gamma1, sqrt_gamma2 : float
        Gamma^(1/2), > 0.
    period_s : float
        h [s], > 0.

    Returns
    -------
    tuple of float
        Theta at the end of the step (non-finite only if the inputs overflow).
    """
    g1, g2 = sqrt_gamma1, sqrt_gamma2
    a = g1 * g1 * p11
    b = g1 * g2 * p12
    d = g2 * g2 * p22
    half_gap = 0.5 * (a - d)
    large = 0.5 * (a + d) + math.hypot(half_gap, b)
    # the small eigenvalue from the determinant, free of the cancellation in (a+d)/2 - r
    determinant = p11 * p22 - p12 * p12
    small = max(g1 * g1 * g2 * g2 * determinant / large, 0.0) if large > 0.0 else 0.0
    large = max(large, 0.0)
    angle = 0.5 * math.atan2(b, half_gap)    # (cos, sin) is the eigenvector of `large`
    cos = math.cos(angle)
    sin = math.sin(angle)
    phi1 = theta1 / g1
    phi2 = theta2 / g2
    c1 = g1 * n1
    c2 = g2 * n2
    h = period_s
    x_large = large * h
    x_small = small * h
    psi_large = (math.exp(-x_large) * (cos * phi1 + sin * phi2)
                 + h * _phi1(x_large) * (cos * c1 + sin * c2))
    psi_small = (math.exp(-x_small) * (cos * phi2 - sin * phi1)
                 + h * _phi1(x_small) * (cos * c2 - sin * c1))
    return (g1 * (cos * psi_large - sin * psi_small), g2 * (sin * psi_large + cos * psi_small))


def _phi1(x: float) -> float:
    """(1 - e^-x) / x for x >= 0, 1 at x = 0 (NaN for NaN)."""
    if x < 1e-8:
        return 1.0 - 0.5 * x
    return -math.expm1(-x) / x


def _finite(name: str, value: object) -> float:
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        raise ValueError(f'{name} must be a finite number, got {value!r}')
    number = float(value)
    if not math.isfinite(number):
        raise ValueError(f'{name} must be finite, got {value!r}')
    return number


def _positive(name: str, value: object) -> float:
    number = _finite(name, value)
    if number <= 0.0:
        raise ValueError(f'{name} must be > 0, got {value!r}')
    return number


def _pair(name: str, value: object) -> tuple[float, float]:
    try:
        items = tuple(value)  # type: ignore[arg-type]
    except TypeError:
        raise ValueError(f'{name} must have 2 entries, got {value!r}') from None
    if len(items) != 2:
        raise ValueError(f'{name} must have 2 entries, got {value!r}')
    return (_finite(name, items[0]), _finite(name, items[1]))


def _check_inside(name: str, values: tuple[float, float],
                  bounds: tuple[tuple[float, float], ...]) -> None:
    for value, (low, high) in zip(values, bounds):
        if not low <= value <= high:
            raise ValueError(f'{name} {list(values)} must lie inside parameter_bounds '
                             f'{[list(b) for b in bounds]}')

