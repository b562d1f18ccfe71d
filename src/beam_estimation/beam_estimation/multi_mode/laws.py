"""One sample of the multi-mode estimator as a numba kernel: memories, levels, the laws.

P, Q (4.12)-(4.13), the monitor E, H^-1 (4.18)/(4.23) and the LS information advance by
the trapezoid rule with exact forgetting factors; then adaptive (4.20) is backward Euler,
gradient (4.26) its exact step with Psi held, LS (4.27) the exact solve. ``step`` and
``batch`` of :class:`~beam_estimation.multi_mode.estimator.MultiModeEstimator` and of the
laws side by side all run :func:`run_samples`. See docs/estimation-multi-mode.md.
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
def _trapezoid(decay: float, old: FloatArray, previous: FloatArray, outer: FloatArray,
               half: float, rows: int, out: FloatArray) -> None:
    """M_k = d M_(k-1) + (d X_(k-1) + X_k) dt / 2 over the first ``rows`` rows."""
    for i in range(rows):
        for j in range(old.shape[1]):
            out[i, j] = decay * old[i, j] + (decay * previous[i, j] + outer[i, j]) * half


@numba.njit(cache=True, error_model='numpy')
def _advance_shared(ints: IntArray, config: FloatArray, state: FloatArray, y: float,
                    u: float, chain: FloatArray, psi: FloatArray, outer: FloatArray,
                    shared: FloatArray, levels: FloatArray) -> bool:
    """What does not depend on the law, for sample k >= 1: the filters and Psi, [Psi Psi^T;
    y Psi^T] into ``outer``, P, Q and the monitor into ``shared`` and lambda_min(P) and the
    monitored level into ``levels``; False if any is not finite."""
    p, count = ints[at.P], ints[at.LEVELS]
    if not propagate(ints, config, state, y, u, chain, psi):
        return False
    for i in range(p):
        for j in range(p):
            outer[i, j] = psi[i] * psi[j]
    for j in range(p):
        outer[p, j] = y * psi[j]
    previous = state[ints[at.O_OUTER]:ints[at.O_OUTER] + (p + 1) * p].reshape((p + 1, p))
    old = _view3(state, ints[at.O_STACK], layer_count(ints), p)
    decays = config[ints[at.O_DECAYS]:ints[at.O_DECAYS] + count]
    half = config[at.F_HALF_DT]
    for layer in range(count):
        # Row p is Q^T in layer 0 and unused in the monitor's.
        _trapezoid(decays[layer], old[layer], previous, outer, half,
                   p + 1 if layer == 0 else p, shared[layer])
        if not _all_finite(shared[layer] if layer == 0 else shared[layer, :p]):
            return False
    # P_k sums k rank-one terms: singular before k = p.
    levels[0] = levels[1] = 0.0
    if ints[at.SAMPLE] >= p:
        levels[0] = levels[1] = smallest_eigenvalue(shared[0, :p])
        if count > 1:
            levels[1] = smallest_eigenvalue(shared[1, :p])
    return True


@numba.njit(cache=True, error_model='numpy')
def _same_shared(ints: IntArray, state: FloatArray, other_ints: IntArray,
                 other: FloatArray) -> bool:
    """Whether two estimators of equal filter and memory settings are in the same state as
    far as :func:`_advance_shared` reads it (so that one's result is the other's)."""
    if ints[at.SAMPLE] != other_ints[at.SAMPLE]:
        return False
    p = ints[at.P]
    regions = ((at.O_CHAIN, 4 * ints[at.N]), (at.O_LAGS, ints[at.HOLD]), (at.O_PSI, p),
               (at.O_OUTER, (p + 1) * p), (at.O_STACK, ints[at.LEVELS] * (p + 1) * p))
    for offset, size in regions:
        mine, theirs = ints[offset], other_ints[offset]
        for i in range(size):
            if state[mine + i] != other[theirs + i]:
                return False
    return True


@numba.njit(cache=True, error_model='numpy')
def _law(ints: IntArray, config: FloatArray, shared: FloatArray, memory: FloatArray,
         theta: FloatArray, psi: FloatArray, y: float, candidate: FloatArray) -> bool:
    """Theta_k of the law into ``candidate`` from [P; Q^T] (``shared[0]``) and the law's
    memory layer; False if it cannot be solved."""
    p, method = ints[at.P], ints[at.METHOD]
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
        solution, info = spd_solve(memory[:p], memory[p])
        candidate[:] = solution
    elif ints[at.SYMMETRIC]:
        # Backward Euler of (4.20), scalar Gamma: (H^-1 + Gamma dt P) Theta_k =
        # H^-1 Theta_(k-1) + Gamma dt Q (Cholesky).
        step = config[at.F_ADAPTATION]
        inverse = memory[:p]
        system = inverse + step * shared[0, :p]
        right = np.dot(inverse, theta) + step * shared[0, p]
        solution, info = spd_solve(system, right)
        candidate[:] = solution
    else:
        # Diagonal Gamma: (H^-1 Gamma^-1 + dt P) Theta_k = H^-1 Gamma^-1 Theta_(k-1) + dt Q.
        dt = config[at.F_DT]
        weights = config[ints[at.O_INVERSE_GAMMA]:ints[at.O_INVERSE_GAMMA] + p]
        weighted = memory[:p] * weights.reshape((1, p))
        system = weighted + dt * shared[0, :p]
        right = np.dot(weighted, theta) + dt * shared[0, p]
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
def _advance_member(ints: IntArray, config: FloatArray, state: FloatArray, y: float,
                    chain: FloatArray, psi: FloatArray, outer: FloatArray,
                    shared: FloatArray, levels: FloatArray, memory_layer: FloatArray,
                    candidate: FloatArray) -> bool:
    """The law's part of sample k >= 1 after :func:`_advance_shared`: its memory, the
    freeze, the update, the extraction and the commit; False if refused (nothing changes)."""
    p, count, memory = ints[at.P], ints[at.LEVELS], ints[at.MEMORY]
    old = _view3(state, ints[at.O_STACK], layer_count(ints), p)
    # The level decides the freeze before the held memory is advanced.
    frozen = levels[1] < config[at.F_THRESHOLD]
    if memory >= 0:
        least_squares = ints[at.METHOD] == at.LEAST_SQUARES
        if frozen:
            memory_layer[:] = old[memory]
        else:
            previous = state[ints[at.O_OUTER]:ints[at.O_OUTER] + (p + 1) * p].reshape(
                (p + 1, p))
            decay = config[ints[at.O_DECAYS] + memory]
            # Row p is Gamma2^-1 Theta_hat for least squares, unused for the adaptive law.
            _trapezoid(decay, old[memory], previous, outer, config[at.F_HALF_DT],
                       p + 1 if least_squares else p, memory_layer)
            if not least_squares:
                memory_layer[p] = 0.0
            if not _all_finite(memory_layer if least_squares else memory_layer[:p]):
                return False
    theta = state[ints[at.O_THETA]:ints[at.O_THETA] + p]
    if not frozen:
        if _law(ints, config, shared, memory_layer, theta, psi, y, candidate):
            theta[:] = candidate
        else:
            ints[at.REJECTED] += 1
    if ints[at.SAMPLE] % ints[at.MODAL_EVERY] == 0:
        _extract(ints, config, state, theta)
    accept_sample(ints, state, y, chain, psi)
    state[ints[at.O_OUTER]:ints[at.O_OUTER] + (p + 1) * p] = outer.reshape((p + 1) * p)
    old[:count] = shared[:count]
    if memory >= 0:
        old[memory] = memory_layer
    ints[at.FROZEN] = 1 if frozen else 0
    state[at.S_LAMBDA_P] = levels[0]
    state[at.S_LEVEL] = levels[1]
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
    """Samples y_k [m], u [V] held over [t_(k-1), t_k), one after the other, through one or
    more estimators of equal filter and memory settings (row m of ``ints``, ``config``,
    ``state`` is estimator m's); out[m, k] is estimator m's published vector after sample
    k. A non-finite sample, or one whose filters or memories would not be finite, is
    refused: nothing changes and the output repeats. Estimators in the same state share
    :func:`_advance_shared`."""
    first = ints[0]
    order, p, count = first[at.ORDER], first[at.P], first[at.LEVELS]
    members = ints.shape[0]
    chain = np.empty((2, order))
    psi = np.empty(p)
    outer = np.empty((p + 1, p))
    shared = np.zeros((count, p + 1, p))
    levels = np.zeros(2)
    own_chain = np.empty((2, order))
    own_psi = np.empty(p)
    own_outer = np.empty((p + 1, p))
    own_shared = np.zeros((count, p + 1, p))
    own_levels = np.zeros(2)
    memory_layer = np.zeros((p + 1, p))
    candidate = np.empty(p)
    same = np.zeros(members, dtype=np.bool_)
    for k in range(ys.shape[0]):
        y, u = ys[k], us[k]
        finite = math.isfinite(y) and math.isfinite(u)
        for m in range(1, members):
            same[m] = finite and _same_shared(ints[m], state[m], first, state[0])
        computed = False
        ok = False
        for m in range(members):
            mine, settings, values = ints[m], config[m], state[m]
            if not finite:
                mine[at.REJECTED] += 1
            elif mine[at.SAMPLE] == 0:              # k = 0: nothing advances
                accept_sample(mine, values, y, chain, psi)
            else:
                if m == 0 or same[m]:
                    if not computed:
                        ok = _advance_shared(first, config[0], state[0], y, u, chain, psi,
                                             outer, shared, levels)
                        computed = True
                    accepted = ok and _advance_member(
                        mine, settings, values, y, chain, psi, outer, shared, levels,
                        memory_layer, candidate)
                else:
                    accepted = _advance_shared(
                        mine, settings, values, y, u, own_chain, own_psi, own_outer,
                        own_shared, own_levels) and _advance_member(
                        mine, settings, values, y, own_chain, own_psi, own_outer,
                        own_shared, own_levels, memory_layer, candidate)
                if not accepted:
                    mine[at.REJECTED] += 1
            publish(mine, values, out[m, k])
