"""Lockstep steps per second: plant in one process, the null controller in another.

Prints the plant's own count of samples per wall second (from its final log line) for a
few models. Target: >= 1500 steps/s. Nothing is asserted.
"""

from __future__ import annotations

import os
import re
import subprocess
import sys
import time

CASES = [
    ('galerkin-2', ['-p', 'model:=galerkin', '-p', 'modes:=2']),
    ('fd K=10', ['-p', 'model:=fd', '-p', 'nodes:=10']),
    ('fd K=100', ['-p', 'model:=fd', '-p', 'nodes:=100']),
]
SIM_SECONDS = 10.0


def run_case(args: list[str]) -> tuple[float, str]:
    env = dict(os.environ, PYTHONUNBUFFERED='1')
    env.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    controller = subprocess.Popen(
        [sys.executable, '-m', 'beam_bringup.null_controller_node'], env=env,
        stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, stdin=subprocess.DEVNULL)
    try:
        plant = subprocess.run(
            [sys.executable, '-m', 'beam_plant.plant_node', '--ros-args', *args, '-p',
             'mode:=lockstep', '-p', f'duration_s:={SIM_SECONDS}', '-p',
             'lockstep_timeout_s:=0.5'],
            env=env, capture_output=True, text=True, timeout=600, stdin=subprocess.DEVNULL)
    finally:
        controller.send_signal(2)
        try:
            controller.wait(timeout=10)
        except subprocess.TimeoutExpired:
            controller.kill()
    text = plant.stdout + plant.stderr
    match = re.search(r'steps_per_second ([0-9.]+)', text)
    timeouts = re.search(r'lockstep_timeouts (\d+)', text)
    return (float(match.group(1)) if match else float('nan'),
            timeouts.group(1) if timeouts else '?')


def main() -> int:
    print(f'Lockstep across two processes, {SIM_SECONDS:g} s of sim time at 800 Hz '
          f'({int(SIM_SECONDS * 800)} steps). Target >= 1500 steps/s.')
    print(f'{"model":<12} {"steps/s":>10} {"timeouts":>9}')
    for name, args in CASES:
        started = time.monotonic()
        rate, timeouts = run_case(args)
        print(f'{name:<12} {rate:>10.0f} {timeouts:>9}   ({time.monotonic() - started:.1f} s)')
    return 0


if __name__ == '__main__':
    sys.exit(main())
