"""The plant figures the docs print (beam_bringup.plant_study) hold what the tests assert."""

from __future__ import annotations

from beam_bringup.plant_study import (
    analytic_frequencies,
    figure_rows,
    galerkin_dry_frequencies,
    galerkin_modal_mass,
    markdown_table,
    PRINTED_BETA_L,
    published_io_coefficients,
)
import numpy as np
from numpy.testing import assert_allclose
import pytest

from beam_plant.galerkin import cantilever_roots
from beam_plant.presets import io_coefficients, make_preset


def test_galerkin_figures() -> None:
    check = galerkin_dry_frequencies(6)
    assert check.natural_frequency.shape == (6,)
    assert np.max(np.abs(check.relative_error)) < 1e-9
    assert_allclose(analytic_frequencies(6, beta_l=PRINTED_BETA_L),
                    analytic_frequencies(6), rtol=1e-8)
    assert_allclose(PRINTED_BETA_L, cantilever_roots(6), atol=5e-9)
    assert_allclose(galerkin_modal_mass(3), 0.2224, rtol=1e-3)


def test_published_io_coefficients_are_the_presets() -> None:
    assert published_io_coefficients() == io_coefficients(make_preset('thesis_io_two_mode'))


def test_markdown_table() -> None:
    assert markdown_table([('a', 'b')]) == '| check | result |\n|---|---|\n| a | b |'


@pytest.mark.slow
def test_figure_rows() -> None:
    rows = dict(figure_rows())
    assert len(rows) == 7
    assert rows['Galerkin m_ii'].startswith('0.2224')
    assert rows['ω1 vs submersion depth (FD K = 50, default C_a)'].startswith(
        'strictly falling')
