"""LogThrottle: one message per key and period, the skipped ones counted."""

from __future__ import annotations

from beam_msgs_py.log_throttle import LogThrottle


class FakeLogger:
    def __init__(self) -> None:
        self.lines: list[tuple[str, str]] = []

    def info(self, message: str) -> None:
        self.lines.append(('info', message))

    def warning(self, message: str) -> None:
        self.lines.append(('warning', message))


def test_one_message_per_key_and_period(monkeypatch: object) -> None:
    now = [100.0]
    monkeypatch.setattr('beam_msgs_py.log_throttle.time.monotonic', lambda: now[0])
    logger = FakeLogger()
    log = LogThrottle(logger, period_s=1.0)
    assert log.warning('trip', 'tripped')
    assert not log.warning('trip', 'tripped')
    assert log.info('back', 'back')              # another key is independent
    now[0] += 0.5
    assert not log.warning('trip', 'tripped')
    now[0] += 0.6
    assert log.warning('trip', 'tripped')
    assert logger.lines == [('warning', 'tripped'), ('info', 'back'),
                            ('warning', 'tripped (2 similar messages left out)')]
    assert log.skipped == {}


def test_levels_mix_on_an_rclpy_logger(ros_context: object) -> None:
    from rclpy.node import Node

    node = Node('log_throttle_test', context=ros_context)
    try:
        log = LogThrottle(node.get_logger(), period_s=0.0)
        for _ in range(2):      # rclpy refuses a second severity from one calling line
            assert log.info('a', 'an info line')
            assert log.warning('b', 'a warning line')
    finally:
        node.destroy_node()
