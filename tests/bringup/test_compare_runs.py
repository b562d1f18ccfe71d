"""beam_bringup.compare: recorded runs side by side.

Two closed loops are simulated offline (the code the nodes run), written to MCAP bags as the
graph would record them, and compared: the figures must be those of the offline runs, the
law the one the controller's diagnostics report.
"""

from __future__ import annotations

import math
from pathlib import Path

from beam_control.closed_loop import ClosedLoopRun, simulate_closed_loop
from beam_control.controllers import VibrationController
from beam_control.metrics import summarise_closed_loop
from beam_msgs_py import contracts
from beam_msgs_py.serialized_writer import SerializedJointStateWriter
from beam_plant.plant import PlantSimulation
import numpy as np
import pytest
from rosbags.typesys import get_typestore, Stores

from beam_bringup.closed_loop_cases import default_cases
from beam_bringup.compare import compare_runs, format_comparison, main
from beam_bringup.recorder import BagWriter

SAMPLES = 1200


def _diagnostics_cdr(stamp_ns: int, values: dict[str, object]) -> bytes:
    store = get_typestore(Stores.ROS2_JAZZY)
    t = store.types
    seconds, nanoseconds = divmod(stamp_ns, 1_000_000_000)
    header = t['std_msgs/msg/Header'](
        stamp=t['builtin_interfaces/msg/Time'](sec=seconds, nanosec=nanoseconds),
        frame_id='beam')
    status = t['diagnostic_msgs/msg/DiagnosticStatus'](
        level=0, name='beam_control/controller', message='ok', hardware_id='beam',
        values=[t['diagnostic_msgs/msg/KeyValue'](key=k, value=str(v))
                for k, v in values.items()])
    message = t['diagnostic_msgs/msg/DiagnosticArray'](header=header, status=[status])
    return bytes(store.serialize_cdr(message, 'diagnostic_msgs/msg/DiagnosticArray'))


def _write_bag(path: Path, run: ClosedLoopRun, law: str) -> None:
    """The bytes the nodes publish (their serialised writers), as the recorder stores them."""
    writer = BagWriter(path)
    topics = (contracts.MEASUREMENT, contracts.TRUE_OUTPUT, contracts.COMMAND,
              contracts.CONTROLLER_STATE, contracts.CONTROL_DIAGNOSTICS)
    for topic in topics:
        writer.add_topic(topic.name, topic.type_name)
    packers = {topic.name: SerializedJointStateWriter(topic, topic.channel_names, 0, 0)
               for topic in topics[:4]}
    for k, stamp in enumerate(run.stamp_ns.tolist()):
        rows = (
            (contracts.MEASUREMENT, (run.tip_measured_m[k], run.strain_measured[k],
                                     run.applied_voltage_v[k])),
            (contracts.TRUE_OUTPUT, (run.tip_true_m[k], run.strain_measured[k],
                                     run.applied_voltage_v[k])),
            (contracts.COMMAND, (run.command_v[k],)),
            (contracts.CONTROLLER_STATE, (
                run.x1[k], run.x2[k], run.z[k], run.unknown_dynamics_mps2[k],
                run.parameters[k, 0], run.parameters[k, 1], run.requested_v[k],
                float(run.saturated[k]), float(run.adaptation_frozen[k]))),
        )
        for topic, values in rows:
            writer.write(topic.name, stamp, packers[topic.name](stamp, values))
    last = int(run.stamp_ns[-1])
    writer.write(contracts.CONTROL_DIAGNOSTICS.name, last,
                 _diagnostics_cdr(last, {'law': law, 'samples': SAMPLES}))
    writer.close()


@pytest.fixture(scope='module')
def bags(tmp_path_factory: pytest.TempPathFactory) -> dict[str, tuple[Path, ClosedLoopRun]]:
    case = default_cases()['one_mode']
    folder = tmp_path_factory.mktemp('compare')
    out = {}
    for law in case.laws:
        if law.label not in ('pd', 'usde'):
            continue
        run = simulate_closed_loop(
            PlantSimulation(case.plant),
            VibrationController(case.plant.sample_period_s, law.settings), SAMPLES)
        path = folder / law.label
        _write_bag(path, run, law.settings.law)
        out[law.label] = (path, run)
    return out


def test_rows_hold_the_offline_figures(bags: dict) -> None:
    rows, runs = compare_runs([bags['usde'][0], bags['pd'][0]], ['USDE', 'PD'])
    assert [row['label'] for row in rows] == ['USDE', 'PD']
    assert [row['law'] for row in rows] == ['usde', 'pd']
    for row, name in zip(rows, ('usde', 'pd')):
        run = bags[name][1]
        # the voltage over [t_k, t_(k+1)) is the one sample k+1 reports (the last is held)
        held = np.append(run.applied_voltage_v[1:], run.applied_voltage_v[-1])
        expected = summarise_closed_loop(run.time_s - run.time_s[0], run.tip_true_m, held)
        for key, value in expected.items():
            assert row[f'control_{key}'] == value, (name, key)
        assert row['control_saturated_fraction'] == float(run.saturated.mean())
        assert row['measurement_samples'] == SAMPLES
    assert math.isfinite(rows[0]['control_settling_time_s'])       # usde settles in 1.5 s
    assert math.isinf(rows[1]['control_settling_time_s'])          # pd keeps an offset
    table = format_comparison(rows)
    assert table.splitlines()[0].startswith('| run | law | samples | settling 2 % [s]')
    usde_line = next(line for line in table.splitlines() if line.startswith('| USDE |'))
    assert f"| {rows[0]['control_settling_time_s']:.3f} |" in usde_line
    assert '| PD | pd | 1200 | not settled |' in table


def test_cli_writes_the_figure_and_refuses_a_missing_bag(bags: dict, tmp_path: Path,
                                                        capsys: pytest.CaptureFixture) -> None:
    out = tmp_path / 'cmp'
    assert main([str(bags['usde'][0]), str(bags['pd'][0]), '--output', str(out)]) == 0
    assert (out / 'compare.png').stat().st_size > 10_000
    assert '"law": "usde"' in (out / 'compare.json').read_text()
    assert main([str(tmp_path / 'nowhere')]) == 2
    assert 'no bag at' in capsys.readouterr().err
    assert main([str(bags['pd'][0]), '--labels', 'a', 'b']) == 2
    assert '2 labels for 1 bags' in capsys.readouterr().err


def test_estimates_table_holds_the_final_relative_errors(bags: dict, tmp_path: Path) -> None:
    """A run with the simulated truth and a one-mode estimator recorded gets a row in the
    estimates table: the final Theta against 2 zeta omega and omega^2 of the truth."""
    path = bags['usde'][0]
    # a second bag with the truth and the estimates only (no controller)
    writer = BagWriter(tmp_path / 'estimates')
    for topic in (contracts.MEASUREMENT, contracts.TRUE_MODAL, contracts.ONE_MODE_PARAMETERS):
        writer.add_topic(topic.name, topic.type_name)
    omega, zeta = 39.1533, 0.0207
    modal = SerializedJointStateWriter(contracts.TRUE_MODAL, ['mode1'], 1, 1)
    writer.write(contracts.TRUE_MODAL.name, 0, modal(0, (omega,), (zeta,), (9.64,)))
    measurement = SerializedJointStateWriter(contracts.MEASUREMENT,
                                             contracts.MEASUREMENT.channel_names, 0, 0)
    parameters = SerializedJointStateWriter(contracts.ONE_MODE_PARAMETERS,
                                            contracts.ONE_MODE_PARAMETERS.channel_names, 0, 0)
    theta = (1.01 * 2 * zeta * omega, 0.999 * omega ** 2, 1.0, 0.0)
    for k in range(10):
        stamp = k * 1_250_000
        writer.write(contracts.MEASUREMENT.name, stamp, measurement(stamp, (0.01, 0.0, 0.0)))
        writer.write(contracts.ONE_MODE_PARAMETERS.name, stamp, parameters(stamp, theta))
    writer.close()
    rows, _ = compare_runs([path, tmp_path / 'estimates'], ['usde', 'estimator'])
    assert 'control_settling_time_s' not in rows[1]
    assert rows[1]['one_mode_theta1_rel_error'] == pytest.approx(0.01, rel=1e-12)
    assert rows[1]['one_mode_theta2_rel_error'] == pytest.approx(-0.001, rel=1e-12)
    table = format_comparison(rows)
    assert '| run | one_mode_theta1 rel. error | one_mode_theta2 rel. error |' in table
    assert '| estimator | +1.00e-02 | -1.00e-03 |' in table
    assert '| usde | usde |' in table           # the closed-loop table keeps the other run
