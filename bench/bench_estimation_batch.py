"""Offline throughput: 60 s of 1 kHz samples through every estimator with batch().

The samples come from the thesis_io_two_mode preset driven by a 7 Hz square wave (exact ZOH). Each
estimator is built as its node builds it (node parameter defaults) and run with batch().
Target: all of them together in <= 3 s (>= 20x real time). The three multi-mode laws are
timed each on its own (a node per law) and side by side (one node with
``method:=adaptive,gradient,ls``, which computes the filters, P, Q and lambda_min(P) once
for the three); the total is given both ways. ``--repeats N`` reports the median of N runs
of each case. Prints only.
"""

from __future__ import annotations

import argparse
import os
import statistics
import time

os.environ.setdefault('OPENBLAS_NUM_THREADS', '1')

from beam_estimation import (  # noqa: E402
    differentiator_node,
    multi_mode_node,
    one_mode_node,
    unknown_dynamics_node,  # noqa: E402
)
from beam_plant.plant import PlantConfig, PlantSimulation  # noqa: E402
import numpy as np  # noqa: E402

RATE_HZ = 1000.0
SECONDS = 60.0
LAWS = ('adaptive', 'gradient', 'ls')
SIDE_BY_SIDE = ','.join(LAWS)


def defaults(parameters: dict) -> dict:
    values = {name: default for name, (default, _) in parameters.items()}
    return values


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--repeats', type=int, default=1,
                        help='runs of each case; the median is printed (default 1)')
    args = parser.parse_args(argv)
    samples = int(SECONDS * RATE_HZ)
    sim = PlantSimulation(PlantConfig(model='thesis_io_two_mode', sample_rate_hz=RATE_HZ))
    k = np.arange(samples)
    measured, _ = sim.batch(np.where(np.sin(2 * np.pi * 7 * k / RATE_HZ) >= 0, 0.1, -0.1))
    y, u = measured[:, 0], measured[:, 2]
    dt = 1.0 / RATE_HZ
    cases = [
        ('differentiator', lambda: differentiator_node.make_differentiator(
            dt, defaults(differentiator_node.PARAMETERS)).batch(y)),
        ('one_mode chain', lambda: one_mode_node.make_chain(
            dt, defaults(one_mode_node.PARAMETERS)).batch(y, u)),
    ]
    for method in ('usde', 'eso', 'rbfnn'):
        values = dict(defaults(unknown_dynamics_node.PARAMETERS), method=method)
        cases.append((f'unknown_dynamics {method}', lambda v=values: (
            unknown_dynamics_node.make_unknown_dynamics_chain(dt, v).batch(y, u))))
    for method in LAWS + (SIDE_BY_SIDE,):
        values = dict(defaults(multi_mode_node.PARAMETERS), method=method)
        cases.append((f'multi_mode {method}', lambda v=values: (
            multi_mode_node.make_multi_mode(dt, v).batch(y, u))))
    print(f'batch() over {SECONDS:g} s of {RATE_HZ:g} Hz samples ({samples} samples)'
          + (f', median of {args.repeats} runs' if args.repeats > 1 else ''))
    print(f'{"estimator":<34} {"time [s]":>9} {"x real time":>12}')
    times = {}
    for name, run in cases:
        elapsed = []
        for _ in range(max(1, args.repeats)):
            start = time.perf_counter()
            out = run()
            elapsed.append(time.perf_counter() - start)
        times[name] = statistics.median(elapsed)
        bad = int(np.sum(~np.isfinite(out)))
        note = f'   ({bad} non-finite outputs!)' if bad else ''
        print(f'{name:<34} {times[name]:>9.3f} {SECONDS / times[name]:>12.0f}{note}')
    others = sum(t for name, t in times.items() if not name.startswith('multi_mode'))
    together = others + times[f'multi_mode {SIDE_BY_SIDE}']
    apart = others + sum(times[f'multi_mode {law}'] for law in LAWS)
    print(f'{"all together, laws side by side":<34} {together:>9.3f} {SECONDS / together:>12.0f}'
          '   (target <= 3 s)')
    print(f'{"all together, a node per law":<34} {apart:>9.3f} {SECONDS / apart:>12.0f}')
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
