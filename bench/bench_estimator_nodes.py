"""Cost of each estimator node's measurement callback, per sample.

Each node is built in-process and its ``on_measurement`` callback is called directly with
prepared measurements of a 7 Hz square-wave run of the one-mode plant, so the figure is the
whole callback: decode, admission, the algorithm, encode and publish (no subscriber). The
measurements are the bytes the subscription delivers (as the plant packs them); the column
"objects" feeds message objects instead (the general decode; rclpy would have spent about
13 us more per sample deserialising them, in the executor, not counted here). The
target is <= 50 us per sample for each node, so that all of them fit in the 1250 us of an
800 Hz loop. The multi-mode laws are also timed with ``modal_every_n_samples`` = 4 (the
extraction at every fourth sample). ``--repeats N`` builds each node N times (alternating
bytes and objects) and prints the best and the median pass: the best is the cost of the code,
the median what this virtual machine gave (it has slow phases of seconds, in which the same
pass takes up to 1.5x as long). Prints only.
"""

from __future__ import annotations

import argparse
import os
import statistics
import time

os.environ.setdefault('OPENBLAS_NUM_THREADS', '1')
os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')

from beam_msgs_py import contracts  # noqa: E402
from beam_msgs_py.serialized_writer import joint_state_writer  # noqa: E402
from beam_plant.plant import PlantConfig, PlantSimulation  # noqa: E402
import numpy as np  # noqa: E402
import rclpy  # noqa: E402
from rclpy.context import Context  # noqa: E402
from rclpy.parameter import Parameter  # noqa: E402

SAMPLES = 4000
RATE_HZ = 800.0


def node_factories() -> list[tuple[str, object, list[Parameter]]]:
    from beam_estimation.differentiator_node import DifferentiatorNode
    from beam_estimation.one_mode_node import OneModeEstimatorNode
    from beam_estimation.unknown_dynamics_node import UnknownDynamicsEstimatorNode

    cases: list[tuple[str, object, list[Parameter]]] = [
        ('differentiator', DifferentiatorNode, []),
        ('one_mode_estimator', OneModeEstimatorNode, []),
    ]
    for method in ('usde', 'eso', 'rbfnn'):
        cases.append((f'unknown_dynamics {method}', UnknownDynamicsEstimatorNode,
                      [Parameter('method', value=method)]))
    try:
        from beam_estimation.multi_mode_node import MultiModeEstimatorNode
    except ImportError:
        return cases
    for method in ('adaptive', 'gradient', 'ls', 'adaptive,gradient,ls'):
        cases.append((f'multi_mode {method}', MultiModeEstimatorNode,
                      [Parameter('method', value=method)]))
    for method in ('adaptive', 'ls'):
        cases.append((f'multi_mode {method}, modal every 4', MultiModeEstimatorNode,
                      [Parameter('method', value=method),
                       Parameter('modal_every_n_samples', value=4)]))
    return cases


def messages() -> list[object]:
    sim = PlantSimulation(PlantConfig(model='ch3_one_mode'))
    k = np.arange(SAMPLES)
    commands = np.where(np.sin(2 * np.pi * 7 * k / RATE_HZ) >= 0, 0.5, -0.5)
    measured, _ = sim.batch(commands)
    return [contracts.MEASUREMENT.encode(contracts.sample_stamp_ns(i, RATE_HZ), row)
            for i, row in enumerate(measured)]


def packed(msgs: list[object]) -> list[bytes]:
    """The measurements as the plant publishes them (and a raw subscription delivers)."""
    write = joint_state_writer(contracts.MEASUREMENT)
    return [write(contracts.stamp_to_ns(msg.header.stamp), list(msg.position))
            for msg in msgs]


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--repeats', type=int, default=5,
                        help='passes over the messages, each with a new node; the best and the '
                             'median are printed (default 5)')
    args = parser.parse_args(argv)
    objects = messages()
    inputs = {'bytes': packed(objects), 'objects': objects}
    context = Context()
    rclpy.init(context=context)
    print(f'Estimator node callbacks, {SAMPLES} samples each (target <= 50 us/sample)'
          + f', best and median of {max(1, args.repeats)} passes; "objects": best pass fed '
          'message objects')
    print(f'{"node":<38} {"best":>8} {"median":>8} {"objects":>8} {"published":>10}')
    print(f'{"":<38} {"[us/sample]":>26}')
    try:
        for name, factory, params in node_factories():
            costs: dict[str, list[float]] = {kind: [] for kind in inputs}
            published = []
            for _ in range(max(1, args.repeats)):
                for kind, msgs in inputs.items():
                    node = factory(context=context, parameter_overrides=params)  # type: ignore
                    callback = node.on_measurement
                    start = time.perf_counter()
                    for msg in msgs:
                        callback(msg)
                    costs[kind].append((time.perf_counter() - start) / SAMPLES)
                    published.append(node.counters['published'])
                    node.destroy_node()
            best, median = min(costs['bytes']), statistics.median(costs['bytes'])
            print(f'{name:<38} {best * 1e6:>8.1f} {median * 1e6:>8.1f} '
                  f'{min(costs["objects"]) * 1e6:>8.1f} {min(published):>10}')
    finally:
        rclpy.try_shutdown(context=context)
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
