"""Settings of the vibration controllers: the laws, their gains and their validation.

:class:`ControllerSettings` holds everything that configures a
:class:`~beam_control.laws.VibrationController` apart from the sample period; the laws
themselves are described in docs/control-design.md.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Any

from beam_estimation.unknown_dynamics import NominalModel
from beam_estimation.velocity import VELOCITY_SOURCES
from beam_msgs_py.checks import finite_number, finite_pair, nonnegative_number, positive_number
from beam_msgs_py.thesis import ONE_MODE_MODEL

from beam_control.actuator import ActuatorLimits

LAWS = ('none', 'pd', 'pd_classic', 'usde', 'usde_eso', 'usde_rbfnn', 'adaptive')
"""The control laws :class:`~beam_control.laws.VibrationController` implements."""

ESTIMATOR_LAWS = ('usde', 'usde_eso', 'usde_rbfnn')
"""Laws of the form (5.23) with an estimate of Fw."""

RUNTIME_GAINS = ('alpha', 'beta', 'kp', 'kd', 'limits', 'adaptation_gain')
"""Settings :meth:`~beam_control.laws.VibrationController.set_gains` may change without a reset."""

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
    omega = positive_number('natural_frequency_rad_s', natural_frequency_rad_s)
    zeta = finite_number('damping_ratio', damping_ratio)
    gain = finite_number('input_gain', input_gain)
    if gain == 0.0:
        raise ValueError('input_gain must be non-zero')
    return NominalModel(stiffness=omega * omega, damping=2.0 * zeta * omega, input_gain=gain)


@dataclass(frozen=True)
class ControllerSettings:
    """Everything that configures a :class:`~beam_control.laws.VibrationController` but h.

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
        Bound on |y''|, the measured tip's acceleration, for 'levant' [m/s^2], > 0; the
        differentiator on x1 = y / W1(L) runs with it divided by |W1(L)|, the one on y
        ('pd_classic') with it as it is (docs/parameters.md).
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
    rbf_forgetting_rate_per_s : float
        l of (5.18) [1/s], > 0.
    rbf_width : float
        Gaussian width of (5.14) [units of |(x1, x2)|], > 0.
    adaptation_gain : tuple of float
        diag(Gamma) of (6.11) on (Theta1 ~ k1, Theta2 ~ c1), each in (0, 1e30].
    forgetting_rate_per_s : float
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
        feedback on x1 takes damping from mode 2 (docs/control-design.md). Discretised by the
        bilinear transform with the cut-off prewarped (scipy.signal.butter), started at
        steady state on the first sample after a reset; must lie below the Nyquist rate.
    """

    law: str = 'pd'
    model: NominalModel = NominalModel()
    tip_mode_shape: float = ONE_MODE_MODEL.tip_mode_shape[0]
    velocity_source: str = 'euler'
    lipschitz_bound: float = 100.0
    alpha: float = 20.0
    beta: float = 100.0
    kp: float = 2e5
    kd: float = 0.15
    filter_time_constant_s: float = 0.001
    observer_bandwidth_rad_s: float = 1000.0
    rbf_learning_gain: float = 1e4
    rbf_forgetting_rate_per_s: float = 800.0
    rbf_width: float = 5.0
    adaptation_gain: tuple[float, float] = (1e11, 1e8)
    forgetting_rate_per_s: float = 0.1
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
        shape = finite_number('tip_mode_shape', self.tip_mode_shape)
        if shape == 0.0:
            raise ValueError('tip_mode_shape (W1(L)) must be non-zero')
        self._set('tip_mode_shape', shape)
        if self.velocity_source not in VELOCITY_SOURCES:
            raise ValueError(f'velocity_source must be one of {list(VELOCITY_SOURCES)}, '
                             f'got {self.velocity_source!r}')
        for name in ('lipschitz_bound', 'filter_time_constant_s', 'observer_bandwidth_rad_s',
                     'rbf_learning_gain', 'rbf_forgetting_rate_per_s', 'rbf_width'):
            self._set(name, positive_number(name, getattr(self, name)))
        for name in ('alpha', 'beta'):
            value = positive_number(name, getattr(self, name))
            if value > MAX_SURFACE_GAIN:
                raise ValueError(f'{name} must be <= {MAX_SURFACE_GAIN:g} 1/s, got {value}')
            self._set(name, value)
        for name in ('kp', 'kd', 'forgetting_rate_per_s'):
            self._set(name, nonnegative_number(name, getattr(self, name)))
        gains = finite_pair('adaptation_gain', self.adaptation_gain)
        for value in gains:
            if not 0.0 < value <= MAX_ADAPTATION_GAIN:
                raise ValueError(f'adaptation_gain entries must lie in (0, '
                                 f'{MAX_ADAPTATION_GAIN:g}], got {list(gains)}')
        self._set('adaptation_gain', gains)
        try:
            bounds = tuple(finite_pair('parameter_bounds', pair) for pair in self.parameter_bounds)
        except TypeError:
            raise ValueError('parameter_bounds must be two (low, high) pairs, got '
                             f'{self.parameter_bounds!r}') from None
        if len(bounds) != 2 or not all(low < high for low, high in bounds):
            raise ValueError('parameter_bounds must be two (low, high) pairs with low < high, '
                             f'got {self.parameter_bounds!r}')
        self._set('parameter_bounds', bounds)
        if self.initial_parameters is not None:
            initial = finite_pair('initial_parameters', self.initial_parameters)
            self._set('initial_parameters', initial)
            _check_inside('initial_parameters', initial, bounds)
        elif self.law == 'adaptive':
            _check_inside('initial_parameters (from model)',
                          (self.model.stiffness, self.model.damping), bounds)
        if not isinstance(self.limits, ActuatorLimits):
            raise ValueError(f'limits must be an ActuatorLimits, got {type(self.limits).__name__}')
        cutoff = nonnegative_number('measurement_lowpass_hz', self.measurement_lowpass_hz)
        self._set('measurement_lowpass_hz', cutoff)

    def _set(self, name: str, value: object) -> None:
        object.__setattr__(self, name, value)

    @property
    def start_parameters(self) -> tuple[float, float]:
        """Theta_hat(0) in effect: ``initial_parameters`` or (k1, c1) of the model."""
        if self.initial_parameters is not None:
            return self.initial_parameters
        return (float(self.model.stiffness), float(self.model.damping))

    def replace(self, **changes: Any) -> ControllerSettings:
        """A validated copy with some settings changed."""
        return replace(self, **changes)


def _check_inside(name: str, values: tuple[float, float],
                  bounds: tuple[tuple[float, float], ...]) -> None:
    for value, (low, high) in zip(values, bounds):
        if not low <= value <= high:
            raise ValueError(f'{name} {list(values)} must lie inside parameter_bounds '
                             f'{[list(b) for b in bounds]}')

