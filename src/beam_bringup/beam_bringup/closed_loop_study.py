"""Closed-loop study: every law on the thesis's plants, offline, with a table and a plot.

The tip is released from 0.01 m and each law runs through
:func:`beam_control.closed_loop.simulate_closed_loop` (the same code the controller node
runs, exact to 1e-12, see ``tests/beam_control/test_controller_node.py``). Cases:

``one_mode``
    The (2.110) one-mode plant with a matched disturbance (0.2 V step from 0.1 s plus a
    0.1 V, 2 Hz sine, i.e. F_w = 9.64 d [m/s^2]), tip noise 1 um, and the controller's k1 and
    c1 20 % low. Ch. 5 gains (alpha = 20, beta = 100, kf = 0.001) for pd and the usde laws,
    Ch. 6 gains (alpha1 = 120, beta1 = 20, Gamma = diag(1e11, 1e8), l = 0.1) for adaptive.
``one_mode_ch6``
    The same plant and mismatch without the disturbance, as in the Ch. 6 simulation: pd and
    adaptive with the Ch. 6 gains.
``fd10_thesis_gains``
    The physical FD beam, K = 10 nodes (20 states), with the one-mode Galerkin model of the
    same beam as controller model and the thesis's gains: every model-based law is
    unstable there (tip-sensing spillover into mode 2, see the README).
``fd10``
    The same plant with gains inside the spillover limit and a 15 Hz measurement low-pass
    (alpha = 5, beta = 20; kf = 0.1 for the USDE, whose F_w_hat must not follow mode 2;
    kf = 0.03 and the thesis's Gamma for adaptive, whose 20 kf warm-up must end before the
    vibration does).
    ``fd10`` also runs the classic PD as pure tip-velocity feedback (kp = 0, kd = 100
    V s/m, the same low-pass): damping injection that keeps the beam's stiffness, for
    comparison with the model-based laws, which cancel it and place real poles at
    -alpha and -beta.
``fd10_tuned``
    ``fd10`` with each of pd, usde and adaptive at its own fastest gains of the sweep
    (``--sweep``: alpha, beta, low-pass and kf over a grid): the best against the best.
``fd10_thesis_model``
    ``fd10`` with the thesis's own one-mode model as the controller's (Ch. 3: Theta1 =
    0.83 1/s, Theta2 = 1600 1/s^2, the same input gain): what Ch. 5 and Ch. 6 retain in
    the controller design of their FD K = 10 runs. The FD beam's own first mode has
    omega1^2 = 1508 1/s^2 and 2 zeta1 omega1 = 0.766 1/s; the Galerkin model of ``fd10``
    has 1533.5 and 0.779, the thesis's 1600 and 0.83.
``fd10_thesis_one_mode``
    The FD K = 10 beam with the one-mode model Ch. 5 and Ch. 6 retain, (2.110) as printed:
    k1 = 1532.98 1/s^2, c1 = 1.62 1/s and b1 = 9.64 m/(s^2 V) (with the sign of the beam's
    own b1, i.e. its patch polarity), the thesis's gains and kf, no low-pass. The beam's
    first mode has b1 = -0.156: the controller's input gain is 62x too large, so every law
    runs at about 1/62 of its designed loop gain.
``fd10_thesis_one_mode_tuned``
    ``fd10_thesis_one_mode`` with pd, usde and adaptive each at its fastest gains of the sweep,
    and pd at the gains of usde and of adaptive (PD as the thesis defines it: the same law
    without its compensation).
``fd10_model_plus20``, ``fd10_model_minus20``
    ``fd10`` with the controller's k1 and c1 20 % high and 20 % low: robustness to the
    model error the USDE is there to compensate.
``submerged``
    The FD K = 10 beam submerged 0.24 m, its own one-mode Galerkin model, a 3 Hz low-pass,
    alpha = 2, beta = 3, kf = 0.1.

Usage: ``python -m beam_bringup.closed_loop_study [--cases fd10 submerged]
[--output DIR] [--models] [--spillover] [--sweep [--jobs N]]``.
"""

from __future__ import annotations

import argparse
from dataclasses import dataclass, field
import json
import math
import os
from pathlib import Path
import sys
import time
from typing import Sequence

from beam_control.closed_loop import ClosedLoopRun, simulate_closed_loop
from beam_control.controllers import (
    ControllerSettings,
    one_mode_model_from_modal,
    VibrationController,
)
from beam_control.metrics import settling_time_s, summarise_closed_loop
from beam_estimation.unknown_dynamics import NominalModel
from beam_plant.plant import build_model, PlantConfig, PlantSimulation
import numpy as np

SAMPLE_RATE_HZ = 800.0
MISMATCH = 0.8
"""The one-mode cases' controller k1 and c1, as a fraction of the plant's."""

THESIS_ONE_MODE = (0.83, 1600.0)
"""(Theta1 [1/s], Theta2 [1/s^2]) of the thesis's one-mode model (3.1)."""

CLASSIC_FD_GAINS = {'kp': 0.0, 'kd': 100.0, 'measurement_lowpass_hz': 15.0}
"""Classic PD on the FD beam: damping injection only (tip velocity feedback), same low-pass."""

CH5_GAINS = {'alpha': 20.0, 'beta': 100.0, 'filter_time_constant_s': 0.001}
CH6_GAINS = {'alpha': 120.0, 'beta': 20.0, 'filter_time_constant_s': 0.001,
             'adaptation_gain': (1e11, 1e8), 'forgetting_rate_per_s': 0.1}


FD10_TUNED_GAINS = {
    'pd': {'alpha': 30.0, 'beta': 40.0, 'measurement_lowpass_hz': 25.0},
    'usde': {'alpha': 30.0, 'beta': 30.0, 'measurement_lowpass_hz': 20.0,
             'filter_time_constant_s': 0.1},
    'adaptive': {'alpha': 30.0, 'beta': 30.0, 'measurement_lowpass_hz': 25.0,
                 'filter_time_constant_s': 0.1, 'adaptation_gain': (1e11, 1e8),
                 'forgetting_rate_per_s': 0.1},
}
"""Each law's fastest-settling gains on ``fd10`` in :func:`gain_sweep`'s grid (the slow test
``test_gain_sweep_best_against_best`` checks they are the sweep's best)."""

THESIS_2110_TUNED_GAINS = {
    'pd': {'alpha': 120.0, 'beta': 300.0, 'measurement_lowpass_hz': 0.0},
    'usde': {'alpha': 20.0, 'beta': 20.0, 'measurement_lowpass_hz': 60.0,
             'filter_time_constant_s': 0.0007},
    'adaptive': {'alpha': 5.0, 'beta': 300.0, 'measurement_lowpass_hz': 30.0,
                 'filter_time_constant_s': 0.001, 'adaptation_gain': (1e11, 1e8),
                 'forgetting_rate_per_s': 0.1},
}
"""The same for ``fd10_thesis_one_mode`` (:data:`THESIS_2110_GRID`)."""


def _gains_label(alpha: float, beta: float, lowpass_hz: float,
                 filter_time_constant_s: float | None = None) -> str:
    """'alpha A, beta B, F Hz[, kf K]' ('no low-pass' for F = 0), as tables and labels
    print a law's gains."""
    cutoff = f'{lowpass_hz:g} Hz' if lowpass_hz > 0.0 else 'no low-pass'
    kf = '' if filter_time_constant_s is None else f', kf {filter_time_constant_s:g}'
    return f'alpha {alpha:g}, beta {beta:g}, {cutoff}{kf}'


def _gains_text(gains: dict) -> str:
    return _gains_label(gains['alpha'], gains['beta'], gains['measurement_lowpass_hz'],
                        gains.get('filter_time_constant_s'))


@dataclass(frozen=True)
class LawRun:
    """One law of a case: its label, settings and the thesis's figure to print beside it."""

    label: str
    settings: ControllerSettings
    thesis: str = ''


@dataclass(frozen=True)
class ClosedLoopCase:
    """A plant, the laws run on it, and the simulated time."""

    name: str
    description: str
    plant: PlantConfig
    laws: tuple[LawRun, ...]
    duration_s: float


@dataclass
class CaseResult:
    """The figures of each law of a case, and the runs behind them."""

    case: ClosedLoopCase
    figures: dict[str, dict[str, float]] = field(default_factory=dict)
    runs: dict[str, ClosedLoopRun] = field(default_factory=dict)


def one_mode_controller_model(cfg: PlantConfig) -> NominalModel:
    """The controller model of a physical plant: the first mode of the one-mode Galerkin
    model of the same beam (same setup and submersion), in the W1(L) = -2 convention."""
    galerkin = build_model(cfg.replace(model='galerkin', modes=1))
    modal = galerkin.modal_parameters()
    return one_mode_model_from_modal(float(modal.natural_frequency[0]),
                                     float(modal.damping_ratio[0]),
                                     float(modal.input_gain[0]))


def _laws(model: NominalModel, entries: Sequence[tuple[str, str, dict, str]]
          ) -> tuple[LawRun, ...]:
    return tuple(LawRun(label, ControllerSettings(law=law, model=model, **gains), thesis)
                 for label, law, gains, thesis in entries)


def default_cases() -> dict[str, ClosedLoopCase]:
    """The study's cases (see the module docstring)."""
    one_mode_plant = PlantConfig(
        model='thesis_one_mode', sample_rate_hz=SAMPLE_RATE_HZ, tip_release_m=0.01,
        tip_noise_std_m=1e-6, noise_seed=3, disturbance_step_v=0.2,
        disturbance_step_time_s=0.1, disturbance_sine_amplitude_v=0.1,
        disturbance_sine_frequency_hz=2.0)
    mismatched = NominalModel(stiffness=MISMATCH * 1532.98, damping=MISMATCH * 1.62,
                              input_gain=9.64)
    clean_plant = one_mode_plant.replace(disturbance_step_v=0.0,
                                         disturbance_sine_amplitude_v=0.0)
    fd_plant = PlantConfig(model='fd', nodes=10, sample_rate_hz=SAMPLE_RATE_HZ,
                           tip_release_m=0.01)
    fd_model = one_mode_controller_model(fd_plant)
    fd_gains = {'alpha': 5.0, 'beta': 20.0, 'filter_time_constant_s': 0.1,
                'measurement_lowpass_hz': 15.0}
    submerged_plant = fd_plant.replace(submerged_length_m=0.24)
    submerged_model = one_mode_controller_model(submerged_plant)
    submerged_gains = {'alpha': 2.0, 'beta': 3.0, 'filter_time_constant_s': 0.1,
                       'measurement_lowpass_hz': 3.0}
    cases = [
        ClosedLoopCase(
            'one_mode', 'one-mode (2.110), k1 and c1 20 % low, disturbance step + sine',
            one_mode_plant, _laws(mismatched, [
                ('none', 'none', {}, ''),
                ('pd', 'pd', CH5_GAINS, ''),
                ('usde', 'usde', CH5_GAINS, 'settles faster than PD, no overshoot'),
                ('usde_eso', 'usde_eso', CH5_GAINS, ''),
                ('usde_rbfnn', 'usde_rbfnn', CH5_GAINS, ''),
                ('adaptive', 'adaptive', CH6_GAINS, ''),
            ]), 5.0),
        ClosedLoopCase(
            'one_mode_ch6', 'one-mode (2.110), k1 and c1 20 % low, no disturbance (Ch. 6)',
            clean_plant, _laws(mismatched, [
                ('none', 'none', {}, ''),
                ('pd (Ch. 6 gains)', 'pd', CH6_GAINS, ''),
                ('adaptive', 'adaptive', CH6_GAINS, 'parameters estimated exactly'),
            ]), 5.0),
        ClosedLoopCase(
            'fd10_thesis_gains', 'FD K = 10, one-mode Galerkin model, the thesis gains',
            fd_plant, _laws(fd_model, [
                ('pd', 'pd', CH5_GAINS, 'about 5 s'),
                ('usde', 'usde', CH5_GAINS, ''),
                ('adaptive', 'adaptive', CH6_GAINS, 'about 2 s'),
            ]), 5.0),
        ClosedLoopCase(
            'fd10', 'FD K = 10, one-mode Galerkin model, gains inside the spillover limit, '
            '15 Hz low-pass', fd_plant, _laws(fd_model, [
                ('none', 'none', {}, 'about 15 s'),
                ('pd', 'pd', fd_gains, 'about 5 s'),
                ('usde', 'usde', fd_gains, ''),
                ('adaptive', 'adaptive', dict(fd_gains, filter_time_constant_s=0.03),
                 'about 2 s'),
                ('pd_classic (kd = 100 V s/m)', 'pd_classic', CLASSIC_FD_GAINS, ''),
            ]), 15.0),
    ]
    cases.append(ClosedLoopCase(
        'fd10_tuned', 'fd10 with each law at the fastest gains of the sweep (--sweep)',
        fd_plant, _laws(fd_model, [
            (f'{law} ({_gains_text(gains)})', law, gains, '')
            for law, gains in FD10_TUNED_GAINS.items()]), 15.0))
    thesis_model = NominalModel(stiffness=THESIS_ONE_MODE[1], damping=THESIS_ONE_MODE[0],
                                input_gain=fd_model.input_gain)
    cases.append(ClosedLoopCase(
        'fd10_thesis_model', 'fd10 with the thesis one-mode model (Theta = 0.83, 1600) in '
        'the controller', fd_plant, _laws(thesis_model, [
            ('pd', 'pd', fd_gains, 'about 5 s'),
            ('usde', 'usde', fd_gains, ''),
            ('adaptive', 'adaptive', dict(fd_gains, filter_time_constant_s=0.03),
             'about 2 s'),
        ]), 15.0))
    thesis_2110 = NominalModel(stiffness=1532.98, damping=1.62,
                               input_gain=math.copysign(9.64, fd_model.input_gain))
    cases.append(ClosedLoopCase(
        'fd10_thesis_one_mode', "FD K = 10 with the thesis's (2.110) model (b1 = 9.64) in the "
        'controller and the thesis gains, no low-pass: Ch. 5 and Ch. 6 as printed',
        fd_plant, _laws(thesis_2110, [
            ('none', 'none', {}, 'about 15 s'),
            ('pd', 'pd', CH5_GAINS, ''),
            ('usde', 'usde', CH5_GAINS, 'smoother than PD, no overshoot'),
            ('usde_eso', 'usde_eso', CH5_GAINS, ''),
            ('usde_rbfnn', 'usde_rbfnn', CH5_GAINS, ''),
            ('pd (Ch. 6 gains)', 'pd', CH6_GAINS, 'about 5 s'),
            ('adaptive', 'adaptive', CH6_GAINS, 'about 2 s'),
        ]), 15.0))
    pd_at = {law: {key: THESIS_2110_TUNED_GAINS[law][key]
                   for key in ('alpha', 'beta', 'measurement_lowpass_hz')}
             for law in ('usde', 'adaptive')}
    cases.append(ClosedLoopCase(
        'fd10_thesis_one_mode_tuned',
        'fd10_thesis_one_mode with each law at its fastest gains of the '
        'sweep, and pd at the gains of usde and of adaptive', fd_plant, _laws(thesis_2110, [
            (f"pd ({_gains_text(THESIS_2110_TUNED_GAINS['pd'])})", 'pd',
             THESIS_2110_TUNED_GAINS['pd'], ''),
            (f"usde ({_gains_text(THESIS_2110_TUNED_GAINS['usde'])})", 'usde',
             THESIS_2110_TUNED_GAINS['usde'], ''),
            (f"pd at usde's gains ({_gains_text(pd_at['usde'])})", 'pd', pd_at['usde'], ''),
            (f"adaptive ({_gains_text(THESIS_2110_TUNED_GAINS['adaptive'])})", 'adaptive',
             THESIS_2110_TUNED_GAINS['adaptive'], ''),
            (f"pd at adaptive's gains ({_gains_text(pd_at['adaptive'])})", 'pd',
             pd_at['adaptive'], ''),
        ]), 15.0))
    for scale, tag in ((1.0 + (1.0 - MISMATCH), 'plus20'), (MISMATCH, 'minus20')):
        model = NominalModel(stiffness=scale * fd_model.stiffness,
                             damping=scale * fd_model.damping,
                             input_gain=fd_model.input_gain)
        cases.append(ClosedLoopCase(
            f'fd10_model_{tag}', f'fd10 with the controller k1 and c1 {100 * (scale - 1):+.0f} %',
            fd_plant, _laws(model, [
                ('pd', 'pd', fd_gains, ''),
                ('usde', 'usde', fd_gains, ''),
                ('adaptive', 'adaptive', dict(fd_gains, filter_time_constant_s=0.03), ''),
            ]), 15.0))
    cases += [
        ClosedLoopCase(
            'submerged', 'FD K = 10 submerged 0.24 m, its one-mode Galerkin model, 3 Hz '
            'low-pass', submerged_plant, _laws(submerged_model, [
                ('none', 'none', {}, ''),
                ('pd', 'pd', submerged_gains, ''),
                ('usde', 'usde', submerged_gains, 'vibration reduced, output saturates'),
            ]), 20.0),
    ]
    return {case.name: case for case in cases}


def run_case(case: ClosedLoopCase, quiet: bool = False) -> CaseResult:
    """Every law of ``case`` from the release; figures on the true (noise-free) tip."""
    result = CaseResult(case)
    samples = int(round(case.duration_s * case.plant.sample_rate_hz))
    for law in case.laws:
        started = time.perf_counter()

        def progress(done: int, total: int, label: str = law.label) -> None:
            if not quiet:
                sys.stderr.write(f'\r  {case.name} / {label}: {done}/{total} samples')
                sys.stderr.flush()

        run = simulate_closed_loop(
            PlantSimulation(case.plant),
            VibrationController(1.0 / case.plant.sample_rate_hz, law.settings), samples,
            progress=progress)
        if not quiet:
            sys.stderr.write(f' ({time.perf_counter() - started:.1f} s)\n')
        figures = summarise_closed_loop(run.time_s, run.tip_true_m, run.command_v)
        limits = law.settings.limits
        figures['within_limits'] = float(
            bool((run.command_v >= limits.voltage_min_v).all()
                 and (run.command_v <= limits.voltage_max_v).all()))
        figures['saturated_fraction'] = float(run.saturated.mean())
        figures['final_parameters'] = [float(v) for v in run.parameters[-1]]  # type: ignore
        result.figures[law.label] = figures
        result.runs[law.label] = run
    return result


def format_table(results: Sequence[CaseResult]) -> str:
    """A markdown table of every case and law."""
    lines = ['| case | law | settling 2 % [s] | overshoot [%] | peak abs(u) [V] | '
             'energy [V^2 s] | RMS tip [mm] | saturated [%] | thesis |',
             '|---|---|---|---|---|---|---|---|---|']
    for result in results:
        for label, figures in result.figures.items():
            settle = figures['settling_time_s']
            settle_text = ('not settled' if math.isinf(settle) else f'{settle:.3f}')
            thesis = next(law.thesis for law in result.case.laws if law.label == label)
            lines.append(
                f'| {result.case.name} | {label} | {settle_text} | '
                f"{100 * figures['overshoot']:.1f} | {figures['peak_command_v']:.1f} | "
                f"{figures['control_energy_v2s']:.3g} | {1e3 * figures['rms_tip_m']:.3f} | "
                f"{100 * figures['saturated_fraction']:.1f} | {thesis} |")
    return '\n'.join(lines)


def speed_ratios(result: CaseResult, reference: str, labels: Sequence[str]
                 ) -> dict[str, float]:
    """settling(reference) / settling(label): how many times faster each law settles."""
    base = result.figures[reference]['settling_time_s']
    ratios = {}
    for label in labels:
        settle = result.figures[label]['settling_time_s']
        ratios[label] = (math.inf if settle == 0.0 else base / settle) if math.isfinite(
            settle) else 0.0
    return ratios


def pd_loop_spectral_radius(plant: PlantConfig, settings: ControllerSettings) -> float:
    """Spectral radius of the sampled loop of ``plant`` under the 'pd' law, no limits.

    The loop is linear without saturation: the plant's exact ZOH discretisation at its
    sample period, the measurement low-pass of ``settings`` (if any), the backward-difference
    velocity of x1 = y / W1 and u_k = ((k1 - beta alpha) x1 + (c1 - beta - alpha) x2) / b1.
    Its closed-loop map is built column by column from one step of that recursion; the loop
    is stable iff the radius is below 1, and -ln(radius) f_s is the slowest decay rate.
    """
    from scipy.linalg import expm
    from scipy.signal import butter

    if settings.law != 'pd' or settings.velocity_source != 'euler':
        raise ValueError('the spectral radius is computed for the pd law with euler velocity')
    model = build_model(plant)
    h = plant.sample_period_s
    n = model.a.shape[0]
    block = np.zeros((n + 1, n + 1))
    block[:n, :n] = model.a
    block[:n, n:] = model.b
    transition = expm(block * h)
    a_d, b_d = transition[:n, :n], transition[:n, n]
    tip = model.c[0]
    k1, c1, b1 = (settings.model.stiffness, settings.model.damping,
                  settings.model.input_gain)
    gain_x1 = (k1 - settings.beta * settings.alpha) / b1
    gain_x2 = (c1 - settings.beta - settings.alpha) / b1
    shape = settings.tip_mode_shape
    lowpass = None
    if settings.measurement_lowpass_hz > 0.0:
        num, den = butter(2, settings.measurement_lowpass_hz, fs=1.0 / h)
        lowpass = (num / den[0], den / den[0])

    def step(state: 'np.ndarray') -> 'np.ndarray':
        x, s1, s2, x1_prev = state[:n], state[n], state[n + 1], state[n + 2]
        y = tip @ x
        if lowpass is None:
            filtered, s1_next, s2_next = y, 0.0, 0.0
        else:
            (b0, bb1, bb2), (_, a1, a2) = lowpass
            filtered = b0 * y + s1
            s1_next = bb1 * y - a1 * filtered + s2
            s2_next = bb2 * y - a2 * filtered
        x1 = filtered / shape
        x2 = (x1 - x1_prev) / h
        u = gain_x1 * x1 + gain_x2 * x2
        return np.concatenate([a_d @ x + b_d * u, [s1_next, s2_next, x1]])

    size = n + 3
    loop = np.column_stack([step(column) for column in np.eye(size)])
    return float(np.max(np.abs(np.linalg.eigvals(loop))))


def spillover_table(plant: PlantConfig, model: NominalModel,
                    gains: Sequence[tuple[float, float]], lowpass_hz: Sequence[float]
                    ) -> str:
    """Markdown table of the pd loop's spectral radius over (alpha, beta) and low-pass."""
    lines = ['| alpha [1/s] | beta [1/s] | low-pass [Hz] | spectral radius | slowest decay '
             '[1/s] |', '|---|---|---|---|---|']
    for alpha, beta in gains:
        for cutoff in lowpass_hz:
            settings = ControllerSettings(law='pd', model=model, alpha=alpha, beta=beta,
                                          measurement_lowpass_hz=cutoff)
            radius = pd_loop_spectral_radius(plant, settings)
            decay = -math.log(radius) * plant.sample_rate_hz
            verdict = f'{decay:.2f}' if radius < 1.0 else 'unstable'
            lines.append(f'| {alpha:g} | {beta:g} | {cutoff:g} | {radius:.6f} | {verdict} |')
    return '\n'.join(lines)


THESIS_TWO_MODE = {'stiffness': (1532.98, 60207.0), 'input_gain': (9.64, 16.1493),
                   'output': (-2.0, 2.0), 'damping_mode1': 1.62}
"""The thesis's two-mode model (2.112): k [1/s^2], b [m/(s^2 V)], y = -2 x1 + 2 x2, c1 [1/s]."""


def thesis_two_mode_rightmost_pole(alpha: float, beta: float, damping_mode2: float
                                   ) -> complex:
    """Rightmost closed-loop pole [1/s] of the thesis's two-mode model (2.112) under the
    model-based pd law (5.23) with F_w_hat = 0, in continuous time with an ideal velocity,
    x1 taken from the measured tip as y / W1(L) = y / -2 (so x1 = eta1 - eta2).

    The law uses the (2.110) one-mode model (k1 = 1532.98, c1 = 1.62, b1 = 9.64);
    ``damping_mode2`` is c2 of mode 2 (1.62 in (2.112), 2 zeta2 omega2 = 63.8 with Ch. 4's
    zeta2 = 0.13). A positive real part: the thesis's own model is unstable at those gains.
    """
    (k1, k2), (b1, b2), (w1, w2) = (THESIS_TWO_MODE['stiffness'],
                                    THESIS_TWO_MODE['input_gain'], THESIS_TWO_MODE['output'])
    c1 = THESIS_TWO_MODE['damping_mode1']
    # x1 = y / w1 = eta1 + (w2 / w1) eta2
    # u = ((k1 - beta alpha) x1 + (c1 - beta - alpha) x1') / b1
    gain_x1, gain_x2 = (k1 - beta * alpha) / b1, (c1 - beta - alpha) / b1
    ratio = w2 / w1
    feedback = np.array([gain_x1, ratio * gain_x1, gain_x2, ratio * gain_x2])
    a = np.array([[0.0, 0.0, 1.0, 0.0], [0.0, 0.0, 0.0, 1.0],
                  [-k1, 0.0, -c1, 0.0], [0.0, -k2, 0.0, -float(damping_mode2)]])
    a[2] += b1 * feedback
    a[3] += b2 * feedback
    poles = np.linalg.eigvals(a)
    return complex(poles[np.argmax(poles.real)])


def thesis_two_mode_table(gains: Sequence[tuple[float, float]],
                          damping_mode2: Sequence[float]) -> str:
    """Markdown table of :func:`thesis_two_mode_rightmost_pole` over gains and c2."""
    lines = ['| alpha [1/s] | beta [1/s] | c2 [1/s] | rightmost pole [1/s] | verdict |',
             '|---|---|---|---|---|']
    for alpha, beta in gains:
        for c2 in damping_mode2:
            pole = thesis_two_mode_rightmost_pole(alpha, beta, c2)
            verdict = 'unstable' if pole.real > 0.0 else 'stable'
            lines.append(f'| {alpha:g} | {beta:g} | {c2:.2f} | {pole.real:.2f} '
                         f'{pole.imag:+.2f}j | {verdict} |')
    return '\n'.join(lines)


THESIS_MODE2_DAMPING = (1.62, 2.0 * 0.13 * 245.3711)
"""c2 of (2.112) and 2 zeta2 omega2 with Ch. 4's zeta2 = 0.13, omega2 = 245.3711 [1/s]."""

SPILLOVER_GAINS = ((20.0, 100.0), (120.0, 20.0), (2.0, 5.0), (3.0, 7.0), (5.0, 20.0))
SPILLOVER_LOWPASS_HZ = (0.0, 15.0)


@dataclass(frozen=True)
class SweepGrid:
    """What :func:`gain_sweep` runs: (alpha, beta) pairs [1/s], measurement low-pass
    cut-offs [Hz] (0 = none), kf [s] per law (None: the law has none), and the simulated
    time of each run [s]."""

    gains: tuple[tuple[float, float], ...]
    lowpass_hz: tuple[float, ...]
    filters: dict[str, tuple[float | None, ...]]
    duration_s: float = 6.0


MATCHED_GRID = SweepGrid(
    gains=tuple((alpha, beta) for alpha in (5.0, 10.0, 20.0, 30.0, 40.0)
                for beta in (5.0, 10.0, 20.0, 30.0, 40.0, 60.0)),
    lowpass_hz=(10.0, 15.0, 20.0, 25.0, 30.0),
    filters={'pd': (None,), 'usde': (0.1, 0.05, 0.03), 'adaptive': (0.1, 0.05, 0.03)})
"""For a controller model of the right input gain: from below the fd10 case's (5, 20) to
past the spillover limit (pd settles fastest inside the grid, at (30, 40) with 25 Hz); no
low-pass is unstable at every gain, and kf = 0.01 diverges at every swept gain."""

THESIS_2110_GRID = SweepGrid(
    gains=tuple((alpha, beta) for alpha in (5.0, 10.0, 20.0, 50.0, 120.0)
                for beta in (5.0, 20.0, 50.0, 100.0, 300.0)),
    lowpass_hz=(0.0, 15.0, 30.0, 60.0),
    filters={'pd': (None,), 'usde': (0.002, 0.001, 0.0007),
             'adaptive': (0.002, 0.001, 0.0005)},
    duration_s=10.0)
"""For ``fd10_thesis_one_mode``, whose controller runs at 1/62 of its loop gain: the thesis's
gains and kf inside a grid around them."""

SWEEP_GRIDS = {'fd10': MATCHED_GRID, 'fd10_thesis_model': MATCHED_GRID,
               'fd10_thesis_one_mode': THESIS_2110_GRID}
"""The cases ``--sweep`` runs, and their grids."""


@dataclass(frozen=True)
class SweepPoint:
    """One run of the gain sweep: a law and its gains, and how it settled."""

    law: str
    alpha: float
    beta: float
    lowpass_hz: float
    filter_time_constant_s: float | None
    settling_time_s: float
    """inf: not settled within the run, or stopped as diverging."""
    peak_command_v: float

    @property
    def gains(self) -> tuple[float, float, float]:
        """(alpha, beta, low-pass): what the laws of a matched comparison share."""
        return (self.alpha, self.beta, self.lowpass_hz)


def _settle_or_stop(plant: PlantConfig, settings: ControllerSettings,
                    duration_s: float) -> tuple[float, float]:
    """(2 % settling time of the true tip, peak |command|) of one release, run in 1 s
    chunks; a run whose tip leaves 1.5x the release or that saturates over half of a
    chunk is stopped and reported as not settled (inf)."""
    simulation = PlantSimulation(plant)
    controller = VibrationController(plant.sample_period_s, settings)
    chunk = int(round(plant.sample_rate_hz))
    total = int(round(duration_s * plant.sample_rate_hz))
    times, tips, peak = [], [], 0.0
    release = abs(plant.tip_release_m)
    done = 0
    while done < total:
        run = simulate_closed_loop(simulation, controller, min(chunk, total - done))
        done += run.time_s.size
        times.append(run.time_s)
        tips.append(run.tip_true_m)
        peak = max(peak, float(np.max(np.abs(run.command_v))))
        if (np.max(np.abs(run.tip_true_m)) > 1.5 * release
                or float(run.saturated.mean()) > 0.5):
            return math.inf, peak
    tip = np.concatenate(tips)
    return settling_time_s(np.concatenate(times), tip), peak


def _sweep_run(job: tuple[PlantConfig, ControllerSettings, float]) -> tuple[float, float]:
    return _settle_or_stop(*job)


def gain_sweep(case: ClosedLoopCase, grid: SweepGrid = MATCHED_GRID, jobs: int = 1,
               quiet: bool = False) -> list[SweepPoint]:
    """Every law of ``grid.filters`` at every (alpha, beta), low-pass and kf of ``grid``, on
    the plant and controller model of ``case``.

    The adaptive law keeps the Gamma and l of ``case``'s adaptive run (Ch. 6's); the others
    their defaults. ``jobs`` > 1 spreads the runs over that many processes (same results).
    The answer to "is there a gain at which a law settles 2x faster than pd": compare the
    best of each law (:func:`sweep_table`).
    """
    from concurrent.futures import ProcessPoolExecutor

    base = {law.settings.law: law.settings for law in case.laws}
    model = next(iter(base.values())).model
    runs = [(law, float(alpha), float(beta), float(cutoff), kf)
            for alpha, beta in grid.gains for cutoff in grid.lowpass_hz
            for law, kfs in grid.filters.items() for kf in kfs]
    work = []
    for law, alpha, beta, cutoff, kf in runs:
        settings = base.get(law, ControllerSettings(law=law, model=model)).replace(
            alpha=alpha, beta=beta, measurement_lowpass_hz=cutoff)
        if kf is not None:
            settings = settings.replace(filter_time_constant_s=kf)
        work.append((case.plant, settings, grid.duration_s))
    pool = ProcessPoolExecutor(max_workers=jobs) if jobs > 1 else None
    outcomes = pool.map(_sweep_run, work, chunksize=4) if pool else map(_sweep_run, work)
    points = []
    try:
        for (law, alpha, beta, cutoff, kf), (settle, peak) in zip(runs, outcomes):
            points.append(SweepPoint(law, alpha, beta, cutoff, kf, settle, peak))
            if not quiet:
                sys.stderr.write(f'\r  sweep {case.name}: {len(points)}/{len(runs)} runs')
                sys.stderr.flush()
    finally:
        if pool is not None:
            pool.shutdown(cancel_futures=True)
    if not quiet:
        sys.stderr.write('\n')
    return points


def best_points(points: Sequence[SweepPoint]) -> dict[str, SweepPoint]:
    """The fastest-settling point of each law (first on the grid among equals)."""
    best: dict[str, SweepPoint] = {}
    for point in points:
        if point.law not in best or point.settling_time_s < best[point.law].settling_time_s:
            best[point.law] = point
    return best


def matched_speedups(points: Sequence[SweepPoint], reference: str = 'pd'
                     ) -> dict[str, tuple[float, SweepPoint, SweepPoint]]:
    """Per law: the largest settling(reference) / settling(law) at the same (alpha, beta,
    low-pass) (the law's best kf there), with the two points; only where both settle."""
    reference_at = {p.gains: p for p in points
                    if p.law == reference and math.isfinite(p.settling_time_s)}
    largest: dict[str, tuple[float, SweepPoint, SweepPoint]] = {}
    for point in points:
        base = reference_at.get(point.gains)
        if (point.law == reference or base is None
                or not math.isfinite(point.settling_time_s) or point.settling_time_s == 0.0):
            continue
        ratio = base.settling_time_s / point.settling_time_s
        if point.law not in largest or ratio > largest[point.law][0]:
            largest[point.law] = (ratio, point, base)
    return largest


def _point_text(point: SweepPoint) -> str:
    return _gains_label(point.alpha, point.beta, point.lowpass_hz,
                        point.filter_time_constant_s)


def jointly_faster(points: Sequence[SweepPoint], factor: float = 2.0,
                   reference: str = 'pd') -> tuple[list[tuple[float, float, float]], int]:
    """The (alpha, beta, low-pass) at which every other law (at its best kf there) settles
    at least ``factor`` times faster than ``reference``, and the number of gains at which
    all laws settle (the ones compared)."""
    fastest: dict[tuple[float, float, float], dict[str, float]] = {}
    for point in points:
        at = fastest.setdefault(point.gains, {})
        at[point.law] = min(at.get(point.law, math.inf), point.settling_time_s)
    laws = {point.law for point in points}
    settled = [gains for gains, at in fastest.items()
               if set(at) == laws and all(math.isfinite(v) and v > 0.0 for v in at.values())]
    hits = [gains for gains in settled
            if all(fastest[gains][reference] >= factor * fastest[gains][law]
                   for law in laws - {reference})]
    return hits, len(settled)


def sweep_table(name: str, points: Sequence[SweepPoint], reference: str = 'pd') -> str:
    """Markdown: each law's best settling time and gains, its speed-up over the best of
    ``reference``, and its largest speed-up over ``reference`` at matched gains."""
    best = best_points(points)
    matched = matched_speedups(points, reference)
    base = best[reference].settling_time_s
    stable = sum(math.isfinite(p.settling_time_s) for p in points)
    lines = [f'{name}: {len(points)} runs, {stable} settled within the run',
             '',
             f'| law | best settling [s] | at | peak abs(u) [V] | best / best {reference} '
             f'| {reference} at these gains | largest matched speed-up over {reference} '
             '| at |',
             '|---|---|---|---|---|---|---|---|']
    reference_at = {p.gains: p.settling_time_s for p in points if p.law == reference}
    for law, point in best.items():
        if law == reference:
            ratio_text, same_text, matched_text, where = '1', '', '', ''
        else:
            ratio_text = f'{base / point.settling_time_s:.2f}x'
            same = reference_at.get(point.gains, math.nan)
            same_text = ('not settled' if math.isinf(same) else
                         f'{same:.3f} s ({same / point.settling_time_s:.2f}x)')
            entry = matched.get(law)
            matched_text = '' if entry is None else (
                f'{entry[0]:.2f}x ({entry[2].settling_time_s:.2f} s against '
                f'{entry[1].settling_time_s:.2f} s)')
            where = '' if entry is None else _point_text(entry[1])
        lines.append(f'| {law} | {point.settling_time_s:.3f} | {_point_text(point)} | '
                     f'{point.peak_command_v:.1f} | {ratio_text} | {same_text} | '
                     f'{matched_text} | {where} |')
    hits, compared = jointly_faster(points, 2.0, reference)
    others = ' and '.join(law for law in best if law != reference)
    listed = '; '.join(_gains_label(*gains) for gains in hits[:6])
    lines += ['', f'{others} both settle at least 2x faster than {reference} at '
              f'{len(hits)} of the {compared} gains where all settle'
              + (f': {listed}' + (' ...' if len(hits) > 6 else '') if hits else '')]
    return '\n'.join(lines)


def plot_sweep(name: str, points: Sequence[SweepPoint], path: Path) -> Path:
    """One panel per law: its fastest settling time at each (alpha, beta) over the swept
    low-pass cut-offs and kf, as a colour map (blank where no run settled)."""
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt

    laws = list(dict.fromkeys(point.law for point in points))
    alphas = sorted({point.alpha for point in points})
    betas = sorted({point.beta for point in points})
    grids = {law: np.full((len(betas), len(alphas)), np.nan) for law in laws}
    for point in points:
        if math.isfinite(point.settling_time_s):
            cell = (betas.index(point.beta), alphas.index(point.alpha))
            grid = grids[point.law]
            grid[cell] = np.fmin(grid[cell], point.settling_time_s)
    finite = [value for grid in grids.values() for value in grid[np.isfinite(grid)]]
    top = max(finite) if finite else 1.0
    fig, axes = plt.subplots(1, len(laws), figsize=(4.4 * len(laws), 3.8), squeeze=False,
                             layout='constrained')
    for ax, law in zip(axes[0], laws):
        image = ax.imshow(grids[law], origin='lower', cmap='viridis_r', vmin=0.0, vmax=top,
                          aspect='auto')
        for (row, col), value in np.ndenumerate(grids[law]):
            if np.isfinite(value):
                ax.text(col, row, f'{value:.2f}', ha='center', va='center', fontsize=7,
                        color='black' if value < 0.5 * top else 'white')
        ax.set_xticks(range(len(alphas)), [f'{a:g}' for a in alphas])
        ax.set_yticks(range(len(betas)), [f'{b:g}' for b in betas])
        ax.set_xlabel('alpha [1/s]')
        ax.set_ylabel('beta [1/s]')
        ax.set_title(f'{name}: {law}')
    fig.colorbar(image, ax=axes[0].tolist(), label='fastest 2 % settling [s] (blank: none)')
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def plot_results(results: Sequence[CaseResult], path: Path) -> Path:
    """Tip displacement and command of every law, one row per case."""
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(len(results), 2, figsize=(12, 3.0 * len(results)),
                             squeeze=False)
    for row, result in enumerate(results):
        for label, run in result.runs.items():
            axes[row][0].plot(run.time_s, 1e3 * run.tip_true_m, lw=0.8, label=label)
            axes[row][1].plot(run.time_s, run.command_v, lw=0.8, label=label)
        axes[row][0].set_ylabel(f'{result.case.name}\ntip [mm]')
        axes[row][1].set_ylabel('command [V]')
        axes[row][0].set_ylim(-15, 15)
        axes[row][0].legend(fontsize=7, loc='upper right')
        for ax in axes[row]:
            ax.grid(alpha=0.3)
    for ax in axes[-1]:
        ax.set_xlabel('t [s]')
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def main(argv: Sequence[str] | None = None) -> int:
    """Run the study and print the table (and the controller models with --models)."""
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    cases = default_cases()
    parser.add_argument('--cases', nargs='+', choices=list(cases), default=list(cases))
    parser.add_argument('--output', type=Path, default=None,
                        help='folder for closed_loop.png and closed_loop.json (with --sweep: '
                        'sweep_CASE.png)')
    parser.add_argument('--models', action='store_true',
                        help="print each case's controller model and stop")
    parser.add_argument('--spillover', action='store_true',
                        help="print the pd loop's spectral radius on the FD K = 10 beam and "
                        'stop')
    parser.add_argument('--sweep', action='store_true',
                        help='run pd, usde and adaptive over a grid of gains on the FD K = 10 '
                        "cases (or --cases), print each law's best and stop (about 5 min)")
    parser.add_argument('--jobs', type=int, default=os.cpu_count() or 1,
                        help='processes for --sweep (default: one per CPU)')
    parser.add_argument('--quiet', action='store_true')
    args = parser.parse_args(argv)
    if args.jobs < 1:
        parser.error(f'--jobs must be >= 1, got {args.jobs}')
    if args.sweep:
        names = list(SWEEP_GRIDS) if args.cases == list(cases) else args.cases
        for name in names:
            points = gain_sweep(cases[name], SWEEP_GRIDS.get(name, MATCHED_GRID),
                                jobs=args.jobs, quiet=args.quiet)
            print(sweep_table(name, points) + '\n')
            if args.output is not None:
                args.output.mkdir(parents=True, exist_ok=True)
                print(f"plot: {plot_sweep(name, points, args.output / f'sweep_{name}.png')}")
        return 0
    if args.spillover:
        case = cases['fd10']
        print(spillover_table(case.plant, case.laws[0].settings.model, SPILLOVER_GAINS,
                              SPILLOVER_LOWPASS_HZ))
        print('\nThe thesis two-mode model (2.112), x1 = y / -2, continuous time:\n')
        print(thesis_two_mode_table(SPILLOVER_GAINS[:3], THESIS_MODE2_DAMPING))
        return 0
    if args.models:
        for name in args.cases:
            model = cases[name].laws[0].settings.model
            print(f'{name}: k1 = {model.stiffness:.6g} 1/s^2, c1 = {model.damping:.6g} 1/s, '
                  f'b1 = {model.input_gain:.6g} m/(s^2 V)')
        return 0
    results = [run_case(cases[name], quiet=args.quiet) for name in args.cases]
    print(format_table(results))
    for result in results:
        if result.case.name in ('fd10', 'one_mode_ch6') and 'none' in result.figures:
            others = [label for label in result.figures if label != 'none']
            ratios = speed_ratios(result, 'none', others)
            print(f'{result.case.name}: settling speed-up over no control: ' + ', '.join(
                f'{label} {ratio:.2f}x' for label, ratio in ratios.items()))
        if result.case.name == 'fd10_thesis_one_mode':
            ratios = speed_ratios(result, 'pd', ['usde'])
            ratios.update(speed_ratios(result, 'pd (Ch. 6 gains)', ['adaptive']))
            print('fd10_thesis_one_mode: settling speed-up over pd: usde '
                  f"{ratios['usde']:.2f}x (Ch. 5 gains), adaptive {ratios['adaptive']:.2f}x "
                  '(over pd with the Ch. 6 gains)')
        if result.case.name in ('fd10', 'fd10_tuned'):
            labels = {label.split(' ')[0]: label for label in result.figures}
            ratios = speed_ratios(result, labels['pd'], [labels['usde'], labels['adaptive']])
            print(f'{result.case.name}: settling speed-up over pd: ' + ', '.join(
                f"{label.split(' ')[0]} {ratio:.2f}x" for label, ratio in ratios.items()))
    if args.output is not None:
        args.output.mkdir(parents=True, exist_ok=True)
        plot = plot_results(results, args.output / 'closed_loop.png')
        (args.output / 'closed_loop.json').write_text(json.dumps(
            {r.case.name: r.figures for r in results}, indent=2, default=str))
        print(f'plot: {plot}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
