"""Build time and per-step cost of the plant models under :class:`ExactSimulator`.

Plain script: prints a table, asserts nothing. Targets: FD K = 500 at <= 200 us per step,
model and simulator built in <= 5 s. Run from the repository root with
``PYTHONPATH=src/beam_plant python bench/bench_plant_models.py`` (or with beam_plant
installed).
"""

from __future__ import annotations

import os
import time
from typing import Callable

from beam_plant.finite_difference import finite_difference_model
from beam_plant.model import LinearBeamModel
from beam_plant.reduction import balanced_truncation
from beam_plant.simulation import ExactSimulator
import numpy as np

DT = 1.0 / 800.0
STEPS = 4000
TARGETS = {'fd-500': '<= 200 us/step, built in <= 5 s'}


def _cases() -> list[tuple[str, Callable[[], LinearBeamModel]]]:
    cases: list[tuple[str, Callable[[], LinearBeamModel]]] = []
    try:
        from beam_plant.galerkin import galerkin_model
        cases.append(('galerkin-2', lambda: galerkin_model(2)))
    except ImportError:
        print('galerkin.py not available; skipping Galerkin-2')
    for nodes in (10, 100, 500):
        cases.append((f'fd-{nodes}', lambda nodes=nodes: finite_difference_model(nodes)))
    return cases


def bench_simulator(build: Callable[[], LinearBeamModel]) -> tuple[float, float, float, str]:
    """(model build [s], simulator build [s], per step [us], path) for a fresh model."""
    start = time.perf_counter()
    model = build()
    built = time.perf_counter()
    sim = ExactSimulator(model, DT)
    ready = time.perf_counter()
    sim.reset(model.release_state(0.01))
    inputs = np.sin(np.arange(STEPS) * 0.1)
    step = sim.step
    begin = time.perf_counter()
    for u in inputs:
        step(u)
    per_step_us = (time.perf_counter() - begin) / STEPS * 1e6
    return built - start, ready - built, per_step_us, sim.method


def main() -> None:
    print(f'ExactSimulator at dt = 1/{1 / DT:.0f} s, {STEPS} steps of step(); '
          f'{os.cpu_count()} CPUs')
    print(f'{"model":<12} {"states":>6} {"path":>6} {"model [s]":>10} {"sim [s]":>9} '
          f'{"total [s]":>10} {"us/step":>9}   target')
    for name, build in _cases():
        model_s, sim_s, per_step_us, path = bench_simulator(build)
        order = build().order
        print(f'{name:<12} {order:>6d} {path:>6} {model_s:>10.3f} {sim_s:>9.3f} '
              f'{model_s + sim_s:>10.3f} {per_step_us:>9.1f}   {TARGETS.get(name, "")}')
    full = finite_difference_model(500)
    start = time.perf_counter()
    reduced, hankel = balanced_truncation(full, 4)
    bt_s = time.perf_counter() - start
    print(f'\nbalanced truncation FD K = 500 -> 4 states: {bt_s:.3f} s (includes the modal '
          f'decomposition); 2 * sum of discarded Hankel values = {2 * hankel[4:].sum():.3e}')
    model_s, sim_s, per_step_us, path = bench_simulator(lambda: reduced)
    print(f'{reduced.name}: simulator {sim_s:.4f} s, {per_step_us:.1f} us/step ({path})')


if __name__ == '__main__':
    main()
