"""Plant node: schedules :class:`beam_plant.plant.PlantSimulation` on the ROS graph.

Publishes, every sample k, the measurement, the noise-free outputs and the model state, all
stamped t_k, and /clock = t_k. Two scheduling modes:

- ``lockstep``: sample k+1 is computed when the command stamped t_k arrives, or after
  ``lockstep_timeout_s`` of wall time, when the last command is held and the timeout is
  counted. Runs as fast as the loop allows and is exactly reproducible.
- ``realtime``: a steady-clock timer at the sample rate steps the model with the latest
  command; a sample whose command had not arrived by the next tick is a deadline miss.

With ``latency_log_path`` set, the node also times each sample -> command round trip (the
command for t_k taken here minus the measurement of t_k published), logs p50/p99/max at
the end and writes the per-sample record to that file (see :meth:`PlantNode.write_latency`).

Run: ``ros2 run beam_plant plant --ros-args -p model:=fd -p nodes:=10`` or
``python -m beam_plant.plant_node --ros-args ...``.
"""

from __future__ import annotations

from dataclasses import fields
import gc
import sys
import time
from typing import Any, Sequence

from beam_msgs_py import contracts
from beam_msgs_py.log_throttle import LogThrottle
from beam_msgs_py.node_main import run_node
from beam_msgs_py.params import (
    float_descriptor,
    int_descriptor,
    markdown_parameter_table,
    ParameterSpecs,
    text_descriptor,
)
from beam_msgs_py.serialized_writer import (
    bytes_publisher,
    ClockWriter,
    joint_state_writer,
    TopicReader,
)
from beam_msgs_py.static_executor import (
    check_executor_name,
    executor_parameter,
    make_executor,
)
import numpy as np
from rcl_interfaces.msg import SetParametersResult
from rclpy.clock import Clock, ClockType
from rclpy.duration import Duration
from rclpy.node import Node
from rclpy.parameter import Parameter
from sensor_msgs.msg import JointState

from beam_plant.model import LinearBeamModel
from beam_plant.plant import PlantConfig, PlantConfigError, PlantSimulation
from beam_plant.presets import PRESETS
from beam_plant.sensors import ActuatorChain, SensorChain

MODES = ('lockstep', 'realtime')
SCHEDULERS = ('deadline', 'timer')
LENGTH_M = 0.36

# Settings that may change while running; all others are structural (read-only).
RUNTIME_SETTINGS = (
    'tip_noise_std_m', 'strain_noise_std', 'tip_quantum_m', 'strain_quantum',
    'amplifier_gain', 'voltage_min_v', 'voltage_max_v')


PARAMETERS: ParameterSpecs = {
    'model': ('galerkin', text_descriptor(
        "Plant model: 'galerkin', 'fd', 'reduced' (balanced truncation of fd) or a preset: "
        + ', '.join(PRESETS))),
    'modes': (2, int_descriptor('Galerkin modes [-]', 1, 6)),
    'nodes': (10, int_descriptor('Finite-difference nodes K [-] (fd, reduced)', 4, 2000)),
    'reduced_order': (4, int_descriptor('Balanced-truncation order r [-] (reduced)', 1, 4000)),
    'sample_rate_hz': (800.0, float_descriptor('Sample rate f_s [Hz]', 1e-3, 1e6)),
    'submerged_length_m': (0.0, float_descriptor(
        'Submersion depth from the free end [m]', 0.0, LENGTH_M)),
    'tip_release_m': (0.01, float_descriptor(
        'Initial tip displacement, released from rest [m]', -0.1, 0.1)),
    'release_shape': ('static', text_descriptor(
        "Initial deflected shape: 'static' (tip-load shape) or 'thesis' ((2.113) collocation "
        'for galerkin, linear profile for fd)')),
    'patch_start_m': (PlantConfig.patch_start_m, float_descriptor(
        'Piezo patch start x_a [m]', 0.0, LENGTH_M)),
    'patch_end_m': (PlantConfig.patch_end_m, float_descriptor(
        'Piezo patch end x_b [m]', 0.0, LENGTH_M)),
    'gauge_position_m': (PlantConfig.gauge_position_m, float_descriptor(
        'Strain gauge position [m]', 0.0, LENGTH_M)),
    'added_mass_coefficient': (PlantConfig.added_mass_coefficient, float_descriptor(
        'Added-mass coefficient C_a of m_a = C_a rho_d A (2.58) [-]', 0.0, 1e4)),
    'fluid_gap_m': (PlantConfig.fluid_gap_m, float_descriptor(
        'Beam-to-wall gap w0 of the squeeze film (2.66) [m]', 1e-6, 10.0)),
    'tip_noise_std_m': (0.0, float_descriptor('Tip displacement noise std [m]', 0.0, 1.0)),
    'strain_noise_std': (0.0, float_descriptor('Gauge strain noise std [-]', 0.0, 1.0)),
    'tip_quantum_m': (0.0, float_descriptor(
        'Tip displacement quantum, 0 = none [m]', 0.0, 1.0)),
    'strain_quantum': (0.0, float_descriptor(
        'ADC strain quantum (LSB), 0 = none [-]', 0.0, 1.0)),
    'noise_seed': (0, int_descriptor('Seed of the noise generator [-]', 0, 2 ** 31 - 1)),
    'amplifier_gain': (1.0, float_descriptor(
        'Amplifier gain, applied = gain * command [V/V]', 1e-6, 1e3)),
    'voltage_min_v': (-100.0, float_descriptor('Lower piezo voltage limit [V]', -1e4, 1e4)),
    'voltage_max_v': (250.0, float_descriptor('Upper piezo voltage limit [V]', -1e4, 1e4)),
    'disturbance_step_v': (0.0, float_descriptor(
        'Injected input disturbance: step size, added after the voltage limits and not '
        'reported (a matched unknown force; F_w = b1 d on a one-mode model) [V]', -1e4, 1e4)),
    'disturbance_step_time_s': (0.0, float_descriptor(
        'Simulated time the disturbance step starts [s]', 0.0, 1e7)),
    'disturbance_sine_amplitude_v': (0.0, float_descriptor(
        'Injected input disturbance: sine amplitude [V]', -1e4, 1e4)),
    'disturbance_sine_frequency_hz': (0.0, float_descriptor(
        'Injected input disturbance: sine frequency [Hz]', 0.0, 1e5)),
    'mode': ('lockstep', text_descriptor("Scheduling: 'lockstep' or 'realtime'")),
    'realtime_scheduler': ('deadline', text_descriptor(
        "Realtime only: 'deadline' (sleep until each sample time, spin for the reply in "
        "between; needs PlantNode.run) or 'timer' (an rclpy steady-clock timer)")),
    'lockstep_timeout_s': (0.5, float_descriptor(
        'Lockstep: wall time to wait for a command before holding the last one [s]',
        1e-4, 3600.0)),
    'startup_wait_s': (5.0, float_descriptor(
        'Wall time to wait for a measurement subscriber before the first sample [s]',
        0.0, 3600.0)),
    'lockstep_wait_topics': ('', text_descriptor(
        'Lockstep: comma-separated stamped topics (e.g. an estimator output) whose answer '
        'to sample k must also arrive before sample k+1, so slow observers never fall '
        'behind; empty = the command only')),
    'min_measurement_subscribers': (1, int_descriptor(
        'Before sample 0, wait (up to startup_wait_s) for this many matched measurement '
        'subscribers (controller, estimators, recorder) [-]', 0, 1000)),
    'startup_settle_s': (0.2, float_descriptor(
        'Wall time between the loop being ready and sample 0, for the other nodes to '
        'match each other [s]', 0.0, 60.0)),
    'duration_s': (0.0, float_descriptor(
        'Simulated time after which the node stops, 0 = run on [s]', 0.0, 1e7)),
    'ground_truth_max_coordinates': (64, int_descriptor(
        'At most this many coordinates on the ground-truth state topic (evenly spaced '
        'subset for large FD models) [-]', 1, 10000)),
    'diagnostics_period_s': (1.0, float_descriptor(
        'Simulated time between diagnostics [s]', 1e-3, 1e6)),
    'publisher_depth': (-1, int_descriptor(
        'Writer-side history of the per-sample topics (measurement, true output and state); '
        'subscribers keep their own 5000. -1 = 200 in realtime mode (a deep reliable writer '
        'stalls ~2 ms every ~760 samples) and the topic depth in lockstep; 0 = the topic '
        'depth [samples]', -1, 100000)),
    'executor': executor_parameter(),
    'latency_log_path': ('', text_descriptor(
        'Record each sample -> command latency (command for t_k taken here minus the '
        'measurement of t_k published) and, with the deadline scheduler, how late each sample '
        'went out; at the end log p50/p99/max and save an (N, 2) .npy of [latency, lateness] '
        '[us] to this path (NaN = never answered); empty = off')),
}


def parameter_table() -> str:
    """The README table of the plant node's parameters."""
    return markdown_parameter_table(PARAMETERS)


for _name, (_, _descriptor) in PARAMETERS.items():
    _descriptor.read_only = _name not in RUNTIME_SETTINGS


class PlantNode(Node):
    """The simulated beam on the graph (see the module docstring)."""

    def __init__(self, **kwargs: Any) -> None:
        super().__init__('plant', **kwargs)
        for name, (default, descriptor) in PARAMETERS.items():
            self.declare_parameter(name, default, descriptor)
        self._check_choice('mode', MODES)
        self._check_choice('realtime_scheduler', SCHEDULERS)
        check_executor_name(str(self.get_parameter('executor').value))
        try:
            self.config = PlantConfig(**{
                f.name: self.get_parameter(f.name).value for f in fields(PlantConfig)})
        except PlantConfigError as error:
            raise PlantConfigError(error.parameter, str(error).split(': ', 1)[1]) from None
        self.mode = str(self.get_parameter('mode').value)
        self.duration_s = float(self.get_parameter('duration_s').value)
        self.lockstep_timeout_s = float(self.get_parameter('lockstep_timeout_s').value)

        build_start = time.perf_counter()
        self.simulation = PlantSimulation(self.config)
        self.build_time_s = time.perf_counter() - build_start
        self.model: LinearBeamModel = self.simulation.model
        self._truth_rows, self._truth_names, self._has_velocity = self._truth_layout(
            int(self.get_parameter('ground_truth_max_coordinates').value))

        self.counters = {
            'samples': 0, 'lockstep_timeouts': 0, 'deadline_misses': 0, 'late_commands': 0,
            'rejected_commands': 0, 'clipped_commands': 0, 'overruns': 0}
        self.done = False
        self._command_v = 0.0
        self._command_stamp_ns = -1
        self._waiting_for_start = True
        self._start_wall = time.monotonic()
        self._first_sample_wall: float | None = None
        self._ready_since: float | None = None
        self._next_tick: float | None = None
        self._prepared = False        # deadline loop: sample k+1 computed, not yet published
        self._tick_timer = None
        self._diag_every = max(1, int(round(
            float(self.get_parameter('diagnostics_period_s').value)
            * self.config.sample_rate_hz)))
        # Warnings per command, at most one a second, skipped ones costing nothing.
        self._log = LogThrottle(self.get_logger(), 1.0)
        self.latency_log_path = str(self.get_parameter('latency_log_path').value)
        self._due_ns = -1
        if self.latency_log_path:
            capacity = (int(self.duration_s * self.config.sample_rate_hz) + 2
                        if self.duration_s > 0.0 else 1 << 16)
            # Monotonic [ns] per sample: measurement published, command taken, due time.
            self._latency_record = np.full((capacity, 3), -1, dtype=np.int64)

        depth = int(self.get_parameter('publisher_depth').value)
        if depth < 0:
            depth = contracts.REALTIME_PUBLISHER_DEPTH if self.mode == 'realtime' else 0
        self._pub_measurement = contracts.MEASUREMENT.create_publisher(self, depth)
        self._pub_output = contracts.TRUE_OUTPUT.create_publisher(self, depth)
        self._pub_state = contracts.TRUE_STATE.create_publisher(self, depth)
        self._pub_modal = contracts.TRUE_MODAL.create_publisher(self)
        self._pub_clock = contracts.CLOCK.create_publisher(self)
        self._pub_diag = contracts.PLANT_DIAGNOSTICS.create_publisher(self)
        # Commands as bytes, read by one struct call (a message object costs several us).
        self._commands = TopicReader(contracts.COMMAND)
        self._sub_command = contracts.COMMAND.create_subscription(
            self, self.on_command, raw=self._commands.raw)
        self._wait_topics = [name.strip() for name in str(
            self.get_parameter('lockstep_wait_topics').value).split(',') if name.strip()]
        self._answered_ns = {name: -1 for name in self._wait_topics}
        for name in self._wait_topics:
            self.create_subscription(
                JointState, name, lambda msg, topic=name: self.on_observer(topic, msg),
                contracts.SAMPLE_QOS)
        self.add_on_set_parameters_callback(self.on_validate_parameters)
        self.add_post_set_parameters_callback(self.on_parameters_set)

        # Serialised once and packed per sample (5 us less per topic than message objects).
        self._write_measurement = joint_state_writer(contracts.MEASUREMENT)
        self._write_output = joint_state_writer(contracts.TRUE_OUTPUT)
        self._write_state = joint_state_writer(
            contracts.TRUE_STATE, self._truth_names,
            len(self._truth_names) if self._has_velocity else 0)
        self._publish_measurement_bytes = bytes_publisher(self._pub_measurement,
                                                          self._write_measurement)
        self._publish_output = bytes_publisher(self._pub_output, self._write_output)
        self._publish_state = bytes_publisher(self._pub_state, self._write_state)
        self._write_clock = ClockWriter()
        self._publish_clock = bytes_publisher(self._pub_clock, self._write_clock)
        self._steady = Clock(clock_type=ClockType.STEADY_TIME)
        self._publish_modal_parameters()
        if self.mode == 'lockstep':
            self._timeout_timer = self.create_timer(
                self.lockstep_timeout_s, self.on_lockstep_timeout, clock=self._steady)
            self._timeout_timer.cancel()
            self._start_timer = self.create_timer(0.01, self.on_start_poll, clock=self._steady)
        else:
            self._start_timer = self.create_timer(0.01, self.on_start_poll, clock=self._steady)
        modal = self.model.modal_parameters()
        self.get_logger().info(
            f'{self.model.name} ({self.model.order} states) built in {self.build_time_s:.3f} s; '
            f'omega = {np.round(modal.natural_frequency[:4], 3).tolist()} rad/s; '
            f'{self.mode} at {self.config.sample_rate_hz:g} Hz')

    # -- parameters ----------------------------------------------------------------------
    def _check_choice(self, name: str, choices: Sequence[str]) -> None:
        value = self.get_parameter(name).value
        if value not in choices:
            raise PlantConfigError(name, f'choose one of {list(choices)}, got {value!r}')

    def on_validate_parameters(self, params: list[Parameter]) -> SetParametersResult:
        """Refuse runtime changes that would make an invalid configuration."""
        changes = {p.name: p.value for p in params if p.name in RUNTIME_SETTINGS}
        if not changes:
            return SetParametersResult(successful=True)
        try:
            self.config.replace(**changes)
        except PlantConfigError as error:
            return SetParametersResult(successful=False, reason=str(error))
        return SetParametersResult(successful=True)

    def on_parameters_set(self, params: list[Parameter]) -> None:
        """Apply accepted runtime changes from the next sample on."""
        changes = {p.name: p.value for p in params if p.name in RUNTIME_SETTINGS}
        if changes:
            self.config = self.config.replace(**changes)
            sim = self.simulation
            sim.set_actuator(ActuatorChain(
                amplifier_gain=self.config.amplifier_gain,
                voltage_min_v=self.config.voltage_min_v,
                voltage_max_v=self.config.voltage_max_v))
            # The new settings continue the same noise stream.
            new_sensors = SensorChain(
                tip_noise_std_m=self.config.tip_noise_std_m,
                strain_noise_std=self.config.strain_noise_std,
                tip_quantum_m=self.config.tip_quantum_m,
                strain_quantum=self.config.strain_quantum, seed=self.config.noise_seed)
            new_sensors.adopt_generator(sim.sensors)
            sim.sensors = new_sensors

    # -- ground truth layout ---------------------------------------------------------------
    def _truth_layout(self, max_coordinates: int) -> tuple[np.ndarray, list[str], bool]:
        names = self.model.state_names
        n = self.model.order
        has_velocity = self.model.second_order is not None
        count = n // 2 if has_velocity else n
        chosen = np.unique(np.round(np.linspace(0, count - 1, min(count, max_coordinates))
                                    ).astype(int))
        if has_velocity and chosen[-1] != count - 1:
            chosen[-1] = count - 1
        rows = np.concatenate([chosen, chosen + count]) if has_velocity else chosen
        return rows, [names[i] for i in chosen], has_velocity

    # -- scheduling ------------------------------------------------------------------------
    def loop_ready(self) -> bool:
        """True once a loop closer is connected both ways.

        That is: some node publishes commands, each such node subscribes to the
        measurement, and every subscription and publisher the graph shows is matched here.
        Starting earlier would lose sample 0 to a controller still being discovered.
        """
        matched_subs = self._pub_measurement.get_subscription_count()
        wanted = max(1, int(self.get_parameter('min_measurement_subscribers').value))
        if matched_subs < wanted or matched_subs < self.count_subscribers(
                contracts.MEASUREMENT.name):
            return False
        commanders = {(i.node_namespace, i.node_name)
                      for i in self.get_publishers_info_by_topic(contracts.COMMAND.name)}
        listeners = {(i.node_namespace, i.node_name)
                     for i in self.get_subscriptions_info_by_topic(contracts.MEASUREMENT.name)}
        return (bool(commanders) and commanders <= listeners
                and self._sub_command.get_publisher_count() >= len(commanders))

    def on_start_poll(self) -> None:
        """Wait (bounded by startup_wait_s) for the loop closer, then publish sample 0."""
        waited = time.monotonic() - self._start_wall
        limit = float(self.get_parameter('startup_wait_s').value)
        if self._ready_since is None and self.loop_ready():
            self._ready_since = time.monotonic()
        ready = self._ready_since is not None
        settle = float(self.get_parameter('startup_settle_s').value)
        if ready and time.monotonic() - self._ready_since < settle and waited < limit + settle:
            return
        if not ready and waited < limit:
            return
        self._start_timer.cancel()
        self._waiting_for_start = False
        self._first_sample_wall = time.monotonic()
        if not ready:
            self.get_logger().warning(
                f'no controller answering {contracts.MEASUREMENT.name} with '
                f'{contracts.COMMAND.name} after {limit:g} s; starting, holding 0 V')
        self._publish_sample()
        if self.mode == 'realtime':
            self._next_tick = time.monotonic() + self.config.sample_period_s
            if self.get_parameter('realtime_scheduler').value == 'timer':
                self._tick_timer = self.create_timer(
                    self.config.sample_period_s, self.on_realtime_tick, clock=self._steady)

    def on_command(self, msg: Any) -> None:
        """Store (realtime) or apply (lockstep) a command (a JointState or its serialised
        bytes, which the subscription delivers)."""
        arrived_ns = time.monotonic_ns()
        try:
            stamp_ns, values = self._commands.decode(msg)
        except ValueError as error:
            self.counters['rejected_commands'] += 1
            self._log.warning('invalid command', f'command rejected, last one held: {error}')
            return
        current = self.simulation.stamp_ns()
        if self.latency_log_path and stamp_ns <= current:
            self._record_command(stamp_ns, arrived_ns)
        if stamp_ns < current or self.done:
            self.counters['late_commands'] += 1
            return
        if stamp_ns > current:
            self.counters['rejected_commands'] += 1
            self._log.warning(
                'command ahead',
                f'command stamped {stamp_ns} ns is ahead of sample {current} ns; ignored')
            return
        self._command_v = float(values[0])
        self._command_stamp_ns = stamp_ns
        self._maybe_advance()

    def on_observer(self, topic: str, msg: Any) -> None:
        """A lockstep observer answered a sample."""
        self._answered_ns[topic] = max(self._answered_ns[topic],
                                       contracts.stamp_to_ns(msg.header.stamp))
        self._maybe_advance()

    def _maybe_advance(self) -> None:
        """Lockstep: step once the command and every observer have answered sample k."""
        if self.mode != 'lockstep' or self._waiting_for_start or self.done:
            return
        current = self.simulation.stamp_ns()
        if self._command_stamp_ns != current:
            return
        if any(answered < current for answered in self._answered_ns.values()):
            return
        self._timeout_timer.cancel()
        self._advance()

    def on_lockstep_timeout(self) -> None:
        """No command for the current sample in time: hold the last one."""
        self._timeout_timer.cancel()
        if self.done:
            return
        self.counters['lockstep_timeouts'] += 1
        self._advance()

    def run(self, executor: Any, timeout_s: float | None = None) -> bool:
        """Spin ``executor`` until the run is done (or ``timeout_s`` of wall time passes).

        In realtime mode with the deadline scheduler this is the loop that keeps time: it
        publishes each sample at its sample time and, in between, spins the executor only
        until the reply arrives or the next sample is due (the structure that missed fewest
        deadlines of those measured). As soon as the reply to sample k is in, it steps the
        model and computes sample k+1, then sleeps until t_(k+1) and only publishes it
        then: the measurement goes out on time instead of a model step later. A reply that
        has not come by t_(k+1) is a deadline miss and the step uses the held command, as
        before. Nothing is taken from the middleware between the step and the publication,
        so no command can answer sample k+1 before it is out. Returns True when the run
        finished.
        """
        deadline_loop = (self.mode == 'realtime'
                         and self.get_parameter('realtime_scheduler').value == 'deadline')
        limit = None if timeout_s is None else time.monotonic() + timeout_s
        while self.context.ok() and not self.done:
            now = time.monotonic()
            if limit is not None and now > limit:
                return False
            if not deadline_loop or self._next_tick is None:
                executor.spin_once(timeout_sec=0.05)
                continue
            if now >= self._next_tick:
                self._due_ns = int(self._next_tick * 1e9)
                self.on_realtime_tick()
                self._next_tick += self.config.sample_period_s
                if now - self._next_tick > self.config.sample_period_s:
                    # More than a period behind: keep the sample clock, restart the schedule.
                    self.counters['overruns'] += 1
                    self._next_tick = now + self.config.sample_period_s
                continue
            if self._prepared:
                time.sleep(self._next_tick - now)
                continue
            if self._command_stamp_ns == self.simulation.stamp_ns():
                self._prepare_next()
                continue
            executor.spin_once(timeout_sec=self._next_tick - now)
        return self.done

    def _prepare_next(self) -> None:
        """Deadline loop: the reply to sample k is in; step and compute sample k+1 now."""
        commanded = self._command_v
        applied = self.simulation.advance(commanded)
        if applied != commanded * self.config.amplifier_gain:
            self.counters['clipped_commands'] += 1
        self.simulation.sample()
        self._prepared = True

    def on_realtime_tick(self) -> None:
        """Step with the latest command; count a miss if it does not answer sample k (a
        sample the deadline loop prepared is only published)."""
        if self.done:
            return
        if self._prepared:
            self._prepared = False
            self._publish_sample()
            return
        if self._command_stamp_ns != self.simulation.stamp_ns():
            self.counters['deadline_misses'] += 1
        self._advance()

    def _advance(self) -> None:
        commanded = self._command_v
        applied = self.simulation.advance(commanded)
        if applied != commanded * self.config.amplifier_gain:
            self.counters['clipped_commands'] += 1
        self._publish_sample()

    def _publish_sample(self) -> None:
        sim = self.simulation
        if self.duration_s > 0.0 and sim.index * self.config.sample_period_s > (
                self.duration_s + 0.5 * self.config.sample_period_s):
            self._finish()
            return
        sample = sim.sample()
        stamp = sample.stamp_ns
        lockstep = self.mode == 'lockstep'
        if not lockstep:
            # Realtime: the sample is due now, and its reply is only taken at the next spin,
            # so the measurement goes out first; the other topics cost the controller nothing.
            self._publish_measurement(sample)
        self._publish_clock(self._write_clock(stamp))
        self._publish_output(self._write_output(stamp, sample.true))
        rows = sim.simulator.state_rows(self._truth_rows)
        count = len(self._truth_names)
        self._publish_state(self._write_state(
            stamp, rows[:count], velocity=rows[count:] if self._has_velocity else None))
        self.counters['samples'] += 1
        if sample.index % self._diag_every == 0:
            self._publish_diagnostics(stamp)
        if lockstep:
            self._timeout_timer.reset()
            # The measurement goes last, so that a fast reply never overtakes the other topics.
            self._publish_measurement(sample)

    def _publish_measurement(self, sample: Any) -> None:
        message = self._write_measurement(sample.stamp_ns, sample.measured)
        if self.latency_log_path:
            self._record_publish(sample.index)
        self._publish_measurement_bytes(message)

    def _finish(self) -> None:
        self.done = True
        if self.mode == 'lockstep':
            self._timeout_timer.cancel()
        elif self._tick_timer is not None:
            self._tick_timer.cancel()
        self._publish_diagnostics(self.simulation.stamp_ns(self.simulation.index - 1))
        latency = ''
        if self.latency_log_path:
            latency = f', {self.write_latency(self.latency_log_path)}'
        self.get_logger().info(f'finished: {self.summary()}{latency}')

    def wait_for_delivery(self, timeout_s: float = 5.0) -> bool:
        """Block (at most ``timeout_s``) until every subscriber has acknowledged everything
        published: a reliable writer that is destroyed drops what its readers have not
        acknowledged yet, and a subscriber that is behind at the end of a real-time run
        (a recorder) would lose the last samples and the final diagnostics."""
        deadline = time.monotonic() + timeout_s
        acked = True
        for publisher in self.publishers:
            remaining = max(0.0, deadline - time.monotonic())
            acked = publisher.wait_for_all_acked(Duration(nanoseconds=int(remaining * 1e9))) \
                and acked
        return acked

    # -- latency record ---------------------------------------------------------------------
    def _record_publish(self, index: int) -> None:
        record = self._latency_record
        if index >= record.shape[0]:
            grown = np.full((2 * record.shape[0], 3), -1, dtype=np.int64)
            grown[:record.shape[0]] = record
            self._latency_record = record = grown
        record[index, 0] = time.monotonic_ns()
        record[index, 2] = self._due_ns

    def _record_command(self, stamp_ns: int, arrived_ns: int) -> None:
        index = int(round(stamp_ns * self.config.sample_rate_hz * 1e-9))
        record = self._latency_record
        if (index < record.shape[0] and record[index, 1] < 0
                and self.simulation.stamp_ns(index) == stamp_ns):
            record[index, 1] = arrived_ns

    def latency_us(self) -> np.ndarray:
        """(N, 2) per published sample: [sample -> command latency, lateness of the
        publication after its due time (deadline scheduler only)] [us]; NaN where unknown
        (no command came, or no due time)."""
        published, arrived, due = self._latency_record[:self.counters['samples']].T
        latency = np.where(arrived >= 0, (arrived - published) * 1e-3, np.nan)
        lateness = np.where(due >= 0, (published - due) * 1e-3, np.nan)
        return np.column_stack([latency, lateness])

    def write_latency(self, path: str) -> str:
        """Save :meth:`latency_us` to ``path`` (.npy) and return its summary as text."""
        table = self.latency_us()
        np.save(path, table)
        latency = table[:, 0]
        answered = latency[np.isfinite(latency)]
        if answered.size == 0:
            return f'latency_us none answered ({path})'
        p50, p99 = np.percentile(answered, [50, 99])
        return (f'latency_us p50 {p50:.0f} p99 {p99:.0f} max {answered.max():.0f} '
                f'unanswered {latency.size - answered.size} ({path})')

    def wall_rate(self) -> tuple[float, float]:
        """(wall time since sample 0 [s], samples per wall second)."""
        if self._first_sample_wall is None:
            return 0.0, 0.0
        wall = time.monotonic() - self._first_sample_wall
        return wall, (self.counters['samples'] - 1) / wall if wall > 0 else 0.0

    def summary(self) -> str:
        """Counters and wall-clock rate as one line."""
        wall, rate = self.wall_rate()
        counters = ', '.join(f'{k} {v}' for k, v in self.counters.items())
        return f'{counters}, wall_time_s {wall:.3f}, steps_per_second {rate:.1f}'

    def _publish_diagnostics(self, stamp_ns: int) -> None:
        problems = (self.counters['lockstep_timeouts'] + self.counters['deadline_misses']
                    + self.counters['rejected_commands'])
        level = 0 if problems == 0 else 1
        values: dict[str, object] = dict(self.counters)
        wall, rate = self.wall_rate()
        values.update({'model': self.model.name, 'mode': self.mode,
                       'sample_rate_hz': self.config.sample_rate_hz, 'done': self.done,
                       'wall_time_s': f'{wall:.3f}', 'steps_per_second': f'{rate:.1f}'})
        self._pub_diag.publish(contracts.diagnostics_message(
            stamp_ns, 'beam_plant', level, 'ok' if level == 0 else 'commands missing', values))

    def _publish_modal_parameters(self) -> None:
        modal = self.model.modal_parameters()
        self._pub_modal.publish(contracts.modal_message(
            self.simulation.stamp_ns(), modal.natural_frequency, modal.damping_ratio,
            modal.input_gain))


def spin_plant(node: PlantNode) -> None:
    """Run the plant with its own loop (see :meth:`PlantNode.run`) in the executor its
    ``executor`` parameter names."""
    executor = make_executor(str(node.get_parameter('executor').value), node.context)
    executor.add_node(node)
    # A full collection of the objects the imports and the node made takes 20-60 ms here,
    # a stall of dozens of samples; frozen, they are never traversed again.
    gc.freeze()
    try:
        if node.run(executor):
            node.wait_for_delivery()
    finally:
        executor.shutdown()


def main(args: Sequence[str] | None = None) -> int:
    """Entry point of ``ros2 run beam_plant plant`` and ``python -m beam_plant.plant_node``."""
    return run_node(PlantNode, 'plant', args, spin=spin_plant)


if __name__ == '__main__':
    sys.exit(main())
