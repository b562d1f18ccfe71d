"""qos_with_depth: only the depth of a KEEP_LAST profile changes."""

from __future__ import annotations

from beam_msgs_py import contracts
from rclpy.qos import HistoryPolicy, QoSProfile


def test_depth_only() -> None:
    shallow = contracts.qos_with_depth(contracts.SAMPLE_QOS, 200)
    assert shallow.depth == 200
    for policy in ('history', 'reliability', 'durability'):
        assert getattr(shallow, policy) == getattr(contracts.SAMPLE_QOS, policy)
    assert contracts.SAMPLE_QOS.depth == 5000          # the contract itself is untouched
    assert contracts.qos_with_depth(contracts.SAMPLE_QOS, 0) is contracts.SAMPLE_QOS
    keep_all = QoSProfile(history=HistoryPolicy.KEEP_ALL, depth=1)
    assert contracts.qos_with_depth(keep_all, 200) is keep_all
