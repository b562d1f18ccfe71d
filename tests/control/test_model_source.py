"""The controller node taking its model from the multi-mode estimator (model_source)."""

from __future__ import annotations

from typing import Any

from beam_msgs_py import contracts
import pytest
from rclpy.parameter import Parameter
from sensor_msgs.msg import JointState

from beam_control.controller_node import ControllerNode
from beam_control.controller_parameters import model_source_from_parameters, parameter_defaults

RATE_HZ = 800.0
PERIOD_NS = 1_250_000
OMEGA, ZETA, GAIN = 114.0, 0.005, -1.27      # the estimate the estimator reports


def _joint_state(stamp_ns: int, names: list[str], position: list[float],
                 velocity: list[float] | None = None,
                 effort: list[float] | None = None) -> JointState:
    msg = JointState()
    msg.header.stamp = contracts.stamp_from_ns(stamp_ns)
    msg.name = names
    msg.position = position
    msg.velocity = velocity or []
    msg.effort = effort or []
    return msg


def _estimate(node: ControllerNode, stamp_ns: int) -> None:
    """The estimator's two messages for one sample, as it publishes them."""
    node.on_estimator_levels(_joint_state(
        stamp_ns, ['adaptive/excitation_level', 'adaptive/modal_valid'], [1.0, 1.0]))
    node.on_estimator_modal(_joint_state(stamp_ns, ['adaptive/mode1', 'adaptive/mode2'],
                                         [OMEGA, 700.0], [ZETA, 0.03], [GAIN, -3.6]))


def _sample(node: ControllerNode, stamp_ns: int, tip_m: float) -> None:
    node.on_measurement(_joint_state(stamp_ns, ['tip_displacement_m', 'strain',
                                                'applied_voltage_v'], [tip_m, 0.0, 0.0]))


def _node(context: Any, **overrides: Any) -> ControllerNode:
    values = {'model_source': 'multi_mode', 'model_start': 'none', 'sign_check': False,
              'model_update_steady_time_s': 0.1, 'model_update_min_interval_s': 0.5,
              **overrides}
    return ControllerNode(context=context, parameter_overrides=[
        Parameter(name, value=value) for name, value in values.items()])


def test_without_a_model_the_node_answers_0_v_until_an_estimate_is_taken(ros_context) -> None:
    node = _node(ros_context)
    try:
        for k in range(20):
            _sample(node, k * PERIOD_NS, 0.01)
        assert node.counters['samples_without_model'] == 20
        assert node.counters['samples'] == 0
        # 0.1 s of a steady, excited estimate: taken at its 81st sample (t = 0.1 s after
        # the first).
        first = 20
        for k in range(first, first + 120):
            _estimate(node, k * PERIOD_NS)
        assert node.counters['model_updates'] == 1
        model = node.settings.model
        assert model.stiffness == pytest.approx(OMEGA ** 2, rel=1e-12)
        assert model.damping == pytest.approx(2 * ZETA * OMEGA, rel=1e-12)
        assert model.input_gain == GAIN
        _sample(node, (first + 120) * PERIOD_NS, 0.01)
        assert node.counters['samples'] == 1
    finally:
        node.destroy_node()


def test_a_known_model_is_moved_by_at_most_the_set_fraction(ros_context) -> None:
    node = _node(ros_context, model_start='parameters', model_stiffness_per_s2=50.0 ** 2,
                 model_damping_per_s=2 * 0.01 * 50.0, model_input_gain=-1.0)
    try:
        for k in range(200):
            _estimate(node, k * PERIOD_NS)
        assert node.counters['model_updates'] == 1
        omega = node.settings.model.stiffness ** 0.5
        assert omega == pytest.approx(75.0, rel=1e-12)       # 50 rad/s + 50 %
        assert node.settings.model.input_gain == pytest.approx(GAIN, rel=1e-12)
    finally:
        node.destroy_node()


def test_model_source_parameters_are_checked_by_name() -> None:
    values = parameter_defaults()
    assert model_source_from_parameters(values).source == 'parameters'
    with pytest.raises(ValueError, match="'model_source'"):
        model_source_from_parameters(dict(values, model_source='bag'))
    with pytest.raises(ValueError, match="'model_start'"):
        model_source_from_parameters(dict(values, model_source='multi_mode', model_start='x'))
    with pytest.raises(ValueError, match="'tip_mode_shape'"):
        model_source_from_parameters(dict(values, model_source='multi_mode',
                                          tip_mode_shape=2.0))
    with pytest.raises(ValueError, match='model_update_steady_time_s'):
        model_source_from_parameters(dict(values, model_update_steady_time_s=0.0))
