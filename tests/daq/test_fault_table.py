"""The fault table of issue 15 (section 6): the virtual cRIO, the bridge and the controller as
real processes on loopback (normal priority), one run of a few seconds of stream per fault.

- loss 5 %, jitter 2 ms, reordering, duplication: the loop runs, the bridge counts what the
  link did, by reason, and the control stays stable (the tip stays within a tenth of L,
  and its RMS over the last second of the run is below the first second's; its ratio to the
  uncontrolled beam's over the same samples, from the cRIO's model run offline, is printed);
- corrupted datagrams: dropped by reason (bad CRC mostly), no process crashes;
- the controller, then the bridge, killed (SIGKILL): the cRIO drives 0 V within the
  watchdog timeout of the last command it took;
- link loss (every datagram lost, set at runtime) and its return: the bridge reports a stall,
  and the loop runs again without a restart;
- an amplifier failure at runtime: the bridge's monitor faults within 50 ms of the first
  sample that asks volts of it, and the AO goes to 0 V after that (the time to it waits for
  the bridge's process, printed).

Every figure asserted is read on the cRIO's sample clock (sample index x period, stamps of
the measurements, the cRIO's events with their sample indices); wall time only bounds the
waits, and what only wall time gives (the stall report's latency) is printed, not asserted.
The observed times are printed as a table at the end of the module (``-s``, and the log).
"""

from __future__ import annotations

from collections.abc import Callable, Iterator, Mapping
from dataclasses import dataclass
import functools
import logging
import os
from pathlib import Path
import re
import signal
import socket
import subprocess
import sys
import time
from typing import Any, IO

from beam_bringup.run import stop_processes
from beam_msgs_py import contracts
from conftest import spin_until
import numpy as np
import pytest

from beam_daq_bridge.bridge_core import MonitorSettings
from beam_daq_bridge.protocol import DEFAULT_WATCHDOG_TIMEOUT_S
from beam_daq_bridge.scaling import beam_setup

pytestmark = pytest.mark.graph

PERIOD_NS = 1_240_000
"""The cRIO's sample period at 800 Hz asked: 806.45 S/s (NI 9235, n = 62) [ns]."""
WATCHDOG_NS = int(round(DEFAULT_WATCHDOG_TIMEOUT_S * 1e9))
MONITOR_LIMIT_NS = 50_000_000
"""An amplifier failure stops actuation within 50 ms [ns]."""
STALL_PERIODS = 3
"""The bridge reports a stall after 3 sample periods without samples (its default)."""
STOP_GRACE_S = 30.0
"""How long a process may take to end on SIGINT [s]."""
WAIT_S = 180.0
"""Bound of every wait: start-up (imports, discovery, the 1 s null, the release 2 s after
the CONFIG) takes seconds on an idle machine, many times that on a loaded one."""
RUN_S = 3.0
"""Stream after the release in a run with a link fault [s of the cRIO's clock]."""
TIP_BOUND_M = 0.1 * beam_setup().beam.length
"""A stable loop keeps the tip well under the beam's length (0.36 m): within a tenth of it.
Released from 0.01 m; observed peaks 10.2 .. 11.8 mm, and once 19.7 mm with 2 ms of jitter
on a loaded machine (a transient the loop then damped)."""
# The last second's tip RMS over the uncontrolled beam's over the same samples is printed,
# not asserted: < 1e-3 with loss, reordering or duplication on an idle machine, 0.02 .. 0.38
# with 2 ms of jitter, and up to 0.98 with reordering on a machine so loaded that the
# controller answered 391 of 909 samples (the cRIO's watchdog then holds 0 V: no control).
LINK_LOSS_S = 1.5
"""How long the link stays lost [s of wall time]: longer than the bridge's peer_timeout_s
(1 s), so that it also configures the cRIO again when the link returns."""
BRIDGE_DIAGNOSTICS = 'beam_daq_bridge'
CRIO_NODE = '/virtual_crio'
MODULES = {
    'virtual_crio': 'beam_daq_bridge.virtual_crio',
    'bridge': 'beam_daq_bridge.bridge_node',
    'controller': 'beam_control.controller_node',
}
RELEASED = re.compile(r'beam released from \S+ m at sample (\d+)')
TRIPPED = re.compile(r'watchdog tripped: 0 V at sample (\d+)'
                     r'(?: \(last command taken at sample (\d+)\))?')
CLEARED = re.compile(r'watchdog cleared at sample (\d+)')
BENCH_FAULTS = re.compile(r'bench faults from sample (\d+): frozen_sensor \w+, '
                          r'amplifier_failure True')

log = logging.getLogger(__name__)


@dataclass
class Observation:
    """One row of the table of observed times."""

    fault: str
    criterion: str
    observed: str
    limit: str


TABLE: list[Observation] = []


def ms(ns: float) -> str:
    return f'{ns * 1e-6:.2f} ms'


class Graph:
    """The three processes, each logging to a file of its own; :meth:`stop` ends them."""

    def __init__(self, logs: Path, crio_parameters: dict[str, object]) -> None:
        self.logs = logs
        self.procs: dict[str, subprocess.Popen[bytes]] = {}
        self._files: list[IO[bytes]] = []
        self.exit_codes: dict[str, int] = {}
        env = dict(os.environ, PYTHONUNBUFFERED='1')
        # Ports of their own: another run of the graph on this machine may hold the defaults.
        crio_port, host_port = free_ports(2)
        arguments = {
            'virtual_crio': [f'{k}:={_literal(v)}' for k, v in crio_parameters.items()]
            + ['status_log_period_s:=1.0', f'bind_port:={crio_port}', f'host_port:={host_port}'],
            'bridge': ['realtime_priority:=0', f'crio_port:={crio_port}',
                       f'local_port:={host_port}'],
            'controller': ['realtime_priority:=0'],
        }
        for name, module in MODULES.items():
            log_file = open(logs / f'{name}.log', 'wb')  # noqa: SIM115 - closed in stop()
            self._files.append(log_file)
            argv = [sys.executable, '-X', 'faulthandler', '-m', module, '--ros-args']
            for parameter in arguments[name]:
                argv += ['-p', parameter]
            self.procs[name] = subprocess.Popen(argv, stdin=subprocess.DEVNULL, stdout=log_file,
                                                stderr=subprocess.STDOUT, env=env)

    def log(self, name: str) -> str:
        return (self.logs / f'{name}.log').read_text(errors='replace')

    def check_alive(self, *names: str) -> None:
        for name in names or tuple(self.procs):
            proc = self.procs[name]
            assert proc.poll() is None, (
                f'{name} exited with {proc.returncode}:\n{self.log(name)[-3000:]}')

    def kill(self, name: str) -> None:
        """SIGKILL, as a host-side crash."""
        proc = self.procs[name]
        proc.send_signal(signal.SIGKILL)
        proc.wait(timeout=WAIT_S)

    def stop(self) -> dict[str, int]:
        """SIGINT to the processes still running; one that has not ended after
        STOP_GRACE_S gets SIGABRT (its Python traceback goes to its log: -X faulthandler),
        then harder; their exit codes."""
        running = {n: p for n, p in self.procs.items() if p.poll() is None}
        for proc in running.values():
            proc.send_signal(signal.SIGINT)
        deadline = time.monotonic() + STOP_GRACE_S
        for proc in running.values():
            try:
                proc.wait(timeout=max(0.0, deadline - time.monotonic()))
            except subprocess.TimeoutExpired:
                proc.send_signal(signal.SIGABRT)
        self.exit_codes = stop_processes(running, grace_s=5.0)
        for name in self.procs:
            if name not in running:
                self.exit_codes.setdefault(name, int(self.procs[name].returncode))
        for log_file in self._files:
            log_file.close()
        return self.exit_codes

    def crio_events(self, pattern: re.Pattern[str]) -> list[re.Match[str]]:
        return [m for m in (pattern.search(line) for line in self.log('virtual_crio')
                            .splitlines()) if m]


def gaps(indices: list[int], first: int) -> list[tuple[int, int]]:
    """The runs of sample indices missing from the sorted ``indices`` from ``first`` on:
    (first missing, count)."""
    edges = np.diff(np.asarray([first - 1, *indices]))
    starts = np.flatnonzero(edges > 1)
    return [(int([first - 1, *indices][k]) + 1, int(edges[k]) - 1) for k in starts]


def free_ports(count: int) -> list[int]:
    """``count`` distinct UDP ports free on loopback now."""
    probes = [socket.socket(socket.AF_INET, socket.SOCK_DGRAM) for _ in range(count)]
    try:
        for probe in probes:
            probe.bind(('127.0.0.1', 0))
        return [int(probe.getsockname()[1]) for probe in probes]
    finally:
        for probe in probes:
            probe.close()


def _literal(value: object) -> str:
    return str(value).lower() if isinstance(value, bool) else str(value)


class Observer:
    """An in-process node beside the graph: every measurement (stamp, tip, piezo voltage in
    force, the bridge's write time), every command's stamp, the bridge's diagnostics (with
    their write times); sets the virtual cRIO's parameters and calls its services."""

    def __init__(self, context: Any) -> None:
        from beam_msgs_py.serialized_writer import TopicReader
        from rclpy.executors import SingleThreadedExecutor
        from rclpy.node import Node

        self.node = Node('fault_table_observer', context=context)
        self.executor = SingleThreadedExecutor(context=context)
        self.executor.add_node(self.node)
        self._measurement = TopicReader(contracts.MEASUREMENT)
        self._command = TopicReader(contracts.COMMAND)
        self.stamps: list[int] = []
        self.tips: list[float] = []
        self.applied: list[float] = []
        self.written_ns: list[int] = []
        self.command_stamps: set[int] = set()
        self.diagnostics: list[tuple[int, dict[str, str]]] = []
        for topic, callback, raw in ((contracts.MEASUREMENT, self._on_measurement,
                                      self._measurement.raw),
                                     (contracts.COMMAND, self._on_command, self._command.raw)):
            self.node.create_subscription(
                topic.msg_type, topic.name, callback,  # type: ignore[arg-type]  # (msg, info)
                topic.qos_for(0, 'best_effort'), raw=raw)
        diagnostics = contracts.PLANT_DIAGNOSTICS
        self.node.create_subscription(
            diagnostics.msg_type, diagnostics.name,
            self._on_diagnostics,  # type: ignore[arg-type]  # (msg, info)
            diagnostics.qos_for(0, 'reliable'))

    def _on_measurement(self, msg: Any, info: Any) -> None:
        stamp_ns, values = self._measurement.decode(msg)
        self.stamps.append(stamp_ns)
        self.tips.append(float(values[0]))
        self.applied.append(float(values[2]))
        self.written_ns.append(int(info['source_timestamp']))

    def _on_command(self, msg: Any, info: Any) -> None:
        del info
        stamp_ns, _ = self._command.decode(msg)
        self.command_stamps.add(stamp_ns)

    def _on_diagnostics(self, msg: Any, info: Any) -> None:
        for status in msg.status:
            if status.name == BRIDGE_DIAGNOSTICS:
                self.diagnostics.append((int(info['source_timestamp']),
                                         {kv.key: kv.value for kv in status.values}))

    # -- waiting -------------------------------------------------------------------------
    def until(self, graph: Graph, condition: Callable[[], bool], what: str,
              alive: tuple[str, ...] = ()) -> None:
        deadline = time.monotonic() + WAIT_S
        while not condition():
            assert time.monotonic() < deadline, f'timed out waiting for {what}'
            graph.check_alive(*alive)
            self.executor.spin_once(timeout_sec=0.02)

    def answered_after(self, stamp_ns: int) -> int:
        """Commands answering measurements stamped after ``stamp_ns``."""
        return sum(1 for s in self.command_stamps if s > stamp_ns)

    def newest_stamp(self) -> int:
        return self.stamps[-1] if self.stamps else -1

    def counters(self) -> dict[str, str]:
        return self.diagnostics[-1][1] if self.diagnostics else {}

    # -- the virtual cRIO's parameters and services ----------------------------------------
    def set_crio(self, **values: object) -> None:
        from rclpy.parameter import Parameter
        from rclpy.parameter_client import AsyncParameterClient

        client = AsyncParameterClient(self.node, CRIO_NODE)
        assert client.wait_for_services(timeout_sec=WAIT_S)
        future = client.set_parameters([Parameter(k, value=v) for k, v in values.items()])
        assert spin_until(self.executor, future.done, WAIT_S)
        results = future.result().results  # type: ignore[union-attr]
        assert all(r.successful for r in results), results

    def call_crio(self, service: str) -> None:
        from std_srvs.srv import Trigger

        client = self.node.create_client(Trigger, f'{CRIO_NODE}/{service}')
        assert client.wait_for_service(timeout_sec=WAIT_S)
        future = client.call_async(Trigger.Request())
        assert spin_until(self.executor, future.done, WAIT_S)
        assert future.result().success  # type: ignore[union-attr]
        self.node.destroy_client(client)

    def close(self) -> None:
        self.executor.shutdown()
        self.node.destroy_node()


@pytest.fixture(scope='module', autouse=True)
def table_of_observed_times(pytestconfig: pytest.Config) -> Iterator[None]:
    """Print (past pytest's capture, as ``capsys.disabled()`` does) and log the table of
    observed times once the module's tests have run."""
    yield
    if not TABLE:
        return
    rows = [('fault', 'criterion', 'observed', 'limit')] + [
        (o.fault, o.criterion, o.observed, o.limit) for o in TABLE]
    widths = [max(len(row[i]) for row in rows) for i in range(4)]
    lines = [' | '.join(cell.ljust(w) for cell, w in zip(row, widths)) for row in rows]
    lines.insert(1, '-+-'.join('-' * w for w in widths))
    text = '\nfault table (sample-clock figures asserted; wall-clock ones only printed)\n' \
        + '\n'.join(lines)
    capture = pytestconfig.pluginmanager.getplugin('capturemanager')
    with capture.global_and_fixture_disabled():
        print(text)
    log.info(text)


@pytest.fixture
def run(ros_context: Any, tmp_path: Path) -> Iterator[Callable[..., tuple[Graph, Observer]]]:
    """Start the graph with the virtual cRIO's ``parameters``; always stopped at the end."""
    made: list[tuple[Graph, Observer]] = []

    def start(**parameters: object) -> tuple[Graph, Observer]:
        observer = Observer(ros_context)
        graph = Graph(tmp_path, parameters)
        made.append((graph, observer))
        return graph, observer

    try:
        yield start
    finally:
        for graph, observer in made:
            if not graph.exit_codes:
                graph.stop()
            observer.close()


def released_index(graph: Graph, observer: Observer) -> int:
    """Wait for the beam's release (the cRIO's event) and return its sample."""
    found: list[int] = []

    def released() -> bool:
        if not found:
            found.extend(int(m.group(1)) for m in graph.crio_events(RELEASED))
        return bool(found)
    observer.until(graph, released, 'the release of the beam')
    return found[0]


def loop_running(graph: Graph, observer: Observer, after_ns: int, answers: int = 50) -> None:
    """Until ``answers`` commands answer measurements stamped after ``after_ns``."""
    observer.until(graph, lambda: observer.answered_after(after_ns) >= answers,
                   f'{answers} commands after {after_ns} ns', alive=tuple(MODULES))


@functools.cache
def open_loop_tips(samples: int) -> np.ndarray:
    """The tip the bridge would report [m] for the first ``samples`` of the released beam
    with no control (the cRIO's model at its defaults, the AO at 0 V), from the release."""
    from beam_daq_bridge.crio_engine import CrioEngine, CrioSettings
    from beam_daq_bridge.protocol import Config, ConfigValues, decode, encode, SamplePacket
    from beam_daq_bridge.scaling import QuarterBridge, tip_from_bridge_ratio

    engine = CrioEngine(CrioSettings())
    engine.receive(encode(Config(0, 0, ConfigValues(800.0, -10.0, 10.0,
                                                    DEFAULT_WATCHDOG_TIMEOUT_S, 1))))
    ratios = [r.bridge_ratio_v_per_v for d in engine.batch(samples)
              if isinstance(m := decode(d), SamplePacket) for r in m.samples]
    bridge, setup = QuarterBridge(), beam_setup()
    return np.asarray([tip_from_bridge_ratio(r, bridge, setup) for r in ratios])


@dataclass
class TipFigures:
    """The released beam's tip as the bridge measured it [m]: peak, RMS over the last second
    of the run and what the uncontrolled beam has over the same samples."""

    peak_m: float
    first_rms_m: float
    last_rms_m: float
    open_loop_rms_m: float
    measurements: int
    answered: int
    span_samples: int


def tip_figures(observer: Observer, release_ns: int) -> TipFigures:
    stamps = np.asarray(observer.stamps, dtype=np.int64)
    tips = np.asarray(observer.tips)
    released = stamps >= release_ns
    stamps, tips = stamps[released], tips[released]
    offsets = (stamps - release_ns) // PERIOD_NS
    first = stamps < release_ns + 1_000_000_000
    last = stamps > stamps[-1] - 1_000_000_000
    reference = open_loop_tips(int(offsets[-1]) + 1)[offsets[last]]
    answered = sum(1 for s in stamps.tolist() if s in observer.command_stamps)
    return TipFigures(float(np.max(np.abs(tips))), float(np.sqrt(np.mean(tips[first] ** 2))),
                      float(np.sqrt(np.mean(tips[last] ** 2))),
                      float(np.sqrt(np.mean(reference ** 2))), int(stamps.size), answered,
                      int(offsets[-1] - offsets[0]) + 1)


def stop_all_cleanly(graph: Graph) -> None:
    codes = graph.stop()
    for name, code in codes.items():
        assert code == 0, f'{name} exited {code}:\n{graph.log(name)[-3000:]}'


# -- link faults: the loop stays stable, the drops are counted -----------------------------
LINK_FAULTS = {
    'loss 5 %': ({'loss_probability': 0.05}, ('sequence_gaps',)),
    'jitter 2 ms': ({'jitter_s': 0.002}, ('dropped_out_of_order', 'dropped_too_old')),
    'reordering 5 %': ({'reorder_probability': 0.05}, ('dropped_out_of_order',)),
    'duplication 5 %': ({'duplicate_probability': 0.05}, ('dropped_duplicate',)),
}
DROP_KEYS = ('sequence_gaps', 'dropped_duplicate', 'dropped_out_of_order', 'dropped_too_old',
             'dropped_bad_crc', 'crio_dropped')


def stable_run(run: Callable[..., tuple[Graph, Observer]], parameters: Mapping[str, object]
               ) -> tuple[Graph, Observer, TipFigures]:
    """A run with ``parameters`` on the virtual cRIO until RUN_S after the release."""
    # The beam rests until the observer sees the loop run, then is released (~/release), so
    # that the observer has the released beam's first samples too.
    graph, observer = run(tip_release_delay_s=3600.0, **parameters)
    loop_running(graph, observer, 0)
    observer.call_crio('release')
    release = released_index(graph, observer) * PERIOD_NS
    end_ns = release + int(RUN_S * 1e9)
    observer.until(graph, lambda: observer.newest_stamp() >= end_ns, 'the end of the run',
                   alive=tuple(MODULES))
    # One more report of the bridge's counters, written after the end of the run.
    reports = len(observer.diagnostics)
    observer.until(graph, lambda: len(observer.diagnostics) > reports, 'a diagnostics report')
    figures = tip_figures(observer, release)
    stop_all_cleanly(graph)
    return graph, observer, figures


@pytest.mark.parametrize('fault', [
    pytest.param('loss 5 %'),
    pytest.param('jitter 2 ms', marks=pytest.mark.slow),
    pytest.param('reordering 5 %', marks=pytest.mark.slow),
    pytest.param('duplication 5 %', marks=pytest.mark.slow),
])
def test_a_faulty_link_is_counted_and_control_stays_stable(
        run: Callable[..., tuple[Graph, Observer]], fault: str) -> None:
    parameters, reasons = LINK_FAULTS[fault]
    _, observer, figures = stable_run(run, parameters)
    counters = observer.counters()
    drops = {key: int(counters.get(key, 0)) for key in DROP_KEYS}
    print(f'{fault}: tip peak {figures.peak_m * 1e3:.3f} mm; RMS over the first second '
          f'{figures.first_rms_m * 1e3:.3f} mm, over the last '
          f'{figures.last_rms_m * 1e3:.4f} mm, uncontrolled '
          f'{figures.open_loop_rms_m * 1e3:.3f} mm; '
          f'{figures.measurements} measurements of {figures.span_samples} samples, '
          f'{figures.answered} answered; counted {drops}')
    assert sum(drops[key] for key in reasons) > 0, (fault, drops)
    assert figures.peak_m < TIP_BOUND_M
    assert figures.last_rms_m < figures.first_rms_m     # bounded and decaying: stable
    TABLE.append(Observation(fault, 'tip RMS last s / first s (/ uncontrolled)',
                             f'{figures.last_rms_m / figures.first_rms_m:.4f} '
                             f'({figures.last_rms_m / figures.open_loop_rms_m:.4f})',
                             '< 1 (printed)'))
    TABLE.append(Observation(fault, 'counted by the bridge',
                             ', '.join(f'{k} {drops[k]}' for k in reasons), '> 0'))


def test_corrupted_datagrams_are_rejected_without_a_crash(
        run: Callable[..., tuple[Graph, Observer]]) -> None:
    _, observer, figures = stable_run(run, {'corrupt_probability': 0.05})
    counters = observer.counters()
    header = ('dropped_bad_crc', 'dropped_bad_magic', 'dropped_bad_version',
              'dropped_length_mismatch', 'dropped_unknown_type', 'crio_dropped')
    drops = {key: int(counters.get(key, 0)) for key in header}
    print(f'corrupted 5 %: counted {drops}; {figures.measurements} measurements, '
          f'{figures.answered} answered; every process exited 0 on SIGINT')
    assert drops['dropped_bad_crc'] > 0 and drops['crio_dropped'] > 0, drops
    TABLE.append(Observation('corrupted 5 %', 'rejected (bridge; cRIO)',
                             f"bad_crc {drops['dropped_bad_crc']}, all "
                             f"{sum(v for k, v in drops.items() if k != 'crio_dropped')}; "
                             f"cRIO {drops['crio_dropped']}", '> 0, exit 0'))


# -- a host-side kill: the cRIO's watchdog drives 0 V ---------------------------------------
@pytest.mark.parametrize('victim', ['controller', pytest.param('bridge', marks=pytest.mark.slow)])
def test_a_killed_host_process_leaves_the_crio_at_zero_volts(
        run: Callable[..., tuple[Graph, Observer]], victim: str) -> None:
    graph, observer = run()
    release = released_index(graph, observer) * PERIOD_NS
    loop_running(graph, observer, release, answers=200)
    graph.kill(victim)
    killed_at = observer.newest_stamp()
    killed_wall = time.monotonic()
    # The trip is logged by the cRIO (its events every 0.1 s); a clear after it would mean
    # that commands still came.
    survivors = tuple(n for n in MODULES if n != victim)

    def tripped_after_kill() -> bool:
        # Tripped now: the last trip is not cleared. It may come before killed_at, when a
        # loaded machine stalled the victim for longer than the watchdog just before the kill
        # (no command came after it, so the figures below hold for it as well).
        trips = graph.crio_events(TRIPPED)
        clears = [int(m.group(1)) for m in graph.crio_events(CLEARED)]
        return bool(trips) and trips[-1].group(2) is not None and (
            not clears or max(clears) < int(trips[-1].group(1))) and (
            int(trips[-1].group(1)) * PERIOD_NS >= killed_at - WATCHDOG_NS
            or time.monotonic() - killed_wall > 1.0)
    observer.until(graph, tripped_after_kill, 'the watchdog trip', alive=survivors)
    time.sleep(0.5)
    trip = graph.crio_events(TRIPPED)[-1]
    zero, last = int(trip.group(1)), int(trip.group(2))
    clears = [int(m.group(1)) for m in graph.crio_events(CLEARED)]
    assert not clears or max(clears) < zero, (clears, zero)
    if victim == 'controller':
        # The bridge still publishes what the cRIO sends: the 0 V written at the trip's tick
        # is held from there on, the voltage of every sample after it.
        observer.until(graph, lambda: observer.newest_stamp() > (zero + 20) * PERIOD_NS,
                       'samples after the trip', alive=survivors)
        after = [v for s, v in zip(observer.stamps, observer.applied) if s > zero * PERIOD_NS]
        assert after and all(v == 0.0 for v in after)
    held_ns = (zero - 1 - last) * PERIOD_NS     # the last sample driven by the last command
    zero_ns = (zero - last) * PERIOD_NS         # the first at 0 V
    print(f'{victim} killed: last command taken at sample {last}, 0 V from sample {zero}: '
          f'held {ms(held_ns)}, 0 V {ms(zero_ns)} after it (watchdog {ms(WATCHDOG_NS)})')
    assert held_ns <= WATCHDOG_NS < zero_ns
    codes = graph.stop()
    assert all(codes[n] == 0 for n in survivors), codes
    TABLE.append(Observation(f'{victim} killed', 'last command -> cRIO AO at 0 V',
                             f'{ms(zero_ns)} (held {ms(held_ns)})',
                             f'{ms(WATCHDOG_NS)} + 1 sample'))


# -- link loss and its return ---------------------------------------------------------------
def test_link_loss_is_reported_and_the_loop_recovers(
        run: Callable[..., tuple[Graph, Observer]]) -> None:
    graph, observer = run()
    release = released_index(graph, observer) * PERIOD_NS
    loop_running(graph, observer, release, answers=200)
    # A loaded machine may stall the loop before the loss: the report is the first one
    # written after the loss was asked for (the middleware's stamps: the system clock).
    asked_ns = time.time_ns()
    observer.set_crio(loss_probability=1.0)

    def stalled() -> bool:
        return any(t > asked_ns and v.get('stalled') == 'True' for t, v in observer.diagnostics)
    observer.until(graph, stalled, 'the stall report', alive=tuple(MODULES))
    report_ns = next(t for t, v in observer.diagnostics
                     if t > asked_ns and v.get('stalled') == 'True')
    # The latency is printed only; on a loaded machine (one CI run) no measurement the
    # observer holds was written before the report, and there is then none to print.
    before = [(s, w) for s, w in zip(observer.stamps, observer.written_ns) if w <= report_ns]
    last_stamp, last_written = before[-1] if before else (-1, report_ns)
    latency_ns = report_ns - last_written
    time.sleep(LINK_LOSS_S)
    observer.set_crio(loss_probability=0.0)
    back = observer.newest_stamp()
    loop_running(graph, observer, back, answers=200)
    observer.until(graph, lambda: any(v.get('stalled') == 'False' for t, v
                                      in observer.diagnostics if t > report_ns),
                   'the stall cleared', alive=tuple(MODULES))
    cleared = [v for t, v in observer.diagnostics if t > report_ns]
    print(f'link loss ({len(before)} of {len(observer.stamps)} samples seen written before '
          f'the report): last sample before it stamped {last_stamp} ns, written '
          f'{ms(latency_ns)} of wall time before the stall report '
          f'({STALL_PERIODS} periods = {ms(STALL_PERIODS * PERIOD_NS)}); link back: '
          f'{observer.answered_after(back)} commands answered samples stamped after '
          f'{back} ns; link_state {cleared[-1].get("link_state")}, peer_lost '
          f'{cleared[-1].get("peer_lost")}')
    assert latency_ns >= 0
    stop_all_cleanly(graph)
    TABLE.append(Observation('link loss', 'last sample -> stall report (wall, printed only)',
                             ms(latency_ns), f'{STALL_PERIODS} periods = '
                             f'{ms(STALL_PERIODS * PERIOD_NS)}'))
    TABLE.append(Observation('link back', 'loop runs again without a restart',
                             f'{observer.answered_after(back)} commands', '> 0'))


# -- amplifier failure -----------------------------------------------------------------------
def test_an_amplifier_failure_stops_actuation(
        run: Callable[..., tuple[Graph, Observer]]) -> None:
    # A dead amplifier shows only when actuation is asked of it: with the beam at rest the
    # command is near 0 V, within the monitor's 2 V tolerance. So the failure is set with the
    # beam at rest, then the beam is released (a pluck): the controller asks for volts from
    # that sample on.
    graph, observer = run(tip_release_delay_s=3600.0)
    loop_running(graph, observer, 0, answers=50)
    observer.set_crio(amplifier_failure=True)
    observer.until(graph, lambda: bool(graph.crio_events(BENCH_FAULTS)), 'the failure',
                   alive=tuple(MODULES))
    failed = int(graph.crio_events(BENCH_FAULTS)[0].group(1))
    observer.call_crio('release')
    observer.until(graph, lambda: bool(graph.crio_events(RELEASED)), 'the pluck',
                   alive=tuple(MODULES))
    failure = int(graph.crio_events(RELEASED)[0].group(1))
    assert failure >= failed
    observer.until(graph, lambda: any(v.get('fault') == 'True' for _, v in observer.diagnostics),
                   "the bridge's monitor fault", alive=tuple(MODULES))
    latched = int(next(v['fault_stamp_ns'] for _, v in observer.diagnostics
                       if v.get('fault') == 'True')) // PERIOD_NS
    end_ns = max(failure * PERIOD_NS + 4 * MONITOR_LIMIT_NS, (latched + 40) * PERIOD_NS)
    observer.until(graph, lambda: observer.newest_stamp() >= end_ns, 'samples after the fault',
                   alive=tuple(MODULES))
    after = sorted((s // PERIOD_NS, v) for s, v in zip(observer.stamps, observer.applied)
                   if s >= failure * PERIOD_NS)
    indices = [i for i, _ in after]
    assert indices, f'no sample seen from the pluck at {failure}'
    driven = [i for i, v in after if v != 0.0]
    zero = next((i for i, v in after if driven and i > driven[-1] and v == 0.0),
                driven[-1] + 1 if driven else failure)
    # The failure shows from the first sample asking more volts of the amplifier than the
    # monitor's tolerance (its reading stays 0 V): |v| > abs + rel |v|. The controller's
    # answer to the pluck comes a loop's delay after it.
    monitor = MonitorSettings()
    threshold_v = monitor.abs_tolerance_v / (1.0 - monitor.rel_tolerance)
    shows = next((i for i, v in after if abs(v) > threshold_v), None)
    assert driven and shows is not None, (
        f'no volts were asked of the failed amplifier: {len(after)} samples from the pluck '
        f'at {failure}, largest {max((abs(v) for _, v in after), default=0.0):.3g} V; the '
        f'failure set at sample {failed}; bridge log:\n{graph.log("bridge")[-3000:]}')
    # The monitor latches once persistence_s of consecutive samples asked volts the monitor
    # did not see. While the loop keeps time that is the persistence after `shows`:
    # asserted. On a loaded machine the bridge's answers come late, the cRIO's watchdog puts
    # 0 V between the driven samples, and each one starts the count again (measured: 397 ms
    # beside two busy loops, with the AO at 0 V from the watchdog 90 ms after `shows`). The
    # time to the AO at 0 V also waits for the bridge's process: printed.
    # A loaded machine also loses samples: the bridge drops a datagram it reads over
    # max_datagram_age_s late (counted 'too_old', then a sequence gap), and a missing sample
    # may hide a 0 V one or the first to ask volts. So the latch is judged only on a complete
    # record from the pluck to it.
    missing = gaps([i for i in indices if i <= latched], failure)
    steady = not missing and all(abs(v) > threshold_v for i, v in after
                                 if shows <= i < latched)
    detected_ns = (latched - shows) * PERIOD_NS
    observed_ns = (zero - shows) * PERIOD_NS
    counters = {k: v for k, v in observer.counters().items()
                if k in ('lost_samples', 'dropped_too_old', 'loop_overrun_samples')}
    at_failure = max(abs(v) for i, v in after if i < shows + 17)
    print(f'amplifier failure from sample {failed}, beam plucked at sample {failure}, volts '
          f'beyond the monitor tolerance asked from sample {shows} (up to {at_failure:.1f} V '
          f'over the next 20 ms): the monitor latched at sample {latched}, '
          f'{ms(detected_ns)} after it; AO at 0 V from sample {zero}, {ms(observed_ns)} after '
          f'it ({ms((zero - failure) * PERIOD_NS)} after the pluck); '
          + ('volts asked of it on every sample until the fault' if steady else
             'not judged: the loop did not keep time (0 V samples between, or samples '
             f"missing: {missing[:8]}, the bridge's counters {counters})"))
    assert detected_ns > 0 and after[-1][1] == 0.0 and zero <= after[-1][0]
    if steady:
        assert detected_ns <= MONITOR_LIMIT_NS
    stop_all_cleanly(graph)
    TABLE.append(Observation('amplifier failure', 'first sample asking volts of it -> '
                             'monitor fault', ms(detected_ns) + ('' if steady else
                                                                 ' (late loop: not judged)'),
                             ms(MONITOR_LIMIT_NS)))
    TABLE.append(Observation('amplifier failure', '... -> AO 0 V (with the host, printed)',
                             ms(observed_ns), '-'))
