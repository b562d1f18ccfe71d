"""Executor and queue options of the per-sample nodes: names checked, subscriptions as asked."""

from __future__ import annotations

from beam_control.controller_node import ControllerNode
from beam_estimation.differentiator_node import DifferentiatorNode
from beam_plant.plant_node import PlantNode
import pytest
from rclpy.executors import SingleThreadedExecutor
from rclpy.parameter import Parameter

from beam_msgs_py import contracts
from beam_msgs_py.static_executor import (
    check_executor_name,
    EXECUTOR_NAMES,
    make_executor,
    StaticExecutor,
)


def test_executor_names(ros_context: object) -> None:
    kinds = {'static': StaticExecutor, 'single': SingleThreadedExecutor}
    assert set(EXECUTOR_NAMES) == set(kinds)
    for name, kind in kinds.items():
        executor = make_executor(name, ros_context)  # type: ignore[arg-type]
        assert type(executor) is kind
        executor.shutdown()
    for refused in ('events', 'multi'):
        with pytest.raises(ValueError, match=f"'executor'.*'{refused}'"):
            check_executor_name(refused)


@pytest.mark.parametrize('factory', [PlantNode, ControllerNode, DifferentiatorNode])
def test_nodes_refuse_an_unknown_executor(ros_context: object, factory: type) -> None:
    with pytest.raises(ValueError, match="'executor'"):
        factory(context=ros_context,
                parameter_overrides=[Parameter('executor', value='events')])


def _subscription_depths(node: object) -> dict[str, int]:
    return {s.topic_name: s.qos_profile.depth for s in node.subscriptions}  # type: ignore


def test_estimator_queue_depth_and_command_subscription(ros_context: object) -> None:
    default = DifferentiatorNode(context=ros_context)
    shallow = DifferentiatorNode(context=ros_context, parameter_overrides=[
        Parameter('queue_depth', value=100), Parameter('input_source', value='command')])
    try:
        # By default u comes with each measurement: no command subscription to wake it.
        assert _subscription_depths(default) == {
            contracts.MEASUREMENT.name: contracts.MEASUREMENT.qos.depth}
        assert _subscription_depths(shallow) == {
            contracts.MEASUREMENT.name: 100, contracts.COMMAND.name: 100}
        assert contracts.MEASUREMENT.qos.depth == 5000      # the contract is untouched
    finally:
        default.destroy_node()
        shallow.destroy_node()


def test_estimator_input_reliability(ros_context: object) -> None:
    from rclpy.qos import ReliabilityPolicy
    node = DifferentiatorNode(context=ros_context, parameter_overrides=[
        Parameter('input_reliability', value='best_effort')])
    try:
        (subscription,) = node.subscriptions
        assert subscription.qos_profile.reliability == ReliabilityPolicy.BEST_EFFORT
        assert subscription.qos_profile.depth == contracts.MEASUREMENT.qos.depth
    finally:
        node.destroy_node()
    assert contracts.MEASUREMENT.qos.reliability == ReliabilityPolicy.RELIABLE
    with pytest.raises(ValueError, match="'input_reliability'"):
        DifferentiatorNode(context=ros_context, parameter_overrides=[
            Parameter('input_reliability', value='sometimes')])
