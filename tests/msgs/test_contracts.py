"""Topic contracts: conversions, rejection of bad samples, QoS, and the docs topic table."""

from __future__ import annotations

from pathlib import Path

import numpy as np
from numpy.testing import assert_array_equal
import pytest
from rclpy.qos import DurabilityPolicy, ReliabilityPolicy
from rclpy.serialization import deserialize_message
from rosbags.typesys import get_typestore, Stores
from sensor_msgs.msg import JointState

from beam_msgs_py import contracts

TOPICS_PAGE = Path(__file__).resolve().parents[2] / 'docs' / 'topics.md'


def test_measurement_round_trip_keeps_values_and_stamp() -> None:
    values = [0.0123456789012345, -3.2e-5, 250.0]
    stamp = contracts.sample_stamp_ns(12345, 800.0)
    msg = contracts.MEASUREMENT.encode(stamp, values)
    assert list(msg.name) == ['tip_displacement_m', 'strain', 'applied_voltage_v']
    got_stamp, got = contracts.MEASUREMENT.decode(msg)
    assert got_stamp == stamp == 15_431_250_000
    assert_array_equal(got, values)


@pytest.mark.parametrize('bad', [float('nan'), float('inf'), -float('inf')])
def test_non_finite_values_are_rejected_on_decode(bad: float) -> None:
    msg = contracts.MEASUREMENT.encode(0, [0.0, 0.0, 0.0])
    msg.position = [0.0, bad, 0.0]
    with pytest.raises(contracts.NonFiniteSampleError, match='strain'):
        contracts.MEASUREMENT.decode(msg)


def test_wrong_channels_are_a_contract_violation() -> None:
    msg = contracts.COMMAND.encode(0, [1.0])
    msg.name = ['voltage']
    with pytest.raises(contracts.ContractViolation, match='piezo_voltage_v'):
        contracts.COMMAND.decode(msg)
    with pytest.raises(contracts.ContractViolation):
        contracts.COMMAND.encode(0, [1.0, 2.0])
    with pytest.raises(contracts.ContractViolation):
        contracts.TRUE_STATE.encode(0, [1.0])


def test_stamps_are_exact_integers() -> None:
    for k in (0, 1, 799, 800, 10 ** 7 + 3):
        stamp = contracts.sample_stamp_ns(k, 800.0)
        assert stamp == k * 1_250_000
        assert contracts.stamp_to_ns(contracts.stamp_from_ns(stamp)) == stamp
    assert contracts.sample_stamp_ns(3, 10_000.0) == 300_000
    with pytest.raises(ValueError):
        contracts.stamp_from_ns(-1)


def test_qos_choices() -> None:
    for topic in (contracts.MEASUREMENT, contracts.COMMAND, contracts.TRUE_STATE):
        assert topic.qos.reliability == ReliabilityPolicy.RELIABLE
        assert topic.qos.depth >= 100
    assert contracts.TRUE_MODAL.qos.durability == DurabilityPolicy.TRANSIENT_LOCAL
    names = [t.name for t in contracts.TOPICS]
    assert len(names) == len(set(names))
    assert all(t.type_name.split('/')[0] in {'sensor_msgs', 'rosgraph_msgs', 'diagnostic_msgs'}
               for t in contracts.TOPICS)


def test_rosbags_and_rclpy_agree_on_the_wire_format() -> None:
    # rosbags encodes, rclpy decodes, and decode() works on both message flavours. (rclpy's
    # serialize_message pads its buffer with stray bytes that rosbags refuses; the DDS wire
    # copy that the recorder stores has none, see tests/bringup/test_closed_loop_graph.py.)
    typestore = get_typestore(Stores.ROS2_JAZZY)
    cls = typestore.types
    stamp = cls['builtin_interfaces/msg/Time'](sec=0, nanosec=8_750_000)
    header = cls['std_msgs/msg/Header'](stamp=stamp, frame_id='beam')
    names = list(contracts.MEASUREMENT.channel_names)
    values = np.array([0.01, 2e-4, -5.0])
    bag_msg = cls['sensor_msgs/msg/JointState'](
        header=header, name=names, position=values, velocity=np.array([]),
        effort=np.array([]))
    raw = bytes(typestore.serialize_cdr(bag_msg, 'sensor_msgs/msg/JointState'))
    ros_msg = deserialize_message(raw, JointState)
    for flavour in (bag_msg, ros_msg):
        got_stamp, got = contracts.MEASUREMENT.decode(flavour)
        assert got_stamp == 8_750_000
        assert_array_equal(got, values)
    bag_msg.position = np.array([0.01, np.nan, 0.0])
    with pytest.raises(contracts.NonFiniteSampleError):
        contracts.MEASUREMENT.decode(bag_msg)


def test_docs_topic_table_matches_the_contracts() -> None:
    text = TOPICS_PAGE.read_text()
    begin, end = '<!-- topics:begin -->', '<!-- topics:end -->'
    assert begin in text and end in text, 'docs/topics.md lacks the topic table markers'
    table = text.split(begin, 1)[1].split(end, 1)[0].strip()
    assert table == contracts.markdown_table(), (
        'docs/topics.md topic table is stale: run python scripts/generate_docs.py --only topics')
    for topic in contracts.TOPICS:
        assert f'`{topic.name}`' in table
