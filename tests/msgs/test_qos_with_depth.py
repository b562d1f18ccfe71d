"""qos_with_depth: only the depth of a KEEP_LAST profile changes."""

from __future__ import annotations

from rclpy.qos import HistoryPolicy, QoSProfile

from beam_msgs_py import contracts


def test_depth_only() -> None:
    shallow = contracts.qos_with_depth(contracts.SAMPLE_QOS, 200)
    assert shallow.depth == 200
    for policy in ('history', 'reliability', 'durability'):
        assert getattr(shallow, policy) == getattr(contracts.SAMPLE_QOS, policy)
    assert contracts.SAMPLE_QOS.depth == 5000          # the contract itself is untouched
    assert contracts.qos_with_depth(contracts.SAMPLE_QOS, 0) is contracts.SAMPLE_QOS
    keep_all = QoSProfile(history=HistoryPolicy.KEEP_ALL, depth=1)
    assert contracts.qos_with_depth(keep_all, 200) is keep_all


def test_qos_for_depth_and_reliability() -> None:
    import pytest
    from rclpy.qos import ReliabilityPolicy

    topic = contracts.MEASUREMENT
    assert topic.qos_for() is topic.qos
    assert topic.qos_for(200).depth == 200
    loose = topic.qos_for(200, 'best_effort')
    assert (loose.depth, loose.reliability) == (200, ReliabilityPolicy.BEST_EFFORT)
    assert loose.durability == topic.qos.durability
    with pytest.raises(ValueError, match='reliability'):
        topic.qos_for(0, 'sometimes')


def test_contract_creates_publishers_and_subscriptions_with_its_qos(ros_context) -> None:
    from rclpy.node import Node
    from rclpy.qos import ReliabilityPolicy

    node = Node('contract_helpers', context=ros_context)
    try:
        publisher = contracts.COMMAND.create_publisher(node, 200)
        assert (publisher.topic_name, publisher.qos_profile.depth) == ('/beam/command', 200)
        assert publisher.msg_type is contracts.COMMAND.msg_type
        clock = contracts.CLOCK.create_publisher(node)
        assert clock.qos_profile.depth == contracts.CLOCK_QOS.depth
        subscription = contracts.MEASUREMENT.create_subscription(
            node, lambda data: None, 50, 'best_effort', raw=True)
        assert subscription.topic_name == contracts.MEASUREMENT.name
        assert subscription.qos_profile.depth == 50
        assert subscription.qos_profile.reliability == ReliabilityPolicy.BEST_EFFORT
        assert subscription.raw
    finally:
        node.destroy_node()
