"""The serialised JointState writer: its bytes are the message an object gives, through
DDS and rosbags too, and the publish path for them."""

from __future__ import annotations

from conftest import spin_until
import numpy as np
import pytest
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.serialization import deserialize_message, serialize_message
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState

from beam_msgs_py import contracts
from beam_msgs_py.serialized_writer import (
    bytes_publisher,
    ClockWriter,
    joint_state_reader,
    joint_state_writer,
    MessageJointStateWriter,
    SerializedJointStateReader,
    SerializedJointStateWriter,
    StampReader,
    TopicReader,
)


@pytest.mark.parametrize('layout', [(['a/mode1', 'a/mode2'], 2, 2), (['x1', 'x2', 'x3'], 0, 0),
                                    (['only'], 1, 0), ([], 0, 0)])
def test_serialized_writer_gives_the_message_of_an_object(layout: tuple) -> None:
    names, velocity_count, effort_count = layout
    writer = SerializedJointStateWriter(contracts.MULTI_MODE_MODAL, names, velocity_count,
                                        effort_count)
    reference = contracts.MULTI_MODE_MODAL.writer(names)
    rng = np.random.default_rng(5)
    for stamp_ns in (0, 1_250_000, 1_999_999_999, 12_345_678_901_234):
        values = rng.standard_normal(len(names)) * 1e3
        velocity = rng.standard_normal(velocity_count).tolist()
        effort = rng.standard_normal(effort_count).tolist()
        got = deserialize_message(writer(stamp_ns, values, velocity=velocity, effort=effort),
                                  JointState)
        assert got == reference(stamp_ns, values, velocity=velocity, effort=effort)
        outputs = rng.standard_normal(10)
        columns = [rng.integers(0, 10, count) for count in (len(names), velocity_count,
                                                            effort_count)]
        got = deserialize_message(writer.take(stamp_ns, outputs, columns), JointState)
        assert got == reference(stamp_ns, outputs[columns[0]], velocity=outputs[columns[1]],
                                effort=outputs[columns[2]])
        take = writer.taker([index.tolist() for index in columns], 10)
        row = outputs.tolist()
        assert take(stamp_ns, row) == writer.take(stamp_ns, outputs, columns)
        assert row == outputs.tolist()                          # the row is not changed
        # A field not given repeats its last values.
        got = deserialize_message(writer(stamp_ns, values), JointState)
        assert got == reference(stamp_ns, values, velocity=velocity, effort=effort)
    with pytest.raises(contracts.ContractViolation):
        writer(0, [1.0] * (len(names) + 1))
    with pytest.raises(contracts.ContractViolation, match='a row of 9 values, 10 expected'):
        writer.taker([[0] * len(names), [0] * velocity_count, [0] * effort_count], 10)(
            0, [1.0] * 9)
    if names:
        with pytest.raises(contracts.ContractViolation, match='outside rows of 10'):
            writer.taker([[10] * len(names), [0] * velocity_count, [0] * effort_count], 10)
    with pytest.raises(contracts.ContractViolation, match='columns of lengths'):
        writer.taker([[0] * (len(names) + 1), [0] * velocity_count, [0] * effort_count], 10)
    fallback = joint_state_writer(contracts.DIFFERENTIATOR_STATES)
    assert isinstance(fallback, SerializedJointStateWriter)


def test_serialized_writer_packs_long_layouts_with_uninitialised_padding() -> None:
    """The middleware leaves padding bytes as they were: a layout of 33 names (the
    parameters of three laws side by side) gets a serialised writer, and its messages
    deserialise to the object's."""
    names = [f'adaptive/theta{i}' for i in range(33)]
    writer = joint_state_writer(contracts.MULTI_MODE_PARAMETERS, names)
    assert isinstance(writer, SerializedJointStateWriter)
    values = np.linspace(-1.0, 1.0, 33)
    assert deserialize_message(writer(5, values), JointState) == (
        contracts.MULTI_MODE_PARAMETERS.writer(names)(5, values))


def test_bytes_publisher_takes_the_handle_only_for_bytes(ros_context: object) -> None:
    node = Node('publisher_probe', context=ros_context)
    try:
        publisher = node.create_publisher(JointState, '/probe/bytes', contracts.SAMPLE_QOS)
        serialised = SerializedJointStateWriter(contracts.MULTI_MODE_MODAL, ['a'], 1, 1)
        objects = MessageJointStateWriter(contracts.MULTI_MODE_MODAL, ['a'], 1, 1)
        assert bytes_publisher(publisher, serialised) == publisher.handle.publish_raw
        assert bytes_publisher(publisher, objects) == publisher.publish
        bytes_publisher(publisher, objects)(objects(1, [1.0], velocity=[2.0], effort=[3.0]))
        bytes_publisher(publisher, serialised)(serialised(1, [1.0], velocity=[2.0],
                                                          effort=[3.0]))
    finally:
        node.destroy_node()


def test_message_writer_has_the_same_interface() -> None:
    writer = MessageJointStateWriter(contracts.MULTI_MODE_MODAL, ['a/mode1'], 1, 1)
    outputs = np.array([3.0, 2.0, 1.0])
    msg = writer.take(7, outputs, [np.array([2]), np.array([1]), np.array([0])])
    assert (list(msg.position), list(msg.velocity), list(msg.effort)) == ([1.0], [2.0], [3.0])
    msg = writer.taker([[2], [1], [0]], 3)(7, [3.0, 2.0, 1.0])
    assert (list(msg.position), list(msg.velocity), list(msg.effort)) == ([1.0], [2.0], [3.0])
    with pytest.raises(contracts.ContractViolation, match='a row of 2 values'):
        writer.taker([[2], [1], [0]], 3)(7, [3.0, 2.0])
    with pytest.raises(contracts.ContractViolation, match='outside rows'):
        writer.taker([[3], [1], [0]], 3)
    msg = writer(8, [4.0], velocity=[5.0], effort=[6.0])
    assert contracts.stamp_to_ns(msg.header.stamp) == 8 and list(msg.effort) == [6.0]


def test_serialized_writer_sends_what_a_message_object_sends(ros_context: object) -> None:
    """Through DDS the refilled bytes arrive as long as an object's (no serialiser slack), and
    rosbags, which refuses trailing bytes, reads them."""
    from rosbags.typesys import get_typestore, Stores

    node = Node('probe', context=ros_context)
    received: list[bytes] = []
    publisher = node.create_publisher(JointState, '/probe/states', contracts.SAMPLE_QOS)
    node.create_subscription(JointState, '/probe/states', received.append, contracts.SAMPLE_QOS,
                             raw=True)
    executor = SingleThreadedExecutor(context=ros_context)
    executor.add_node(node)
    typestore = get_typestore(Stores.ROS2_JAZZY)
    try:
        assert spin_until(executor, lambda: publisher.get_subscription_count() >= 1, 10.0)
        for names, velocity_count, effort_count in ((['x1_hat_m', 'x2_hat_m_per_s'], 0, 0),
                                                    (['mode1'], 1, 1),
                                                    (['a/mode1', 'a/mode2', 'a/mode3'], 3, 3)):
            writer = SerializedJointStateWriter(contracts.MULTI_MODE_MODAL, names,
                                                velocity_count, effort_count)
            values = [0.5] * len(names)
            velocity, effort = [1.5] * velocity_count, [2.5] * effort_count
            publisher.publish(contracts.MULTI_MODE_MODAL.writer(names)(
                7, values, velocity=velocity, effort=effort))
            publisher.publish(writer(7, values, velocity=velocity, effort=effort))
            count = len(received) + 2
            assert spin_until(executor, lambda: len(received) >= count, 10.0)
            by_object, by_writer = received[-2:]
            assert len(by_writer) == len(by_object)
            msg = typestore.deserialize_cdr(by_writer, 'sensor_msgs/msg/JointState')
            assert list(msg.name) == names and msg.position.tolist() == values
            assert msg.effort.tolist() == effort and msg.header.stamp.nanosec == 7
    finally:
        executor.shutdown()
        node.destroy_node()


@pytest.mark.parametrize('layout', [(['tip_displacement_m', 'strain', 'applied_voltage_v'], 0, 0),
                                    (['a/mode1', 'a/mode2'], 2, 2), (['only'], 1, 0),
                                    (['x'], 0, 0), ([], 0, 0)])
def test_reader_reads_what_writers_and_objects_serialise(layout: tuple) -> None:
    """The reader gives the stamp and the values of packed bytes and of the middleware's own
    serialisation of a message object (whose padding bytes are left as they were)."""
    names, velocity_count, effort_count = layout
    reader = SerializedJointStateReader(contracts.MULTI_MODE_MODAL, names, velocity_count,
                                        effort_count)
    writer = SerializedJointStateWriter(contracts.MULTI_MODE_MODAL, names, velocity_count,
                                        effort_count)
    reference = contracts.MULTI_MODE_MODAL.writer(names)
    rng = np.random.default_rng(3)
    for stamp_ns in (0, 1_250_000, 12_345_678_901_234):
        position = (rng.standard_normal(len(names)) * 1e3).tolist()
        velocity = rng.standard_normal(velocity_count).tolist()
        effort = rng.standard_normal(effort_count).tolist()
        expected = (stamp_ns, tuple(position + velocity + effort))
        assert reader(writer(stamp_ns, position, velocity=velocity, effort=effort)) == expected
        data = serialize_message(reference(stamp_ns, position, velocity=velocity,
                                           effort=effort))
        assert reader(data[:reader.length]) == expected      # what DDS delivers: no slack
    packed = writer(5, [1.0] * len(names), velocity=[2.0] * velocity_count,
                    effort=[3.0] * effort_count)
    assert reader(packed + b'\0') is None and reader(packed[:-1]) is None
    assert reader(packed[:1] + b'\0' + packed[2:]) is None           # big-endian kind


def test_reader_refuses_other_layouts() -> None:
    reader = joint_state_reader(contracts.MEASUREMENT)
    assert reader is not None
    other = contracts.MEASUREMENT.writer(('tip_displacement_m', 'strain', 'applied_voltage_x'))
    assert reader(serialize_message(other(7, [1.0, 2.0, 3.0]))[:reader.length]) is None
    framed = contracts.MEASUREMENT.writer()(7, [1.0, 2.0, 3.0])
    framed.header.frame_id = 'bench'
    assert reader(serialize_message(framed)[:reader.length]) is None


def test_topic_reader_decodes_as_the_contract() -> None:
    reader = TopicReader(contracts.MEASUREMENT)
    assert reader.raw
    writer = joint_state_writer(contracts.MEASUREMENT)
    assert reader.decode(writer(9, [1e-3, 2e-6, 1.5])) == (9, (1e-3, 2e-6, 1.5))
    stamp_ns, values = reader.decode(writer(9, [1e308, 1e308, 1.0]))    # the sum overflows
    assert stamp_ns == 9 and list(values) == [1e308, 1e308, 1.0]
    with pytest.raises(contracts.NonFiniteSampleError):
        reader.decode(writer(9, [1e-3, float('nan'), 1.5]))
    other = contracts.MEASUREMENT.writer(('a', 'b', 'c'))(9, [1.0, 2.0, 3.0])
    with pytest.raises(contracts.ContractViolation):
        reader.decode(serialize_message(other))
    message = contracts.MEASUREMENT.writer()(11, [1.0, 2.0, 3.0])
    stamp_ns, values = reader.decode(message)                   # objects pass through
    assert stamp_ns == 11 and list(values) == [1.0, 2.0, 3.0]
    assert reader.message(serialize_message(message)) == message
    assert reader.message(message) is message


@pytest.mark.parametrize('stamp_ns', [0, 1_250_000, 1_999_999_999, 12_345_678_901_234])
def test_stamp_reader_reads_the_stamp_of_any_layout(stamp_ns: int) -> None:
    read = StampReader()
    assert read.raw
    for names, with_velocity in ((['a'], False), ([f'law{i}/mode{j}' for i in range(3)
                                                   for j in range(4)], True), ([], False)):
        message = JointState(name=names, position=[float(i) for i in range(len(names))],
                             velocity=[1.0] * len(names) if with_velocity else [])
        message.header.stamp = contracts.stamp_from_ns(stamp_ns)
        message.header.frame_id = 'beam'
        data = serialize_message(message)
        assert read(data) == stamp_ns == contracts.stamp_to_ns(
            deserialize_message(data, JointState).header.stamp)
        assert read(message) == stamp_ns                        # objects are read too
    # Big-endian CDR (another writer's choice) is deserialised, not misread: an empty
    # JointState stamped 7 s + 5 ns, frame 'beam'.
    big = (b'\0\0\0\0' + (7).to_bytes(4, 'big') + (5).to_bytes(4, 'big')
           + (5).to_bytes(4, 'big') + b'beam\0' + bytes(3) + bytes(16))
    assert read(big) == 7_000_000_005


def test_clock_writer_gives_the_serialised_clock() -> None:
    write = ClockWriter()
    assert write.returns_bytes
    for stamp_ns in (0, 1_250_000, 1_999_999_999, 12_345_678_901_234):
        assert write(stamp_ns) == serialize_message(contracts.clock_message(stamp_ns))
        assert deserialize_message(write(stamp_ns), Clock) == contracts.clock_message(stamp_ns)
