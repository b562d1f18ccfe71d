"""The middleware settings every beam process starts with (beam_msgs_py.middleware)."""

from __future__ import annotations

from pathlib import Path
import subprocess
import sys
import time
import xml.etree.ElementTree as ElementTree

from beam_msgs_py.middleware import configure_middleware, PROFILE_PATH


def test_the_project_profile_is_set_unless_the_user_has_one() -> None:
    env: dict[str, str] = {}
    assert configure_middleware(env) == str(PROFILE_PATH)
    assert env == {'FASTRTPS_DEFAULT_PROFILES_FILE': str(PROFILE_PATH)}
    mine = {'FASTDDS_DEFAULT_PROFILES_FILE': '/etc/my_profile.xml'}
    assert configure_middleware(mine) == '/etc/my_profile.xml'
    assert mine == {'FASTDDS_DEFAULT_PROFILES_FILE': '/etc/my_profile.xml'}
    other = {'RMW_IMPLEMENTATION': 'rmw_cyclonedds_cpp'}
    assert configure_middleware(other) is None
    assert other == {'RMW_IMPLEMENTATION': 'rmw_cyclonedds_cpp'}


NAMESPACE = {'dds': 'http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles'}


def default_profile(kind: str) -> ElementTree.Element:
    """The project profile's ``kind`` element (participant, data_writer); it must be the
    default profile of its kind."""
    element = ElementTree.parse(PROFILE_PATH).getroot().find(f'dds:profiles/dds:{kind}',
                                                              NAMESPACE)
    assert element is not None and element.get('is_default_profile') == 'true'
    return element


def seconds(parent: ElementTree.Element, path: str) -> float:
    """The duration (``sec``, ``nanosec``) at ``path`` below ``parent`` [s]."""
    element = parent.find(path, NAMESPACE)
    assert element is not None
    sec = element.find('dds:sec', NAMESPACE)
    nanosec = element.find('dds:nanosec', NAMESPACE)
    return (int(sec.text or 0) if sec is not None else 0) + (
        int(nanosec.text or 0) * 1e-9 if nanosec is not None else 0.0)


def test_the_profile_drops_a_silent_participant_after_one_second() -> None:
    discovery = default_profile('participant').find(
        'dds:rtps/dds:builtin/dds:discovery_config', NAMESPACE)
    assert discovery is not None
    assert seconds(discovery, 'dds:leaseDuration') == 1.0
    assert seconds(discovery, 'dds:leaseAnnouncement') == 0.2


def test_the_profile_asks_for_acknowledgements_every_tenth_of_a_second() -> None:
    """A reader acknowledges when a writer's heartbeat asks: with Fast DDS's 3 s period a
    node waiting for its samples to be acknowledged (the plant at its end) waited up to 3 s
    for samples long delivered."""
    assert seconds(default_profile('data_writer'), 'dds:times/dds:heartbeatPeriod') == 0.1


def test_a_subscriber_killed_with_sigkill_is_dropped_within_seconds(ros_context: object,
                                                                      tmp_path: Path) -> None:
    """The profile is in effect in a node's process: a recorder killed with SIGKILL stops
    being a matched subscriber of a writer within a few seconds (its 1 s lease), where
    Fast DDS's own 20 s lease kept the writer sending to its dead port for 20 s. The bound
    is ten times the lease, so that only a profile that is not applied fails it."""
    from rclpy.node import Node

    from beam_msgs_py import contracts

    node = Node('middleware_test_writer', context=ros_context)
    publisher = contracts.MEASUREMENT.create_publisher(node)
    recorder = subprocess.Popen(
        [sys.executable, '-m', 'beam_bringup.recorder', '--ros-args', '-p',
         f'output:={tmp_path / "bag"}', '-p', f'topics:=[{contracts.MEASUREMENT.name}]'],
        stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    try:
        deadline = time.monotonic() + 60.0
        while publisher.get_subscription_count() < 1:
            assert time.monotonic() < deadline, 'the recorder never subscribed'
            assert recorder.poll() is None, recorder.stderr.read() if recorder.stderr else ''
            time.sleep(0.05)
        recorder.kill()
        recorder.wait(timeout=10.0)
        killed = time.monotonic()
        while publisher.get_subscription_count() > 0 and time.monotonic() - killed < 30.0:
            time.sleep(0.05)
        dropped_after = time.monotonic() - killed
        still_matched = publisher.get_subscription_count()
    finally:
        if recorder.poll() is None:
            recorder.kill()
        node.destroy_node()
    assert still_matched == 0, 'the dead subscriber was never dropped'
    assert dropped_after < 10.0, f'dead subscriber still matched after {dropped_after:.1f} s'
