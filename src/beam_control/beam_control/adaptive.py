"""The adaptive law of Ch. 6, (6.2)-(6.11): filters, P and Q, the exact Theta_hat step.

:class:`AdaptiveLaw` is the 'adaptive' law of :class:`~beam_control.laws.VibrationController`
on (x1, x2, z, u_(k-1)) of one sample; its discretisation (trapezoid filters, half-sample
alignment, warm-up, projection, anti-windup) is described in docs/control-design.md.
"""

from __future__ import annotations

import math

from beam_estimation.exact_steps import adaptation_step_2x2, forgetting_trapezoid
from beam_estimation.one_mode import filter_weights
import numpy as np
from numpy.typing import NDArray

from beam_control.settings import ADAPTIVE_WARMUP_FILTER_CONSTANTS, ControllerSettings


class AdaptiveLaw:
    """Theta_hat of (6.11) and the command (6.10), sample by sample.

    Parameters
    ----------
    sample_period_s : float
        h [s], > 0.
    settings : ControllerSettings
        kf, l, Gamma, the projection box, Theta_hat(0), the model's b1, alpha and beta.

    Attributes
    ----------
    rejected_updates : int
        Refused (non-finite) updates since the last reset.
    """

    def __init__(self, sample_period_s: float, settings: ControllerSettings) -> None:
        h = float(sample_period_s)
        self.sample_period_s = h
        self._settings = settings
        decay, w_prev, w_now, w_held = filter_weights(h / settings.filter_time_constant_s,
                                                      'trapezoidal')
        self._f_decay, self._f_prev, self._f_now, self._f_held = decay, w_prev, w_now, w_held
        self._inv_kf = 1.0 / settings.filter_time_constant_s
        self._forget = math.exp(-settings.forgetting_rate_per_s * h)
        self._half_h = 0.5 * h
        self._forget_half_h = self._forget * self._half_h
        self._warmup_samples = math.ceil(
            ADAPTIVE_WARMUP_FILTER_CONSTANTS * settings.filter_time_constant_s / h - 1e-9)
        (self._low1, self._high1), (self._low2, self._high2) = settings.parameter_bounds
        self._b1 = float(settings.model.input_gain)
        self._inv_b1 = 1.0 / self._b1
        self.set_gains(settings)
        self.theta1, self.theta2 = settings.start_parameters
        self.reset()

    def set_gains(self, settings: ControllerSettings) -> None:
        """Take alpha, beta and Gamma from ``settings``, keeping all state."""
        self._beta_alpha = settings.beta * settings.alpha
        self._beta_plus_alpha = settings.beta + settings.alpha
        self._sqrt_gamma1 = math.sqrt(settings.adaptation_gain[0])
        self._sqrt_gamma2 = math.sqrt(settings.adaptation_gain[1])

    def reset(self, keep_parameters: bool = False) -> None:
        """Zero filters, P and Q and restart the warm-up; Theta_hat(0) unless kept."""
        if not keep_parameters:
            self.theta1, self.theta2 = self._settings.start_parameters
        self._samples = 0
        self._x1f = self._x2f = self._uf = 0.0
        self._x1_prev = self._reg_x1_prev = self._reg_x2_prev = self._u_prev = 0.0
        self._p11 = self._p12 = self._p22 = self._q1 = self._q2 = 0.0
        self._i11 = self._i12 = self._i22 = self._j1 = self._j2 = 0.0
        self.rejected_updates = 0

    @property
    def auxiliary(self) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """(P (2, 2), Q (2,)) of (6.5)."""
        return (np.array([[self._p11, self._p12], [self._p12, self._p22]]),
                np.array([self._q1, self._q2]))

    def step(self, x1: float, x2: float, z: float, u: float, saturated: bool
             ) -> tuple[float, float, float, bool]:
        """One sample: (requested command [V], Theta1, Theta2, frozen).

        Parameters
        ----------
        x1, x2, z : float
            Modal displacement [m], velocity [m/s] and alpha x1 + x2 [m/s] at t_k.
        u : float
            u_(k-1) [V], applied over [t_(k-1), t_k).
        saturated : bool
            The previous command was not the law's (anti-windup: Theta_hat is held).
        """
        theta1, theta2 = self.theta1, self.theta2
        k = self._samples
        frozen = True
        if k == 0:
            # (6.2): zero filter states; nothing is advanced at the first sample
            x1f = x2f = uf = 0.0
            reg_x1 = x1
        else:
            # regression signals at t_(k-1/2)
            reg_x1 = 0.5 * (x1 + self._x1_prev)
            held_u = 0.5 * (u + self._u_prev)
            decay, w_prev, w_now = self._f_decay, self._f_prev, self._f_now
            x1f = decay * self._x1f + w_prev * self._reg_x1_prev + w_now * reg_x1
            x2f = decay * self._x2f + w_prev * self._reg_x2_prev + w_now * x2
            uf = decay * self._uf + self._f_held * held_u
        target = (x2 - x2f) * self._inv_kf - self._b1 * uf
        # Phi_f = [-x1f, -x2f]: integrands Phi_f Phi_f^T and Phi_f target
        i11 = x1f * x1f
        i12 = x1f * x2f
        i22 = x2f * x2f
        j1 = -x1f * target
        j2 = -x2f * target
        p11, p12, p22, q1, q2 = self._p11, self._p12, self._p22, self._q1, self._q2
        warmup = self._warmup_samples
        if k > warmup:
            # (6.5) by the trapezoid rule with the exact forgetting factor e^(-l h)
            weights = self._forget, self._forget_half_h, self._half_h
            p11 = forgetting_trapezoid(p11, self._i11, i11, *weights)
            p12 = forgetting_trapezoid(p12, self._i12, i12, *weights)
            p22 = forgetting_trapezoid(p22, self._i22, i22, *weights)
            q1 = forgetting_trapezoid(q1, self._j1, j1, *weights)
            q2 = forgetting_trapezoid(q2, self._j2, j2, *weights)
        if k and k >= warmup and not saturated:
            # Theta_hat' = -Gamma (P Theta_hat - N), N = Q + Phi z, Phi = [-x1, -x2]
            theta1, theta2 = adaptation_step_2x2(
                theta1, theta2, p11, p12, p22, q1 - x1 * z, q2 - x2 * z,
                self._sqrt_gamma1, self._sqrt_gamma2, tau=self.sample_period_s, sign=1.0)
            # projection onto the box (NaN stays NaN and is refused below)
            theta1 = min(max(theta1, self._low1), self._high1)
            theta2 = min(max(theta2, self._low2), self._high2)
            frozen = False
        if math.isfinite(x1f + x2f + uf + p11 + p12 + p22 + q1 + q2 + i11 + i12 + i22 + j1 + j2
                         + theta1 + theta2 + reg_x1 + x2 + u):
            self._x1f, self._x2f, self._uf = x1f, x2f, uf
            self._x1_prev, self._reg_x1_prev, self._reg_x2_prev, self._u_prev = (
                x1, reg_x1, x2, u)
            self._p11, self._p12, self._p22, self._q1, self._q2 = p11, p12, p22, q1, q2
            self._i11, self._i12, self._i22, self._j1, self._j2 = i11, i12, i22, j1, j2
            self.theta1, self.theta2 = theta1, theta2
            self._samples = k + 1
        else:
            self.rejected_updates += 1
            theta1, theta2 = self.theta1, self.theta2
            frozen = True
        # (6.10): u = (-beta z + Theta1 x1 + Theta2 x2 - alpha x2) / b1
        requested = ((theta1 - self._beta_alpha) * x1
                     + (theta2 - self._beta_plus_alpha) * x2) * self._inv_b1
        return (requested, theta1, theta2, frozen)
