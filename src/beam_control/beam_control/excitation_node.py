"""Excitation node: square, sine, chirp, PRBS or step input, answering each sample.

``mode = replace``: the node closes the plant loop itself, answering sample k with u(t_k)
on ``/beam/command``. ``mode = add``: a controller publishes on ``/beam/control/command``
(remap it there), and the node publishes controller + u(t_k) for each sample on
``/beam/command`` as soon as the controller's answer to that sample arrives. The time is
the sample's stamp, so runs are reproducible.

Every command it publishes goes through an :class:`~beam_control.actuator.ActuatorGuard`
(``voltage_min_v``, ``voltage_max_v``, ``slew_rate_v_per_s``, the controller's defaults):
the sum of a controller's command and the excitation is clipped like any command, and a
non-finite value (which the topic contracts already refuse) would go out as 0 V.

Run: ``ros2 run beam_control excitation --ros-args -p waveform:=square -p amplitude_v:=0.1``
or ``python -m beam_control.excitation_node``.
"""

from __future__ import annotations

import sys
from typing import Any, Sequence

from beam_msgs_py import contracts
from beam_msgs_py.component import Component
from beam_msgs_py.log_throttle import LogThrottle
from beam_msgs_py.node_main import run_node
from beam_msgs_py.params import float_descriptor, int_descriptor, text_descriptor
from beam_msgs_py.serialized_writer import bytes_publisher, joint_state_writer, TopicReader
import numpy as np
from rclpy.node import Node

from beam_control.actuator import ActuatorGuard, ActuatorLimits
from beam_control.excitation import Excitation, WAVEFORMS

MODES = ('replace', 'add')

PARAMETERS = {
    'waveform': ('square', text_descriptor(f'One of {", ".join(WAVEFORMS)}', read_only=True)),
    'amplitude_v': (0.1, float_descriptor('Amplitude [V]', -1e4, 1e4, read_only=True)),
    'frequency_hz': (7.0, float_descriptor(
        'Frequency (square, sine, chirp start) or bit rate (prbs) [Hz]', 1e-6, 1e6,
        read_only=True)),
    'offset_v': (0.0, float_descriptor('Offset while on [V]', -1e4, 1e4, read_only=True)),
    'start_s': (0.0, float_descriptor('Sample time the signal starts [s]', 0.0, 1e7,
                                      read_only=True)),
    'stop_s': (0.0, float_descriptor('Sample time it stops, 0 = never [s]', 0.0, 1e7,
                                     read_only=True)),
    'chirp_end_frequency_hz': (50.0, float_descriptor('Chirp end frequency [Hz]', 1e-6, 1e6,
                                                      read_only=True)),
    'chirp_duration_s': (10.0, float_descriptor('Chirp sweep length [s]', 1e-6, 1e7,
                                                read_only=True)),
    'seed': (1, int_descriptor('PRBS seed [-]', 1, 32767, read_only=True)),
    'mode': ('replace', text_descriptor(
        "'replace' (answer each sample with the excitation) or 'add' (controller command "
        'from /beam/control/command plus the excitation)', read_only=True)),
    'voltage_min_v': (-100.0, float_descriptor(
        'Lowest command [V] (thesis Ch. 5: -100 V)', -1e4, 1e4, read_only=True)),
    'voltage_max_v': (250.0, float_descriptor(
        'Highest command [V] (thesis Ch. 5: +250 V)', -1e4, 1e4, read_only=True)),
    'slew_rate_v_per_s': (0.0, float_descriptor(
        'Largest command change per second, 0 = no limit [V/s]', 0.0, 1e9, read_only=True)),
    'sample_rate_hz': (800.0, float_descriptor(
        'Sample rate f_s, for the slew limit per sample [Hz]', 1.0, 1e6, read_only=True)),
}

LIMIT_PARAMETERS = ('voltage_min_v', 'voltage_max_v', 'slew_rate_v_per_s', 'sample_rate_hz')
BLOCK_SAMPLES = 1024
"""Samples of u computed ahead by one :meth:`Excitation.batch` call (:class:`StreamSignal`)."""


class StreamSignal:
    """u(t_k) of an :class:`Excitation` at the stamps of a stream, computed ahead by
    :meth:`Excitation.batch` for the next :data:`BLOCK_SAMPLES` stamps at the period of the
    last two (one numpy call per block: 20 us a sample by ``step``). A stamp off that grid
    (the first, a gap, a restart) is computed by ``step`` and starts a new block."""

    def __init__(self, signal: Excitation) -> None:
        self.signal = signal
        self._start_ns = 0
        self._period_ns = 0
        self._values: list[float] = []
        self._last_ns: int | None = None

    def __call__(self, stamp_ns: int) -> float:
        """u at the sample stamped ``stamp_ns`` [V]."""
        last, self._last_ns = self._last_ns, stamp_ns
        if self._period_ns > 0:
            index, rest = divmod(stamp_ns - self._start_ns, self._period_ns)
            if rest == 0 and 0 <= index < len(self._values):
                return self._values[index]
        if last is not None and stamp_ns > last:
            self._start_ns, self._period_ns = stamp_ns, stamp_ns - last
            stamps = stamp_ns + self._period_ns * np.arange(BLOCK_SAMPLES, dtype=np.int64)
            self._values = self.signal.batch(stamps * 1e-9).tolist()
            return self._values[0]
        return self.signal.step(stamp_ns * 1e-9)


class ExcitationNode(Node):
    """Publishes the excitation (alone or added to a controller) for every sample."""

    def __init__(self, **kwargs: Any) -> None:
        super().__init__('excitation', **kwargs)
        for name, (default, descriptor) in PARAMETERS.items():
            self.declare_parameter(name, default, descriptor)
        values = {name: self.get_parameter(name).value for name in PARAMETERS}
        self.mode = str(values.pop('mode'))
        if self.mode not in MODES:
            raise ValueError(f"parameter 'mode': choose one of {list(MODES)}, got {self.mode!r}")
        limits = {name: float(values.pop(name)) for name in LIMIT_PARAMETERS}
        try:
            self.guard = ActuatorGuard(ActuatorLimits(
                voltage_min_v=limits['voltage_min_v'], voltage_max_v=limits['voltage_max_v'],
                slew_rate_v_per_s=limits['slew_rate_v_per_s']), 1.0 / limits['sample_rate_hz'])
        except ValueError as error:
            raise ValueError(f"parameters 'voltage_min_v', 'voltage_max_v', "
                             f"'slew_rate_v_per_s': {error}") from None
        try:
            self.signal = Excitation(**values)
        except ValueError as error:
            raise ValueError(f'excitation parameters: {error}') from None
        self._u = StreamSignal(self.signal)
        self.published = 0
        self.rejected = 0
        self.clipped = 0
        self._log = LogThrottle(self.get_logger(), 5.0)
        self._pub = contracts.COMMAND.create_publisher(self)
        # Bytes in and out, as the controller (beam_msgs_py.serialized_writer).
        self._write = joint_state_writer(contracts.COMMAND)
        self._send = bytes_publisher(self._pub, self._write)
        self._measurements = TopicReader(contracts.MEASUREMENT)
        self._commands = TopicReader(contracts.CONTROLLER_COMMAND)
        contracts.MEASUREMENT.create_subscription(self, self.on_measurement,
                                                  raw=self._measurements.raw)
        if self.mode == 'add':
            contracts.CONTROLLER_COMMAND.create_subscription(self, self.on_controller,
                                                             raw=self._commands.raw)

    def on_measurement(self, msg: Any) -> None:
        """replace: answer sample k now; add: nothing to do until the controller answers."""
        try:
            stamp_ns, _ = self._measurements.decode(msg)
        except ValueError:
            self.rejected += 1
            return
        if self.mode == 'replace':
            self._publish(stamp_ns, 0.0)

    def on_controller(self, msg: Any) -> None:
        """add: controller command for sample k, plus u(t_k)."""
        try:
            stamp_ns, values = self._commands.decode(msg)
        except ValueError:
            self.rejected += 1
            return
        self._publish(stamp_ns, float(values[0]))

    def _publish(self, stamp_ns: int, base_v: float) -> None:
        value = self.guard.step(base_v + self._u(stamp_ns))
        if self.guard.saturated:
            self.clipped += 1
            self._log.warning('clipped', f'command clipped to the actuator limits '
                              f'({self.clipped} so far)')
        self._send(self._write(stamp_ns, [value]))
        self.published += 1


#: The node for composition (beam_bringup.compose; see beam_msgs_py.component).
COMPONENT = Component(ExcitationNode, 'excitation')


def main(args: Sequence[str] | None = None) -> int:
    """Entry point of ``ros2 run beam_control excitation``."""
    return run_node(ExcitationNode, 'excitation', args)


if __name__ == '__main__':
    sys.exit(main())
