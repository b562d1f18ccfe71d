"""One sample of the multi-mode estimator as a numba kernel: memories, levels, the laws.

P, Q (4.12)-(4.13), the monitor E, H^-1 (4.18)/(4.23) and the LS information advance by
the trapezoid rule with exact forgetting factors; then adaptive (4.20) is backward Euler,
gradient (4.26) its exact step with Psi held, LS (4.27) the exact solve. ``step`` and
``batch`` of :class:`~beam_estimation.multi_mode.estimator.MultiModeEstimator` both run
:func:`run_samples`. See docs/estimation-multi-mode.md.
"""

from __future__ import annotations

import math

import numba
import numpy as np
from numpy.typing import NDArray

from beam_estimation.exact_steps import phi1
from beam_estimation.multi_mode import layout as at
from beam_estimation.multi_mode.extraction import extract_kernel
from beam_estimation.multi_mode.lapack import scaled_solve, smallest_eigenvalue, spd_solve
from beam_estimation.multi_mode.regressor import accept_sample, propagate

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]

_phi1 = numba.njit(cache=True)(phi1)


@numba.njit(cache=True)
def layer_count(ints: IntArray) -> int:
    """Layers of the memory stack: [P; Q^T], the monitor [E; -], the law's memory."""
    return ints[at.LEVELS] + (1 if ints[at.MEMORY] >= 0 else 0)


@numba.njit(cache=True)
def _view3(state: FloatArray, offset: int, layers: int, p: int) -> FloatArray:
    return state[offset:offset + layers * (p + 1) * p].reshape((layers, p + 1, p))


@numba.njit(cache=True, error_model='numpy')
def _all_finite(values: FloatArray) -> bool:
    for value in values.reshape(values.size):
        if not math.isfinite(value):
            return False
    return True


@numba.njit(cache=True, error_model='numpy')
def _advance_memories(ints: IntArray, config: FloatArray, state: FloatArray,
                      psi: FloatArray, y: float, outer: FloatArray,
                      stack: FloatArray) -> bool:
    """[Psi Psi^T; y Psi^T] into ``outer`` and the trapezoid step of every memory into
    ``stack``; False if P, Q or the monitor are not finite."""
    p, levels, memory = ints[at.P], ints[at.LEVELS], ints[at.MEMORY]
    layers = layer_count(ints)
    for i in range(p):
        for j in range(p):
            outer[i, j] = psi[i] * psi[j]
    for j in range(p):
        outer[p, j] = y * psi[j]
    previous = state[ints[at.O_OUTER]:ints[at.O_OUTER] + (p + 1) * p].reshape((p + 1, p))
    old = _view3(state, ints[at.O_STACK], layers, p)
    decays = config[ints[at.O_DECAYS]:ints[at.O_DECAYS] + layers]
    half = config[at.F_HALF_DT]
    for layer in range(layers):
        decay = decays[layer]
        # Row p is Q^T in layer 0 and Gamma2^-1 Theta_hat in the LS memory; else unused.
        rows = p + 1 if layer == 0 or (
            layer == memory and ints[at.METHOD] == at.LEAST_SQUARES) else p
        for i in range(rows):
            for j in range(p):
                stack[layer, i, j] = (decay * old[layer, i, j]
                                      + (decay * previous[i, j] + outer[i, j]) * half)
    if not _all_finite(stack[0]):
        return False
    for layer in range(1, levels):
        if not _all_finite(stack[layer, :p]):
            return False
    return True


@numba.njit(cache=True, error_model='numpy')
def _law(ints: IntArray, config: FloatArray, stack: FloatArray, theta: FloatArray,
         psi: FloatArray, y: float, candidate: FloatArray) -> bool:
    """Theta_k of the law into ``candidate``; False if it cannot be solved."""
    p, memory, method = ints[at.P], ints[at.MEMORY], ints[at.METHOD]
    info = 0
    if method == at.GRADIENT:
        # (4.26) with Psi, y held over the step: exact, rho = Psi^T Gamma1 Psi.
        gain = config[ints[at.O_GRADIENT]:ints[at.O_GRADIENT] + p]
        dt = config[at.F_DT]
        stiffness = 0.0
        for i in range(p):
            stiffness = stiffness + gain[i] * psi[i] * psi[i]
        factor = _phi1(-(stiffness * dt)) * dt
        error = y - np.dot(psi, theta)
        for i in range(p):
            candidate[i] = theta[i] + gain[i] * psi[i] * factor * error
    elif method == at.LEAST_SQUARES:
        # (4.27) exactly: Theta_k = (Gamma2^-1)^-1 (Gamma2^-1 Theta_hat).
        solution, info = spd_solve(stack[memory, :p], stack[memory, p])
        candidate[:] = solution
    elif ints[at.SYMMETRIC]:
        # Backward Euler of (4.20), scalar Gamma: (H^-1 + Gamma dt P) Theta_k =
        # H^-1 Theta_(k-1) + Gamma dt Q (Cholesky).
        step = config[at.F_ADAPTATION]
        inverse = stack[memory, :p]
        system = inverse + step * stack[0, :p]
        right = np.dot(inverse, theta) + step * stack[0, p]
        solution, info = spd_solve(system, right)
        candidate[:] = solution
    else:
        # Diagonal Gamma: (H^-1 Gamma^-1 + dt P) Theta_k = H^-1 Gamma^-1 Theta_(k-1) + dt Q.
        dt = config[at.F_DT]
        weights = config[ints[at.O_INVERSE_GAMMA]:ints[at.O_INVERSE_GAMMA] + p]
        weighted = stack[memory, :p] * weights.reshape((1, p))
        system = weighted + dt * stack[0, :p]
        right = np.dot(weighted, theta) + dt * stack[0, p]
        solution, info = scaled_solve(system, right)
        candidate[:] = solution
    return info == 0 and _all_finite(candidate)


@numba.njit(cache=True, error_model='numpy')
def _extract(ints: IntArray, config: FloatArray, state: FloatArray,
             theta: FloatArray) -> None:
    """(4.9)-(4.11) of Theta_hat, reusing the last extraction of the same Theta_hat; the
    modal channels keep the last valid values."""
    n, p = ints[at.N], ints[at.P]
    kept = state[ints[at.O_EXTRACTED_THETA]:ints[at.O_EXTRACTED_THETA] + p]
    extracted = state[ints[at.O_EXTRACTED_MODAL]:ints[at.O_EXTRACTED_MODAL] + 3 * n + 1]
    same = ints[at.HAS_EXTRACTED] == 1
    for i in range(p):
        same = same and kept[i] == theta[i]
    if not same:
        k = config[ints[at.O_K]:ints[at.O_K] + 2 * n]
        shapes = config[ints[at.O_SHAPES]:ints[at.O_SHAPES] + n]
        valid = extract_kernel(theta, k, shapes, extracted[:3 * n])
        extracted[3 * n] = 1.0 if valid else 0.0
        kept[:] = theta
        ints[at.HAS_EXTRACTED] = 1
    valid = extracted[3 * n] == 1.0
    if valid:
        state[ints[at.O_MODAL]:ints[at.O_MODAL] + 3 * n] = extracted[:3 * n]
    ints[at.MODAL_VALID] = 1 if valid else 0


@numba.njit(cache=True, error_model='numpy')
def _advance(ints: IntArray, config: FloatArray, state: FloatArray, y: float, u: float,
             chain: FloatArray, psi: FloatArray, outer: FloatArray, stack: FloatArray,
             candidate: FloatArray) -> bool:
    """Sample k >= 1 with finite y, u; False if refused (nothing changes)."""
    p, levels, memory = ints[at.P], ints[at.LEVELS], ints[at.MEMORY]
    if not propagate(ints, config, state, y, u, chain, psi):
        return False
    if not _advance_memories(ints, config, state, psi, y, outer, stack):
        return False
    # The level decides the freeze before the held memories are advanced.
    lambda_p = level = 0.0
    if ints[at.SAMPLE] >= p:                 # P_k sums k rank-one terms before
        lambda_p = level = smallest_eigenvalue(stack[0, :p])
        if levels > 1:
            level = smallest_eigenvalue(stack[1, :p])
    frozen = level < config[at.F_THRESHOLD]
    layers = layer_count(ints)
    old = _view3(state, ints[at.O_STACK], layers, p)
    if memory >= 0:
        if frozen:
            stack[memory] = old[memory]
        elif not _all_finite(stack[memory, :p]) or (
                ints[at.METHOD] == at.LEAST_SQUARES and not _all_finite(stack[memory, p])):
            return False
    theta = state[ints[at.O_THETA]:ints[at.O_THETA] + p]
    if not frozen:
        if _law(ints, config, stack, theta, psi, y, candidate):
            theta[:] = candidate
        else:
            ints[at.REJECTED] += 1
    if ints[at.SAMPLE] % ints[at.MODAL_EVERY] == 0:
        _extract(ints, config, state, theta)
    accept_sample(ints, state, y, chain, psi)
    state[ints[at.O_OUTER]:ints[at.O_OUTER] + (p + 1) * p] = outer.reshape((p + 1) * p)
    old[:] = stack
    ints[at.FROZEN] = 1 if frozen else 0
    state[at.S_LAMBDA_P] = lambda_p
    state[at.S_LEVEL] = level
    return True


@numba.njit(cache=True)
def publish(ints: IntArray, state: FloatArray, out: FloatArray) -> None:
    """[Theta_hat, omega, zeta, b_bar, lambda_min_P, level, modal_valid, frozen]."""
    n, p = ints[at.N], ints[at.P]
    out[:p] = state[ints[at.O_THETA]:ints[at.O_THETA] + p]
    out[p:p + 3 * n] = state[ints[at.O_MODAL]:ints[at.O_MODAL] + 3 * n]
    out[p + 3 * n] = state[at.S_LAMBDA_P]
    out[p + 3 * n + 1] = state[at.S_LEVEL]
    out[p + 3 * n + 2] = float(ints[at.MODAL_VALID])
    out[p + 3 * n + 3] = float(ints[at.FROZEN])


@numba.njit(cache=True, error_model='numpy')
def run_samples(ints: IntArray, config: FloatArray, state: FloatArray, ys: FloatArray,
                us: FloatArray, out: FloatArray) -> None:
    """Samples y_k [m], u [V] held over [t_(k-1), t_k), one after the other; out[k] is the
    published vector after sample k. A non-finite sample, or one whose filters or memories
    would not be finite, is refused: nothing changes and the output repeats."""
    order, p = ints[at.ORDER], ints[at.P]
    layers = layer_count(ints)
    chain = np.empty((2, order))
    psi = np.empty(p)
    outer = np.empty((p + 1, p))
    stack = np.zeros((layers, p + 1, p))
    candidate = np.empty(p)
    for k in range(ys.shape[0]):
        y, u = ys[k], us[k]
        if not (math.isfinite(y) and math.isfinite(u)):
            ints[at.REJECTED] += 1
        elif ints[at.SAMPLE] == 0:            # k = 0: nothing advances
            accept_sample(ints, state, y, chain, psi)
        elif not _advance(ints, config, state, y, u, chain, psi, outer, stack, candidate):
            ints[at.REJECTED] += 1
        publish(ints, state, out[k])
