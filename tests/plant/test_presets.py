"""Published models (2.110), (2.112), (2.116), (4.25) and Ch. 3 as presets."""

import math

import numpy as np
from numpy.testing import assert_allclose
import pytest

from beam_plant.galerkin import galerkin_model, mode_shape
from beam_plant.presets import (
    io_coefficients,
    io_coefficients_from_modes,
    make_preset,
    PRESETS,
)
from beam_plant.properties import BeamSetup


def _check_modal(model, stiffness, damping, gain, tip, release_per_cm):
    n = len(stiffness)
    a = np.zeros((2 * n, 2 * n))
    a[:n, n:] = np.eye(n)
    a[n:, :n] = -np.diag(stiffness)
    a[n:, n:] = -np.diag(damping)
    b = np.concatenate([np.zeros(n), gain])[:, None]
    assert_allclose(model.a, a, rtol=1e-14, atol=0.0)
    assert_allclose(model.b, b, rtol=1e-14, atol=0.0)
    assert_allclose(model.c[0], np.concatenate([tip, np.zeros(n)]), rtol=1e-14, atol=0.0)
    assert_allclose(model.release_state(0.01), release_per_cm, rtol=1e-12, atol=1e-15)
    assert np.all(model.d == 0.0)


def test_thesis_one_mode():
    _check_modal(make_preset('thesis_one_mode'), [1532.98], [1.62], [9.64], [-2.0],
                 [-0.005, 0.0])


def test_thesis_two_mode():
    _check_modal(make_preset('thesis_two_mode'), [1532.98, 60207.0], [1.62, 1.62],
                 [9.64, 16.1493], [-2.0, 2.0], [-0.0058, -0.0008, 0.0, 0.0])


def test_thesis_three_mode():
    _check_modal(make_preset('thesis_three_mode'), [1532.98, 60207.0, 472020.0],
                 [1.62, 1.62, 1.62], [9.64, 16.1493, -16.1722], [-2.0, 2.0, -2.0],
                 [-0.0057, -0.0009, -0.0002, 0.0, 0.0, 0.0])


def test_ch3_one_mode():
    _check_modal(make_preset('ch3_one_mode'), [1600.0], [0.83], [9.64], [-2.0],
                 [-0.005, 0.0])


def test_thesis_io_two_mode_matrices_and_modal_parameters():
    omega = np.array([39.1533, 245.3711])
    zeta = np.array([0.0207, 0.13])
    model = make_preset('thesis_io_two_mode')
    _check_modal(model, omega ** 2, 2.0 * zeta * omega, [9.64, 16.1493], [-2.0, 2.0],
                 [-0.0058, -0.0008, 0.0, 0.0])
    modal = model.modal_parameters()
    assert_allclose(modal.natural_frequency, omega, rtol=1e-12)
    assert_allclose(modal.damping_ratio, zeta, rtol=1e-12)
    assert_allclose(modal.input_gain, [9.64, 16.1493], rtol=1e-12)


def test_strain_rows_come_from_the_mode_shapes():
    setup = BeamSetup()
    beam = setup.beam
    expected = np.array([0.5 * beam.thickness
                         * float(mode_shape(i, setup.gauge.position_m, beam.length, 2))
                         for i in (1, 2, 3)])
    assert_allclose(make_preset('thesis_three_mode').c[1, :3], expected, rtol=1e-14)
    assert_allclose(make_preset('thesis_io_two_mode').c[1, :2], expected[:2], rtol=1e-14)
    assert_allclose(make_preset('ch3_one_mode').c[1, :1], expected[:1], rtol=1e-14)
    assert_allclose(galerkin_model(3, setup).c[1, :3], expected, rtol=1e-12)


def _round_significant(value: float, digits: int) -> float:
    exponent = math.floor(math.log10(abs(value)))
    return round(value, digits - 1 - exponent)


# (4.25) as printed: (value, significant digits).
PUBLISHED_4_25 = {
    'a3': (65.42, 4), 'a2': (6.18e4, 3), 'a1': (1.95e5, 3), 'a0': (9.23e7, 3),
    'b2': (13.02, 4), 'b1': (-1.18e3, 3), 'b0': (-1.11e6, 3),
}
# The same to more digits, from (4.3)-(4.5) with the printed omega, zeta, b_bar.
RECOMPUTED_4_25 = {
    'a3': 65.42, 'a2': 61843.0, 'a1': 195391.0, 'a0': 9.2296e7,
    'b2': 13.019, 'b1': -1177.6, 'b0': -1.1113e6,
}


def test_io_coefficients_of_4_25():
    model = make_preset('thesis_io_two_mode')
    by_ss2tf = io_coefficients(model)
    modal = model.modal_parameters()
    by_modes = io_coefficients_from_modes(modal.natural_frequency, modal.damping_ratio,
                                          modal.input_gain)
    for name, (value, digits) in PUBLISHED_4_25.items():
        computed = getattr(by_ss2tf, name)
        assert _round_significant(computed, digits) == pytest.approx(value, rel=1e-12), name
        assert _round_significant(computed, 4) == pytest.approx(
            _round_significant(RECOMPUTED_4_25[name], 4), rel=1e-12), name
        assert_allclose(getattr(by_modes, name), computed, rtol=1e-9, err_msg=name)
    assert_allclose(by_ss2tf.denominator, [1.0, 65.42, 61843.0, 195391.0, 9.2296e7], rtol=5e-4)
    assert_allclose(by_ss2tf.numerator, [13.019, -1177.6, -1.1113e6], rtol=5e-4)


def test_io_coefficients_agree_on_a_physical_model():
    model = galerkin_model(2)
    modal = model.modal_parameters()
    by_ss2tf = io_coefficients(model)
    by_modes = io_coefficients_from_modes(modal.natural_frequency, modal.damping_ratio,
                                          modal.input_gain)
    assert_allclose(by_modes.denominator, by_ss2tf.denominator, rtol=1e-9)
    assert_allclose(by_modes.numerator, by_ss2tf.numerator, rtol=1e-8)
    with pytest.raises(ValueError):
        io_coefficients(galerkin_model(3))


def test_every_preset_builds_and_is_described():
    for name, factory in PRESETS.items():
        model = factory()
        assert model.description and '(' in model.description, name
        assert model.second_order is not None
        assert model.order == 2 * model.second_order.mass.shape[0]


def test_unknown_preset_lists_the_valid_names():
    with pytest.raises(ValueError) as error:
        make_preset('four_mode')
    for name in PRESETS:
        assert name in str(error.value)
