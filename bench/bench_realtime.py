"""Realtime plant across two processes: achieved rate and deadline misses.

The plant runs in realtime mode (a steady-clock timer at the sample rate) against the null
controller in another process. A miss is a sample whose command had not arrived by the next
tick. Prints only; nothing is asserted.
"""

from __future__ import annotations

import os
import re
import subprocess
import sys

SIM_SECONDS = 10.0
RATES_HZ = (800.0, 1000.0)


def run(rate_hz: float, scheduler: str) -> dict[str, float]:
    env = dict(os.environ, PYTHONUNBUFFERED='1')
    env.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    controller = subprocess.Popen(
        [sys.executable, '-m', 'beam_bringup.null_controller_node'], env=env,
        stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, stdin=subprocess.DEVNULL)
    try:
        plant = subprocess.run(
            [sys.executable, '-m', 'beam_plant.plant_node', '--ros-args', '-p', 'model:=fd',
             '-p', 'nodes:=10', '-p', 'mode:=realtime', '-p', f'sample_rate_hz:={rate_hz}',
             '-p', f'duration_s:={SIM_SECONDS}', '-p', f'realtime_scheduler:={scheduler}'],
            env=env, capture_output=True, text=True, timeout=300, stdin=subprocess.DEVNULL)
    finally:
        controller.send_signal(2)
        try:
            controller.wait(timeout=10)
        except subprocess.TimeoutExpired:
            controller.kill()
    text = plant.stdout + plant.stderr
    values = {}
    for key in ('samples', 'deadline_misses', 'steps_per_second', 'wall_time_s'):
        match = re.search(rf'{key} ([0-9.]+)', text)
        values[key] = float(match.group(1)) if match else float('nan')
    return values


def main() -> int:
    print(f'Realtime plant (FD K = 10) vs null controller in another process, {SIM_SECONDS:g} s')
    print(f'{"scheduler":>9} {"rate [Hz]":>9} {"achieved [1/s]":>15} {"samples":>8} '
          f'{"misses":>7} {"miss %":>7}')
    for scheduler in ('deadline', 'timer'):
        for rate in RATES_HZ:
            v = run(rate, scheduler)
            share = 100.0 * v['deadline_misses'] / max(v['samples'] - 1, 1)
            print(f'{scheduler:>9} {rate:>9.0f} {v["steps_per_second"]:>15.1f} '
                  f'{v["samples"]:>8.0f} {v["deadline_misses"]:>7.0f} {share:>7.2f}')
    print('Plant and null controller at normal priority (no SCHED_FIFO). The closed loop '
          'with the estimators under SCHED_FIFO, measured against the issue 4 target '
          '(< 0.1 % misses at 800 Hz), is bench/bench_closed_loop_realtime.py.')
    return 0


if __name__ == '__main__':
    sys.exit(main())
