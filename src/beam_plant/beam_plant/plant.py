"""The simulated plant without ROS: configuration, model factory, and the sampled loop.

:class:`PlantConfig` holds every setting of the plant node, validated with errors that name
the setting. :func:`build_model` turns it into a :class:`LinearBeamModel`.
:class:`PlantSimulation` runs the sensor chain, the exact discrete model and the actuator
chain sample by sample; the node only schedules it, and offline code reuses it directly.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, fields
import math

from beam_msgs_py.checks import (
    integer_in_range,
    nonnegative_number,
    one_of,
    positive_number,
)
import numpy as np
from numpy.typing import NDArray

from beam_plant.finite_difference import finite_difference_model
from beam_plant.galerkin import galerkin_model, MAX_MODES
from beam_plant.model import LinearBeamModel
from beam_plant.presets import make_preset, PRESETS
from beam_plant.properties import (
    BeamProperties,
    BeamSetup,
    FluidProperties,
    PiezoPatch,
    StrainGauge,
)
from beam_plant.reduction import balanced_truncation
from beam_plant.sensors import ActuatorChain, SensorChain
from beam_plant.simulation import ExactSimulator

PHYSICAL_MODELS = ('galerkin', 'fd', 'reduced')
RELEASE_SHAPES = ('static', 'thesis')


class PlantConfigError(ValueError):
    """A plant setting is invalid; ``parameter`` names it."""

    def __init__(self, parameter: str, message: str) -> None:
        super().__init__(f'parameter {parameter!r}: {message}')
        self.parameter = parameter


@dataclass(frozen=True)
class PlantConfig:
    """Settings of the simulated plant (the plant node's parameters, same names).

    Attributes
    ----------
    model : str
        'galerkin', 'fd', 'reduced' (balanced truncation of 'fd'), or a preset name
        (see :data:`beam_plant.presets.PRESETS`).
    modes : int
        Galerkin modes, 1..6.
    nodes : int
        Finite-difference nodes K >= 4 (for 'fd' and 'reduced').
    reduced_order : int
        Order r of the balanced truncation, 1..2K.
    sample_rate_hz : float
        Sample rate f_s [Hz]; the period is 1/f_s.
    submerged_length_m : float
        Submersion depth from the free end [m], 0..L.
    tip_release_m : float
        Initial tip displacement, released from rest at t = 0 [m].
    release_shape : str
        'static': the static tip-load deflection shape; 'thesis': the thesis's (2.113)
        collocation for Galerkin and a linear profile for FD.
    disturbance_step_v, disturbance_step_time_s, disturbance_sine_amplitude_v, \
    disturbance_sine_frequency_hz : float
        Injected input disturbance d(t) = step (from its time on) + A sin(2 pi f t), in volts
        at the piezo, added inside the beam after the actuator limits and not reported on the
        applied-voltage channel: an unknown, matched force. Held over each sample period at
        its value at t_k. On a one-mode model it is the lumped force F_w = b1 d [m/s^2] of
        (5.3). All zero by default.
    """

    model: str = 'galerkin'
    modes: int = 2
    nodes: int = 10
    reduced_order: int = 4
    sample_rate_hz: float = 800.0
    submerged_length_m: float = 0.0
    tip_release_m: float = 0.01
    release_shape: str = 'static'
    patch_start_m: float = PiezoPatch.start_m
    patch_end_m: float = PiezoPatch.end_m
    gauge_position_m: float = StrainGauge.position_m
    added_mass_coefficient: float = FluidProperties.added_mass_coefficient
    fluid_gap_m: float = FluidProperties.gap_m
    tip_noise_std_m: float = 0.0
    strain_noise_std: float = 0.0
    tip_quantum_m: float = 0.0
    strain_quantum: float = 0.0
    noise_seed: int = 0
    amplifier_gain: float = 1.0
    voltage_min_v: float = -100.0
    voltage_max_v: float = 250.0
    disturbance_step_v: float = 0.0
    disturbance_step_time_s: float = 0.0
    disturbance_sine_amplitude_v: float = 0.0
    disturbance_sine_frequency_hz: float = 0.0

    def __post_init__(self) -> None:
        validate_config(self)

    def setup(self) -> BeamSetup:
        """The physical setup this configuration describes."""
        return BeamSetup(
            beam=BeamProperties(),
            piezo=PiezoPatch(start_m=self.patch_start_m, end_m=self.patch_end_m),
            gauge=StrainGauge(position_m=self.gauge_position_m),
            fluid=FluidProperties(
                submerged_length_m=self.submerged_length_m,
                added_mass_coefficient=self.added_mass_coefficient,
                gap_m=self.fluid_gap_m),
        )

    @property
    def sample_period_s(self) -> float:
        """1 / f_s [s]."""
        return 1.0 / self.sample_rate_hz

    def replace(self, **changes: object) -> 'PlantConfig':
        """A copy with some settings changed (validated)."""
        values = {f.name: getattr(self, f.name) for f in fields(self)}
        values.update(changes)
        return PlantConfig(**values)  # type: ignore[arg-type]


def _named(name: str, check: Callable[..., object], value: object, *limits: object) -> None:
    """Run a :mod:`beam_msgs_py.checks` validator; its error names the setting."""
    try:
        check(name, value, *limits)
    except ValueError as error:
        raise PlantConfigError(name, str(error)) from None


def validate_config(cfg: PlantConfig) -> None:
    """Raise :class:`PlantConfigError` naming the first invalid setting."""
    length = BeamProperties().length
    _named('model', one_of, cfg.model, PHYSICAL_MODELS + tuple(PRESETS))
    _named('modes', integer_in_range, cfg.modes, 1, MAX_MODES)
    if cfg.nodes < 4:
        raise PlantConfigError('nodes', f'the FD model needs K >= 4 nodes, got {cfg.nodes}')
    if cfg.model == 'reduced':
        _named('reduced_order', integer_in_range, cfg.reduced_order, 1, 2 * cfg.nodes)
    _named('sample_rate_hz', positive_number, cfg.sample_rate_hz)
    if not 0.0 <= cfg.submerged_length_m <= length:
        raise PlantConfigError(
            'submerged_length_m', f'must lie in [0, L = {length}] m, got {cfg.submerged_length_m}')
    if not (math.isfinite(cfg.tip_release_m) and abs(cfg.tip_release_m) <= 0.1):
        raise PlantConfigError(
            'tip_release_m', f'must be finite with |d| <= 0.1 m, got {cfg.tip_release_m}')
    _named('release_shape', one_of, cfg.release_shape, RELEASE_SHAPES)
    if not 0.0 <= cfg.patch_start_m < cfg.patch_end_m <= length:
        raise PlantConfigError(
            'patch_start_m', f'need 0 <= patch_start_m < patch_end_m <= L = {length} m, got '
            f'{cfg.patch_start_m}, {cfg.patch_end_m}')
    if not 0.0 <= cfg.gauge_position_m < length:
        raise PlantConfigError(
            'gauge_position_m', f'must lie in [0, L = {length}) m, got {cfg.gauge_position_m}')
    _named('added_mass_coefficient', nonnegative_number, cfg.added_mass_coefficient)
    _named('fluid_gap_m', positive_number, cfg.fluid_gap_m)
    for name in ('tip_noise_std_m', 'strain_noise_std', 'tip_quantum_m', 'strain_quantum'):
        _named(name, nonnegative_number, getattr(cfg, name))
    _named('amplifier_gain', positive_number, cfg.amplifier_gain)
    if not (math.isfinite(cfg.voltage_min_v) and math.isfinite(cfg.voltage_max_v)
            and cfg.voltage_min_v < cfg.voltage_max_v):
        raise PlantConfigError(
            'voltage_min_v', f'need voltage_min_v < voltage_max_v, got {cfg.voltage_min_v}, '
            f'{cfg.voltage_max_v}')
    for name in ('disturbance_step_v', 'disturbance_sine_amplitude_v'):
        value = getattr(cfg, name)
        if not (math.isfinite(value) and abs(value) <= 1e4):
            raise PlantConfigError(name, f'must be finite with |d| <= 1e4 V, got {value}')
    for name in ('disturbance_step_time_s', 'disturbance_sine_frequency_hz'):
        _named(name, nonnegative_number, getattr(cfg, name))


def disturbance_v(cfg: PlantConfig, time_s: float) -> float:
    """The injected input disturbance d(t) [V] of ``cfg`` at ``time_s`` [s]."""
    value = cfg.disturbance_step_v if time_s >= cfg.disturbance_step_time_s else 0.0
    if cfg.disturbance_sine_amplitude_v:
        value += cfg.disturbance_sine_amplitude_v * math.sin(
            2.0 * math.pi * cfg.disturbance_sine_frequency_hz * time_s)
    return value


def build_model(cfg: PlantConfig) -> LinearBeamModel:
    """The model a configuration names."""
    setup = cfg.setup()
    if cfg.model == 'galerkin':
        shape = 'collocation' if cfg.release_shape == 'thesis' else 'static'
        return galerkin_model(cfg.modes, setup, release_shape=shape)
    if cfg.model in ('fd', 'reduced'):
        shape = 'linear' if cfg.release_shape == 'thesis' else 'static'
        full = finite_difference_model(cfg.nodes, setup, release_shape=shape)
        if cfg.model == 'fd':
            return full
        reduced, _ = balanced_truncation(full, cfg.reduced_order)
        return reduced
    return make_preset(cfg.model)


@dataclass(frozen=True)
class PlantSample:
    """What the plant reports at t_k.

    Attributes
    ----------
    index : int
        k.
    stamp_ns : int
        t_k [ns].
    measured : ndarray, shape (3,)
        Noisy tip displacement [m], strain [-], applied voltage over [t_(k-1), t_k) [V].
    true : ndarray, shape (3,)
        The same without noise or quantisation.
    """

    index: int
    stamp_ns: int
    measured: NDArray[np.float64]
    true: NDArray[np.float64]


class PlantSimulation:
    """Sensor chain, exact discrete model and actuator chain, one sample at a time.

    Call :meth:`sample` for y_k, then :meth:`advance` with the command answering it.
    """

    def __init__(self, cfg: PlantConfig, model: LinearBeamModel | None = None) -> None:
        self.config = cfg
        self.model = model if model is not None else build_model(cfg)
        self.simulator = ExactSimulator(self.model, cfg.sample_period_s)
        self.sensors = SensorChain(
            tip_noise_std_m=cfg.tip_noise_std_m, strain_noise_std=cfg.strain_noise_std,
            tip_quantum_m=cfg.tip_quantum_m, strain_quantum=cfg.strain_quantum,
            seed=cfg.noise_seed)
        self._disturbed = bool(cfg.disturbance_step_v or cfg.disturbance_sine_amplitude_v)
        self.actuator = ActuatorChain(
            amplifier_gain=cfg.amplifier_gain, voltage_min_v=cfg.voltage_min_v,
            voltage_max_v=cfg.voltage_max_v)
        self.reset()

    def reset(self) -> None:
        """Back to t = 0 at the release state, with the noise generator re-seeded."""
        self.simulator.reset(self.model.release_state(self.config.tip_release_m))
        self.sensors.reset()
        self.index = 0
        self.applied_voltage_v = 0.0
        self._sampled: PlantSample | None = None

    def stamp_ns(self, index: int | None = None) -> int:
        """t_k [ns] of sample ``index`` (default: the current one)."""
        k = self.index if index is None else index
        return int(round(k * 1e9 / self.config.sample_rate_hz))

    def sample(self) -> PlantSample:
        """y_k at t_k (the same object until :meth:`advance`)."""
        if self._sampled is None:
            true_outputs = self.simulator.output()
            measured_outputs = self.sensors.step(true_outputs)
            volts = self.applied_voltage_v
            self._sampled = PlantSample(
                index=self.index, stamp_ns=self.stamp_ns(),
                measured=np.array([measured_outputs[0], measured_outputs[1], volts]),
                true=np.array([true_outputs[0], true_outputs[1], volts]))
        return self._sampled

    def advance(self, command_v: float) -> float:
        """Apply ``command_v`` over [t_k, t_(k+1)) and step; returns the applied voltage.

        The command passes the actuator chain (gain, then clipping to the limits).
        """
        self.sample()
        applied = float(self.actuator.apply(command_v))
        if self._disturbed:
            time_s = self.index / self.config.sample_rate_hz
            self.simulator.step(applied + disturbance_v(self.config, time_s))
        else:
            self.simulator.step(applied)
        self.applied_voltage_v = applied
        self.index += 1
        self._sampled = None
        return applied

    def set_actuator(self, actuator: ActuatorChain) -> None:
        """Change gain or limits from the next sample on."""
        self.actuator = actuator

    def batch(self, commands_v: NDArray[np.float64]) -> tuple[NDArray[np.float64],
                                                              NDArray[np.float64]]:
        """Samples 0..N-1 answered by ``commands_v`` (N,): (measured (N, 3), true (N, 3))."""
        commands = np.asarray(commands_v, dtype=float)
        measured = np.empty((commands.size, 3))
        true = np.empty((commands.size, 3))
        for i, command in enumerate(commands):
            current = self.sample()
            measured[i] = current.measured
            true[i] = current.true
            self.advance(float(command))
        return measured, true
