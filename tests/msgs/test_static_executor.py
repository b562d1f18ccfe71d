"""StaticExecutor: the callbacks rclpy's executors run, run the same way, with a kept wait set."""

from __future__ import annotations

import time

from conftest import SPIN_TIMEOUT_S, spin_until
import pytest
from rcl_interfaces.srv import GetParameters
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from std_msgs.msg import Float64

from beam_msgs_py.static_executor import StaticExecutor


def test_subscription_timer_and_late_entities(ros_context: object) -> None:
    node = Node('static_executor_test', context=ros_context)
    received: list[float] = []
    node.create_subscription(Float64, '/static_executor/in', lambda m: received.append(m.data),
                             100)
    publisher = node.create_publisher(Float64, '/static_executor/in', 100)
    ticks: list[float] = []
    node.create_timer(0.005, lambda: ticks.append(time.monotonic()))
    executor = StaticExecutor(context=ros_context)
    executor.add_node(node)
    try:
        assert spin_until(executor, lambda: publisher.get_subscription_count() >= 1)
        for k in range(20):
            publisher.publish(Float64(data=float(k)))
        assert spin_until(executor, lambda: len(received) == 20 and len(ticks) >= 5)
        assert received == [float(k) for k in range(20)]
        # An entity created while the executor holds the others is picked up.
        late: list[float] = []
        node.create_subscription(Float64, '/static_executor/late', lambda m: late.append(
            m.data), 10)
        late_publisher = node.create_publisher(Float64, '/static_executor/late', 10)
        assert spin_until(executor, lambda: late_publisher.get_subscription_count() >= 1)
        late_publisher.publish(Float64(data=7.0))
        assert spin_until(executor, lambda: late == [7.0])
    finally:
        executor.shutdown()
        node.destroy_node()


def test_a_publisher_may_be_replaced_between_waits(ros_context: object) -> None:
    """A publisher destroyed and made anew while the executor holds the entities (the
    controller's writers once the stream says it is real time): the next wait does not touch
    the destroyed one's event handlers, and the new writer is matched and delivers."""
    node = Node('static_executor_replace', context=ros_context)
    out: list[float] = []
    node.create_subscription(Float64, '/static_executor/out', lambda m: out.append(m.data), 10)
    writer = node.create_publisher(Float64, '/static_executor/out', 10)
    executor = StaticExecutor(context=ros_context, event_poll_period_s=0.0)
    executor.add_node(node)
    try:
        assert spin_until(executor, lambda: writer.get_subscription_count() >= 1)
        for _ in range(2):      # the executor holds the entities (and events) now
            executor.spin_once(timeout_sec=0.0)
        node.destroy_publisher(writer)
        writer = node.create_publisher(Float64, '/static_executor/out', 5)
        for _ in range(5):      # every wait adds the event handlers (poll period 0)
            executor.spin_once(timeout_sec=0.0)
        assert spin_until(executor, lambda: writer.get_subscription_count() >= 1)
        writer.publish(Float64(data=2.0))
        assert spin_until(executor, lambda: out == [2.0])
    finally:
        executor.shutdown()
        node.destroy_node()


def test_services_clients_and_coroutines(ros_context: object) -> None:
    server = Node('static_executor_server', context=ros_context)
    server.declare_parameter('gain', 3.5)
    client_node = Node('static_executor_client', context=ros_context)
    client = client_node.create_client(GetParameters, '/static_executor_server/get_parameters')
    done: list[float] = []

    async def on_message(msg: Float64) -> None:
        done.append(msg.data)

    client_node.create_subscription(Float64, '/static_executor/async', on_message, 10)
    publisher = server.create_publisher(Float64, '/static_executor/async', 10)
    executor = StaticExecutor(context=ros_context)
    executor.add_node(server)
    executor.add_node(client_node)
    try:
        assert spin_until(executor, client.service_is_ready)
        future = client.call_async(GetParameters.Request(names=['gain']))
        executor.spin_until_future_complete(future, timeout_sec=SPIN_TIMEOUT_S)
        assert future.done()
        assert future.result().values[0].double_value == 3.5
        assert spin_until(executor, lambda: publisher.get_subscription_count() >= 1)
        publisher.publish(Float64(data=2.0))
        assert spin_until(executor, lambda: done == [2.0])
    finally:
        executor.shutdown()
        client_node.destroy_node()
        server.destroy_node()


def test_spin_ends_on_context_shutdown() -> None:
    import rclpy
    from rclpy.context import Context

    context = Context()
    rclpy.init(context=context)
    node = Node('static_executor_shutdown', context=context)
    executor = StaticExecutor(context=context)
    executor.add_node(node)
    node.create_timer(0.01, lambda: rclpy.shutdown(context=context))
    try:
        executor.spin()             # returns, as rclpy's executors do
        with pytest.raises(ExternalShutdownException):
            executor.spin_once(timeout_sec=0.01)
    finally:
        executor.shutdown()
        node.destroy_node()
        rclpy.try_shutdown(context=context)
    assert not context.ok()


def test_wake_period_takes_a_burst_in_one_wake_up(ros_context: object) -> None:
    """With wake_period_s, messages that came while it waited are all taken, in order, by
    one spin_once; and wake-ups are at least a period apart."""
    node = Node('static_executor_burst', context=ros_context)
    received: list[float] = []
    node.create_subscription(Float64, '/static_executor/burst', lambda m: received.append(
        m.data), 100)
    publisher = node.create_publisher(Float64, '/static_executor/burst', 100)
    executor = StaticExecutor(context=ros_context, wake_period_s=0.05)
    executor.add_node(node)
    try:
        assert spin_until(executor, lambda: publisher.get_subscription_count() >= 1)
        executor.spin_once(timeout_sec=0.0)             # starts a period now
        for k in range(40):
            publisher.publish(Float64(data=float(k)))
        started = time.monotonic()
        while len(received) < 40 and time.monotonic() - started < SPIN_TIMEOUT_S:
            executor.spin_once(timeout_sec=1.0)
        waited = time.monotonic() - started
        assert received == [float(k) for k in range(40)]
        assert waited >= 0.04       # it let the period pass first (a lower bound: any load)
        executor.spin_once(timeout_sec=0.0)
    finally:
        executor.shutdown()
        node.destroy_node()
    with pytest.raises(ValueError, match='wake_period_s'):
        StaticExecutor(wake_period_s=-1.0)


def test_internals_present_and_fallback(ros_context: object, monkeypatch) -> None:
    """This rclpy has every internal the executor uses; without one, make_executor warns and
    gives rclpy's SingleThreadedExecutor instead of failing in the middle of a run."""
    from rclpy.executors import SingleThreadedExecutor

    from beam_msgs_py import static_executor
    executor = StaticExecutor(context=ros_context)
    assert executor.missing_internals() == []
    executor.shutdown()
    monkeypatch.delattr(static_executor._rclpy, 'WaitSet')
    with pytest.warns(RuntimeWarning, match='_rclpy.WaitSet'):
        fallback = static_executor.make_executor('static', ros_context)  # type: ignore
    assert type(fallback) is SingleThreadedExecutor
    fallback.shutdown()


def test_a_failed_take_during_shutdown_is_a_shutdown() -> None:
    """rclpy's SIGINT handler shuts the context down from its own thread; a take that fails
    meanwhile must end the spin as a shutdown (ExternalShutdownException), not as an error."""
    import threading

    import rclpy
    from rclpy.context import Context

    context = Context()
    rclpy.init(context=context)
    executor = StaticExecutor(context=context)
    try:
        started = time.monotonic()
        executor._raise_if_shutting_down(grace_s=0.05)      # still running: returns
        assert time.monotonic() - started >= 0.04
        threading.Timer(0.02, lambda: rclpy.shutdown(context=context)).start()
        with pytest.raises(ExternalShutdownException):     # returns when the timer fires
            executor._raise_if_shutting_down(grace_s=SPIN_TIMEOUT_S)
    finally:
        executor.shutdown()
        rclpy.try_shutdown(context=context)


def test_services_are_polled_and_answered(ros_context: object) -> None:
    """Services join a wait only every event_poll_period_s: a request to a node that has
    nothing else to do is answered all the same, because spin_once(None) returns by the
    next poll at the latest."""
    from rclpy.executors import SingleThreadedExecutor

    server = Node('static_executor_polled_server', context=ros_context)
    server.declare_parameter('gain', 2.5)
    server_executor = StaticExecutor(context=ros_context, event_poll_period_s=0.2)
    server_executor.add_node(server)
    client_node = Node('static_executor_polled_client', context=ros_context)
    client_executor = SingleThreadedExecutor(context=ros_context)
    client_executor.add_node(client_node)
    client = client_node.create_client(GetParameters,
                                       '/static_executor_polled_server/get_parameters')
    try:
        server_executor.spin_once(0.0)          # a poll now, the next one 0.2 s later
        assert client.wait_for_service(timeout_sec=SPIN_TIMEOUT_S)
        future = client.call_async(GetParameters.Request(names=['gain']))
        deadline = time.monotonic() + SPIN_TIMEOUT_S
        while not future.done():
            assert time.monotonic() < deadline, 'the request was never answered'
            server_executor.spin_once()         # no timeout: returns by the next poll
            client_executor.spin_once(0.0)
        assert future.result().values[0].double_value == 2.5  # type: ignore[union-attr]
    finally:
        server_executor.shutdown()
        client_executor.shutdown()
        client_node.destroy_node()
        server.destroy_node()


def test_qos_events_are_polled_not_lost(ros_context: object) -> None:
    """QoS event handlers join a wait only every event_poll_period_s, yet an event still
    reaches its callback: a best-effort writer and a reliable reader are incompatible."""
    from rclpy.event_handler import SubscriptionEventCallbacks
    from rclpy.qos import QoSProfile, ReliabilityPolicy

    node = Node('static_executor_events', context=ros_context)
    events: list[object] = []
    node.create_subscription(
        Float64, '/static_executor/events', lambda m: None,
        QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE),
        event_callbacks=SubscriptionEventCallbacks(incompatible_qos=events.append))
    executor = StaticExecutor(context=ros_context, event_poll_period_s=0.2)
    executor.add_node(node)
    other = Node('static_executor_events_writer', context=ros_context)
    try:
        executor.spin_once(0.0)
        other.create_publisher(Float64, '/static_executor/events', QoSProfile(
            depth=10, reliability=ReliabilityPolicy.BEST_EFFORT))
        # spin_once(None) returns by the next poll at the latest, with the event taken.
        assert spin_until(executor, lambda: len(events) >= 1)
    finally:
        executor.shutdown()
        node.destroy_node()
        other.destroy_node()


def test_event_poll_period_is_checked() -> None:
    with pytest.raises(ValueError, match='event_poll_period_s'):
        StaticExecutor(event_poll_period_s=-0.1)
