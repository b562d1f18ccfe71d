"""Nodes start from the colcon install tree and from `python -m`, honouring --ros-args."""

from __future__ import annotations

from pathlib import Path
import subprocess
import sys
import time

import pytest
import yaml

pytestmark = pytest.mark.graph

# A run that ends by itself: no controller, so every sample times out quickly.
SHORT_RUN = ['-p', 'model:=thesis_one_mode', '-p', 'startup_wait_s:=0.0', '-p',
             'lockstep_timeout_s:=0.001', '-p', 'duration_s:=0.01']


def run(cmd: list[str], env: dict[str, str] | None = None) -> subprocess.CompletedProcess[str]:
    return subprocess.run(cmd, capture_output=True, text=True, timeout=120, env=env,
                          stdin=subprocess.DEVNULL)


def test_plant_from_install_tree_with_params_file_and_remap(colcon_workspace: object,
                                                            tmp_path: Path) -> None:
    exe = colcon_workspace.executable('beam_plant', 'plant')  # type: ignore[attr-defined]
    params = tmp_path / 'plant.yaml'
    params.write_text(yaml.safe_dump({'/**': {'ros__parameters': {
        'model': 'fd', 'nodes': 6, 'sample_rate_hz': 1000.0}}}))
    result = run([str(exe), '--ros-args', '--params-file', str(params), '-p',
                  'startup_wait_s:=0.0', '-p', 'lockstep_timeout_s:=0.001', '-p',
                  'duration_s:=0.005', '-r', '__node:=installed_plant'],
                 env=colcon_workspace.environment())  # type: ignore[attr-defined]
    print(result.stdout + result.stderr)
    assert result.returncode == 0
    assert '[installed_plant]' in result.stderr
    assert 'fd-6' in result.stderr and 'at 1000 Hz' in result.stderr
    assert 'samples 6,' in result.stderr  # t = 0 .. 5 ms at 1 kHz


def test_plant_with_python_m(tmp_path: Path) -> None:
    result = run([sys.executable, '-m', 'beam_plant.plant_node', '--ros-args', *SHORT_RUN])
    print(result.stderr)
    assert result.returncode == 0
    assert 'samples 9,' in result.stderr  # t = 0 .. 10 ms at 800 Hz


@pytest.mark.parametrize('args, fragment', [
    (['-p', 'nodes:=2', '-p', 'model:=fd'], 'nodes'),
    (['-p', 'model:=no_such_preset'], "'model'"),
    (['-p', 'sample_rate_hz:=-800.0'], 'sample_rate_hz'),
    (['-p', 'submerged_length_m:=0.5'], 'submerged_length_m'),
])
def test_plant_refuses_bad_parameters_with_a_message(args: list[str], fragment: str) -> None:
    result = run([sys.executable, '-m', 'beam_plant.plant_node', '--ros-args', *args])
    print(result.stderr.strip().splitlines()[-1])
    assert result.returncode == 2
    assert 'invalid configuration' in result.stderr and fragment in result.stderr


def _graph_node_names() -> set[str]:
    """Names of the nodes on this test's ROS domain, seen from a short-lived probe."""
    import rclpy
    context = rclpy.Context()
    rclpy.init(context=context)
    try:
        probe = rclpy.create_node('installed_nodes_probe', context=context)
        time.sleep(0.3)
        names = {f'{ns.rstrip("/")}/{n}' for n, ns in probe.get_node_names_and_namespaces()}
        probe.destroy_node()
        return names
    finally:
        rclpy.try_shutdown(context=context)


def _wait_until_on_graph(proc: subprocess.Popen, known: set[str],
                         timeout_s: float = 60.0) -> set[str]:
    """The names of the nodes not in ``known`` once one is on the graph (the process has
    imported, built its node and started spinning); empty if the process exits or
    ``timeout_s`` passes.
    Waiting for the graph instead of a fixed time keeps a loaded machine from sending
    SIGINT while the interpreter is still importing."""
    import rclpy
    context = rclpy.Context()
    rclpy.init(context=context)
    try:
        probe = rclpy.create_node('installed_nodes_probe', context=context)
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline and proc.poll() is None:
            names = {f'{ns.rstrip("/")}/{n}' for n, ns in probe.get_node_names_and_namespaces()}
            new = names - known - {'/installed_nodes_probe'}
            if new:
                probe.destroy_node()
                return new
            time.sleep(0.1)
        probe.destroy_node()
        return set()
    finally:
        rclpy.try_shutdown(context=context)


def test_other_nodes_start_from_install_and_stop_on_sigint(colcon_workspace: object,
                                                        tmp_path: Path) -> None:
    env = colcon_workspace.environment()  # type: ignore[attr-defined]
    executables = (('beam_bringup', 'null_controller'), ('beam_bringup', 'record'),
                   ('beam_estimation', 'differentiator'),
                   ('beam_estimation', 'one_mode_estimator'),
                   ('beam_estimation', 'multi_mode_estimator'),
                   ('beam_estimation', 'unknown_dynamics_estimator'),
                   ('beam_control', 'controller'), ('beam_control', 'excitation'))
    known = _graph_node_names()
    for package, name in executables:
        exe = colcon_workspace.executable(package, name)  # type: ignore[attr-defined]
        args = ['--ros-args', '-p', f'output:={tmp_path / "bag"}'] if name == 'record' else []
        proc = subprocess.Popen([str(exe), *args], env=env, stdout=subprocess.PIPE,
                                stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL, text=True)
        try:
            joined = _wait_until_on_graph(proc, known)
            assert joined, f'{name} never joined the graph'
            known |= joined  # a stopped node may linger in discovery for a while
            with pytest.raises(subprocess.TimeoutExpired):
                proc.wait(timeout=0.5)  # still running: it started and spins
        finally:
            proc.send_signal(2)
            code = proc.wait(timeout=20.0)
        output = proc.stdout.read()  # type: ignore[union-attr]
        print(name, code, output[-400:])
        assert code == 0, output
    assert (tmp_path / 'bag' / 'metadata.yaml').is_file()


@pytest.mark.parametrize('module, args, fragment', [
    ('beam_estimation.multi_mode_node', ['-p', 'method:=adaptive,magic'], "'method'"),
    ('beam_estimation.unknown_dynamics_node', ['-p', 'method:=kalman'], "'method'"),
    ('beam_estimation.one_mode_node', ['-p', 'tip_mode_shape:=0.0'], "'tip_mode_shape'"),
    ('beam_estimation.differentiator_node', ['-p', 'variant:=fancy'], "'variant'"),
    ('beam_control.controller_node', ['-p', 'law:=lqr'], "'law'"),
    ('beam_control.controller_node', ['-p', 'model_input_gain:=0.0'], "'model_input_gain'"),
])
def test_estimators_refuse_bad_parameters(module: str, args: list[str], fragment: str) -> None:
    result = run([sys.executable, '-m', module, '--ros-args', '-p', 'sample_rate_hz:=800.0',
                  *args])
    print(result.stderr.strip().splitlines()[-1])
    assert result.returncode == 2
    assert 'invalid configuration' in result.stderr and fragment in result.stderr
