"""Fluid force terms (2.58), (2.65)-(2.67) and the wetted-region coverage."""

import math

import numpy as np
from numpy.testing import assert_allclose
import pytest

from beam_plant.fluid import added_mass_per_length, squeeze_film_damping_per_length, wet_fraction
from beam_plant.properties import BeamSetup, FluidProperties


def _setup(submerged_m: float, **fluid: float) -> BeamSetup:
    return BeamSetup(fluid=FluidProperties(submerged_length_m=submerged_m, **fluid))


def test_added_mass_default_value():
    m_a = added_mass_per_length(_setup(0.1))
    # C_a rho_d A with the default C_a = pi b^2 / (4 A): the plate value rho_d pi b^2 / 4.
    assert_allclose(m_a, 1000.0 * math.pi * 0.08 ** 2 / 4.0, rtol=1e-12)
    assert_allclose(m_a, 5.026548, rtol=1e-6)
    assert_allclose(added_mass_per_length(_setup(0.1, added_mass_coefficient=2.0)),
                    2.0 * 1000.0 * 8.0e-5, rtol=1e-12)


def test_squeeze_film_default_value_and_scaling():
    b_s = squeeze_film_damping_per_length(_setup(0.1))
    width = 8.0e-5 / math.sqrt(12.0 * 6.67e-12 / 8.0e-5)  # b = A / h, about 79.98 mm
    assert_allclose(b_s, 96.0 * 1.0e-3 * width ** 3 / (math.pi ** 4 * 0.01 ** 3), rtol=1e-12)
    assert_allclose(b_s, 0.5042152, rtol=1e-6)
    # Linear in the viscosity, inverse cube in the gap; independent of the depth.
    assert_allclose(squeeze_film_damping_per_length(_setup(0.1, viscosity=3.0e-3)), 3.0 * b_s,
                    rtol=1e-12)
    assert_allclose(squeeze_film_damping_per_length(_setup(0.1, gap_m=0.005)), 8.0 * b_s,
                    rtol=1e-12)
    assert squeeze_film_damping_per_length(_setup(0.36)) == b_s


def test_dry_beam_has_no_fluid_terms():
    assert added_mass_per_length(_setup(0.0)) == 0.0
    assert squeeze_film_damping_per_length(_setup(0.0)) == 0.0
    assert np.all(wet_fraction([0.0, 0.3], [0.36, 0.36], _setup(0.0)) == 0.0)


def test_wet_fraction_hand_cases():
    setup = _setup(0.1)  # wetted region 0.26 <= x <= 0.36
    lo = np.array([0.0, 0.30, 0.20, 0.25, 0.35, 0.0, 0.26, 0.25, 0.36])
    hi = np.array([0.1, 0.35, 0.30, 0.27, 0.37, 0.36, 0.26, 0.25, 0.36])
    expected = np.array([0.0, 1.0, 0.4, 0.5, 0.5, 0.1 / 0.36, 1.0, 0.0, 1.0])
    got = wet_fraction(lo, hi, setup)
    assert_allclose(got, expected, rtol=1e-12, atol=1e-12)
    # Fully covered and fully dry intervals are exact, not just close.
    assert got[1] == 1.0 and got[0] == 0.0


def test_wet_fraction_full_submersion_broadcast_and_partition():
    full = _setup(0.36)
    assert wet_fraction(0.0, 0.36, full) == 1.0
    setup = _setup(0.123)
    edges = np.linspace(0.0, 0.36, 37)
    fractions = wet_fraction(edges[:-1], edges[1:], setup)
    # Coverage of a partition adds up to the submerged length.
    assert_allclose(np.sum(fractions * np.diff(edges)), 0.123, rtol=1e-12)
    assert wet_fraction(np.zeros((3, 1)), np.full((1, 4), 0.36), setup).shape == (3, 4)


def test_wet_fraction_rejects_reversed_interval():
    with pytest.raises(ValueError):
        wet_fraction(0.3, 0.2, _setup(0.1))
