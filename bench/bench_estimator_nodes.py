"""Cost of every estimator node's and every controller law node's callback, as a ratio.

Each node is built in-process and its ``on_measurement`` callback is called directly, so
the figure is the whole callback: decode, admission, the algorithm, encode and publish (no
subscriber). Estimator nodes get the bytes the plant publishes (a 7 Hz square-wave run of
the one-mode plant), controller nodes those of a closed-loop usde run, packed likewise
(``bench_controller.py``). Every callback is timed on its own; a node's figure is the
median over its samples. With ``--repeats N`` every node runs once per pass, in turn; a
node's ratio is its median over the differentiator node's in the same pass (seconds apart,
so that a slow phase of the machine touches both), and the figures printed are the medians
over the N passes. The target: every node within 3x of the differentiator node. Prints
only.

Run: ``.venv/bin/python bench/bench_estimator_nodes.py [--repeats N] [--samples N]``.
"""

from __future__ import annotations

import argparse
import os
import statistics
from typing import Any, Callable

os.environ.setdefault('OPENBLAS_NUM_THREADS', '1')
os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
os.environ.setdefault('ROS_DOMAIN_ID', str(101 + os.getpid() % 100))

from beam_control.controller_node import ControllerNode  # noqa: E402
from beam_control.controllers import LAWS  # noqa: E402
from beam_msgs_py import contracts  # noqa: E402
from beam_msgs_py.serialized_writer import joint_state_writer  # noqa: E402
from beam_plant.plant import PlantConfig, PlantSimulation  # noqa: E402
import bench_controller  # noqa: E402
import numpy as np  # noqa: E402
import rclpy  # noqa: E402
from rclpy.context import Context  # noqa: E402
from rclpy.parameter import Parameter  # noqa: E402

RATE_HZ = 800.0
TARGET_RATIO = 3.0
REFERENCE = 'differentiator'
WARMUP_SAMPLES = 200


def estimator_cases() -> list[tuple[str, Any, list[Parameter]]]:
    """(name, node class, parameters) of every estimator node configuration timed."""
    from beam_estimation.differentiator_node import DifferentiatorNode
    from beam_estimation.multi_mode_node import MultiModeEstimatorNode
    from beam_estimation.one_mode_node import OneModeEstimatorNode
    from beam_estimation.unknown_dynamics_node import UnknownDynamicsEstimatorNode

    cases: list[tuple[str, Any, list[Parameter]]] = [
        (REFERENCE, DifferentiatorNode, []),
        ('one_mode_estimator', OneModeEstimatorNode, []),
    ]
    for method in ('usde', 'eso', 'rbfnn'):
        cases.append((f'unknown_dynamics {method}', UnknownDynamicsEstimatorNode,
                      [Parameter('method', value=method)]))
    for method in ('adaptive', 'gradient', 'ls', 'adaptive,gradient,ls'):
        cases.append((f'multi_mode {method}', MultiModeEstimatorNode,
                      [Parameter('method', value=method)]))
    cases.append(('multi_mode adaptive, modal every 4', MultiModeEstimatorNode,
                  [Parameter('method', value='adaptive'),
                   Parameter('modal_every_n_samples', value=4)]))
    return cases


def controller_parameters(law: str) -> list[Parameter]:
    """The parameters bench_controller.py gives the controller node for ``law``."""
    params = [Parameter(name, value=value)
              for name, value in bench_controller.CONTROLLER_OVERRIDES.items()]
    params.append(Parameter('law', value=law))
    # A watchdog longer than the run: the node is called, not spun, so its timers never fire.
    params.append(Parameter('stale_after_samples', value=10_000_000))
    return params


def estimator_messages(samples: int) -> list[bytes]:
    """Measurements of the one-mode plant under a 7 Hz square wave, packed as published."""
    sim = PlantSimulation(PlantConfig(model='ch3_one_mode'))
    k = np.arange(samples)
    commands = np.where(np.sin(2 * np.pi * 7 * k / RATE_HZ) >= 0, 0.5, -0.5)
    measured, _ = sim.batch(commands)
    write = joint_state_writer(contracts.MEASUREMENT)
    return [write(contracts.sample_stamp_ns(i, RATE_HZ), list(row))
            for i, row in enumerate(measured)]


def controller_messages(samples: int) -> list[bytes]:
    """Measurements of a closed-loop usde run (bench_controller.py's signal), packed as
    published: the controller's subscription takes bytes, as the estimators' do."""
    tip_m, applied_v = bench_controller.record_signal(samples)
    write = joint_state_writer(contracts.MEASUREMENT)
    return [write(contracts.sample_stamp_ns(k, RATE_HZ), [tip_m[k], 0.0, applied_v[k]])
            for k in range(samples)]


def time_callback(make: Callable[[], Any], messages: list[Any]) -> tuple[float, int]:
    """Median duration [us] of ``on_measurement`` over ``messages`` (after a warm-up on a
    node of its own), and the samples the timed node published or answered."""
    warm = make()
    for msg in messages[:WARMUP_SAMPLES]:
        warm.on_measurement(msg)
    warm.destroy_node()
    node = make()
    try:
        durations = bench_controller.time_calls(node.on_measurement, messages)
        counters = node.counters
        done = int(counters.get('published', counters.get('samples', 0)))
        return float(np.median(durations)) * 1e-3, done
    finally:
        node.destroy_node()


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--repeats', type=int, default=5,
                        help='passes over all nodes; the medians over them are reported '
                             '(default 5)')
    parser.add_argument('--samples', type=int, default=4000,
                        help='samples per node and pass (default 4000)')
    args = parser.parse_args(argv)
    estimator_inputs = estimator_messages(args.samples)
    control_inputs = controller_messages(args.samples)
    context = Context()
    rclpy.init(context=context, args=['--ros-args', '--log-level', 'warn'])
    cases: list[tuple[str, Callable[[], Any], list[Any]]] = []
    for name, factory, params in estimator_cases():
        cases.append((name, lambda f=factory, p=params: f(context=context,
                                                          parameter_overrides=p),
                      estimator_inputs))
    for law in LAWS:
        cases.append((f'controller {law}', lambda law=law: ControllerNode(
            context=context, parameter_overrides=controller_parameters(law)),
            control_inputs))
    medians: dict[str, list[float]] = {name: [] for name, _, _ in cases}
    done: dict[str, int] = {}
    try:
        for _ in range(max(1, args.repeats)):
            for name, make, messages in cases:
                median, done[name] = time_callback(make, messages)
                medians[name].append(median)
    finally:
        rclpy.try_shutdown(context=context)
    passes = len(medians[REFERENCE])
    print(f'Node callbacks, median per sample of {args.samples} samples; medians over '
          f'{passes} passes of the time and of the ratio to the {REFERENCE} node in the '
          f'same pass; load {os.getloadavg()[0]:.2f}; target: within {TARGET_RATIO:g}x')
    print(f'{"node":<40} {"median [us]":>11} {"ratio":>7} {"target":>7} {"samples":>8}')
    failed = 0
    for name, _, _ in cases:
        median = statistics.median(medians[name])
        ratio = statistics.median(
            mine / theirs for mine, theirs in zip(medians[name], medians[REFERENCE]))
        verdict = 'PASS' if ratio <= TARGET_RATIO else 'FAIL'
        failed += verdict == 'FAIL'
        print(f'{name:<40} {median:>11.1f} {ratio:>6.2f}x {verdict:>7} {done[name]:>8}')
    print(f'{len(cases) - failed} of {len(cases)} nodes within {TARGET_RATIO:g}x of the '
          f'{REFERENCE} node')
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
