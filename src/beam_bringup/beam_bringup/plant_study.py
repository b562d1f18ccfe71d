"""Figures of the plant models for the docs: each function returns numbers, none prints.

The tests in tests/plant assert on these functions; the docs generator calls
:func:`figure_rows` (or ``python -m beam_bringup.plant_study``, which prints the table).
Equations by thesis number: (A.19) analytic frequencies, (2.90) balanced truncation,
(4.25) the I/O model.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
import math
import sys
import time

from beam_plant.finite_difference import fd_natural_frequencies, finite_difference_model
from beam_plant.galerkin import cantilever_roots, DEFAULT_SETUP, galerkin_model
from beam_plant.model import LinearBeamModel
from beam_plant.presets import io_coefficients, IOCoefficients, make_preset
from beam_plant.properties import BeamSetup, FluidProperties
from beam_plant.reduction import balanced_truncation
from beam_plant.simulation import ExactSimulator, modal_decomposition
import numpy as np
from numpy.typing import NDArray

SAMPLE_PERIOD_S = 1.0 / 800.0
RELEASE_M = 0.01
"""Tip release of the release comparisons [m]."""


PRINTED_BETA_L = (1.875104069, 4.694091133, 7.854757438, 10.99554073, 14.13716839,
                  17.27875953)
"""beta_i L, i = 1..6, as Table A.1 of the thesis prints them (roots of cos cosh + 1 = 0)."""


def analytic_frequencies(count: int, setup: BeamSetup = DEFAULT_SETUP,
                         mass_per_length: float | None = None,
                         beta_l: Sequence[float] | None = None) -> NDArray[np.float64]:
    """(A.19): omega_i = (beta_i L)^2 sqrt(EI / (rho A L^4)), i = 1..count [rad/s].

    ``beta_l`` defaults to the computed roots :func:`~beam_plant.galerkin.cantilever_roots`;
    :data:`PRINTED_BETA_L` gives the thesis's printed ones.
    """
    beam = setup.beam
    mass = beam.mass_per_length if mass_per_length is None else mass_per_length
    roots = cantilever_roots(count) if beta_l is None else np.array(beta_l[:count])
    return roots ** 2 * math.sqrt(beam.flexural_rigidity / (mass * beam.length ** 4))


@dataclass(frozen=True)
class FrequencyCheck:
    """Model frequencies against (A.19) [rad/s], with the model's damping ratios [-]."""

    natural_frequency: NDArray[np.float64]
    analytic: NDArray[np.float64]
    damping_ratio: NDArray[np.float64]

    @property
    def relative_error(self) -> NDArray[np.float64]:
        """omega_i / (A.19) - 1 [-]."""
        return self.natural_frequency / self.analytic - 1.0


def galerkin_dry_frequencies(n_modes: int = 6) -> FrequencyCheck:
    """The dry Galerkin model's omega_i against (A.19) with the printed Table A.1 roots."""
    modal = galerkin_model(n_modes).modal_parameters()
    return FrequencyCheck(modal.natural_frequency,
                          analytic_frequencies(n_modes, beta_l=PRINTED_BETA_L),
                          modal.damping_ratio)


def galerkin_modal_mass(n_modes: int = 3) -> NDArray[np.float64]:
    """Diagonal m_ii of the dry Galerkin mass matrix (2.109) [kg]."""
    second_order = galerkin_model(n_modes).second_order
    assert second_order is not None
    return np.diag(second_order.mass).copy()


@dataclass(frozen=True)
class Convergence:
    """omega_1 of the FD model against (A.19) as K doubles."""

    nodes: tuple[int, ...]
    omega1: NDArray[np.float64]
    """omega_1 per K [rad/s]."""
    exact: float
    """omega_1 of (A.19) [rad/s]."""

    @property
    def relative_error(self) -> NDArray[np.float64]:
        """|omega_1 / exact - 1| per K [-]."""
        return np.abs(self.omega1 / self.exact - 1.0)

    @property
    def observed_order(self) -> NDArray[np.float64]:
        """log2 of the error ratio between neighbouring K (K doubling) [-]."""
        error = self.relative_error
        return np.log2(error[:-1] / error[1:])


def fd_convergence(nodes: Sequence[int] = (50, 100, 200)) -> Convergence:
    """omega_1 of the dry FD model for each K (doubling K) against (A.19)."""
    omega = np.array([fd_natural_frequencies(k, DEFAULT_SETUP, count=1)[0] for k in nodes])
    return Convergence(tuple(nodes), omega, float(analytic_frequencies(1)[0]))


def release_response(model: LinearBeamModel, steps: int = 1600,
                     release_m: float = RELEASE_M) -> NDArray[np.float64]:
    """(steps, 2) tip [m] and strain [-] after a release from rest, no input, 800 Hz."""
    sim = ExactSimulator(model, SAMPLE_PERIOD_S)
    sim.reset(model.release_state(release_m))
    return sim.batch(np.zeros(steps))


@dataclass(frozen=True)
class ReleaseComparison:
    """RMS of a reference release and the RMS differences of other models to it."""

    reference_rms: NDArray[np.float64]
    """(2,) tip [m] and strain [-] RMS of the reference."""
    differences: dict[int, NDArray[np.float64]]
    """Galerkin modes -> (2,) RMS difference of tip [m] and strain [-]."""


def galerkin_release_differences(modes: Sequence[int] = (1, 2, 3), nodes: int = 500,
                                 steps: int = 1600) -> ReleaseComparison:
    """Galerkin releases (static shape) against the FD K = ``nodes`` release, 2 s."""
    reference = release_response(finite_difference_model(nodes, release_shape='static'), steps)
    differences = {}
    for n_modes in modes:
        response = release_response(galerkin_model(n_modes, release_shape='static'), steps)
        differences[n_modes] = np.sqrt(np.mean((response - reference) ** 2, axis=0))
    return ReleaseComparison(np.sqrt(np.mean(reference ** 2, axis=0)), differences)


def omega1_versus_depth(depths_m: Sequence[float] | NDArray[np.float64] | None = None,
                        nodes: int = 50) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """(depths [m], omega_1 [rad/s]) of the FD model, default C_a, 0..L in 1 cm steps."""
    depths = np.linspace(0.0, 0.36, 37) if depths_m is None else np.asarray(depths_m)
    omega = np.array([
        fd_natural_frequencies(nodes, BeamSetup(fluid=FluidProperties(submerged_length_m=d)),
                               count=1)[0] for d in depths])
    return depths, omega


def frequency_response(model: LinearBeamModel, omega: NDArray[np.float64]
                       ) -> NDArray[np.complex128]:
    """G(j omega), shape (N, 2), by direct solves (for small models)."""
    eye = np.eye(model.order)
    return np.array([model.c @ np.linalg.solve(1j * w * eye - model.a, model.b[:, 0])
                     + model.d[:, 0] for w in omega])


def modal_frequency_response(model: LinearBeamModel, omega: NDArray[np.float64]
                             ) -> NDArray[np.complex128]:
    """G(j omega) of a large model from its modal decomposition, shape (N, 2)."""
    modal = modal_decomposition(model)
    residues = modal.output * modal.input[None, :]
    result: NDArray[np.complex128] = (
        1.0 / (1j * omega[:, None] - modal.eigenvalues[None, :])) @ residues.T
    return result


def truncation_grid() -> NDArray[np.float64]:
    """Frequencies [rad/s] of the error check: 1..1e5 rad/s, dense around omega_1, omega_2."""
    return np.unique(np.concatenate([
        np.logspace(0.0, 5.0, 3000),
        np.linspace(37.0, 41.0, 801),      # around omega_1 = 39.16 rad/s
        np.linspace(235.0, 255.0, 801),    # around omega_2 = 245.4 rad/s
    ]))


@dataclass(frozen=True)
class TruncationCheck:
    """Balanced truncation (2.90) of an FD model against the full model."""

    full: LinearBeamModel
    reduced: LinearBeamModel
    hankel: NDArray[np.float64]
    """All Hankel singular values of the full model, descending."""
    build_s: float
    """Wall time of the truncation [s] (machine-dependent, for information)."""

    @property
    def error_bound(self) -> float:
        """2 sum of the discarded Hankel singular values."""
        return 2.0 * float(self.hankel[self.reduced.order:].sum())

    def frequency_ratio(self) -> NDArray[np.float64]:
        """omega_1, omega_2 of the reduced model over those of the full one, minus 1 [-]."""
        full = fd_natural_frequencies(self.full.order // 2, count=2)
        reduced = np.sort(np.abs(np.linalg.eigvals(self.reduced.a)))[::2]
        return reduced[:2] / full - 1.0

    def max_error(self) -> float:
        """max over :func:`truncation_grid` of sigma(G - G_r) (modal G)."""
        omega = truncation_grid()
        error = np.linalg.norm(modal_frequency_response(self.full, omega)
                               - frequency_response(self.reduced, omega), axis=1)
        return float(error.max())


def fd_truncation(nodes: int = 500, order: int = 4) -> TruncationCheck:
    """Balanced truncation of the dry FD K = ``nodes`` model to ``order`` states."""
    full = finite_difference_model(nodes)
    start = time.perf_counter()
    reduced, hankel = balanced_truncation(full, order)
    return TruncationCheck(full, reduced, hankel, time.perf_counter() - start)


def published_io_coefficients() -> IOCoefficients:
    """(4.25) recomputed from the ``thesis_io_two_mode`` preset by ss2tf."""
    return io_coefficients(make_preset('thesis_io_two_mode'))


def static_tip_gain(model: LinearBeamModel) -> float:
    """Static tip displacement per volt, -C A^-1 B [m/V]."""
    return float(-(model.c @ np.linalg.solve(model.a, model.b))[0, 0])


def figure_rows() -> list[tuple[str, str]]:
    """(check, result) rows of the plant figures table in the docs."""
    frequencies = galerkin_dry_frequencies()
    convergence = fd_convergence()
    io = published_io_coefficients()
    release = galerkin_release_differences()
    truncation = fd_truncation()
    ratio = truncation.frequency_ratio()
    depths, omega1 = omega1_versus_depth()
    omega_text = ', '.join(f'{w:.6f}' if w < 1000 else f'{w:.3f}'
                           for w in frequencies.natural_frequency)
    differences = ', '.join(f'-{n} {d[0]:.3g} m' for n, d in release.differences.items())
    return [
        ('Galerkin ω_i vs (A.19), i = 1…6',
         f'relative error ≤ {np.abs(frequencies.relative_error).max():.0e} ({omega_text} rad/s)'),
        ('Galerkin m_ii', f'{galerkin_modal_mass()[0]:.6f} (thesis 0.2224)'),
        ('FD ω1 error at K = ' + ' / '.join(map(str, convergence.nodes)),
         ' / '.join(f'{e:.3g}' for e in convergence.relative_error) + ', observed order '
         + ', '.join(f'{p:.4f}' for p in convergence.observed_order)),
        ('(4.25) from the `thesis_io_two_mode` preset',
         ', '.join(f'{v:.6g}' for v in (io.a3, io.a2, io.a1, io.a0)) + '; '
         + ', '.join(f'{v:.6g}' for v in (io.b2, io.b1, io.b0))),
        ('tip RMS difference to FD K = 500 after a 0.01 m release (2 s)',
         f'Galerkin{differences} (FD tip RMS {release.reference_rms[0]:.3g} m)'),
        ('balanced truncation of FD K = 500 to order 4',
         f'ω1, ω2 off by {ratio[0]:.2g} and {100 * ratio[1]:+.2f} %; max σ(G − G_r) '
         f'{truncation.max_error():.2g} ≤ 2Σ(discarded) = {truncation.error_bound:.3g}'),
        ('ω1 vs submersion depth (FD K = 50, default C_a)',
         f'{"strictly falling" if np.all(np.diff(omega1) < 0.0) else "NOT monotonic"}, '
         f'{omega1[0]:.3f} rad/s dry to {omega1[-1]:.3f} rad/s at {depths[-1]:.2f} m'),
    ]


def markdown_table(rows: Sequence[tuple[str, str]]) -> str:
    """The rows as a Markdown table."""
    lines = ['| check | result |', '|---|---|']
    lines += [f'| {check} | {result} |' for check, result in rows]
    return '\n'.join(lines)


def main() -> int:
    """Print the plant figures table."""
    print(markdown_table(figure_rows()))
    return 0


if __name__ == '__main__':
    sys.exit(main())
