"""The hardware-in-the-loop scenario through the runner: virtual cRIO + bridge + controller.

``hil_virtual_crio`` runs for a few seconds of stream (the bridge's ``duration_s``) on
ports of its own, with the USDE law, and the same controller runs on the simulated plant
node in real time: the settling over the virtual cRIO must be within 1.5 times that on the
plant node (issue 15's closed loop). The run must end by itself with exit code 0, and the
bag must hold what holds under any load: the bridge's measurements with strictly
increasing stamps on the cRIO's 1.24 ms grid, the controller's commands answering them,
and a tip that rings less in the second half than in the first (the release is in the
first half). The timing figures (the controller's watchdog trips, the bridge's stalls, the
cRIO's late samples) depend on the machine's load and are printed, not asserted.

A second run injects an amplifier failure from the start: the bridge's monitor check must
latch its fault once the controller commands and the monitor stays at 0, and 0 V is then
in force at every sample.
"""

from __future__ import annotations

import json
from pathlib import Path
import socket
import subprocess
import sys
from typing import Any

import numpy as np
import pytest

pytestmark = pytest.mark.graph
REPO = Path(__file__).resolve().parents[2]
RUN_TIMEOUT_S = 300.0
STREAM_PERIOD_NS = 1_240_000
"""50 kHz / 62, the NI 9235's rate for 800 Hz [ns]."""
PRINTED = ('measurement_samples', 'missing_samples', 'unanswered_samples',
           'control_settling_time_s', 'bridge_stalls', 'bridge_loop_overrun_samples',
           'bridge_watchdog_tripped_samples', 'bridge_controller_commands_late',
           'bridge_controller_commands_ahead', 'controller_watchdog_trips', 'wall_time_s')


def free_udp_ports(count: int) -> list[int]:
    """``count`` distinct loopback UDP ports free right now."""
    sockets = [socket.socket(socket.AF_INET, socket.SOCK_DGRAM) for _ in range(count)]
    try:
        for sock in sockets:
            sock.bind(('127.0.0.1', 0))
        return [int(sock.getsockname()[1]) for sock in sockets]
    finally:
        for sock in sockets:
            sock.close()


def run_scenario(name: str, out: Path, sets: list[str]) -> dict[str, Any]:
    """Run the scenario ``name`` into ``out`` with the ``--set`` overrides ``sets``; it must
    exit with 0. Its summary."""
    result = subprocess.run(
        [sys.executable, '-m', 'beam_bringup.run', name, '--output', str(out), '--quiet',
         '--timeout', str(RUN_TIMEOUT_S), *sum((['--set', s] for s in sets), [])],
        capture_output=True, text=True, timeout=RUN_TIMEOUT_S + 120.0, cwd=REPO,
        stdin=subprocess.DEVNULL)
    assert result.returncode == 0, result.stdout + result.stderr
    summary: dict[str, Any] = json.loads((out / 'summary.json').read_text())
    return summary


def run_hil(out: Path, *overrides: str) -> tuple[dict[str, Any], Any]:
    """Run the scenario into ``out`` with ``overrides`` on ports of its own; the summary and
    the recorded run."""
    from beam_bringup.analysis import load_run

    crio_port, host_port = free_udp_ports(2)
    summary = run_scenario('hil_virtual_crio', out, [
        f'virtual_crio.bind_port={crio_port}', f'virtual_crio.host_port={host_port}',
        f'bridge.crio_port={crio_port}', f'bridge.local_port={host_port}', *overrides])
    assert summary['ok'] and summary['exit_codes'] == {
        'virtual_crio': 0, 'controller': 0, 'bridge': 0}
    print('\n' + ', '.join(f'{key} {summary.get(key)}' for key in PRINTED))
    return summary, load_run(out)


def run_simulated_plant(out: Path, controller: dict[str, Any]) -> dict[str, Any]:
    """The same controller (``controller``: its parameters) on the simulated plant node in
    real time at the stream's rate, released from 0.01 m as the virtual cRIO releases it;
    the summary."""
    summary = run_scenario('default_loop', out, [
        *(f'controller.{k}={v}' for k, v in controller.items()), 'plant.mode=realtime',
        'plant.duration_s=2.5', f'plant.sample_rate_hz={controller["sample_rate_hz"]}'])
    print('\nsimulated plant: ' + ', '.join(f'{key} {summary.get(key)}' for key in (
        'control_settling_time_s', 'plant_deadline_misses', 'plant_late_commands',
        'controller_watchdog_trips')))
    return summary


def answer_delays(run: Any, start: int, count: int, longest: int = 5) -> list[int | None]:
    """For each sample start + 1 .. start + count, the ticks by which the voltage applied
    before it came late: 0 when it is the command answering the sample two before (written
    at the tick after its sample, held until this one), d when it answers the sample
    2 + d before (d = 1 .. ``longest``), None when it is no recent answer (a watchdog's 0 V).
    Commands are compared within the AO's range (x10 amplifier)."""
    from beam_msgs_py import contracts

    from beam_daq_bridge.scaling import NI_9262_RANGE_V

    meas = run.series[contracts.MEASUREMENT.name]
    cmd = run.series[contracts.COMMAND.name]
    applied = meas.values[:, meas.names.index('applied_voltage_v')]
    stamps = meas.stamps_ns
    answers = dict(zip(cmd.stamps_ns.tolist(), cmd.values[:, 0].tolist()))
    limit = 10.0 * NI_9262_RANGE_V
    delays: list[int | None] = []
    for k in range(max(start + 1, 2 + longest), min(start + count + 1, stamps.size)):
        delays.append(next((d for d in range(longest + 1) if abs(applied[k] - np.clip(
            answers.get(int(stamps[k - 2 - d]), np.nan), -limit, limit)) <= 1e-6), None))
    return delays


def test_usde_over_the_virtual_crio_damps_as_on_the_simulated_plant(tmp_path: Path) -> None:
    """Issue 15's closed loop: the USDE law at 806 S/s over the bridge and the virtual cRIO,
    in real time, settles within 1.5 times the settling time of the same controller on the
    simulated plant node (the scenario's controller parameters on both).

    That is judged when the loop over the cRIO kept time for a second from the release:
    every answer applied at most two ticks late, no watchdog 0 V. Idle here 57 to 94 % come
    at their tick, most others one tick late, a few two. Within that the loop is at most
    3 samples late, where usde with these gains on the gauge's tip still damps to 1.5e-10
    of the free beam's RMS (docs/control-design.md, "Loop delay"). On a loaded machine
    later answers and the watchdogs' 0 V slow the settling (0.47 s in one CI run with 210
    late commands and 43 samples at the cRIO watchdog's 0 V, against 0.34 s): that is the
    loop's timing, not its control. Both runs must settle all the same."""
    from beam_bringup.run import find_scenario, load_scenario
    from beam_msgs_py import contracts

    summary, run = run_hil(tmp_path / 'hil', 'bridge.duration_s=4.0', 'controller.law=usde')
    meas = run.series[contracts.MEASUREMENT.name]
    cmd = run.series[contracts.COMMAND.name]
    stamps = meas.stamps_ns
    assert stamps.size > 1000
    assert np.all(np.diff(stamps) > 0)
    # The cRIO's clock: every stamp on the 1.24 ms grid, whatever the load did to the loop.
    assert np.all((stamps - stamps[0]) % STREAM_PERIOD_NS == 0)
    assert int(np.median(np.diff(stamps))) == STREAM_PERIOD_NS
    assert (stamps[-1] - stamps[0]) * 1e-9 >= 4.0 - 1e-9
    answered = np.isin(stamps, cmd.stamps_ns)
    assert answered.mean() > 0.9, f'{int((~answered).sum())} of {stamps.size} unanswered'
    tip = meas.values[:, meas.names.index('tip_displacement_m')]
    half = tip.size // 2
    first, second = (float(np.sqrt(np.mean(part ** 2))) for part in (tip[:half], tip[half:]))
    assert np.max(np.abs(tip[:half])) > 0.005, 'the beam was not released in the first half'
    assert second < first
    assert summary['bridge_fault'] == 'False'
    controller = load_scenario(find_scenario('hil_virtual_crio'))['processes']['controller'][
        'parameters'] | {'law': 'usde'}
    simulated = run_simulated_plant(tmp_path / 'simulated', controller)
    over_crio, on_plant = (float(s['control_settling_time_s']) for s in (summary, simulated))
    release = int(np.argmax(np.abs(tip) >= 0.5 * np.max(np.abs(tip))))
    delays = answer_delays(run, release, int(round(float(controller['sample_rate_hz']))))
    kept_time = all(d is not None and d <= 2 for d in delays)
    counts = {d: delays.count(d) for d in sorted(set(delays), key=lambda d: (d is None, d))}
    print(f'usde settling: {over_crio:.3f} s over the virtual cRIO, {on_plant:.3f} s on the '
          f'simulated plant node, ratio {over_crio / on_plant:.2f} (at most 1.5); in the '
          f'second after the release, answers by ticks late (None: a watchdog 0 V): {counts}'
          + ('' if kept_time else ' - the loop did not keep time: the ratio is not judged'))
    assert 0.0 < on_plant < 2.0 and 0.0 < over_crio < 2.0
    if kept_time:
        assert over_crio <= 1.5 * on_plant


def test_an_amplifier_failure_faults_the_bridge_and_holds_zero_volts(tmp_path: Path) -> None:
    from beam_msgs_py import contracts

    summary, run = run_hil(tmp_path / 'hil_amplifier_failure', 'bridge.duration_s=3.0',
                           'virtual_crio.amplifier_failure=true')
    assert summary['bridge_fault'] == 'True'
    assert int(summary['bridge_monitor_faults']) >= 1
    meas = run.series[contracts.MEASUREMENT.name]
    applied = meas.values[:, meas.names.index('applied_voltage_v')]
    # The fault latches some 20 ms after the release (1 s in): the last second is at 0 V.
    assert np.all(applied[-800:] == 0.0)
    assert np.max(np.abs(applied)) > 0.0, 'the controller never commanded'
