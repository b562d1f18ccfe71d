"""The plant on a beam file: overrides, presets and models passed in, the linear-range
guard, and the node refusing a bad beam file (exit code 2, the field named)."""

from __future__ import annotations

import os
from pathlib import Path
import subprocess
import sys

from beam_msgs_py import contracts
from conftest import spin_until
import numpy as np
import pytest
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter

from beam_plant.beam_file import load_beam_file, shipped_path
from beam_plant.galerkin import galerkin_model
from beam_plant.plant import FROM_BEAM_FILE, PlantConfig, PlantConfigError, PlantSimulation
from beam_plant.plant_node import PlantNode
from beam_plant.validity import LinearRangeGuard

PROCESS_TIMEOUT_S = 120.0


def test_physical_models_use_the_beam_file() -> None:
    cfg = PlantConfig(beam_file='aluminium_300x2')
    assert cfg.setup() == load_beam_file('aluminium_300x2').setup
    assert cfg.length_m == 0.30
    omega = PlantSimulation(cfg).model.modal_parameters().natural_frequency[0]
    assert omega == pytest.approx(114.0, rel=0.01)


def test_positions_are_validated_against_the_files_length() -> None:
    PlantConfig(beam_file='gfrp_400x3', gauge_position_m=0.38)         # L = 0.40 m
    with pytest.raises(PlantConfigError, match="'gauge_position_m'.*L = 0.36"):
        PlantConfig(gauge_position_m=0.38)
    with pytest.raises(PlantConfigError, match="'submerged_length_m'.*L = 0.3"):
        PlantConfig(beam_file='aluminium_300x2', submerged_length_m=0.32)
    with pytest.raises(PlantConfigError, match="'patch_end_m'.*L = 0.25"):
        PlantConfig(beam_file='brass_250x1p5', patch_end_m=0.26)
    with pytest.raises(PlantConfigError, match="'patch_start_m'"):
        PlantConfig(patch_start_m=0.08)           # beyond the file's patch end, 0.071 m
    with pytest.raises(PlantConfigError, match="'fluid_gap_m'.*from the beam file"):
        PlantConfig(fluid_gap_m=-0.5)


def test_overrides_replace_the_file_values_and_are_listed() -> None:
    cfg = PlantConfig(beam_file='brass_250x1p5', patch_start_m=0.02, submerged_length_m=0.1)
    setup = cfg.setup()
    assert setup.piezo.start_m == 0.02 and setup.fluid.submerged_length_m == 0.1
    assert setup.piezo.end_m == 0.071
    assert setup.gauge == load_beam_file('brass_250x1p5').setup.gauge
    assert cfg.overrides() == {'patch_start_m': (0.010, 0.02), 'submerged_length_m': (0.0, 0.1)}
    assert PlantConfig().overrides() == {}
    assert PlantConfig().patch_start_m == FROM_BEAM_FILE


def test_bad_beam_file_is_a_config_error_naming_the_field(tmp_path: Path) -> None:
    path = tmp_path / 'bad.yaml'
    path.write_text(shipped_path('thesis_steel').read_text().replace('end_m: 0.071', 'end_m: 0.5'))
    with pytest.raises(PlantConfigError, match="'beam_file'.*field 'patch.end_m'") as info:
        PlantConfig(beam_file=str(path))
    assert info.value.parameter == 'beam_file'
    with pytest.raises(PlantConfigError, match="'beam_file'.*no_such_beam"):
        PlantConfig(beam_file='no_such_beam')


def test_presets_refuse_another_beam_or_an_override(tmp_path: Path) -> None:
    PlantConfig(model='thesis_one_mode')
    # A copy of the thesis file is the thesis beam.
    copy = tmp_path / 'thesis.yaml'
    copy.write_text(shipped_path('thesis_steel').read_text())
    PlantConfig(model='thesis_two_mode', beam_file=str(copy))
    with pytest.raises(PlantConfigError, match="'beam_file'.*published model of the thesis"):
        PlantConfig(model='thesis_one_mode', beam_file='gfrp_400x3')
    with pytest.raises(PlantConfigError, match="'submerged_length_m'.*no beam override"):
        PlantConfig(model='ch3_one_mode', submerged_length_m=0.1)
    wet = tmp_path / 'wet.yaml'
    wet.write_text(copy.read_text().replace('submerged_length_m: 0.0', 'submerged_length_m: 0.1'))
    with pytest.raises(PlantConfigError, match="'beam_file'"):
        PlantConfig(model='thesis_io_two_mode', beam_file=str(wet))


def test_a_model_passed_in_refuses_beam_settings_it_would_ignore() -> None:
    model = galerkin_model(1, load_beam_file('aluminium_300x2').setup)
    PlantSimulation(PlantConfig(), model=model)
    for changes in ({'beam_file': 'aluminium_300x2'}, {'patch_end_m': 0.06},
                    {'added_mass_coefficient': 3.0}, {'submerged_length_m': 0.1}):
        with pytest.raises(PlantConfigError, match=next(iter(changes))):
            PlantSimulation(PlantConfig(**changes), model=model)  # type: ignore[arg-type]


def test_guard_counts_and_batch_equals_step() -> None:
    rng = np.random.default_rng(3)
    tip = rng.normal(0.0, 0.03, 500)
    strain = rng.normal(0.0, 8e-4, 500)
    stepped = LinearRangeGuard(0.036, 1e-3)
    flags = [stepped.step(float(t), float(s)) for t, s in zip(tip, strain)]
    batched = LinearRangeGuard(0.036, 1e-3)
    assert np.array_equal(batched.batch(tip, strain), flags)
    assert stepped.counts() == batched.counts() == {
        'out_of_linear_range_samples': int(np.sum(np.abs(tip) > 0.036)),
        'strain_over_range_samples': int(np.sum(np.abs(strain) > 1e-3))}
    assert 0 < stepped.out_of_linear_range_samples < 500
    assert 0 < stepped.strain_over_range_samples < 500
    stepped.reset()
    assert stepped.total == 0
    with pytest.raises(ValueError, match='max_tip_m'):
        LinearRangeGuard(0.0, 1e-3)


def test_plant_simulation_counts_samples_beyond_the_linear_range() -> None:
    # Thesis beam: 0.1 L = 0.036 m. A 5 cm release decays through the limit; a 1 cm one
    # never reaches it. Gauge strain of the static shape: 3 h (L - x) / (2 L^3) per metre
    # of tip, 8.7e-3 per metre at x = 0.09 m, so a 5 cm release reads 4.3e-4 < 1e-3.
    samples = 800
    quiet = PlantSimulation(PlantConfig(tip_release_m=0.01))
    quiet.batch(np.zeros(samples))
    assert quiet.guard.total == 0
    loud = PlantSimulation(PlantConfig(tip_release_m=0.05))
    _, true = loud.batch(np.zeros(samples))
    assert loud.guard.out_of_linear_range_samples == int(np.sum(np.abs(true[:, 0]) > 0.036)) > 0
    assert loud.guard.strain_over_range_samples == 0
    tight = PlantSimulation(PlantConfig(tip_release_m=0.05, linear_range_tip_fraction=0.5))
    tight.batch(np.zeros(samples))
    assert tight.guard.out_of_linear_range_samples == 0
    loud.reset()
    assert loud.guard.total == 0


class DiagnosticsListener(Node):
    def __init__(self, **kwargs: object) -> None:
        super().__init__('diagnostics_listener', **kwargs)
        self.statuses: list[object] = []
        self.create_subscription(
            contracts.PLANT_DIAGNOSTICS.msg_type, contracts.PLANT_DIAGNOSTICS.name,
            lambda msg: self.statuses.extend(msg.status), contracts.PLANT_DIAGNOSTICS.qos)


def test_node_reports_the_guard_counts_at_warn(ros_context: object) -> None:
    listener = DiagnosticsListener(context=ros_context)
    plant = PlantNode(context=ros_context, parameter_overrides=[
        Parameter('beam_file', value='aluminium_300x2'), Parameter('tip_release_m', value=0.05),
        Parameter('lockstep_timeout_s', value=1e-4), Parameter('startup_wait_s', value=0.0),
        Parameter('min_measurement_subscribers', value=0),
        Parameter('diagnostics_period_s', value=0.05), Parameter('duration_s', value=0.2)])
    executor = SingleThreadedExecutor(context=ros_context)
    executor.add_node(plant)
    executor.add_node(listener)
    try:
        assert spin_until(executor, lambda: plant.done, timeout_s=60.0)
        spin_until(executor, lambda: False, timeout_s=0.3)
    finally:
        executor.shutdown()
        plant.destroy_node()
        listener.destroy_node()
    guard = plant.simulation.guard
    assert guard.max_tip_m == pytest.approx(0.03)
    assert guard.out_of_linear_range_samples > 0
    last = listener.statuses[-1]
    values = {kv.key: kv.value for kv in last.values}  # type: ignore[attr-defined]
    assert values['out_of_linear_range_samples'] == str(guard.out_of_linear_range_samples)
    assert values['strain_over_range_samples'] == str(guard.strain_over_range_samples)
    assert values['beam'] == 'aluminium_300x2'
    assert last.level == bytes([1])  # type: ignore[attr-defined]
    assert 'linear range exceeded' in last.message  # type: ignore[attr-defined]


def _bad_file(tmp_path: Path, old: str, new: str) -> Path:
    text = shipped_path('aluminium_300x2').read_text()
    assert old in text
    path = tmp_path / 'beam.yaml'
    path.write_text(text.replace(old, new))
    return path


@pytest.mark.parametrize('old, new, field', [
    ('  density_kg_m3: 2700.0\n', '', 'material.density_kg_m3'),       # a missing field
    ('length_m: 0.30', 'length_m: -0.30', 'geometry.length_m'),         # a negative length
    ('end_m: 0.071', 'end_m: 0.35', 'patch.end_m'),                     # a patch off the beam
])
def test_node_exits_with_code_2_naming_the_field(tmp_path: Path, old: str, new: str,
                                                 field: str) -> None:
    path = _bad_file(tmp_path, old, new)
    env = dict(os.environ, ROS_DOMAIN_ID=os.environ.get('ROS_DOMAIN_ID', '41'))
    result = subprocess.run(
        [sys.executable, '-m', 'beam_plant.plant_node', '--ros-args', '-p',
         f'beam_file:={path}'], capture_output=True, text=True, timeout=PROCESS_TIMEOUT_S,
        env=env)
    assert result.returncode == 2, result.stderr
    lines = [line for line in result.stderr.splitlines() if 'invalid configuration' in line]
    assert len(lines) == 1, result.stderr
    assert f"field '{field}'" in lines[0] and "'beam_file'" in lines[0] and str(path) in lines[0]
    assert 'Traceback' not in result.stderr


def test_node_logs_the_beam_and_each_override() -> None:
    env = dict(os.environ, ROS_DOMAIN_ID=os.environ.get('ROS_DOMAIN_ID', '41'))
    result = subprocess.run(
        [sys.executable, '-m', 'beam_plant.plant_node', '--ros-args',
         '-p', 'beam_file:=gfrp_400x3', '-p', 'gauge_position_m:=0.05',
         '-p', 'startup_wait_s:=0.0', '-p', 'min_measurement_subscribers:=0',
         '-p', 'lockstep_timeout_s:=0.0001', '-p', 'duration_s:=0.01'],
        capture_output=True, text=True, timeout=PROCESS_TIMEOUT_S, env=env)
    assert result.returncode == 0, result.stderr
    assert "beam 'gfrp_400x3' from" in result.stderr
    assert "gauge_position_m = 0.05 overrides the beam file's gauge.position_m = 0.09" \
        in result.stderr
