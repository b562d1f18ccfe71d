"""Exact steps of linear laws that are stiff at the thesis's gains.

``phi1``, the forgetting trapezoid of the auxiliary filters and the 2 x 2 adaptation step
serve the one-mode estimator of Ch. 3 and the adaptive controller of Ch. 6 alike. Plain
``math`` on floats, so that a compiled kernel can call the same code
(:mod:`beam_estimation.exact_kernels`).
"""

from __future__ import annotations

import math

EXP_OVERFLOW = 709.0
"""Bound on z for e^z (just below ln of the largest float, 709.78); above it, inf."""


def exp_or_inf(z: float) -> float:
    """e^z, inf instead of OverflowError."""
    return math.exp(z) if z < EXP_OVERFLOW else math.inf


def phi1(z: float) -> float:
    """(e^z - 1) / z, 1 at z = 0, inf instead of OverflowError."""
    if abs(z) < 1e-8:
        return 1.0 + 0.5 * z
    if z >= EXP_OVERFLOW:
        return math.inf
    return math.expm1(z) / z


def forgetting_trapezoid(value: float, previous_integrand: float, integrand: float,
                         forget: float, forget_half_tau: float, half_tau: float) -> float:
    """One step of X' = -l X + I by the trapezoid rule with the exact forgetting factor.

    ``forget`` = e^(-l tau), ``forget_half_tau`` = e^(-l tau) tau / 2, ``half_tau`` = tau / 2:
    X_k = e^(-l tau) X_(k-1) + tau/2 (e^(-l tau) I_(k-1) + I_k), as (3.7) and (6.5) filter
    the entries of M, N (P, Q).
    """
    return forget * value + forget_half_tau * previous_integrand + half_tau * integrand


def adaptation_step_2x2(theta1: float, theta2: float, m11: float, m12: float, m22: float,
                        n1: float, n2: float, g1: float, g2: float, tau: float, sign: float
                        ) -> tuple[float, float]:
    """Theta(tau) of Theta' = -sign Gamma (M Theta - N), M, N constant, Gamma = diag(g^2).

    With phi = Gamma^(-1/2) Theta the law reads phi' = -sign (S phi - c), S = Gamma^(1/2) M
    Gamma^(1/2) symmetric positive semi-definite and c = Gamma^(1/2) N. In the eigenbasis of
    S (closed form for 2 x 2) each coordinate obeys psi' = -sign (lambda psi - d) and steps
    exactly, psi(tau) = e^z psi(0) + sign tau phi1(z) d with z = -sign lambda tau; a
    singular M is handled (Theta moves by tau Gamma N along its null space).

    Parameters
    ----------
    theta1, theta2 : float
        Theta at the start of the step.
    m11, m12, m22 : float
        M (symmetric).
    n1, n2 : float
        N.
    g1, g2 : float
        Gamma^(1/2), > 0.
    tau : float
        Step [s], > 0.
    sign : float
        +1 for a decaying law, -1 to run it backwards.

    Returns
    -------
    tuple of float
        Theta at the end of the step (non-finite only if the inputs overflow).
    """
    a = g1 * g1 * m11
    b = g1 * g2 * m12
    d = g2 * g2 * m22
    determinant_m = m11 * m22 - m12 * m12
    half_gap = 0.5 * (a - d)
    large = 0.5 * (a + d) + math.hypot(half_gap, b)
    # the small eigenvalue from the determinant, free of the cancellation in (a+d)/2 - r
    small = max(g1 * g1 * g2 * g2 * determinant_m / large, 0.0) if large > 0.0 else 0.0
    angle = 0.5 * math.atan2(b, half_gap)      # the column (cos, sin) belongs to `large`
    cos = math.cos(angle)
    sin = math.sin(angle)
    phi_1 = theta1 / g1
    phi_2 = theta2 / g2
    c1 = g1 * n1
    c2 = g2 * n2
    z_large = -sign * large * tau
    z_small = -sign * small * tau
    psi_large = (exp_or_inf(z_large) * (cos * phi_1 + sin * phi_2)
                 + sign * tau * phi1(z_large) * (cos * c1 + sin * c2))
    psi_small = (exp_or_inf(z_small) * (cos * phi_2 - sin * phi_1)
                 + sign * tau * phi1(z_small) * (cos * c2 - sin * c1))
    return g1 * (cos * psi_large - sin * psi_small), g2 * (sin * psi_large + cos * psi_small)


def lambda_min_2x2(m11: float, m12: float, m22: float) -> float:
    """The smaller eigenvalue of the symmetric PSD 2 x 2 M (0 if M is 0): excitation."""
    m_large = 0.5 * (m11 + m22) + math.hypot(0.5 * (m11 - m22), m12)
    return max((m11 * m22 - m12 * m12) / m_large, 0.0) if m_large > 0.0 else 0.0
