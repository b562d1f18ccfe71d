"""Offline throughput: 60 s of 1 kHz samples through every estimator with batch().

The samples come from the io_4_25 preset driven by a 7 Hz square wave (exact ZOH). Each
estimator is built as its node builds it (node parameter defaults) and run with batch().
Target: all of them together in <= 3 s (>= 20x real time). Prints only.
"""

from __future__ import annotations

import os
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


def defaults(parameters: dict) -> dict:
    values = {name: default for name, (default, _) in parameters.items()}
    return values


def main() -> int:
    samples = int(SECONDS * RATE_HZ)
    sim = PlantSimulation(PlantConfig(model='io_4_25', sample_rate_hz=RATE_HZ))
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
    for method in ('adaptive', 'gradient', 'ls'):
        values = dict(defaults(multi_mode_node.PARAMETERS), method=method)
        cases.append((f'multi_mode {method}', lambda v=values: (
            multi_mode_node.make_multi_mode(dt, v).batch(y, u))))
    print(f'batch() over {SECONDS:g} s of {RATE_HZ:g} Hz samples ({samples} samples)')
    print(f'{"estimator":<26} {"time [s]":>9} {"x real time":>12}')
    total = 0.0
    for name, run in cases:
        start = time.perf_counter()
        out = run()
        elapsed = time.perf_counter() - start
        total += elapsed
        bad = int(np.sum(~np.isfinite(out)))
        note = f'   ({bad} non-finite outputs!)' if bad else ''
        print(f'{name:<26} {elapsed:>9.3f} {SECONDS / elapsed:>12.0f}{note}')
    print(f'{"all together":<26} {total:>9.3f} {SECONDS / total:>12.0f}   (target <= 3 s)')
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
