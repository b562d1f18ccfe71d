"""Metrics on signals whose settling time, overshoot, energy and RMS are known exactly."""

from __future__ import annotations

import math

import numpy as np
from numpy.testing import assert_allclose
import pytest
from scipy.optimize import brentq

from beam_control.metrics import (
    control_energy,
    overshoot_fraction,
    peak_abs,
    rms,
    settling_time_s,
    summarise_closed_loop,
)


@pytest.mark.parametrize('dt', [1e-3, 1.25e-3, 1e-4])
def test_settling_time_of_an_exponential(dt: float) -> None:
    rate = 4.0
    t = np.arange(0.0, 3.0, dt)
    tip = 0.01 * np.exp(-rate * t)
    exact = math.log(1 / 0.02) / rate  # e^(-a t) = 2 %
    settled = settling_time_s(t, tip)
    # the first sample from which the record stays inside the band
    assert exact <= settled < exact + dt + 1e-12
    assert settled == t[np.flatnonzero(tip > 0.02 * 0.01)[-1] + 1]


def test_settling_time_of_a_damped_cosine_is_its_last_band_exit() -> None:
    sigma, omega = 3.0, 40.0
    dt = 1e-5
    t = np.arange(0.0, 3.0, dt)
    tip = -0.005 * np.exp(-sigma * t) * np.cos(omega * t)
    band = 0.02
    envelope_time = math.log(1 / band) / sigma

    def excess(time: float) -> float:
        return math.exp(-sigma * time) * abs(math.cos(omega * time)) - band

    # the last peak of |cos| before the envelope crosses the band, then its falling edge
    last_peak = math.floor(envelope_time * omega / math.pi) * math.pi / omega
    if excess(last_peak) <= 0.0:
        last_peak -= math.pi / omega
    exit_time = brentq(excess, last_peak, last_peak + 0.5 * math.pi / omega, xtol=1e-14)
    assert exit_time <= envelope_time
    assert_allclose(settling_time_s(t, tip), exit_time, atol=2 * dt)


def test_settling_time_edge_cases() -> None:
    t = np.linspace(0.0, 1.0, 11)
    assert settling_time_s(t, np.full(11, 1e-3), reference=1.0) == 0.0
    assert settling_time_s(t, np.linspace(1.0, 0.5, 11)) == math.inf
    assert settling_time_s(t + 5.0, np.r_[1.0, np.zeros(10)]) == pytest.approx(0.1)
    assert settling_time_s([], []) == 0.0
    with pytest.raises(ValueError, match='increasing'):
        settling_time_s([0.0, 0.0], [1.0, 0.0])
    with pytest.raises(ValueError, match='band_fraction'):
        settling_time_s(t, t, band_fraction=0.0)
    with pytest.raises(ValueError, match='differ'):
        settling_time_s(t, t[:-1])


def test_overshoot_of_a_released_mode_is_the_textbook_value() -> None:
    # released from rest: x = x0 e^(-sigma t) (cos wd t + sigma/wd sin wd t); its extrema
    # lie at t = n pi / wd, the first opposite one at exp(-zeta pi / sqrt(1 - zeta^2)) x0
    zeta, omega = 0.2, 39.0
    sigma, damped = zeta * omega, omega * math.sqrt(1 - zeta ** 2)
    t = np.arange(20001) * (math.pi / damped / 1000)  # the peaks lie on the grid
    for release in (0.01, -0.01):
        x = release * np.exp(-sigma * t) * (np.cos(damped * t)
                                            + sigma / damped * np.sin(damped * t))
        expected = math.exp(-zeta * math.pi / math.sqrt(1 - zeta ** 2))
        assert_allclose(overshoot_fraction(x), expected, rtol=1e-12)
    assert overshoot_fraction(np.exp(-t)) == 0.0
    assert math.isnan(overshoot_fraction([0.0, 1.0]))


def test_energy_rms_and_peak_of_held_sinusoids() -> None:
    samples_per_period, periods, dt = 40, 3, 1e-3
    k = np.arange(samples_per_period * periods + 1)
    u = 2.0 * np.sin(2 * np.pi * k / samples_per_period)
    t = k * dt
    # held samples: sum_(k < N-1) u_k^2 dt, and sum of sin^2 over a period is M/2
    assert_allclose(control_energy(t, u), 4.0 * 0.5 * samples_per_period * periods * dt,
                    rtol=1e-12)
    assert_allclose(rms(u[:-1]), 2.0 / math.sqrt(2.0), rtol=1e-12)
    assert_allclose(peak_abs(u), 2.0, rtol=1e-12)
    assert control_energy(t, np.full(t.size, 3.0)) == pytest.approx(9.0 * t[-1], rel=1e-12)
    assert control_energy([0.0], [5.0]) == 0.0
    assert peak_abs([]) == 0.0 and rms([]) == 0.0


def test_summary_collects_every_figure() -> None:
    t = np.arange(0.0, 2.0, 1e-3)
    tip = 0.01 * np.exp(-5.0 * t)
    command = np.where(t < 0.5, -3.0, 0.0)
    summary = summarise_closed_loop(t, tip, command)
    assert set(summary) == {'settling_time_s', 'overshoot', 'peak_command_v',
                            'control_energy_v2s', 'rms_tip_m'}
    assert summary['settling_time_s'] == settling_time_s(t, tip)
    assert summary['overshoot'] == 0.0
    assert summary['peak_command_v'] == 3.0
    assert summary['control_energy_v2s'] == pytest.approx(9.0 * 0.5, rel=1e-12)
    assert summary['rms_tip_m'] == rms(tip)
