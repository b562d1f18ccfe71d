"""Spillover of the model-based pd law into the beam's higher modes: poles and radii.

With the tip measured and the patch at the root, mode 2 enters x1 = y / W1(L) with the
opposite sign of its input gain, so velocity feedback on x1 takes damping from mode 2
(docs/control-design.md). Two linear analyses show it: the spectral radius of the sampled
pd loop on a linear plant model, and the rightmost pole of the thesis's two-mode model
(2.112) under the pd law in continuous time.
"""

from __future__ import annotations

import math
from typing import Any, Sequence

from beam_estimation.unknown_dynamics import NominalModel
from beam_msgs_py.thesis import (
    IO_MODEL_DAMPING_RATIO,
    IO_MODEL_NATURAL_FREQUENCY_RAD_S,
    ONE_MODE_MODEL,
    TWO_MODE_MODEL,
)
import numpy as np
from numpy.typing import NDArray
from scipy.linalg import expm

from beam_control.filters import lowpass_coefficients
from beam_control.settings import ControllerSettings

THESIS_MODE2_DAMPING = (
    TWO_MODE_MODEL.damping_per_s[1],
    2.0 * IO_MODEL_DAMPING_RATIO[1] * IO_MODEL_NATURAL_FREQUENCY_RAD_S[1])
"""c2 of (2.112) and 2 zeta2 omega2 with Ch. 4's zeta2 = 0.13, omega2 = 245.3711 [1/s]."""


def pd_loop_matrix(plant_model: Any, sample_period_s: float, settings: ControllerSettings,
                   input_delay_samples: int = 0) -> NDArray[np.float64]:
    """The closed-loop map of a linear plant under the 'pd' law, no limits, sampled at h.

    The loop is linear without saturation: the plant's exact ZOH discretisation at the
    sample period, the measurement low-pass of ``settings`` (if any), the backward-difference
    velocity of x1 = y / W1 and u_k = ((k1 - beta alpha) x1 + (c1 - beta - alpha) x2) / b1,
    applied ``input_delay_samples`` periods late (0: over [t_k, t_(k+1)), as in lockstep; 1: a
    real-time reply that missed its period). The map is built column by column from one step
    of that recursion; its eigenvalues are the closed-loop poles in the z-plane.

    Parameters
    ----------
    plant_model : LinearBeamModel
        Anything with matrices ``a`` (n, n), ``b`` (n, 1) and ``c`` (tip row first).
    sample_period_s : float
        h [s].
    settings : ControllerSettings
        A 'pd' law with 'euler' velocity.
    input_delay_samples : int
        Extra whole samples between the command and the plant, >= 0.
    """
    if settings.law != 'pd' or settings.velocity_source != 'euler':
        raise ValueError('the loop is computed for the pd law with euler velocity')
    delay = int(input_delay_samples)
    if delay < 0:
        raise ValueError(f'input_delay_samples must be >= 0, got {input_delay_samples}')
    h = float(sample_period_s)
    n = plant_model.a.shape[0]
    block = np.zeros((n + 1, n + 1))
    block[:n, :n] = plant_model.a
    block[:n, n:] = plant_model.b
    transition = expm(block * h)
    a_d, b_d = transition[:n, :n], transition[:n, n]
    tip = plant_model.c[0]
    k1, c1, b1 = (settings.model.stiffness, settings.model.damping,
                  settings.model.input_gain)
    gain_x1 = (k1 - settings.beta * settings.alpha) / b1
    gain_x2 = (c1 - settings.beta - settings.alpha) / b1
    shape = settings.tip_mode_shape
    lowpass = None
    if settings.measurement_lowpass_hz > 0.0:
        lowpass = lowpass_coefficients(settings.measurement_lowpass_hz, h)

    def step(state: NDArray[np.float64]) -> NDArray[np.float64]:
        x, s1, s2, x1_prev = state[:n], state[n], state[n + 1], state[n + 2]
        queue = state[n + 3:]
        y = tip @ x
        if lowpass is None:
            filtered, s1_next, s2_next = y, 0.0, 0.0
        else:
            b0, bb1, bb2, a1, a2 = lowpass
            filtered = b0 * y + s1
            s1_next = bb1 * y - a1 * filtered + s2
            s2_next = bb2 * y - a2 * filtered
        x1 = filtered / shape
        x2 = (x1 - x1_prev) / h
        u = gain_x1 * x1 + gain_x2 * x2
        if delay:
            applied, queue = queue[0], np.concatenate([queue[1:], [u]])
        else:
            applied = u
        return np.concatenate([a_d @ x + b_d * applied, [s1_next, s2_next, x1], queue])

    return np.column_stack([step(column) for column in np.eye(n + 3 + delay)])


def pd_loop_poles(plant_model: Any, sample_period_s: float, settings: ControllerSettings,
                  input_delay_samples: int = 0) -> NDArray[np.complex128]:
    """The closed-loop poles of :func:`pd_loop_matrix` as continuous rates ln(z) / h [1/s],
    sorted by decay rate (slowest first); zero poles of the map are left out."""
    h = float(sample_period_s)
    z = np.linalg.eigvals(pd_loop_matrix(plant_model, h, settings, input_delay_samples))
    z = z[np.abs(z) > 1e-12]
    poles = np.log(z.astype(complex)) / h
    return poles[np.argsort(-poles.real)]


def pd_loop_spectral_radius(plant_model: Any, sample_period_s: float,
                            settings: ControllerSettings, input_delay_samples: int = 0
                            ) -> float:
    """Spectral radius of :func:`pd_loop_matrix`: the loop is stable iff it is below 1, and
    -ln(radius) / h is the slowest decay rate."""
    loop = pd_loop_matrix(plant_model, sample_period_s, settings, input_delay_samples)
    return float(np.max(np.abs(np.linalg.eigvals(loop))))


def spillover_table(plant_model: Any, sample_period_s: float, model: NominalModel,
                    gains: Sequence[tuple[float, float]], lowpass_hz: Sequence[float]) -> str:
    """Markdown table of :func:`pd_loop_spectral_radius` over (alpha, beta) and low-pass."""
    lines = ['| alpha [1/s] | beta [1/s] | low-pass [Hz] | spectral radius | slowest decay '
             '[1/s] |', '|---|---|---|---|---|']
    rate_hz = 1.0 / float(sample_period_s)
    for alpha, beta in gains:
        for cutoff in lowpass_hz:
            settings = ControllerSettings(law='pd', model=model, alpha=alpha, beta=beta,
                                          measurement_lowpass_hz=cutoff)
            radius = pd_loop_spectral_radius(plant_model, sample_period_s, settings)
            decay = -math.log(radius) * rate_hz
            verdict = f'{decay:.2f}' if radius < 1.0 else 'unstable'
            lines.append(f'| {alpha:g} | {beta:g} | {cutoff:g} | {radius:.6f} | {verdict} |')
    return '\n'.join(lines)


def thesis_two_mode_rightmost_pole(alpha: float, beta: float, damping_mode2: float
                                   ) -> complex:
    """Rightmost closed-loop pole [1/s] of the thesis's two-mode model (2.112) under the
    model-based pd law (5.23) with F_w_hat = 0, in continuous time with an ideal velocity,
    x1 taken from the measured tip as y / W1(L) = y / -2 (so x1 = eta1 - eta2).

    The law uses the (2.110) one-mode model (k1, c1, b1 of mode 1); ``damping_mode2`` is
    c2 of mode 2 (see :data:`THESIS_MODE2_DAMPING`). A positive real part: the thesis's own
    model is unstable at those gains.
    """
    k1, k2 = TWO_MODE_MODEL.stiffness_per_s2
    b1, b2 = TWO_MODE_MODEL.input_gain
    w1, w2 = TWO_MODE_MODEL.tip_mode_shape
    c1 = ONE_MODE_MODEL.damping_per_s[0]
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
                          damping_mode2: Sequence[float] = THESIS_MODE2_DAMPING) -> str:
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
