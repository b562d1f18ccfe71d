"""Wall time of the estimation scenarios through the graph, recorded (issue 14).

Runs ``table41_estimation`` (20 001 samples at 2 kHz, three multi-mode laws side by side)
and ``ch3_estimation`` (4001 samples at 800 Hz, differentiator and one-mode) with the
runner, recording every topic, and prints per scenario: the plant's wall time and lockstep
steps per second (its own count), the wall time until the bag was closed (metadata.yaml
written) and the whole run's wall time (start-up, the bag's closing, the summary and the
figures), the plant's CPU per sample, and the messages of every sampled topic in the bag
against the samples the plant published (nothing may be lost), and the load average before
each run. Target: the whole Table 4.1 run (the runner's invocation: start-up, the plant's
10 s of simulated time, the bag's closing, the summary and the figures) in under 20 s of
wall time on an idle 2-core machine. Nothing is asserted.

Run: ``python bench/bench_estimation_scenarios.py [--scenarios NAME ...]``.
"""

from __future__ import annotations

import argparse
import json
import os
from pathlib import Path
import re
import subprocess
import sys
import tempfile
import time

import yaml

SCENARIOS = ('table41_estimation', 'ch3_estimation')
TARGET_S = {'table41_estimation': 20.0}
"""Targets of the whole run's wall time [s]."""


def run(name: str, folder: Path) -> dict[str, object]:
    """One recorded run of ``name``; its figures."""
    env = dict(os.environ, PYTHONUNBUFFERED='1')
    env.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    env.setdefault('OPENBLAS_NUM_THREADS', '1')
    out = folder / name
    load = os.getloadavg()[0]
    started_wall = time.time()
    started = time.monotonic()
    done = subprocess.run([sys.executable, '-m', 'beam_bringup.run', name, '--output', str(out),
                           '--quiet'], env=env, capture_output=True, text=True, timeout=1800,
                          stdin=subprocess.DEVNULL)
    total = time.monotonic() - started
    if done.returncode != 0:
        return {'error': (done.stdout + done.stderr)[-400:]}
    log = (out / 'logs' / 'plant.log').read_text()
    finished = re.search(r'samples (\d+), .*wall_time_s ([0-9.]+), steps_per_second '
                         r'([0-9.]+), cpu_per_sample_us ([0-9.]+)', log)
    if finished is None:
        return {'error': 'no "finished" line in the plant log'}
    samples = int(finished.group(1))
    counts = {t['topic_metadata']['name']: t['message_count'] for t in yaml.safe_load(
        (out / 'metadata.yaml').read_text())['rosbag2_bagfile_information'][
            'topics_with_message_count']}
    summary = json.loads((out / 'summary.json').read_text())
    sampled = {topic: n for topic, n in counts.items() if n >= samples - 1 or topic in (
        '/beam/measurement', '/beam/command')}
    return {'samples': samples, 'plant_wall_s': float(finished.group(2)),
            'steps_per_second': float(finished.group(3)),
            'cpu_per_sample_us': float(finished.group(4)), 'run_wall_s': total,
            'bag_closed_s': (out / 'metadata.yaml').stat().st_mtime - started_wall,
            'lockstep_timeouts': summary.get('plant_lockstep_timeouts'),
            'short_topics': {t: n for t, n in sampled.items() if n < samples},
            'sampled_topics': len(sampled), 'load': load}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--scenarios', nargs='+', default=list(SCENARIOS))
    args = parser.parse_args(argv)
    print('Estimation scenarios through the graph, recorded (plant, estimators, recorder).')
    print(f'{"scenario":<20} {"samples":>8} {"plant s":>8} {"steps/s":>8} {"bag s":>6} '
          f'{"run s":>6} {"cpu us":>7} {"timeouts":>8} {"load":>5}  lost')
    with tempfile.TemporaryDirectory() as folder:
        for name in args.scenarios:
            figures = run(name, Path(folder))
            if 'error' in figures:
                print(f'{name:<20} FAILED: {figures["error"]}')
                continue
            short = figures['short_topics']
            lost = 'none of ' + str(figures['sampled_topics']) + ' sampled topics' \
                if not short else f'SHORT: {short}'
            target = TARGET_S.get(name)
            verdict = '' if target is None else (
                f'  target < {target:g} s: '
                f'{"PASS" if float(figures["run_wall_s"]) < target else "FAIL"} (run s)')
            print(f'{name:<20} {figures["samples"]:>8} {figures["plant_wall_s"]:>8.1f} '
                  f'{figures["steps_per_second"]:>8.0f} {figures["bag_closed_s"]:>6.1f} '
                  f'{figures["run_wall_s"]:>6.1f} '
                  f'{figures["cpu_per_sample_us"]:>7.0f} {figures["lockstep_timeouts"]!s:>8} '
                  f'{figures["load"]:>5.2f}  '
                  f'{lost}{verdict}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
