"""The plant's latency record with a fake clock: no rclpy, no wall time."""

from __future__ import annotations

from pathlib import Path

from beam_msgs_py import contracts
import numpy as np
from numpy.testing import assert_allclose

from beam_plant.latency import LatencyRecorder

RATE_HZ = 800.0


def stamp_ns(index: int) -> int:
    return contracts.sample_stamp_ns(index, RATE_HZ)


def test_latency_and_lateness_per_sample(tmp_path: Path) -> None:
    now = [1_000_000]
    recorder = LatencyRecorder(RATE_HZ, 2, stamp_ns, clock_ns=lambda: now[0])
    recorder.published(0, -1)                       # sample 0 has no due time
    recorder.command(stamp_ns(0), now[0] + 300_000)
    recorder.command(stamp_ns(0), now[0] + 900_000)  # a second answer does not count
    now[0] += 1_250_000
    recorder.published(1, now[0] - 20_000)          # went out 20 us late
    now[0] += 1_250_000
    recorder.published(2, now[0])                   # beyond the capacity: the record grows
    recorder.command(stamp_ns(2), now[0] + 100_000)
    recorder.command(stamp_ns(2) + 1, now[0])       # not a sample time: ignored
    recorder.command(stamp_ns(40), now[0])          # beyond the record: ignored
    assert recorder.record.shape[0] == 4
    table = recorder.latency_us(3)
    assert_allclose(table[:, 0], [300.0, np.nan, 100.0])
    assert_allclose(table[:, 1], [np.nan, 20.0, 0.0])
    path = tmp_path / 'latency.npy'
    summary = recorder.write(str(path), 3)
    assert_allclose(np.load(path), table)
    assert summary.startswith('latency_us p50 200 p99 298 max 300 unanswered 1')


def test_nothing_answered(tmp_path: Path) -> None:
    recorder = LatencyRecorder(RATE_HZ, 8, stamp_ns, clock_ns=lambda: 5)
    recorder.published(0, -1)
    path = tmp_path / 'none.npy'
    assert recorder.write(str(path), 1) == f'latency_us none answered ({path})'
