"""Cost of the Chapter 4 multi-mode estimators: adaptive (4.20), gradient (4.26), LS (4.27).

Plain script: prints a table, asserts nothing. It measures the algorithm alone (no ROS):
microseconds per ``step`` call at 1 kHz, and ``batch`` over 60 s of 1 kHz samples (the
target for all estimators together is <= 3 s). It also times the regressor alone and the
Table 4.1 run (10 s at 10 kHz). The data are the (4.25) plant under the 7 Hz, 0.1 V square
wave of Section 4.4.1, simulated exactly. Run from the repository root with
``OPENBLAS_NUM_THREADS=1 .venv/bin/python bench/bench_estimation_multi_mode.py``.
"""

from __future__ import annotations

import os
import time

from beam_estimation.multi_mode import IORegressor, METHODS, MultiModeEstimator
from beam_plant.presets import make_preset
from beam_plant.simulation import ExactSimulator
import numpy as np

BATCH_RATE_HZ = 1000
BATCH_DURATION_S = 60.0
STEP_CALLS = 5000
TABLE_RATE_HZ = 10000
TABLE_DURATION_S = 10.0
REPEATS = 3


def _data(rate_hz: int, duration_s: float) -> tuple[np.ndarray, np.ndarray]:
    """(y_k [m], u over [t_(k-1), t_k) [V]) of the (4.25) plant under the square wave."""
    count = int(duration_s * rate_hz) + 1
    k = np.arange(count)
    plant_input = np.where(((7 * k) % rate_hz) * 2 < rate_hz, 0.1, -0.1)
    y = ExactSimulator(make_preset('thesis_io_two_mode'), 1.0 / rate_hz).batch(plant_input)[:, 0]
    return y, np.concatenate([[0.0], plant_input[:-1]])


def _best(run: object) -> float:
    """Best wall time [s] of REPEATS calls of ``run()``."""
    times = []
    for _ in range(REPEATS):
        start = time.perf_counter()
        run()  # type: ignore[operator]
        times.append(time.perf_counter() - start)
    return min(times)


def main() -> None:
    y, u = _data(BATCH_RATE_HZ, BATCH_DURATION_S)
    table_y, table_u = _data(TABLE_RATE_HZ, TABLE_DURATION_S)
    dt = 1.0 / BATCH_RATE_HZ
    print(f'multi-mode estimators, n = 2, Lambda = (s + 100)^4, thesis gains; '
          f'{os.cpu_count()} CPUs, OPENBLAS_NUM_THREADS={os.environ.get("OPENBLAS_NUM_THREADS")}')
    print(f'{"estimator":<22} {"us/step":>9} {"batch 60 s @ 1 kHz [s]":>24} '
          f'{"us/sample":>10} {"10 s @ 10 kHz [s]":>18}')

    def regressor_batch() -> None:
        IORegressor(2, dt).batch(y, u)

    regressor = IORegressor(2, dt)
    regressor.batch(y[:100], u[:100])
    start = time.perf_counter()
    for a, b in zip(y[100:100 + STEP_CALLS], u[100:100 + STEP_CALLS]):
        regressor.step(a, b)
    per_step = (time.perf_counter() - start) / STEP_CALLS * 1e6
    seconds = _best(regressor_batch)
    print(f'{"regressor (4.8)":<22} {per_step:9.1f} {seconds:24.3f} '
          f'{seconds / y.size * 1e6:10.2f} {"":>18}')
    total = 0.0
    for method in METHODS:
        estimator = MultiModeEstimator(2, dt, method=method)
        estimator.batch(y[:100], u[:100])
        start = time.perf_counter()
        for a, b in zip(y[100:100 + STEP_CALLS], u[100:100 + STEP_CALLS]):
            estimator.step(a, b)
        per_step = (time.perf_counter() - start) / STEP_CALLS * 1e6

        def batch(method: str = method) -> None:
            MultiModeEstimator(2, dt, method=method).batch(y, u)

        def table(method: str = method) -> None:
            MultiModeEstimator(2, 1.0 / TABLE_RATE_HZ, method=method).batch(table_y, table_u)

        seconds = _best(batch)
        total = max(total, seconds)
        print(f'{method:<22} {per_step:9.1f} {seconds:24.3f} '
              f'{seconds / y.size * 1e6:10.2f} {_best(table):18.3f}')
    print(f'a node runs one law: at most {total:.3f} s of the 3 s budget for 60 s at 1 kHz')


if __name__ == '__main__':
    main()
