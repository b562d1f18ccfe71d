"""The two physical models against each other: FD K = 500 and Galerkin with 1..6 modes."""

from beam_bringup.plant_study import galerkin_release_differences, static_tip_gain
from numpy.testing import assert_allclose
import pytest

from beam_plant.finite_difference import fd_natural_frequencies, finite_difference_model
from beam_plant.galerkin import galerkin_model
from beam_plant.properties import BeamSetup, FluidProperties


def test_release_difference_falls_as_modes_are_added():
    # 2 s static release of 0.01 m at 800 Hz against FD K = 500 (the docs print the RMS).
    comparison = galerkin_release_differences((1, 2, 3), nodes=500, steps=1600)
    tip_rms = comparison.reference_rms[0]
    tip_differences = [comparison.differences[modes][0] for modes in (1, 2, 3)]
    assert tip_differences[0] > tip_differences[1] > tip_differences[2]
    assert tip_differences[2] < 1e-3 * tip_rms


@pytest.mark.parametrize('depth_m', [0.0, 0.08, 0.16, 0.36])
def test_frequencies_and_damping_agree(depth_m):
    setup = BeamSetup(fluid=FluidProperties(submerged_length_m=depth_m))
    fd_omega = fd_natural_frequencies(500, setup, count=2)
    galerkin = galerkin_model(6, setup).modal_parameters()
    fd_modal = finite_difference_model(200, setup).modal_parameters()
    # FD K = 500 is 3.4e-6 below (A.19) for omega_1; the Galerkin shapes are exact there.
    assert_allclose(galerkin.natural_frequency[0], fd_omega[0], rtol=1e-5)
    assert_allclose(galerkin.natural_frequency[1], fd_omega[1], rtol=3e-4)
    assert_allclose(galerkin.damping_ratio[:2], fd_modal.damping_ratio[:2], rtol=1e-3)


def test_static_tip_gain_agrees():
    fd = finite_difference_model(500)
    galerkin = galerkin_model(6)
    fd_gain = static_tip_gain(fd)
    galerkin_gain = static_tip_gain(galerkin)
    assert_allclose(galerkin_gain, fd_gain, rtol=5e-3)
