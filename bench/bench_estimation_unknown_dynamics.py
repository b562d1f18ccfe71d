"""Cost of the Chapter 5 unknown-dynamics estimators: USDE, ESO and RBFNN.

Plain script: prints a table, asserts nothing. Measures the algorithm alone (no ROS):
microseconds per ``step`` call, and ``batch`` over 60 s of 1 kHz samples. Run from the
repository root with ``OPENBLAS_NUM_THREADS=1 .venv/bin/python
bench/bench_estimation_unknown_dynamics.py``.
"""

from __future__ import annotations

import os
import time
from typing import Callable

from beam_estimation.unknown_dynamics import (
    ExtendedStateObserver,
    RBFNetworkEstimator,
    USDE,
)
import numpy as np

STEP_PERIOD_S = 1e-4
STEP_CALLS = 20000
BATCH_PERIOD_S = 1e-3
BATCH_DURATION_S = 60.0
REPEATS = 3


def _signals(period: float, count: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A decaying first-mode oscillation (5 mm, 39.15 rad/s) and a 7 Hz 0.5 V square wave."""
    t = np.arange(count) * period
    omega, decay = 39.153, 0.81
    envelope = -0.005 * np.exp(-decay * t)
    x1 = envelope * np.cos(omega * t)
    x2 = envelope * (-decay * np.cos(omega * t) - omega * np.sin(omega * t))
    u = np.where((7.0 * t) % 1.0 < 0.5, 0.5, -0.5)
    return x1, x2, u


def _cases(period: float) -> list[tuple[str, Callable[[], object]]]:
    return [
        ('USDE', lambda: USDE(period)),
        ('ESO (x1, u)', lambda: ExtendedStateObserver(period)),
        ('ESO (5.21, x2)', lambda: ExtendedStateObserver(period, use_measured_velocity=True)),
        ('RBFNN (5 neurons)', lambda: RBFNetworkEstimator(period)),
    ]


def bench_step(build: Callable[[], object]) -> float:
    """Best of REPEATS: mean us per step() call at 10 kHz."""
    x1, x2, u = (s.tolist() for s in _signals(STEP_PERIOD_S, STEP_CALLS))
    best = float('inf')
    for _ in range(REPEATS):
        estimator = build()
        step = estimator.step  # type: ignore[attr-defined]
        begin = time.perf_counter()
        for a, b, c in zip(x1, x2, u):
            step(a, b, c)
        best = min(best, (time.perf_counter() - begin) / STEP_CALLS * 1e6)
    return best


def bench_batch(build: Callable[[], object]) -> float:
    """Best of REPEATS: seconds for batch() over 60 s of 1 kHz samples."""
    count = int(round(BATCH_DURATION_S / BATCH_PERIOD_S))
    x1, x2, u = _signals(BATCH_PERIOD_S, count)
    best = float('inf')
    for _ in range(REPEATS):
        estimator = build()
        begin = time.perf_counter()
        estimator.batch(x1, x2, u)  # type: ignore[attr-defined]
        best = min(best, time.perf_counter() - begin)
    return best


def main() -> None:
    count = int(round(BATCH_DURATION_S / BATCH_PERIOD_S))
    print(f'step(): {STEP_CALLS} calls at 1/{1 / STEP_PERIOD_S:.0f} s; batch(): {count} '
          f'samples ({BATCH_DURATION_S:.0f} s at 1/{1 / BATCH_PERIOD_S:.0f} s); best of '
          f'{REPEATS}; {os.cpu_count()} CPUs, OPENBLAS_NUM_THREADS='
          f'{os.environ.get("OPENBLAS_NUM_THREADS", "unset")}')
    print(f'{"estimator":<18} {"us/step":>8} {"batch [s]":>10} {"samples/s":>11} '
          f'{"x real time":>12}')
    step_cases = dict(_cases(STEP_PERIOD_S))
    for name, build in _cases(BATCH_PERIOD_S):
        per_step = bench_step(step_cases[name])
        seconds = bench_batch(build)
        print(f'{name:<18} {per_step:8.2f} {seconds:10.3f} {count / seconds:11.0f} '
              f'{BATCH_DURATION_S / seconds:12.0f}')


if __name__ == '__main__':
    main()
