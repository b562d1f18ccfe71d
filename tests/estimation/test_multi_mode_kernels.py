"""The small-matrix kernels behind MultiModeEstimator.step: Cholesky on the graded matrices,
the LAPACK routines the kernels call against scipy's and numpy's, lambda_min(P) along a
whole run, the non-symmetric law of a per-parameter Gamma, the reuse of a held extraction,
pickling, and the modal_every_n_samples option."""

import pickle

from beam_plant.presets import make_preset
from beam_plant.simulation import ExactSimulator
import numpy as np
from numpy.testing import assert_allclose, assert_array_equal
import pytest
import scipy.linalg.lapack

from beam_estimation import multi_mode
from beam_estimation.multi_mode import (
    AdaptiveGains,
    EstimatorSettings,
    lapack,
    METHODS,
    MultiModeEstimator,
)

POLE = 100.0
RATE_HZ = 1000
LAMBDA_P, LEVEL, VALID, FROZEN = 13, 14, 15, 16
MODAL = slice(7, 13)


def square_wave_run(seconds: float, rate_hz: int = RATE_HZ, noise_m: float = 1e-6
                    ) -> tuple[np.ndarray, np.ndarray]:
    """(y_k, u over [t_(k-1), t_k)) of the (4.25) plant under the 7 Hz, 0.1 V square wave."""
    count = int(seconds * rate_hz) + 1
    k = np.arange(count)
    plant_input = np.where(((7 * k) % rate_hz) * 2 < rate_hz, 0.1, -0.1)
    y = ExactSimulator(make_preset('thesis_io_two_mode'), 1.0 / rate_hz).batch(plant_input)[:, 0]
    y = y + noise_m * np.random.default_rng(11).standard_normal(count)
    return y, np.concatenate([[0.0], plant_input[:-1]])


def stepped(estimator: MultiModeEstimator, y: np.ndarray, u: np.ndarray) -> np.ndarray:
    return np.array([estimator.step(a, b) for a, b in zip(y, u)])


def power_of_two_scale(matrix: np.ndarray) -> np.ndarray:
    """diag(A)^-1/2 rounded to powers of two."""
    return np.ldexp(1.0, np.round(-0.5 * np.log2(np.diagonal(matrix))).astype(int))


@pytest.fixture(scope='module')
def graded_matrices() -> dict[str, np.ndarray]:
    """P, H^-1 + Gamma dt P and Gamma2^-1 after 3 s of the Table 4.1 run at 1 kHz."""
    y, u = square_wave_run(3.0, noise_m=0.0)
    adaptive = MultiModeEstimator(2, 1.0 / RATE_HZ, POLE, method='adaptive')
    adaptive.batch(y, u)
    ls = MultiModeEstimator(2, 1.0 / RATE_HZ, POLE, method='ls')
    ls.batch(y, u)
    p, _ = adaptive.auxiliary_matrices
    return {'P': p, 'adaptive': adaptive.inverse_gain + 80.0 / RATE_HZ * p,
            'ls': ls.inverse_gain}


@pytest.mark.parametrize('name', ['P', 'adaptive', 'ls'])
def test_cholesky_solve_is_the_jacobi_scaled_computation(
        graded_matrices: dict[str, np.ndarray], name: str) -> None:
    """Solving with the graded matrix itself gives the bits of the Jacobi-scaled solve with
    D rounded to powers of two."""
    matrix = graded_matrices[name]
    scale = power_of_two_scale(matrix)
    scaled = matrix * scale[:, None] * scale[None, :]
    right = np.linspace(1.0, 2.0, matrix.shape[0]) * np.sqrt(np.diagonal(matrix))
    solution, info = lapack.spd_solve(matrix, right)
    scaled_solution, scaled_info = lapack.spd_solve(scaled, scale * right)
    assert info == scaled_info == 0
    assert_array_equal(solution, scale * scaled_solution)
    reference = np.linalg.solve(scaled, scale * right) * scale
    assert_allclose(solution, reference, rtol=1e-10)


def reference_lambda_min(p: np.ndarray) -> float:
    """The previous method: 1 / lambda_max of the inverse of the exactly Jacobi-scaled P by LU
    (numpy's public API)."""
    scale = 1.0 / np.sqrt(np.diagonal(p))
    outer = scale[:, None] * scale[None, :]
    inverse = np.linalg.inv(p * outer) * outer
    return 1.0 / np.linalg.eigvalsh(0.5 * (inverse + inverse.T))[-1]


def test_lambda_min_along_a_run_matches_the_scaled_lu_reference() -> None:
    """lambda_min(P) at every sample of 4 s, transient included, against the Jacobi-scaled
    LU inverse: the two differ only by rounding amplified by cond(D^-1 P D^-1)."""
    y, u = square_wave_run(4.0)
    estimator = MultiModeEstimator(2, 1.0 / RATE_HZ, POLE, method='gradient')
    rows = []
    for k, (a, b) in enumerate(zip(y, u)):
        out = estimator.step(a, b)
        if k >= 50 and k % 10 == 0:
            p, _ = estimator.auxiliary_matrices
            rows.append((out[LAMBDA_P], reference_lambda_min(p)))
    got, want = np.array(rows).T
    error = np.abs(got / want - 1.0)
    assert np.all(want > 0.0)
    assert error.max() < 1e-9


def test_kernel_lapack_gives_the_bits_of_scipy_and_numpy(
        graded_matrices: dict[str, np.ndarray]) -> None:
    """The LAPACK routines the kernels call are those of scipy.linalg.lapack (dposv, dsygv,
    dgesv after the same scaling) and numpy.linalg.eigvals (dgeev): the same bits; the
    least-squares solve (dgeqr2, dorm2r, dtrtrs) against numpy's lstsq."""
    matrix = graded_matrices['adaptive']
    right = np.linspace(1.0, 2.0, matrix.shape[0]) * np.sqrt(np.diagonal(matrix))
    solution, info = lapack.spd_solve(matrix, right)
    assert info == 0
    assert_array_equal(solution, scipy.linalg.lapack.dposv(matrix, right, 1)[1])
    p = graded_matrices['P']
    eigenvalues = scipy.linalg.lapack.dsygv(np.eye(p.shape[0]), p, 1, 'N', 'L')[0]
    assert lapack.smallest_eigenvalue(p) == 1.0 / eigenvalues[-1]
    assert lapack.smallest_eigenvalue(-np.eye(7)) == 0.0           # not positive definite
    general = matrix * np.linspace(0.5, 2.0, matrix.shape[0])[None, :]
    scale = 1.0 / np.sqrt(np.diagonal(general))
    expected = scale * scipy.linalg.lapack.dgesv(
        general * (scale[:, None] * scale[None, :]), scale * right)[2]
    solution, info = lapack.scaled_solve(general, right)
    assert info == 0
    assert_array_equal(solution, expected)
    companion = np.eye(4, k=-1)
    companion[0] = [-0.4, -0.6, -0.04, -0.01]
    real, imag, info = lapack.eigenvalues(companion)
    assert info == 0
    assert_array_equal(real + 1j * imag, np.linalg.eigvals(companion))
    design = np.array([[1.0, 2.0], [3.0, 4.0], [5.0, 7.0]])
    target = np.array([1.0, -1.0, 2.0])
    solution, info = lapack.least_squares(design, target)
    assert info == 0
    assert_allclose(solution, np.linalg.lstsq(design, target, rcond=None)[0], rtol=1e-13)


@pytest.mark.parametrize('method', METHODS)
def test_modal_every_n_samples(method: str) -> None:
    """N = 7: Theta_hat, the levels and the freezing are those of N = 1; the modal channels
    are N = 1's at k = 7, 14, ... and held in between; batch equals step."""
    every = 7
    y, u = square_wave_run(1.5)
    reference = MultiModeEstimator(2, 1.0 / RATE_HZ, POLE, method=method).batch(y, u)
    settings = EstimatorSettings(modal_every_n_samples=every)
    by_step = stepped(MultiModeEstimator(2, 1.0 / RATE_HZ, POLE, method=method,
                                         settings=settings), y, u)
    batched = MultiModeEstimator(2, 1.0 / RATE_HZ, POLE, method=method, settings=settings)
    edges = [0, 1, 5, 17, 400, 401, y.size]
    by_batch = np.concatenate([batched.batch(y[a:b], u[a:b]) for a, b in zip(edges, edges[1:])])
    assert_array_equal(by_batch, by_step)
    keep = np.r_[0:7, LAMBDA_P, LEVEL, FROZEN]
    assert_array_equal(by_step[:, keep], reference[:, keep])
    k = np.arange(y.size)
    extracted = (k >= 1) & (k % every == 0)
    assert_array_equal(by_step[extracted, VALID], reference[extracted, VALID])
    valid = extracted & (reference[:, VALID] == 1.0)
    assert valid.sum() > 10 or method == 'gradient'     # gradient: none valid from zeros
    assert_array_equal(by_step[valid][:, MODAL], reference[valid][:, MODAL])
    # Between extractions the modal channels and modal_valid hold.
    between = (k >= 1) & ~extracted
    assert_array_equal(by_step[between][:, np.r_[MODAL, VALID]],
                       by_step[np.flatnonzero(between) - 1][:, np.r_[MODAL, VALID]])


def test_modal_every_n_samples_is_validated() -> None:
    for value in (0, -1, 1.5, True):
        with pytest.raises(ValueError, match='modal_every_n_samples'):
            EstimatorSettings(modal_every_n_samples=value)  # type: ignore[arg-type]
    assert EstimatorSettings().modal_every_n_samples == 1


def test_per_parameter_adaptation_gain_batch_equals_step() -> None:
    """A diagonal (non-scalar) Gamma makes the law's system non-symmetric: LU after Jacobi
    scaling, the same in step and batch."""
    y, u = square_wave_run(1.0)
    gains = AdaptiveGains(adaptation_gain=(80.0, 80.0, 40.0, 80.0, 80.0, 160.0, 80.0),
                          initial_gain=tuple(1e22 * v for v in (1, 1, 10, 10, 10, 10, 10)),
                          gain_forgetting_rate_per_s=0.1)
    by_step = stepped(MultiModeEstimator(2, 1.0 / RATE_HZ, POLE, gains=gains), y, u)
    by_batch = MultiModeEstimator(2, 1.0 / RATE_HZ, POLE, gains=gains).batch(y, u)
    assert_array_equal(by_batch, by_step)
    assert np.all(np.isfinite(by_step))
    scalar = MultiModeEstimator(2, 1.0 / RATE_HZ, POLE).batch(y, u)
    # Same law, other gains: the estimates stay close to the thesis-gain run's.
    assert_allclose(by_step[-1, 7:11], scalar[-1, 7:11], rtol=5e-2)


def test_frozen_steps_reuse_the_extraction() -> None:
    """While frozen Theta_hat is held and the extraction is not repeated; the outputs are the
    same as when it is (batch)."""
    y, u = square_wave_run(1.0)
    settings = EstimatorSettings(freeze_threshold=1e300)
    by_step = stepped(MultiModeEstimator(2, 1.0 / RATE_HZ, POLE, settings=settings), y, u)
    by_batch = MultiModeEstimator(2, 1.0 / RATE_HZ, POLE, settings=settings).batch(y, u)
    assert_array_equal(by_step, by_batch)
    assert np.all(by_step[:, FROZEN] == 1.0) and np.all(by_step[:, :7] == 0.0)


def test_pickled_estimator_continues_identically() -> None:
    """The state is plain arrays: a pickled copy continues as the original does."""
    y, u = square_wave_run(0.5)
    estimator = MultiModeEstimator(2, 1.0 / RATE_HZ, POLE)
    stepped(estimator, y[:200], u[:200])
    copy = pickle.loads(pickle.dumps(estimator))
    assert_array_equal(stepped(copy, y[200:], u[200:]), stepped(estimator, y[200:], u[200:]))
    assert copy.sample_index == estimator.sample_index == y.size
    assert_array_equal(copy.output, estimator.output)
    assert_array_equal(copy.inverse_gain, estimator.inverse_gain)


def test_side_by_side_batch_equals_each_batch() -> None:
    """batch_side_by_side (what SideBySide.batch runs) gives each estimator's own batch bit
    for bit: laws that share settings and state, one with another forgetting rate, and one
    whose state was advanced before. Refused samples inside the run, and a run in pieces."""
    y, u = square_wave_run(1.2)
    y[300], u[640] = np.nan, np.inf

    def make() -> list[MultiModeEstimator]:
        made = [MultiModeEstimator(2, 1.0 / RATE_HZ, POLE, method=method) for method in METHODS]
        made.append(MultiModeEstimator(2, 1.0 / RATE_HZ, POLE, method='ls', settings=(
            EstimatorSettings(freeze_threshold=1e-24))))
        made.append(MultiModeEstimator(2, 1.0 / RATE_HZ, POLE, settings=(
            EstimatorSettings(forgetting_rate_per_s=0.02))))
        ahead = MultiModeEstimator(2, 1.0 / RATE_HZ, POLE, method='gradient')
        ahead.batch(y[:50], u[:50])
        made.append(ahead)
        return made

    edges = [0, 1, 9, 250, 700, y.size]
    alone = make()
    separate = [np.concatenate([estimator.batch(y[a:b], u[a:b])
                                for a, b in zip(edges, edges[1:])]) for estimator in alone]
    together = make()
    pieces = [multi_mode.batch_side_by_side(together, y[a:b], u[a:b])
              for a, b in zip(edges, edges[1:])]
    for index, expected in enumerate(separate):
        assert_array_equal(np.concatenate([piece[index] for piece in pieces]), expected)
    assert [e.rejected_updates for e in together] == [e.rejected_updates for e in alone]


def test_step_list_is_step_as_a_list() -> None:
    """What the node publishes (step_list, a list of floats, and SideBySide's concatenation
    of the lists) equals step's arrays, including refused samples and the first one."""
    from beam_estimation.chains import SideBySide

    y, u = square_wave_run(0.3)
    y[100], u[150] = np.nan, np.inf
    for methods in (('adaptive',), METHODS):
        as_arrays = SideBySide({m: MultiModeEstimator(2, 1.0 / RATE_HZ, POLE, method=m)
                                for m in methods})
        as_lists = SideBySide({m: MultiModeEstimator(2, 1.0 / RATE_HZ, POLE, method=m)
                               for m in methods})
        for a, b in zip(y, u):
            row = as_lists.step_list(a, b)
            assert isinstance(row, list) and all(type(value) is float for value in row)
            assert_array_equal(np.array(row), as_arrays.step(a, b))
        assert as_lists.rejected_updates == as_arrays.rejected_updates > 0
