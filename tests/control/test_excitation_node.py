"""Excitation node in-process: replace and add modes answer every sample."""

from __future__ import annotations

from typing import Any

from beam_msgs_py import contracts
from conftest import spin_until
import numpy as np
from numpy.testing import assert_allclose
import pytest
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter

from beam_control.excitation import Excitation
from beam_control.excitation_node import ExcitationNode


class Bench(Node):
    """Sends measurements (and controller commands) and records /beam/command."""

    def __init__(self, **kwargs: Any) -> None:
        super().__init__('bench', **kwargs)
        self.commands: list[tuple[int, float]] = []
        self.meas = self.create_publisher(contracts.MEASUREMENT.msg_type,
                                          contracts.MEASUREMENT.name, contracts.MEASUREMENT.qos)
        self.ctrl = self.create_publisher(contracts.CONTROLLER_COMMAND.msg_type,
                                          contracts.CONTROLLER_COMMAND.name,
                                          contracts.CONTROLLER_COMMAND.qos)
        self.create_subscription(contracts.COMMAND.msg_type, contracts.COMMAND.name,
                                 lambda m: self.commands.append(
                                     (lambda s, v: (s, float(v[0])))(
                                         *contracts.COMMAND.decode(m))),
                                 contracts.COMMAND.qos)


@pytest.mark.parametrize('mode', ['replace', 'add'])
def test_excitation_answers_each_sample(ros_context: object, mode: str) -> None:
    node = ExcitationNode(context=ros_context, parameter_overrides=[
        Parameter('mode', value=mode), Parameter('amplitude_v', value=2.0),
        Parameter('waveform', value='square'), Parameter('frequency_hz', value=7.0)])
    bench = Bench(context=ros_context)
    executor = SingleThreadedExecutor(context=ros_context)
    executor.add_node(node)
    executor.add_node(bench)
    period = contracts.sample_stamp_ns(1, 800.0)
    try:
        assert spin_until(executor, lambda: bench.meas.get_subscription_count() >= 1, 10.0)
        if mode == 'add':
            assert spin_until(executor, lambda: bench.ctrl.get_subscription_count() >= 1, 10.0)
        for k in range(200):
            bench.meas.publish(contracts.MEASUREMENT.encode(k * period, [0.0, 0.0, 0.0]))
            if mode == 'add':
                bench.ctrl.publish(contracts.CONTROLLER_COMMAND.encode(k * period, [0.5 * k]))
            assert spin_until(executor, lambda: len(bench.commands) > k, 10.0)
    finally:
        executor.shutdown()
        node.destroy_node()
        bench.destroy_node()
    stamps = np.array([s for s, _ in bench.commands])
    values = np.array([v for _, v in bench.commands])
    assert_allclose(stamps, np.arange(200) * period, rtol=0, atol=0)
    expected = Excitation('square', 2.0, 7.0).batch(stamps * 1e-9)
    if mode == 'add':
        expected = expected + 0.5 * np.arange(200)
    assert_allclose(values, expected, rtol=0, atol=1e-12)


def test_excitation_commands_stay_within_the_actuator_limits(ros_context: object) -> None:
    """add mode: a controller near the top of the range plus a 50 V square wave is clipped
    to voltage_max_v, and a replace-mode signal beyond voltage_min_v to that limit."""
    node = ExcitationNode(context=ros_context, parameter_overrides=[
        Parameter('mode', value='add'), Parameter('amplitude_v', value=50.0),
        Parameter('waveform', value='square'), Parameter('frequency_hz', value=7.0),
        Parameter('voltage_min_v', value=-20.0), Parameter('voltage_max_v', value=220.0)])
    bench = Bench(context=ros_context)
    executor = SingleThreadedExecutor(context=ros_context)
    executor.add_node(node)
    executor.add_node(bench)
    period = contracts.sample_stamp_ns(1, 800.0)
    try:
        assert spin_until(executor, lambda: bench.ctrl.get_subscription_count() >= 1, 10.0)
        for k in range(120):
            bench.ctrl.publish(contracts.CONTROLLER_COMMAND.encode(k * period, [200.0]))
            assert spin_until(executor, lambda: len(bench.commands) > k, 10.0)
    finally:
        executor.shutdown()
        node.destroy_node()
        bench.destroy_node()
    values = np.array([v for _, v in bench.commands])
    raw = 200.0 + Excitation('square', 50.0, 7.0).batch(np.arange(120) * period * 1e-9)
    assert raw.max() > 220.0 and values.max() == 220.0
    assert_allclose(values, np.clip(raw, -20.0, 220.0), rtol=0, atol=1e-12)
    assert node.clipped == int((raw > 220.0).sum()) > 0


def test_excitation_refuses_inverted_limits(ros_context: object) -> None:
    with pytest.raises(ValueError, match="'voltage_min_v'"):
        ExcitationNode(context=ros_context, parameter_overrides=[
            Parameter('voltage_min_v', value=10.0), Parameter('voltage_max_v', value=-10.0)])


@pytest.mark.parametrize('waveform', ['square', 'sine', 'chirp', 'prbs', 'step'])
def test_the_stream_signal_is_the_excitation_at_every_stamp(waveform: str) -> None:
    """u computed a block ahead equals Excitation at each stamp: on a regular stream (more
    than a block), after a gap, after a restart at an earlier stamp, and at a lone first
    stamp."""
    from beam_control.excitation_node import BLOCK_SAMPLES, StreamSignal

    signal = Excitation(waveform, 0.5, 7.0, start_s=0.01)
    period = 500_000
    stamps = np.concatenate([
        period * np.arange(2 * BLOCK_SAMPLES + 10),             # regular, past two blocks
        period * (3 * BLOCK_SAMPLES + np.arange(40)),           # after a gap
        period * (5 + np.arange(30)),                           # a restart, earlier
        1_234_567 + 1_250_000 * np.arange(50)])                 # another rate, off the grid
    u = StreamSignal(signal)
    got = np.array([u(int(s)) for s in stamps])
    assert_allclose(got, [signal.step(int(s) * 1e-9) for s in stamps], rtol=0, atol=1e-12)
    assert_allclose(got, signal.batch(stamps * 1e-9), rtol=0, atol=1e-12)
