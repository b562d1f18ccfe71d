"""Offline throughput: 60 s of 1 kHz samples through every estimator with batch().

The samples come from the thesis_io_two_mode preset driven by a 7 Hz square wave (exact ZOH). Each
estimator is built as its node builds it (node parameter defaults) and run with batch().
Target (issue 11): all of them together (differentiator, one-mode, USDE, ESO, RBFNN and the
three multi-mode laws) at least 20x faster than real time, i.e. in <= 3 s. The three
multi-mode laws are timed each on its own (a node per law) and side by side (one node with
``method:=adaptive,gradient,ls``, which computes the filters, P, Q and lambda_min(P) once
for the three); the total is given both ways. Each case first runs once on 1 s of the
samples (compiled kernels load from their cache there). ``--repeats N`` reports the median
of N runs of each case, the cases taken in turn. Prints only.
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
TARGET_FACTOR = 20.0
WARMUP_SAMPLES = 1000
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
        ('differentiator', lambda n=samples: differentiator_node.make_differentiator(
            dt, defaults(differentiator_node.PARAMETERS)).batch(y[:n])),
        ('one_mode chain', lambda n=samples: one_mode_node.make_chain(
            dt, defaults(one_mode_node.PARAMETERS)).batch(y[:n], u[:n])),
    ]
    for method in ('usde', 'eso', 'rbfnn'):
        values = dict(defaults(unknown_dynamics_node.PARAMETERS), method=method)
        cases.append((f'unknown_dynamics {method}', lambda n=samples, v=values: (
            unknown_dynamics_node.make_unknown_dynamics_chain(dt, v).batch(y[:n], u[:n]))))
    for method in LAWS + (SIDE_BY_SIDE,):
        values = dict(defaults(multi_mode_node.PARAMETERS), method=method)
        cases.append((f'multi_mode {method}', lambda n=samples, v=values: (
            multi_mode_node.make_multi_mode(dt, v).batch(y[:n], u[:n]))))
    for _, run in cases:
        run(WARMUP_SAMPLES)
    print(f'batch() over {SECONDS:g} s of {RATE_HZ:g} Hz samples ({samples} samples)'
          + (f', median of {args.repeats} runs' if args.repeats > 1 else ''))
    print(f'load {os.getloadavg()[0]:.2f}; "cpu" is the CPU time of this process, which '
          'a loaded machine inflates less than the wall time')
    print(f'{"estimator":<34} {"time [s]":>9} {"x real time":>12} {"cpu [s]":>9}')
    elapsed: dict[str, list[float]] = {name: [] for name, _ in cases}
    cpu: dict[str, list[float]] = {name: [] for name, _ in cases}
    bad: dict[str, int] = {}
    for _ in range(max(1, args.repeats)):
        for name, run in cases:
            start, start_cpu = time.perf_counter(), time.process_time()
            out = run()
            elapsed[name].append(time.perf_counter() - start)
            cpu[name].append(time.process_time() - start_cpu)
            bad[name] = int(np.sum(~np.isfinite(out)))
    times = {name: statistics.median(values) for name, values in elapsed.items()}
    cpu_times = {name: statistics.median(values) for name, values in cpu.items()}
    for name, _ in cases:
        note = f'   ({bad[name]} non-finite outputs!)' if bad[name] else ''
        print(f'{name:<34} {times[name]:>9.3f} {SECONDS / times[name]:>12.0f} '
              f'{cpu_times[name]:>9.3f}{note}')
    for label, law_cases in (('all together, laws side by side', [SIDE_BY_SIDE]),
                             ('all together, a node per law', list(LAWS))):
        chosen = [name for name in times if not name.startswith('multi_mode')] + [
            f'multi_mode {law}' for law in law_cases]
        total = sum(times[name] for name in chosen)
        total_cpu = sum(cpu_times[name] for name in chosen)
        verdict = 'PASS' if SECONDS / total >= TARGET_FACTOR else 'FAIL'
        print(f'{label:<34} {total:>9.3f} {SECONDS / total:>12.0f} {total_cpu:>9.3f}   '
              f'(target >= {TARGET_FACTOR:g}x: {verdict}; on CPU time '
              f'{SECONDS / total_cpu:.0f}x)')
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
