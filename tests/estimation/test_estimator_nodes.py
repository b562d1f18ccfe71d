"""Estimator nodes in-process: their outputs equal batch() on the same samples, and bad
input (NaN, Inf, stamps that go backwards) never enters their state."""

from __future__ import annotations

import math
from typing import Any, Callable

from beam_msgs_py import contracts
from beam_msgs_py.serialized_writer import joint_state_writer
from beam_plant.plant_node import PlantNode
from conftest import spin_until
import numpy as np
from numpy.testing import assert_allclose
import pytest
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.serialization import serialize_message

from beam_estimation.differentiator_node import DifferentiatorNode, make_differentiator
from beam_estimation.differentiator_node import PARAMETERS as DIFF_PARAMETERS
from beam_estimation.estimator_node import all_finite
from beam_estimation.multi_mode_node import make_multi_mode, MultiModeEstimatorNode
from beam_estimation.multi_mode_node import PARAMETERS as MM_PARAMETERS
from beam_estimation.one_mode_node import make_chain, OneModeEstimatorNode
from beam_estimation.one_mode_node import PARAMETERS as ONE_MODE_PARAMETERS
from beam_estimation.unknown_dynamics_node import (
    make_unknown_dynamics_chain,
    UnknownDynamicsEstimatorNode,
)
from beam_estimation.unknown_dynamics_node import PARAMETERS as UD_PARAMETERS

RATE_HZ = 800.0
SAMPLES = 1200


def square_wave(index: int, amplitude_v: float = 0.5, frequency_hz: float = 7.0) -> float:
    """The excitation of the estimation runs, sampled at t_k."""
    return amplitude_v if np.sin(2 * np.pi * frequency_hz * index / RATE_HZ) >= 0 else -amplitude_v


class Collector(Node):
    """Closes the plant loop with a square wave and records topics as (stamp, values)."""

    def __init__(self, topics: list[contracts.TopicContract], excite: bool = True,
                 **kwargs: Any) -> None:
        super().__init__('collector', **kwargs)
        self.samples: list[tuple[int, np.ndarray]] = []
        self.got: dict[str, list[tuple[int, np.ndarray, list[str]]]] = {t.name: [] for t in topics}
        self.excite = excite
        self.pub = self.create_publisher(
            contracts.COMMAND.msg_type, contracts.COMMAND.name, contracts.COMMAND.qos)
        self.create_subscription(contracts.MEASUREMENT.msg_type, contracts.MEASUREMENT.name,
                                 self.on_sample, contracts.MEASUREMENT.qos)
        for topic in topics:
            self.create_subscription(topic.msg_type, topic.name,
                                     lambda m, name=topic.name: self.on_topic(name, m), topic.qos)

    def on_sample(self, msg: Any) -> None:
        try:
            stamp, values = contracts.MEASUREMENT.decode(msg)
        except contracts.NonFiniteSampleError:
            return
        if self.excite:
            index = len(self.samples)
            self.pub.publish(contracts.COMMAND.encode(stamp, [square_wave(index)]))
        self.samples.append((stamp, values))

    def on_topic(self, name: str, msg: Any) -> None:
        stamp = contracts.stamp_to_ns(msg.header.stamp)
        values = np.concatenate([np.asarray(msg.position), np.asarray(msg.velocity),
                                 np.asarray(msg.effort)])
        self.got[name].append((stamp, values, list(msg.name)))


def run_with_plant(ros_context: object, estimators: list[Node],
                   topics: list[contracts.TopicContract], plant_params: dict[str, Any]
                   ) -> Collector:
    params = dict(plant_params, mode='lockstep', sample_rate_hz=RATE_HZ,
                  duration_s=(SAMPLES - 1) / RATE_HZ, lockstep_timeout_s=5.0)
    plant = PlantNode(context=ros_context, parameter_overrides=[
        Parameter(k, value=v) for k, v in params.items()])
    collector = Collector(topics, context=ros_context)
    executor = SingleThreadedExecutor(context=ros_context)
    for node in [plant, collector, *estimators]:
        executor.add_node(node)
    try:
        done = spin_until(executor, lambda: plant.done and all(
            len(v) >= SAMPLES for v in collector.got.values()), timeout_s=120.0)
        assert done, {k: len(v) for k, v in collector.got.items()}
    finally:
        executor.shutdown()
        for node in [plant, collector, *estimators]:
            node.destroy_node()
    return collector


def defaults(parameters: dict[str, tuple[Any, Any]]) -> dict[str, Any]:
    """A node's parameter defaults, as its make_* function takes them."""
    return {name: default for name, (default, _) in parameters.items()}


CASES: dict[str, tuple[Callable[..., Node], list[contracts.TopicContract],
                       Callable[[np.ndarray, np.ndarray], np.ndarray]]] = {
    'differentiator': (
        DifferentiatorNode, [contracts.DIFFERENTIATOR_STATES],
        lambda y, u: make_differentiator(1 / RATE_HZ, defaults(DIFF_PARAMETERS)).batch(y)),
    'one_mode': (
        OneModeEstimatorNode,
        [contracts.ONE_MODE_STATES, contracts.ONE_MODE_PARAMETERS],
        lambda y, u: make_chain(1 / RATE_HZ, defaults(ONE_MODE_PARAMETERS)).batch(y, u)),
    'multi_mode': (
        MultiModeEstimatorNode, [contracts.MULTI_MODE_PARAMETERS],
        lambda y, u: make_multi_mode(1 / RATE_HZ, defaults(MM_PARAMETERS)).batch(y, u)),
    'usde': (
        UnknownDynamicsEstimatorNode, [contracts.DISTURBANCE_ESTIMATE],
        lambda y, u: make_unknown_dynamics_chain(
            1 / RATE_HZ, defaults(UD_PARAMETERS)).batch(y, u)),
}
# Columns of each topic compared with batch(): (topic's first columns, batch columns).
COLUMNS = {'differentiator': ([slice(0, 2)], slice(0, 2)),
           'one_mode': ([slice(0, 2), slice(0, 2)], slice(0, 4)),
           'multi_mode': ([slice(0, 7)], slice(0, 7)),
           'usde': ([slice(0, 3)], slice(0, 3))}


def published_matrix(collector: Collector, topics: list[contracts.TopicContract],
                     columns: list[slice]) -> np.ndarray:
    """Concatenate the first columns of each topic's values, sample by sample."""
    parts = []
    for topic, cols in zip(topics, columns):
        rows = collector.got[topic.name]
        parts.append(np.array([values[cols] for _, values, _ in rows]))
    return np.hstack(parts)


@pytest.mark.parametrize('case', sorted(CASES))
def test_estimator_node_equals_batch_on_plant_samples(ros_context: object, case: str) -> None:
    factory, topics, batch = CASES[case]
    estimator = factory(context=ros_context)
    collector = run_with_plant(ros_context, [estimator], topics, {'model': 'ch3_one_mode'})
    stamps = np.array([s for s, _ in collector.samples])
    y = np.array([v[0] for _, v in collector.samples])
    u = np.array([v[2] for _, v in collector.samples])
    reference = batch(y, u)
    for topic in topics:
        assert [s for s, _, _ in collector.got[topic.name]] == list(stamps[:SAMPLES])
    topic_columns, batch_columns = COLUMNS[case]
    published = published_matrix(collector, topics, topic_columns)
    expected = reference[:, batch_columns]
    assert_allclose(published, expected[:SAMPLES], rtol=1e-12, atol=1e-12)
    assert estimator.gate.counts['non_finite'] == 0


def seen_by(node: Any) -> int:
    """Samples an estimator node has judged so far (accepted or rejected)."""
    counts = node.gate.counts
    return counts['accepted'] + counts['non_finite'] + counts['not_later']


class Injector(Node):
    """Publishes a scripted measurement stream."""

    def __init__(self, **kwargs: Any) -> None:
        super().__init__('injector', **kwargs)
        self.pub = self.create_publisher(
            contracts.MEASUREMENT.msg_type, contracts.MEASUREMENT.name, contracts.MEASUREMENT.qos)

    def send(self, stamp_ns: int, values: list[float]) -> None:
        msg = contracts.MEASUREMENT.encode(stamp_ns, [0.0, 0.0, 0.0])
        msg.position = [float(v) for v in values]
        self.pub.publish(msg)


@pytest.mark.parametrize('case', sorted(CASES))
def test_bad_samples_never_enter_the_state(ros_context: object, case: str) -> None:
    factory, topics, batch = CASES[case]
    estimator = factory(context=ros_context)
    injector = Injector(context=ros_context)
    collector = Collector(topics, excite=False, context=ros_context)
    executor = SingleThreadedExecutor(context=ros_context)
    for node in (estimator, injector, collector):
        executor.add_node(node)
    period = contracts.sample_stamp_ns(1, RATE_HZ)
    t = np.arange(400) / RATE_HZ
    y = 0.01 * np.cos(39.15 * t) * np.exp(-0.4 * t)
    u = np.where(np.sin(2 * np.pi * 7 * t) >= 0, 5.0, -5.0)
    good = [(k * period, [y[k], 0.0, u[k]]) for k in range(t.size)]
    stream = []
    for k, sample in enumerate(good):
        stream.append(sample)
        if k % 50 == 10:
            stream.append((sample[0] + period // 2, [np.nan, 0.0, u[k]]))
        if k % 50 == 20:
            stream.append((sample[0] + period // 3, [y[k], 0.0, np.inf]))
        if k % 50 == 30:
            stream.append((sample[0] - 3 * period, [y[k] + 1.0, 0.0, u[k]]))  # backwards
        if k % 50 == 40:
            stream.append((sample[0], [y[k] - 1.0, 0.0, u[k]]))  # same stamp again
    try:
        assert spin_until(executor, lambda: injector.pub.get_subscription_count() >= 2, 10.0)
        for stamp, values in stream:
            seen = seen_by(estimator)
            injector.send(stamp, values)
            assert spin_until(executor, lambda: seen_by(estimator) > seen, timeout_s=10.0)
        assert spin_until(executor, lambda: all(
            len(v) >= len(good) for v in collector.got.values()), timeout_s=30.0)
    finally:
        executor.shutdown()
        for node in (estimator, injector, collector):
            node.destroy_node()
    counts = estimator.gate.counts
    assert counts['non_finite'] == 16 and counts['not_later'] == 16
    assert counts['accepted'] == len(good) and counts['bridged_samples'] == 0
    reference = batch(y, u)
    for topic in topics:
        rows = collector.got[topic.name]
        assert [s for s, _, _ in rows] == [s for s, _ in good]
        assert all(np.all(np.isfinite(values)) for _, values, _ in rows)
    first = np.array([values[:2] for _, values, _ in collector.got[topics[0].name]])
    assert_allclose(first, reference[:, :2], rtol=1e-12, atol=1e-12)


def test_gap_is_bridged_by_holding_the_last_sample(ros_context: object) -> None:
    estimator = DifferentiatorNode(context=ros_context, parameter_overrides=[
        Parameter('max_gap_samples', value=5)])
    injector = Injector(context=ros_context)
    collector = Collector([contracts.DIFFERENTIATOR_STATES], excite=False, context=ros_context)
    executor = SingleThreadedExecutor(context=ros_context)
    for node in (estimator, injector, collector):
        executor.add_node(node)
    period = contracts.sample_stamp_ns(1, RATE_HZ)
    y = 0.01 * np.cos(39.15 * np.arange(100) / RATE_HZ)
    kept = [k for k in range(100) if not 40 <= k < 43 and not 60 <= k < 80]
    try:
        assert spin_until(executor, lambda: injector.pub.get_subscription_count() >= 2, 10.0)
        for k in kept:
            seen = seen_by(estimator)
            injector.send(k * period, [y[k], 0.0, 0.0])
            assert spin_until(executor, lambda: seen_by(estimator) > seen, timeout_s=10.0)
        assert spin_until(executor, lambda: len(
            collector.got[contracts.DIFFERENTIATOR_STATES.name]) >= len(kept), 30.0)
    finally:
        executor.shutdown()
        for node in (estimator, injector, collector):
            node.destroy_node()
    counts = estimator.gate.counts
    assert counts['bridged_samples'] == 3 and counts['restarts'] == 1
    # Offline: hold sample 39 for the three missing ones, restart at sample 80.
    reference = make_differentiator(1 / RATE_HZ, defaults(DIFF_PARAMETERS))
    expected = []
    for k in range(80):
        if k in kept:
            expected.append(reference.step(y[k]))
        elif 40 <= k < 43:
            reference.step(y[39])
    reference.reset(keep_parameters=True)
    expected += [reference.step(y[k]) for k in range(80, 100)]
    got = np.array([v[:2] for _, v, _ in collector.got[contracts.DIFFERENTIATOR_STATES.name]])
    assert_allclose(got, np.array(expected), rtol=1e-12, atol=1e-12)


def test_runtime_gain_change_validated(ros_context: object) -> None:
    node = OneModeEstimatorNode(context=ros_context)
    try:
        bad = node.set_parameters([Parameter('filter_time_constant_s', value=-1.0)])[0]
        assert not bad.successful  # refused by the descriptor range
        bad = node.set_parameters([Parameter('differentiator_variant', value='magic')])[0]
        assert not bad.successful and 'differentiator_variant' in bad.reason
        good = node.set_parameters([Parameter('gamma_theta2', value=1e7)])[0]
        assert good.successful
    finally:
        node.destroy_node()


def test_runtime_max_gap_samples_reaches_the_gate(ros_context: object) -> None:
    node = DifferentiatorNode(context=ros_context)
    try:
        assert node.gate.max_gap_samples == 10
        assert node.set_parameters([Parameter('max_gap_samples', value=3)])[0].successful
        assert node.gate.max_gap_samples == 3
    finally:
        node.destroy_node()


def test_measurement_with_other_channels_is_rejected(ros_context: object) -> None:
    node = DifferentiatorNode(context=ros_context)
    try:
        msg = contracts.MEASUREMENT.encode(0, [0.0, 0.0, 0.0])
        msg.name = ['tip_displacement_m', 'strain', 'voltage']
        node.on_measurement(msg)
        msg = contracts.MEASUREMENT.encode(0, [0.0, 0.0, 0.0])
        msg.position = [0.0, 0.0]
        node.on_measurement(msg)
        msg = contracts.MEASUREMENT.encode(0, [0.0, float('nan'), 0.0])  # strain too
        node.on_measurement(msg)
        assert node.gate.counts['non_finite'] == 3 and node.gate.counts['accepted'] == 0
        # The same as the bytes the subscription delivers.
        for index, values in enumerate(([0.0, 0.0], [0.0, float('nan'), 0.0])):
            msg = contracts.MEASUREMENT.encode(index, [0.0, 0.0, 0.0])
            msg.position = values
            node.on_measurement(serialize_message(msg))
        msg = contracts.MEASUREMENT.encode(0, [0.0, 0.0, 0.0])
        msg.name = ['tip_displacement_m', 'strain', 'voltage']
        node.on_measurement(serialize_message(msg))
        assert node.gate.counts['non_finite'] == 6 and node.gate.counts['accepted'] == 0
    finally:
        node.destroy_node()


@pytest.mark.parametrize('factory', [DifferentiatorNode, OneModeEstimatorNode,
                                     UnknownDynamicsEstimatorNode, MultiModeEstimatorNode])
def test_measurement_bytes_give_what_message_objects_give(ros_context: object,
                                                          factory: Callable) -> None:
    """The measurement subscription takes bytes (read by one struct call); fed bytes, packed
    or as the middleware serialises an object, a node publishes what it publishes for
    message objects, bad samples included."""
    outputs: dict[str, list] = {'objects': [], 'packed': [], 'serialised': []}
    writer = joint_state_writer(contracts.MEASUREMENT)
    length = len(writer(0, [0.0, 0.0, 0.0]))          # what DDS delivers: no slack
    t = np.arange(120) / RATE_HZ
    samples = [[0.01 * math.cos(39.0 * x), 0.0, 5.0 if math.sin(44.0 * x) >= 0 else -5.0]
               for x in t]
    samples[40] = [math.nan, 0.0, 5.0]
    for kind, got in outputs.items():
        node = factory(context=ros_context, parameter_overrides=[
            Parameter('sample_rate_hz', value=RATE_HZ)])
        try:
            subscription = next(s for s in node.subscriptions
                                if s.topic_name == contracts.MEASUREMENT.name)
            assert subscription.raw
            node.publish_if_finite = (lambda stamp_ns, out, got=got: got.append(
                (stamp_ns, np.asarray(all_outputs(out), dtype=float).tolist())) or True)
            for index, values in enumerate(samples):
                stamp_ns = contracts.sample_stamp_ns(index, RATE_HZ)
                message = contracts.MEASUREMENT.encode(stamp_ns, [0.0, 0.0, 0.0])
                message.position = values
                node.on_measurement(message if kind == 'objects' else (
                    writer(stamp_ns, values) if kind == 'packed'
                    else serialize_message(message)[:length]))
            assert node.gate.counts['non_finite'] == 1
        finally:
            node.destroy_node()
    assert len(outputs['objects']) == len(samples) - 1
    assert outputs['packed'] == outputs['objects'] == outputs['serialised']


def all_outputs(outputs: Any) -> list[float]:
    """The numbers of a node's outputs (array, list, or tuple of them), flattened."""
    if isinstance(outputs, (tuple, list)) and outputs and not isinstance(outputs[0], float):
        return [v for item in outputs for v in np.asarray(item, dtype=float).reshape(-1)]
    return np.asarray(outputs, dtype=float).reshape(-1).tolist()


def test_all_finite_sees_through_an_overflowing_sum() -> None:
    assert all_finite(np.array([1e308, 1e308, -1.0]))
    assert not all_finite(np.array([1e308, np.inf, -1.0]))
    assert not all_finite((np.zeros(3), float('nan')))
    assert all_finite((np.zeros((2, 2)), 1.0, {'a': np.ones(2)}))


def test_multi_mode_node_publishes_batch_on_both_topics(ros_context: object) -> None:
    """Every published number of both multi-mode topics, two laws side by side and the
    extraction every third sample, equals batch() (the serialised writers included)."""
    from beam_plant.presets import make_preset
    from beam_plant.simulation import ExactSimulator

    count, rate_hz = 300, 1000.0
    k = np.arange(count)
    plant_input = np.where(((7 * k) % 1000) * 2 < 1000, 0.1, -0.1)
    y = ExactSimulator(make_preset('thesis_io_two_mode'), 1.0 / rate_hz).batch(plant_input)[:, 0]
    u = np.concatenate([[0.0], plant_input[:-1]])
    overrides = {'method': 'adaptive,ls', 'modal_every_n_samples': 3, 'sample_rate_hz': rate_hz}
    estimator = MultiModeEstimatorNode(context=ros_context, parameter_overrides=[
        Parameter(name, value=value) for name, value in overrides.items()])
    topics = [contracts.MULTI_MODE_PARAMETERS, contracts.MULTI_MODE_MODAL]
    collector = Collector(topics, excite=False, context=ros_context)
    executor = SingleThreadedExecutor(context=ros_context)
    executor.add_node(collector)
    try:
        assert spin_until(executor, lambda: all(
            publisher.get_subscription_count() >= 1
            for publisher in (estimator._pub_params, estimator._pub_modal)), 10.0)
        for index in range(count):
            estimator.on_measurement(contracts.MEASUREMENT.encode(
                contracts.sample_stamp_ns(index, rate_hz), [y[index], 0.0, u[index]]))
            executor.spin_once(timeout_sec=0.0)
        assert spin_until(executor, lambda: all(
            len(rows) >= count for rows in collector.got.values()), 30.0)
    finally:
        executor.shutdown()
        for node in (estimator, collector):
            node.destroy_node()
    assert estimator.algorithm.estimators['ls'].settings.modal_every_n_samples == 3
    values = dict(defaults(MM_PARAMETERS), **overrides)
    reference = make_multi_mode(1.0 / rate_hz, values)
    expected = reference.batch(y, u)
    names = reference.channel_names
    parameters = np.array([v for _, v, _ in collector.got[contracts.MULTI_MODE_PARAMETERS.name]])
    modal = np.array([v for _, v, _ in collector.got[contracts.MULTI_MODE_MODAL.name]])
    param_names = collector.got[contracts.MULTI_MODE_PARAMETERS.name][0][2]
    assert param_names == [n for n in names if not n.split('/')[1].startswith(
        ('omega', 'zeta', 'b_bar'))]
    assert np.array_equal(parameters, expected[:, [names.index(n) for n in param_names]])
    modal_columns = [names.index(f'{method}/{quantity}{i}{unit}')
                     for quantity, unit in (('omega', '_rad_per_s'), ('zeta', ''),
                                            ('b_bar', '_m_per_s2_V'))
                     for method in ('adaptive', 'ls') for i in (1, 2)]
    assert np.array_equal(modal, expected[:, modal_columns])
    assert np.any(modal[100:] != 0.0)
