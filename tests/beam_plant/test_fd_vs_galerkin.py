"""The two physical models against each other: FD K = 500 and Galerkin with 1..6 modes."""

import numpy as np
from numpy.testing import assert_allclose
import pytest

from beam_plant.finite_difference import fd_natural_frequencies, finite_difference_model
from beam_plant.galerkin import galerkin_model
from beam_plant.properties import BeamSetup, FluidProperties
from beam_plant.simulation import ExactSimulator

DT = 1.0 / 800.0
RELEASE_M = 0.01


def _release_response(model, steps: int) -> np.ndarray:
    sim = ExactSimulator(model, DT)
    sim.reset(model.release_state(RELEASE_M))
    return sim.batch(np.zeros(steps))


@pytest.fixture(scope='module')
def fd500_release():
    return _release_response(finite_difference_model(500, release_shape='static'), 1600)


def test_release_difference_falls_as_modes_are_added(fd500_release):
    reference = fd500_release
    tip_rms = np.sqrt(np.mean(reference[:, 0] ** 2))
    print(f'\n2 s static release of {RELEASE_M} m, dt = 1/800 s; FD K = 500 tip RMS '
          f'{tip_rms:.4e} m, strain RMS {np.sqrt(np.mean(reference[:, 1] ** 2)):.4e}')
    tip_differences = []
    for modes in (1, 2, 3):
        response = _release_response(galerkin_model(modes, release_shape='static'), 1600)
        difference = np.sqrt(np.mean((response - reference) ** 2, axis=0))
        tip_differences.append(difference[0])
        print(f'  Galerkin {modes}: RMS difference tip {difference[0]:.4e} m '
              f'({difference[0] / tip_rms:.2e} of the tip RMS), strain {difference[1]:.4e}')
    assert tip_differences[0] > tip_differences[1] > tip_differences[2]
    assert tip_differences[2] < 1e-3 * tip_rms


@pytest.mark.parametrize('depth_m', [0.0, 0.08, 0.16, 0.36])
def test_frequencies_and_damping_agree(depth_m):
    setup = BeamSetup(fluid=FluidProperties(submerged_length_m=depth_m))
    fd_omega = fd_natural_frequencies(500, setup, count=2)
    galerkin = galerkin_model(6, setup).modal_parameters()
    fd_modal = finite_difference_model(200, setup).modal_parameters()
    print(f'\ndepth {depth_m} m: omega FD {fd_omega}, Galerkin-6 '
          f'{galerkin.natural_frequency[:2]}; zeta FD {fd_modal.damping_ratio[:2]}, '
          f'Galerkin-6 {galerkin.damping_ratio[:2]}')
    # FD K = 500 is 3.4e-6 below (A.19) for omega_1; the Galerkin shapes are exact there.
    assert_allclose(galerkin.natural_frequency[0], fd_omega[0], rtol=1e-5)
    assert_allclose(galerkin.natural_frequency[1], fd_omega[1], rtol=3e-4)
    assert_allclose(galerkin.damping_ratio[:2], fd_modal.damping_ratio[:2], rtol=1e-3)


def test_static_tip_gain_agrees():
    fd = finite_difference_model(500)
    galerkin = galerkin_model(6)
    fd_gain = -(fd.c @ np.linalg.solve(fd.a, fd.b))[0, 0]
    galerkin_gain = -(galerkin.c @ np.linalg.solve(galerkin.a, galerkin.b))[0, 0]
    print(f'\nstatic tip gain: FD K = 500 {fd_gain:.6e} m/V, Galerkin-6 {galerkin_gain:.6e} m/V')
    assert_allclose(galerkin_gain, fd_gain, rtol=5e-3)
