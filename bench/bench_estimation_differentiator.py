"""Per-step cost and batch throughput of the Levant differentiator and the one-mode estimator.

Plain script: prints a table, asserts nothing. The signal is the Ch. 3 one-mode plant
(released at 0.01 m, 7 Hz 10 V square wave) sampled at 1 kHz for 60 s; only the algorithms
are timed, not the plant. Target: batch over the 60 s for all four estimators together
<= 3 s. Run from the repository root with ``.venv/bin/python
bench/bench_estimation_differentiator.py`` (OPENBLAS_NUM_THREADS=1 for steady numbers).
"""

from __future__ import annotations

import os
import time
from typing import Callable

from beam_estimation.differentiator import DifferentiatorSettings, LevantDifferentiator
from beam_estimation.one_mode import OneModeChain, OneModeEstimator, OneModeGains
from beam_plant.presets import make_preset
from beam_plant.simulation import ExactSimulator
import numpy as np

RATE_HZ = 1000.0
DURATION_S = 60.0
STEP_SAMPLES = 20000
TARGET_TOTAL_S = 3.0
TIP_LIPSCHITZ = 40.0      # m/s^2
B11 = 9.64


def signals() -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(tip [m], held voltage [V], modal x1 [m], modal x2 [m/s]) over 60 s at 1 kHz."""
    model = make_preset('ch3_one_mode')
    dt = 1.0 / RATE_HZ
    n = int(DURATION_S * RATE_HZ)
    t = np.arange(n) * dt
    voltage = 10.0 * np.sign(np.sin(2.0 * np.pi * 7.0 * t + 0.1))
    simulator = ExactSimulator(model, dt)
    simulator.reset(model.release_state(0.01))
    states = np.empty((n, 2))
    tip = np.empty(n)
    for k, value in enumerate(voltage):
        states[k] = simulator.state
        tip[k] = simulator.step(value)[0]
    held = np.concatenate([[0.0], voltage[:-1]])
    return tip, held, states[:, 0], states[:, 1]


def per_step_us(step: Callable[[], None], count: int) -> float:
    begin = time.perf_counter()
    for _ in range(count):
        step()
    return (time.perf_counter() - begin) / count * 1e6


def timed(run: Callable[[], object]) -> float:
    begin = time.perf_counter()
    run()
    return time.perf_counter() - begin


def main() -> None:
    tip, held, x1, x2 = signals()
    dt = 1.0 / RATE_HZ
    print(f'{DURATION_S:.0f} s at {RATE_HZ:.0f} Hz = {tip.size} samples; '
          f'{os.cpu_count()} CPUs; OPENBLAS_NUM_THREADS={os.environ.get("OPENBLAS_NUM_THREADS")}')

    def differentiator(variant: str) -> LevantDifferentiator:
        return LevantDifferentiator(dt, TIP_LIPSCHITZ, variant=variant)

    def estimator() -> OneModeEstimator:
        return OneModeEstimator(dt, B11, OneModeGains())

    def chain() -> OneModeChain:
        return OneModeChain(dt, B11, DifferentiatorSettings(TIP_LIPSCHITZ), OneModeGains())

    cases: list[tuple[str, Callable[[], object], Callable[[object, int], None],
                      Callable[[object], object]]] = [
        ('LevantDifferentiator implicit', lambda: differentiator('implicit'),
         lambda obj, k: obj.step(tip[k]), lambda obj: obj.batch(tip)),
        ('LevantDifferentiator explicit', lambda: differentiator('explicit'),
         lambda obj, k: obj.step(tip[k]), lambda obj: obj.batch(tip)),
        ('OneModeEstimator', estimator,
         lambda obj, k: obj.step(x1[k], x2[k], held[k]), lambda obj: obj.batch(x1, x2, held)),
        ('OneModeChain (implicit)', chain,
         lambda obj, k: obj.step(tip[k], held[k]), lambda obj: obj.batch(tip, held)),
    ]
    print(f'{"algorithm":<32} {"step [us]":>10} {"batch 60 s [s]":>15} {"batch [us/sample]":>18}')
    total = 0.0
    for name, build, step, batch in cases:
        stepper = build()
        counter = iter(range(STEP_SAMPLES))
        step_us = per_step_us(lambda: step(stepper, next(counter)), STEP_SAMPLES)
        batcher = build()
        batch_s = timed(lambda: batch(batcher))
        total += batch_s
        print(f'{name:<32} {step_us:>10.2f} {batch_s:>15.3f} {batch_s / tip.size * 1e6:>18.2f}')
    print(f'all four batches together: {total:.3f} s (target <= {TARGET_TOTAL_S:.0f} s)')


if __name__ == '__main__':
    main()
