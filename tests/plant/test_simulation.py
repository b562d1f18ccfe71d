"""Exact zero-order-hold simulator: both paths against expm and cont2discrete, K = 500."""


import numpy as np
from numpy.testing import assert_allclose, assert_array_equal
import pytest
import scipy.linalg
import scipy.signal

from beam_plant.finite_difference import energy_factor, fd_second_order, finite_difference_model
from beam_plant.galerkin import galerkin_model
from beam_plant.model import LinearBeamModel
from beam_plant.properties import BeamSetup, FluidProperties
from beam_plant.simulation import (
    DENSE_MAX_ORDER,
    ExactSimulator,
    modal_decomposition,
    phi1,
)

DT = 1.0 / 800.0
WET = BeamSetup(fluid=FluidProperties(submerged_length_m=0.2))


def _plain(model: LinearBeamModel) -> LinearBeamModel:
    """The same matrices without the mechanical form (forces the generic eig path)."""
    return LinearBeamModel(name=model.name + '-plain', a=model.a, b=model.b, c=model.c,
                           d=model.d, state_names=model.state_names,
                           unit_release_state=model.unit_release_state)


MODELS = {
    'fd-10': lambda: finite_difference_model(10),
    'fd-50': lambda: finite_difference_model(50),
    'fd-50-wet': lambda: finite_difference_model(50, WET),
    'galerkin-1': lambda: galerkin_model(1),
    'galerkin-2': lambda: galerkin_model(2),
    'galerkin-2-wet': lambda: galerkin_model(2, WET),
    'galerkin-2-plain': lambda: _plain(galerkin_model(2)),
}


def _one_step_maps(sim: ExactSimulator) -> tuple[np.ndarray, np.ndarray]:
    """Phi and Gamma read back through reset/step/state."""
    n = sim.model.order
    phi = np.empty((n, n))
    for j in range(n):
        sim.reset(np.eye(n)[j])
        sim.step(0.0)
        phi[:, j] = sim.state
    sim.reset()
    sim.step(1.0)
    return phi, sim.state


def _blockwise_error(mine: np.ndarray, reference: np.ndarray) -> float:
    """Largest error of each displacement/velocity block relative to that block's size."""
    half = reference.shape[0] // 2
    halves = (slice(0, half), slice(half, None))
    blocks = [(r, c) for r in halves for c in halves] if reference.ndim == 2 else halves
    return max(np.abs(mine[b] - reference[b]).max() / np.abs(reference[b]).max()
               for b in blocks)


@pytest.mark.parametrize('bad', [0.0, -1e-3, float('nan'), float('inf')])
def test_bad_sample_period_is_rejected(bad):
    with pytest.raises(ValueError, match='dt'):
        ExactSimulator(galerkin_model(1), bad)


def test_bad_method_and_state_are_rejected():
    with pytest.raises(ValueError, match='method'):
        ExactSimulator(galerkin_model(1), DT, method='euler')
    sim = ExactSimulator(galerkin_model(1), DT)
    with pytest.raises(ValueError, match='shape'):
        sim.reset(np.zeros(3))


@pytest.mark.parametrize('name', sorted(MODELS))
def test_modal_path_matches_dense_expm(name):
    model = MODELS[name]()
    modal = ExactSimulator(model, DT, method='modal')
    dense = ExactSimulator(model, DT, method='dense')
    phi_m, gamma_m = _one_step_maps(modal)
    phi_d, gamma_d = _one_step_maps(dense)
    map_error = max(_blockwise_error(phi_m, phi_d), _blockwise_error(gamma_m, gamma_d))
    rng = np.random.default_rng(7)
    inputs = 20.0 * rng.standard_normal(400)
    responses = []
    for sim in (modal, dense):
        sim.reset(model.release_state(0.01))
        responses.append(sim.batch(inputs))
    scale = np.abs(responses[1]).max(axis=0)
    response_error = (np.abs(responses[0] - responses[1]).max(axis=0) / scale).max()
    assert map_error < 1e-9
    # Over 400 steps the eigenvalue round-off of either path (1e-10 of omega_1 at K = 50)
    # turns into a phase error of order 1e-10 * omega_1 * t.
    assert response_error < 3e-8


@pytest.mark.parametrize('name', ['fd-10', 'galerkin-2', 'galerkin-2-wet'])
def test_both_paths_match_cont2discrete(name):
    model = MODELS[name]()
    phi_ref, gamma_ref, _, _, _ = scipy.signal.cont2discrete(
        (model.a, model.b, model.c, model.d), DT, method='zoh')
    for method, tolerance in (('dense', 1e-13), ('modal', 1e-11)):
        phi, gamma = _one_step_maps(ExactSimulator(model, DT, method=method))
        error = max(_blockwise_error(phi, phi_ref), _blockwise_error(gamma, gamma_ref[:, 0]))
        assert error < tolerance


@pytest.mark.parametrize('method', ['modal', 'dense'])
def test_batch_equals_repeated_step(method):
    model = finite_difference_model(30)
    rng = np.random.default_rng(3)
    inputs = 10.0 * rng.standard_normal(500)
    sim = ExactSimulator(model, DT, method=method)
    sim.reset(model.release_state(0.005))
    stepped = np.array([sim.step(u) for u in inputs])
    end_state = sim.state
    sim.reset(model.release_state(0.005))
    batched = sim.batch(inputs)
    assert_allclose(batched, stepped, rtol=0, atol=1e-12 * np.abs(stepped).max())
    assert_allclose(sim.state, end_state, rtol=0, atol=1e-12 * np.abs(end_state).max())
    assert batched.shape == (500, 2)


def test_step_returns_the_sample_before_the_step():
    model = galerkin_model(2)
    for method in ('modal', 'dense'):
        sim = ExactSimulator(model, DT, method=method)
        x0 = model.release_state(0.01)
        sim.reset(x0)
        assert sim.sample_index == 0 and sim.time_s == 0.0
        before = sim.output()
        assert_allclose(before, model.c @ x0, rtol=1e-12, atol=1e-18)
        y0 = sim.step(5.0)
        assert_allclose(y0, before, rtol=1e-13, atol=1e-18)
        assert sim.sample_index == 1 and sim.time_s == DT
        assert_allclose(sim.output(), model.c @ sim.state, rtol=1e-12, atol=1e-18)
        expected = model.c @ sim.state
        assert_allclose(sim.step(0.0), expected, rtol=1e-12, atol=1e-18)


def test_state_rows_pick_states_cheaply():
    model = finite_difference_model(60)
    sim = ExactSimulator(model, DT)
    assert sim.method == 'modal'
    sim.reset(model.release_state(0.01))
    sim.batch(np.full(37, 3.0))
    rows = [0, 29, 59, 60, 119]
    assert_allclose(sim.state_rows(rows), sim.state[rows], rtol=1e-13, atol=1e-18)
    assert_array_equal(ExactSimulator(model, DT).state, np.zeros(model.order))


def test_auto_choice_follows_the_threshold():
    small = ExactSimulator(finite_difference_model(DENSE_MAX_ORDER // 2), DT)
    large = ExactSimulator(finite_difference_model(DENSE_MAX_ORDER // 2 + 1), DT)
    assert small.method == 'dense'
    assert large.method == 'modal'
    assert large.condition < 1e3


def test_phi1_is_accurate_for_small_and_large_arguments():
    magnitudes = np.logspace(-14, -1, 27)
    for angle in (0.0, 0.7, 2.0, np.pi):
        z = magnitudes * np.exp(1j * angle)
        # Taylor series to 12 terms is exact to rounding for |z| <= 0.1.
        reference = sum(z ** k / float(np.prod(np.arange(1, k + 2))) for k in range(12))
        assert_allclose(phi1(z), reference, rtol=4e-15, atol=0)
    big = np.array([-1e3, -7.5e7, -1e3 + 5j])
    assert_allclose(phi1(big), (np.exp(big) - 1.0) / big, rtol=1e-15)
    assert phi1(np.array([0.0]))[0] == 1.0


def _analytic_release_tip(n_nodes: int, setup: BeamSetup, times: np.ndarray,
                          tip_m: float) -> np.ndarray:
    """Free response of the dry FD model from its exact modes (independent of the simulator).

    K = EI/dx^4 F^T F with F = W^1/2 G, so the SVD of F M^-1/2 gives the mass-normalised
    modes and omega_i to ~1e-11; the dry damping is C = (C/E) K, so the modes decouple.
    """
    mech = fd_second_order(n_nodes, setup)
    beam = setup.beam
    dx = beam.length / n_nodes
    root_mass = np.sqrt(np.diag(mech.mass))
    _, sigma, vt = scipy.linalg.svd(energy_factor(n_nodes) / root_mass[None, :])
    omega = np.sqrt(beam.flexural_rigidity) / dx ** 2 * sigma
    release = tip_m * finite_difference_model(n_nodes, setup).unit_release_state[:n_nodes]
    initial = vt @ (root_mass * release)
    tip_shape = vt[:, -1] / root_mass[-1]
    decay = 0.5 * beam.kelvin_voigt / beam.youngs_modulus * omega ** 2
    tip = np.zeros_like(times)
    for w, a, eta0, shape in zip(omega, decay, initial, tip_shape):
        if a < w:
            wd = np.sqrt((w - a) * (w + a))
            eta = np.exp(-a * times) * (np.cos(wd * times) + a / wd * np.sin(wd * times))
        else:
            fast = -a - np.sqrt((a - w) * (a + w))
            slow = w * w / fast
            eta = (fast * np.exp(slow * times) - slow * np.exp(fast * times)) / (fast - slow)
        tip += shape * eta0 * eta
    return tip


@pytest.fixture(scope='module')
def fd500():
    model = finite_difference_model(500)
    return model, ExactSimulator(model, DT)


def test_fd500_release_is_bounded_and_matches_the_modal_solution(fd500):
    model, sim = fd500
    release_m = 0.01
    steps = 8000  # 10 s
    sim.reset(model.release_state(release_m))
    outputs = sim.batch(np.zeros(steps))
    end_state = sim.state
    times = DT * np.arange(steps)
    reference = _analytic_release_tip(500, BeamSetup(), times, release_m)
    error = np.abs(outputs[:, 0] - reference).max()
    envelope = np.abs(outputs[:, 0]).reshape(10, 800).max(axis=1)
    assert np.all(np.isfinite(outputs)) and np.all(np.isfinite(end_state))
    assert np.abs(outputs[:, 0]).max() <= release_m * (1.0 + 1e-9)
    assert np.all(np.diff(envelope) < 0.0)
    assert np.abs(end_state).max() < np.abs(model.release_state(release_m)).max()
    # omega_1 of the stored K is resolved to ~1.5e-7 (eigh), i.e. a phase error of
    # ~1.5e-7 * omega_1 * t: 6e-8 m at 2.5 s; the FD model itself is 3.4e-6 off (A.19).
    assert error < 2e-7


def test_fd500_agrees_with_a_finer_step(fd500):
    model, sim = fd500
    sim.reset(model.release_state(0.01))
    square = 30.0 * np.sign(np.sin(2 * np.pi * 7.0 * DT * np.arange(1600)))
    coarse = sim.batch(square)
    fine_sim = ExactSimulator(model, DT / 8)
    fine_sim.reset(model.release_state(0.01))
    fine = fine_sim.batch(np.repeat(square, 8))[::8]
    assert_allclose(coarse, fine, rtol=0, atol=1e-10 * np.abs(fine).max())


def test_fd500_modal_frequency_is_accurate(fd500):
    # eig of the companion matrix itself misplaces omega_1 by about 1e-3 at K = 500.
    model, _ = fd500
    lam = modal_decomposition(model).eigenvalues
    first = lam[np.argmin(np.abs(lam))]
    mech = fd_second_order(500)
    dx = 0.36 / 500
    sigma = scipy.linalg.svd(energy_factor(500) / np.sqrt(np.diag(mech.mass))[None, :],
                             compute_uv=False)
    exact = np.sqrt(BeamSetup().beam.flexural_rigidity) / dx ** 2 * sigma.min()
    assert abs(abs(first) / exact - 1.0) < 1e-6
    # LinearBeamModel.modal_parameters uses the same decomposition.
    omega_1 = model.modal_parameters().natural_frequency[0]
    assert abs(omega_1 / exact - 1.0) < 1e-6
