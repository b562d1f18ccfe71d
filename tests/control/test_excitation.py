"""Excitation waveforms against their definitions."""

from __future__ import annotations

import numpy as np
from numpy.testing import assert_allclose, assert_array_equal
import pytest

from beam_control.excitation import Excitation, prbs15


def test_square_wave_of_the_ch4_runs() -> None:
    square = Excitation('square', amplitude_v=0.1, frequency_hz=7.0)
    t = np.arange(0, 1, 1e-4)
    u = square.batch(t)
    assert set(np.unique(u)) == {-0.1, 0.1}
    assert u[0] == 0.1
    flips = np.flatnonzero(np.diff(u) != 0)
    assert_allclose(np.diff(t[flips]), 1 / 14, atol=2e-4)  # half a period
    assert square.step(0.05) == u[500]


def test_sine_chirp_step_and_window() -> None:
    t = np.linspace(0, 2, 2001)
    assert_allclose(Excitation('sine', 2.0, 3.0).batch(t), 2.0 * np.sin(6 * np.pi * t))
    chirp = Excitation('chirp', 1.0, 1.0, chirp_end_frequency_hz=5.0, chirp_duration_s=2.0)
    assert_allclose(chirp.batch(t[:-1]), np.sin(2 * np.pi * (t[:-1] + t[:-1] ** 2)), atol=1e-12)
    step = Excitation('step', 5.0, 1.0, offset_v=1.0, start_s=0.5, stop_s=1.5)
    u = step.batch(t)
    assert_array_equal(u[(t >= 0.5) & (t < 1.5)], 6.0)
    assert_array_equal(u[(t < 0.5) | (t >= 1.5)], 0.0)


def test_prbs_is_maximal_length_and_balanced() -> None:
    bits = prbs15()
    assert bits.size == 32767 and bits.sum() == 16384  # 2^14 ones in an m-sequence
    prbs = Excitation('prbs', 1.0, 100.0)
    u = prbs.batch(np.arange(0, 1, 1e-3))
    assert set(np.unique(u)) == {-1.0, 1.0}
    assert np.all(u[:10] == u[0])  # one bit lasts 10 ms at 100 bit/s


@pytest.mark.parametrize('bad', [{'waveform': 'noise'}, {'frequency_hz': 0.0},
                                 {'amplitude_v': float('nan')}, {'seed': 0}])
def test_bad_settings(bad: dict) -> None:
    with pytest.raises(ValueError):
        Excitation(**bad)
