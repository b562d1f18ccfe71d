"""Plant node: schedules :class:`beam_plant.plant.PlantSimulation` on the ROS graph.

Publishes, every sample k, the measurement, the noise-free outputs and the model state, all
stamped t_k, and /clock = t_k. Two scheduling modes (:mod:`beam_plant.scheduling` decides):

- ``lockstep`` (default): sample k+1 is computed when the command stamped t_k arrives (and
  every ``lockstep_wait_topics`` observer answered sample k - W + 1, W =
  ``lockstep_observer_window``), or after ``lockstep_timeout_s`` of wall time, when the last
  command is held and the timeout is counted. The run ends once the observers answered the
  last sample. Exactly reproducible.
- ``realtime``: samples go out at the sample rate of wall time, stepped with the latest
  command; a sample whose command has not arrived when the next one is due is a deadline
  miss. ``realtime_scheduler`` picks who keeps time: ``deadline`` (default; the loop of
  :meth:`PlantNode.run` sleeps until each due time) or ``timer`` (an rclpy steady timer).

With ``latency_log_path`` set, the node also times each sample -> command round trip
(:mod:`beam_plant.latency`). Parameters: :mod:`beam_plant.plant_parameters`.

Run: ``ros2 run beam_plant plant --ros-args -p model:=fd -p nodes:=10`` or
``python -m beam_plant.plant_node --ros-args ...``.
"""

from __future__ import annotations

from functools import partial
import gc
import sys
import time
from typing import Any, Sequence

from beam_msgs_py import contracts
from beam_msgs_py.checks import one_of
from beam_msgs_py.component import Component
from beam_msgs_py.cpu_meter import CpuMeter
from beam_msgs_py.log_throttle import LogThrottle
from beam_msgs_py.node_main import run_node
from beam_msgs_py.realtime import take_realtime_priority
from beam_msgs_py.serialized_writer import (
    bytes_publisher,
    ClockWriter,
    joint_state_writer,
    StampReader,
    TopicReader,
)
from beam_msgs_py.static_executor import check_executor_name, make_executor
import numpy as np
from numpy.typing import NDArray
from rcl_interfaces.msg import SetParametersResult
from rclpy.clock import Clock, ClockType
from rclpy.duration import Duration
from rclpy.node import Node
from rclpy.parameter import Parameter
from sensor_msgs.msg import JointState

from beam_plant.latency import LatencyRecorder
from beam_plant.model import LinearBeamModel
from beam_plant.plant import (
    BEAM_OVERRIDES,
    config_fields,
    PlantConfig,
    PlantConfigError,
    PlantSimulation,
)
from beam_plant.plant_parameters import (  # noqa: F401 (re-exported for the docs tables)
    OBSERVER_WINDOW,
    parameter_table,
    PARAMETERS,
    RUNTIME_SETTINGS,
)
from beam_plant.scheduling import Action, MODES, PlantScheduler, SCHEDULERS, ScheduleSettings
from beam_plant.sensors import ActuatorChain, SensorChain

REALTIME_MONITOR_DECIMATION = 8
"""monitor_decimation 'auto' in realtime mode: /clock and ground truth at 1/8 of the rate."""


class PlantNode(Node):
    """The simulated beam on the graph (see the module docstring)."""

    def __init__(self, **kwargs: Any) -> None:
        super().__init__('plant', **kwargs)
        for name, (default, descriptor) in PARAMETERS.items():
            self.declare_parameter(name, default, descriptor)
        self.mode = self._choice('mode', MODES)
        realtime_scheduler = self._choice('realtime_scheduler', SCHEDULERS)
        check_executor_name(str(self.get_parameter('executor').value))
        try:
            self.config = PlantConfig(**{
                name: self.get_parameter(name).value for name in config_fields()})
        except PlantConfigError as error:
            raise PlantConfigError(error.parameter, str(error).split(': ', 1)[1]) from None
        self.duration_s = float(self.get_parameter('duration_s').value)
        self.lockstep_timeout_s = float(self.get_parameter('lockstep_timeout_s').value)

        build_start = time.perf_counter()
        self.simulation = PlantSimulation(self.config)
        self.build_time_s = time.perf_counter() - build_start
        self.model: LinearBeamModel = self.simulation.model
        self._truth_rows, self._truth_names, self._has_velocity = self._truth_layout(
            int(self.get_parameter('ground_truth_max_coordinates').value))

        self.scheduler = PlantScheduler(ScheduleSettings(
            mode=self.mode, realtime_scheduler=realtime_scheduler,
            sample_period_s=self.config.sample_period_s, duration_s=self.duration_s,
            startup_wait_s=float(self.get_parameter('startup_wait_s').value),
            startup_settle_s=float(self.get_parameter('startup_settle_s').value),
            observer_window=self._observer_window()))
        self._draining = False
        self.counters = self.scheduler.counters
        self._command_v = 0.0
        self._command_stamp_ns = -1
        self._tick_timer: Any = None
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
            self._latency_record = LatencyRecorder(
                self.config.sample_rate_hz, capacity, self.simulation.stamp_ns)

        every = int(self.get_parameter('monitor_decimation').value)
        self.monitor_every = (every if every >= 0 else
                              REALTIME_MONITOR_DECIMATION if self.mode == 'realtime' else 1)
        self.cpu = CpuMeter()
        depth = int(self.get_parameter('publisher_depth').value)
        if depth < 0:
            depth = contracts.REALTIME_PUBLISHER_DEPTH if self.mode == 'realtime' else 0
        self._pub_measurement = contracts.MEASUREMENT.create_publisher(self, depth)
        self._pub_output = contracts.TRUE_OUTPUT.create_publisher(self, depth)
        self._pub_state = contracts.TRUE_STATE.create_publisher(self, depth)
        self._pub_modal = contracts.TRUE_MODAL.create_publisher(self)
        self._pub_clock = contracts.CLOCK.create_publisher(self, depth)
        self._pub_diag = contracts.PLANT_DIAGNOSTICS.create_publisher(self)
        # Latched: tells the controller's watchdog which clock the stream keeps.
        self._pub_stream_mode = contracts.PLANT_STREAM_MODE.create_publisher(self)
        last = self.scheduler.last_index
        self._pub_stream_mode.publish(contracts.stream_mode_message(
            self.mode, None if last is None else self.simulation.stamp_ns(last)))
        # Commands as bytes, read by one struct call (a message object costs several us).
        self._commands = TopicReader(contracts.COMMAND)
        self._sub_command = contracts.COMMAND.create_subscription(
            self, self.on_command, raw=self._commands.raw)
        self._wait_topics = [name.strip() for name in str(
            self.get_parameter('lockstep_wait_topics').value).split(',') if name.strip()]
        self._answered_ns = {name: -1 for name in self._wait_topics}
        # Only the stamp of an answer is read, from its bytes.
        self._answer_stamp = StampReader()
        for name in self._wait_topics:
            self.create_subscription(
                JointState, name, partial(self.on_observer, name), contracts.SAMPLE_QOS,
                raw=self._answer_stamp.raw)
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
        self._guard = self.simulation.guard
        self._guard_quiet = True        # no sample beyond the linear range yet
        self._guard_logged = 0
        beam = self.config.beam
        self.get_logger().info(
            f'beam {beam.name!r} from {beam.path} (L = {self.config.length_m:g} m'
            + (f'; {beam.source}' if beam.source else '') + ')')
        for name, (from_file, used) in self.config.overrides().items():
            self.get_logger().info(
                f"{name} = {used:g} overrides the beam file's "
                f'{BEAM_OVERRIDES[name][2]} = {from_file:g}')
        modal = self.model.modal_parameters()
        self.get_logger().info(
            f'{self.model.name} ({self.model.order} states) built in {self.build_time_s:.3f} s; '
            f'omega = {np.round(modal.natural_frequency[:4], 3).tolist()} rad/s; '
            f'{self.mode} at {self.config.sample_rate_hz:g} Hz')
        if self.monitor_every != 1:
            self.get_logger().info(
                (f'/clock, true outputs and true state every {self.monitor_every} samples'
                 if self.monitor_every else '/clock, true outputs and true state off')
                + ' (monitor_decimation)')
        self.realtime_priority = 0

    # -- parameters ----------------------------------------------------------------------
    def _choice(self, name: str, choices: Sequence[str]) -> str:
        try:
            return one_of(name, self.get_parameter(name).value, choices)
        except ValueError as error:
            raise PlantConfigError(name, str(error)) from None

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
        ready = self.scheduler.poll_start(self.loop_ready)
        if ready is None:
            return
        self._start_timer.cancel()
        if not ready:
            limit = self.scheduler.settings.startup_wait_s
            self.get_logger().warning(
                f'no controller answering {contracts.MEASUREMENT.name} with '
                f'{contracts.COMMAND.name} after {limit:g} s; starting, holding 0 V')
        self._publish_sample()
        self.scheduler.sample_zero_published()
        if self.mode == 'realtime' and not self.scheduler.settings.deadline_loop:
            self._tick_timer = self.create_timer(
                self.config.sample_period_s, self.on_realtime_tick, clock=self._steady)

    def on_command(self, msg: Any) -> None:
        """Store (realtime) or apply (lockstep) a command (a JointState or its serialised
        bytes, which the subscription delivers)."""
        arrived_ns = time.monotonic_ns()
        self.cpu.start()
        try:
            self._take_command(msg, arrived_ns)
        finally:
            self.cpu.stop()

    def _take_command(self, msg: Any, arrived_ns: int) -> None:
        try:
            stamp_ns, values = self._commands.decode(msg)
        except ValueError as error:
            self.counters['rejected_commands'] += 1
            self._log.warning('invalid command', f'command rejected, last one held: {error}')
            return
        current = self.simulation.stamp_ns()
        if self.latency_log_path and stamp_ns <= current:
            self._latency_record.command(stamp_ns, arrived_ns)
        if stamp_ns < current or self.done:
            self.counters['late_commands'] += 1
            return
        if stamp_ns > current and values[0] == 0.0:
            # A controller's watchdog answering a late sample: 0 V stamped on a sample time
            # to come (the sample's own answer follows). Counted, not an error.
            self.counters['zero_commands_ahead'] += 1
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

    def _observer_window(self) -> int:
        """W from ``lockstep_observer_window`` (-1: the default, within half the writer
        depth); refused when the writer could overwrite a sample an observer still needs."""
        window = int(self.get_parameter('lockstep_observer_window').value)
        depth = int(self.get_parameter('publisher_depth').value)
        depth = depth if depth > 0 else contracts.SAMPLE_QOS.depth
        if window < 0:
            return max(1, min(OBSERVER_WINDOW, depth // 2))
        if window == 0:
            raise ValueError("parameter 'lockstep_observer_window': give 1 or more samples "
                             '(or -1 for the default)')
        if self.mode == 'lockstep' and depth < 2 * window:
            raise ValueError(
                f"parameter 'lockstep_observer_window': {window} samples need a "
                f"publisher_depth of at least {2 * window} (got {depth}), or a sample an "
                'observer has not taken yet could be overwritten')
        return window

    def on_observer(self, topic: str, msg: Any) -> None:
        """A lockstep observer answered a sample."""
        self._answered_ns[topic] = max(self._answered_ns[topic], self._answer_stamp(msg))
        if self._draining:
            if self._observers_answered_last():
                self._finish()
            else:
                self._timeout_timer.reset()  # they make progress: wait on
            return
        self._maybe_advance()

    def _observers_answered_last(self) -> bool:
        sim = self.simulation
        return self.scheduler.observers_answered(sim.stamp_ns(sim.index - 1),
                                                 self._answered_ns.values())

    def _maybe_advance(self) -> None:
        """Lockstep: step once the command and every observer have answered sample k."""
        if self.scheduler.lockstep_may_advance(
                self.simulation.stamp_ns(), self._command_stamp_ns, self._answered_ns.values()):
            self._timeout_timer.cancel()
            self._advance()

    def on_lockstep_timeout(self) -> None:
        """No command for the current sample in time: hold the last one (after the last
        sample: the observers did not answer it in time; end the run)."""
        self._timeout_timer.cancel()
        if self.scheduler.lockstep_timed_out():
            if self._draining:
                self._finish()
            else:
                self._advance()

    def run(self, executor: Any, timeout_s: float | None = None) -> bool:
        """Spin ``executor`` until the run is done (or ``timeout_s`` of wall time passes).

        In realtime mode with the deadline scheduler this is the loop that keeps time
        (:meth:`PlantScheduler.next_action` decides each step): each sample goes out at its
        due time; in between the executor is spun only until the reply arrives, and as soon
        as it is in, the model is stepped and sample k+1 computed, then published when due.
        Nothing is taken from the middleware between that step and the publication, so no
        command can answer sample k+1 before it is out. On 2-core machines this structure
        missed under 0.1 % of the deadlines at 800 Hz, an rclpy timer about 1.5 %.
        Returns True when the run finished.
        """
        scheduler = self.scheduler
        scheduler.begin_run(timeout_s)
        answered = self._command_answers_current
        while self.context.ok() and not self.done:
            action, seconds = scheduler.next_action(answered)
            if action is Action.SPIN:
                executor.spin_once(timeout_sec=seconds)
            elif action is Action.PUBLISH:
                self._due_ns = int(seconds * 1e9)
                self.on_realtime_tick()
            elif action is Action.SLEEP:
                time.sleep(seconds)
            elif action is Action.PREPARE:
                self._prepare_next()
            else:
                return False
        return self.done

    def take_realtime_priority(self) -> None:
        """In real time, put all the threads of this process under SCHED_FIFO as the
        ``realtime_priority`` parameter says, or say what is lacking. Called by the node's own
        loop (:func:`spin_plant`), not at construction: a node built inside another program
        (a test) leaves that program's scheduling alone."""
        self.realtime_priority = take_realtime_priority(
            self.get_logger(), int(self.get_parameter('realtime_priority').value),
            self.mode == 'realtime')

    def _command_answers_current(self) -> bool:
        return self._command_stamp_ns == self.simulation.stamp_ns()

    def _prepare_next(self) -> None:
        """Deadline loop: the reply to sample k is in; step and compute sample k+1 now."""
        self.cpu.start()
        self._step()
        self.simulation.sample()
        self.cpu.stop()

    def on_realtime_tick(self) -> None:
        """Step with the latest command; count a miss if it does not answer sample k (a
        sample the deadline loop prepared is only published)."""
        if self.done:
            return
        self.cpu.start()
        if self.scheduler.tick(self._command_answers_current()):
            self._publish_sample()
        else:
            self._advance()
        self.cpu.stop()

    def _step(self) -> None:
        """Step the model with the latest command, counting a clipped one."""
        commanded = self._command_v
        applied = self.simulation.advance(commanded)
        if applied != commanded * self.config.amplifier_gain:
            self.counters['clipped_commands'] += 1

    def _advance(self) -> None:
        self._step()
        self._publish_sample()

    def _publish_sample(self) -> None:
        sim = self.simulation
        if self.scheduler.past_end(sim.index):
            if self.mode == 'lockstep' and not self._observers_answered_last():
                self._draining = True  # the observers' answers to the last samples
                self._timeout_timer.reset()
                return
            self._finish()
            return
        sample = sim.sample()
        stamp = sample.stamp_ns
        self.cpu.next_sample()
        lockstep = self.mode == 'lockstep'
        if self._guard_quiet and self._guard.total:
            self._warn_linear_range(first=True)
        if not lockstep:
            # Realtime: the sample is due now, and its reply is only taken at the next spin,
            # so the measurement goes out first; the other topics cost the controller nothing.
            self._publish_measurement(sample)
        every = self.monitor_every
        if every == 1 or (every and sample.index % every == 0):
            self._publish_clock(self._write_clock(stamp))
            self._publish_output(self._write_output(stamp, sample.true))
            rows = sim.simulator.state_rows(self._truth_rows)
            count = len(self._truth_names)
            self._publish_state(self._write_state(
                stamp, rows[:count], velocity=rows[count:] if self._has_velocity else None))
        self.scheduler.published()
        if sample.index % self._diag_every == 0:
            self._publish_diagnostics(stamp)
        if lockstep:
            self._timeout_timer.reset()
            # The measurement goes last, so that a fast reply never overtakes the other topics.
            self._publish_measurement(sample)

    def _publish_measurement(self, sample: Any) -> None:
        message = self._write_measurement(sample.stamp_ns, sample.measured)
        if self.latency_log_path:
            self._latency_record.published(sample.index, self._due_ns)
        self._publish_measurement_bytes(message)

    def _finish(self) -> None:
        self._draining = False
        self.scheduler.finish()
        if self.mode == 'lockstep':
            self._timeout_timer.cancel()
        elif self._tick_timer is not None:
            self._tick_timer.cancel()
        self._publish_diagnostics(self.simulation.stamp_ns(self.simulation.index - 1))
        latency = ''
        if self.latency_log_path:
            latency = f', {self.write_latency(self.latency_log_path)}'
        guard = ''
        if self._guard.total:
            guard = ', ' + ', '.join(f'{k} {v}' for k, v in self._guard.counts().items())
        start = self.scheduler.first_sample_wall
        self.get_logger().info(
            f'finished: {self.summary()}, {self.cpu.summary()}, first_sample_monotonic_s '
            f'{start if start is not None else float("nan"):.6f}{guard}{latency}')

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

    @property
    def done(self) -> bool:
        """True once the run has ended (``duration_s`` reached)."""
        return self.scheduler.done

    def latency_us(self) -> NDArray[np.float64]:
        """(N, 2) per published sample: [sample -> command latency, lateness of the
        publication after its due time (deadline scheduler only)] [us]; NaN where unknown
        (no command came, or no due time)."""
        return self._latency_record.latency_us(self.counters['samples'])

    def write_latency(self, path: str) -> str:
        """Save :meth:`latency_us` to ``path`` (.npy) and return its summary as text."""
        return self._latency_record.write(path, self.counters['samples'])

    def wall_rate(self) -> tuple[float, float]:
        """(wall time since sample 0 [s], samples per wall second)."""
        return self.scheduler.wall_rate()

    def summary(self) -> str:
        """Counters and wall-clock rate as one line."""
        return self.scheduler.summary()

    def _warn_linear_range(self, first: bool = False) -> None:
        """Log the validity guard's counts: the first time at once, then throttled."""
        guard = self._guard
        text = (f'the linear model left its range: {guard.out_of_linear_range_samples} '
                f'samples with |tip| > {guard.max_tip_m:g} m '
                f'(linear_range_tip_fraction x L), {guard.strain_over_range_samples} with '
                f'|strain| > {guard.max_strain:g} (the gauge range of the beam file)')
        if first:
            self._guard_quiet = False
        if first or guard.total != self._guard_logged:
            # The first call logs (and starts the throttle period), later ones at most 1/s.
            self._log.warning('linear range', text)
        self._guard_logged = guard.total

    def _publish_diagnostics(self, stamp_ns: int) -> None:
        problems = (self.counters['lockstep_timeouts'] + self.counters['deadline_misses']
                    + self.counters['rejected_commands'])
        beyond = self._guard.total
        messages = (['commands missing'] if problems else []) + (
            ['linear range exceeded'] if beyond else [])
        if beyond and not self._guard_quiet:
            self._warn_linear_range()
        level = 1 if messages else 0
        values: dict[str, object] = dict(self.counters)
        values.update(self._guard.counts())
        wall, rate = self.wall_rate()
        values.update({'model': self.model.name, 'mode': self.mode,
                       'beam': self.config.beam.name,
                       'sample_rate_hz': self.config.sample_rate_hz, 'done': self.done,
                       'wall_time_s': f'{wall:.3f}', 'steps_per_second': f'{rate:.1f}',
                       'monitor_decimation': self.monitor_every,
                       'realtime_priority': self.realtime_priority})
        values.update({k: f'{v:.1f}' for k, v in self.cpu.figures().items()})
        self._pub_diag.publish(contracts.diagnostics_message(
            stamp_ns, 'beam_plant', level, '; '.join(messages) or 'ok', values))

    def _publish_modal_parameters(self) -> None:
        modal = self.model.modal_parameters()
        self._pub_modal.publish(contracts.modal_message(
            self.simulation.stamp_ns(), modal.natural_frequency, modal.damping_ratio,
            modal.input_gain))


def spin_plant(node: PlantNode, executor: Any = None) -> None:
    """Run the plant with its own loop (see :meth:`PlantNode.run`) in ``executor`` (shared
    with composed nodes), by default the one its ``executor`` parameter names."""
    if executor is None:
        executor = make_executor(str(node.get_parameter('executor').value), node.context)
    executor.add_node(node)
    node.take_realtime_priority()
    # A full collection of the objects the imports and the node made takes 20-60 ms here,
    # a stall of dozens of samples; frozen, they are never traversed again.
    gc.freeze()
    try:
        if node.run(executor):
            node.wait_for_delivery()
    finally:
        executor.shutdown()


#: The node for composition (beam_bringup.compose; see beam_msgs_py.component).
COMPONENT = Component(PlantNode, 'plant', spin=spin_plant)


def main(args: Sequence[str] | None = None) -> int:
    """Entry point of ``ros2 run beam_plant plant`` and ``python -m beam_plant.plant_node``."""
    return run_node(PlantNode, 'plant', args, spin=spin_plant)


if __name__ == '__main__':
    sys.exit(main())
