"""Multi-process graph: the plant and a loop-closing controller as separate processes."""

from __future__ import annotations

import json
import os
from pathlib import Path
import signal
import subprocess
import sys

from beam_bringup.analysis import load_run, summarise_run
from beam_msgs_py import contracts
from conftest import spin_until
import numpy as np
import pytest
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node

pytestmark = pytest.mark.graph
REPO = Path(__file__).resolve().parents[2]


def start(module: str, *ros_args: str) -> subprocess.Popen[bytes]:
    """``python -m module --ros-args ...`` with output captured."""
    return subprocess.Popen(
        [sys.executable, '-m', module, '--ros-args', *ros_args],
        stdout=subprocess.PIPE, stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL,
        env=dict(os.environ, PYTHONUNBUFFERED='1'))


class Watcher(Node):
    """Collects measurement and command stamps from the other processes."""

    def __init__(self, **kwargs: object) -> None:
        super().__init__('graph_watcher', **kwargs)
        self.samples: list[int] = []
        self.commands: list[int] = []
        self.create_subscription(
            contracts.MEASUREMENT.msg_type, contracts.MEASUREMENT.name,
            lambda m: self.samples.append(contracts.MEASUREMENT.decode(m)[0]),
            contracts.MEASUREMENT.qos)
        self.create_subscription(
            contracts.COMMAND.msg_type, contracts.COMMAND.name,
            lambda m: self.commands.append(contracts.COMMAND.decode(m)[0]),
            contracts.COMMAND.qos)


def test_plant_and_controller_processes_exit_cleanly_on_sigint(ros_context: object) -> None:
    watcher = Watcher(context=ros_context)
    executor = SingleThreadedExecutor(context=ros_context)
    executor.add_node(watcher)
    controller = start('beam_bringup.null_controller_node', '-p', 'voltage_v:=5.0')
    plant = start('beam_plant.plant_node', '-p', 'model:=fd', '-p', 'nodes:=10', '-p',
                  'mode:=lockstep', '-r', '__node:=beam_plant_under_test')
    try:
        ok = spin_until(executor, lambda: len(watcher.samples) >= 400
                        and len(watcher.commands) >= 300, timeout_s=60.0)
        assert ok, f'only {len(watcher.samples)} samples, {len(watcher.commands)} commands seen'
        for proc in (plant, controller):
            assert proc.poll() is None, proc.stdout.read().decode()  # type: ignore[union-attr]
        # The -r remap renamed the plant node.
        assert 'beam_plant_under_test' in watcher.get_node_names()
        for proc in (plant, controller):
            proc.send_signal(signal.SIGINT)
        codes = [proc.wait(timeout=20.0) for proc in (plant, controller)]
        assert codes == [0, 0], [p.stdout.read().decode() for p in (plant, controller)]
    finally:
        for proc in (plant, controller):
            if proc.poll() is None:
                proc.kill()
                proc.wait()
        executor.shutdown()
        watcher.destroy_node()
    samples = np.array(watcher.samples)
    steps = np.diff(samples)
    # Samples follow t_k = k / 800 s without a gap, and commands answer them: every sample
    # from the first command the watcher saw on (its command subscription may be matched
    # a little after its measurement one, and a lockstep plant does not wait for it).
    assert np.all(steps == contracts.sample_stamp_ns(1, 800.0))
    commands = np.array(watcher.commands)
    assert commands.size >= 300, f'{commands.size} commands seen'
    watched = samples[(samples >= commands.min()) & (samples < samples[-2])]
    answered = np.isin(watched, commands)
    assert answered.mean() > 0.99, f'{answered.sum()} of {watched.size} samples answered'


def test_runner_records_and_summarises_the_demo(tmp_path: Path) -> None:
    out = tmp_path / 'demo-bag'
    result = subprocess.run(
        # A lockstep timeout is a wall-clock fact: 10 s instead of 0.5 s keeps "every sample
        # answered in lockstep" true on a loaded machine, where a process may stall 0.5 s.
        [sys.executable, '-m', 'beam_bringup.run', 'plant_demo', '--set', 'plant.duration_s=2.0',
         '--set', 'plant.lockstep_timeout_s=10.0', '--output', str(out), '--quiet'],
        capture_output=True, text=True, timeout=240, cwd=REPO, stdin=subprocess.DEVNULL)
    assert result.returncode == 0, result.stdout + result.stderr
    summary = json.loads((out / 'summary.json').read_text())
    assert summary['exit_codes'] == {'plant': 0, 'controller': 0}
    assert summary['measurement_samples'] == 1601
    assert summary['missing_samples'] == 0
    assert summary['unanswered_samples'] == 0
    assert summary['plant_lockstep_timeouts'] == '0'
    assert (out / 'metadata.yaml').is_file()
    assert (out / 'run.png').stat().st_size > 10_000
    # The bag reads back with rosbags and the free vibration rings near omega_1.
    again = summarise_run(load_run(out))
    assert again['measurement_samples'] == 1601
    assert abs(again['dominant_frequency_rad_s'] / again['model_omega1_rad_s'] - 1) < 0.02


def test_ch3_estimation_scenario_estimates_online(tmp_path: Path) -> None:
    out = tmp_path / 'ch3'
    result = subprocess.run(
        [sys.executable, '-m', 'beam_bringup.run', 'ch3_estimation', '--set',
         'plant.duration_s=1.5', '--output', str(out), '--quiet'],
        capture_output=True, text=True, timeout=300, cwd=REPO, stdin=subprocess.DEVNULL)
    assert result.returncode == 0, result.stdout + result.stderr
    summary = json.loads((out / 'summary.json').read_text())
    assert set(summary['exit_codes'].values()) == {0}
    assert summary['unanswered_samples'] == 0
    run = load_run(out)
    samples = run.series[contracts.MEASUREMENT.name].stamps_ns
    for topic in (contracts.ONE_MODE_PARAMETERS, contracts.DIFFERENTIATOR_STATES):
        assert np.array_equal(run.series[topic.name].stamps_ns, samples), topic.name
    assert abs(summary['one_mode_theta2_rel_error']) < 0.01
    assert (out / 'estimates.png').is_file()


@pytest.mark.slow
def test_table41_scenario_through_the_graph(tmp_path: Path) -> None:
    """The Table 4.1 run through ROS (plant, excitation and the three laws as processes):
    the adaptive law meets the acceptance bounds at 2 kHz."""
    out = tmp_path / 't41'
    result = subprocess.run(
        [sys.executable, '-m', 'beam_bringup.run', 'table41_estimation', '--output', str(out),
         '--quiet'], capture_output=True, text=True, timeout=1200, cwd=REPO,
        stdin=subprocess.DEVNULL)
    assert result.returncode == 0, result.stdout + result.stderr
    summary = json.loads((out / 'summary.json').read_text())
    for mode in (1, 2):
        assert abs(summary[f'adaptive_omega{mode}_rel_error']) < 5e-4
        assert abs(summary[f'adaptive_zeta{mode}_rel_error']) < 5e-3
    diag = [d for d in load_run(out).diagnostics if 'multi_mode' in d['_name']][-1]
    assert diag['bridged_samples'] == '0' and diag['restarts'] == '0'
