"""The linear model type shared by every plant model, and its modal parameters.

Every plant model (Galerkin, finite difference, balanced reduction, published presets) is a
:class:`LinearBeamModel`: continuous-time matrices with one input, the piezo voltage
u [V], and two outputs, the tip displacement w(L) [m] and the surface strain at the gauge
[m/m]. The simulator discretises it; the plant node only schedules steps.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

OUTPUT_NAMES = ('tip_displacement_m', 'strain')
TIP_ROW = 0
STRAIN_ROW = 1


@dataclass(frozen=True, eq=False)
class SecondOrderModel:
    """M q'' + C q' + K q = z u, with outputs y = Y q.

    Attributes
    ----------
    mass, damping, stiffness : ndarray, shape (m, m)
        M [kg or kg-equivalent], C [N s/m], K [N/m] in the model's coordinates q.
    input_vector : ndarray, shape (m,)
        z [N/V] (generalised force per volt).
    output_matrix : ndarray, shape (2, m)
        Rows: tip displacement [m] and gauge strain [-] per unit of q.
    """

    mass: NDArray[np.float64]
    damping: NDArray[np.float64]
    stiffness: NDArray[np.float64]
    input_vector: NDArray[np.float64]
    output_matrix: NDArray[np.float64]

    def state_space(self) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
        """Return (A, B, C) for the state x = [q, q'] (2.84)."""
        m = self.mass.shape[0]
        minv_k = np.linalg.solve(self.mass, self.stiffness)
        minv_c = np.linalg.solve(self.mass, self.damping)
        minv_z = np.linalg.solve(self.mass, self.input_vector)
        a = np.zeros((2 * m, 2 * m))
        a[:m, m:] = np.eye(m)
        a[m:, :m] = -minv_k
        a[m:, m:] = -minv_c
        b = np.zeros((2 * m, 1))
        b[m:, 0] = minv_z
        c = np.zeros((2, 2 * m))
        c[:, :m] = self.output_matrix
        return a, b, c


@dataclass(frozen=True, eq=False)
class LinearBeamModel:
    """Continuous-time LTI beam model x' = A x + B u, y = C x + D u.

    Attributes
    ----------
    name : str
        Short identifier, e.g. ``'galerkin-2'`` or ``'preset:4.25'``.
    a, b, c, d : ndarray
        Shapes (n, n), (n, 1), (2, n), (2, 1). Outputs are :data:`OUTPUT_NAMES`.
    state_names : tuple of str
        One name per state, e.g. ``('eta1', 'eta1_dot')`` or ``('w1', ..., 'w1_dot', ...)``.
    unit_release_state : ndarray, shape (n,)
        The initial state for a tip released from rest at +1 m; a release of d metres is
        ``d * unit_release_state`` (the model is linear).
    second_order : SecondOrderModel or None
        The mechanical form, where the model has one.
    description : str
        One line for logs and reports.
    """

    name: str
    a: NDArray[np.float64]
    b: NDArray[np.float64]
    c: NDArray[np.float64]
    d: NDArray[np.float64]
    state_names: tuple[str, ...]
    unit_release_state: NDArray[np.float64]
    second_order: SecondOrderModel | None = None
    description: str = ''
    _cache: dict[str, object] = field(default_factory=dict, repr=False, compare=False)

    def __post_init__(self) -> None:
        n = self.a.shape[0]
        if self.a.shape != (n, n):
            raise ValueError(f'A must be square, got {self.a.shape}')
        if self.b.shape != (n, 1) or self.c.shape != (2, n) or self.d.shape != (2, 1):
            raise ValueError(
                f'bad shapes: B {self.b.shape}, C {self.c.shape}, D {self.d.shape} for n = {n}')
        if len(self.state_names) != n or self.unit_release_state.shape != (n,):
            raise ValueError('state_names and unit_release_state must have one entry per state')
        for label, mat in (('A', self.a), ('B', self.b), ('C', self.c), ('D', self.d)):
            if not np.all(np.isfinite(mat)):
                raise ValueError(f'{label} of model {self.name} has non-finite entries')

    @property
    def order(self) -> int:
        """Number of states n."""
        return int(self.a.shape[0])

    def release_state(self, tip_release_m: float) -> NDArray[np.float64]:
        """Initial state for a tip released from rest at ``tip_release_m`` [m]."""
        return float(tip_release_m) * self.unit_release_state

    def modal_parameters(self) -> 'ModalParameters':
        """Natural frequencies, damping ratios and input gains of the underdamped modes."""
        cached = self._cache.get('modal')
        if cached is None:
            # The eigenvalues come from the well-scaled realisation of the simulator: eig of
            # a stiff companion A (the FD model at K = 500) misplaces omega_1 by ~1e-3.
            from beam_plant.simulation import modal_decomposition  # imports this module

            decomposition = modal_decomposition(self)
            cached = _modal_parameters_from_residues(
                decomposition.eigenvalues, decomposition.output[TIP_ROW] * decomposition.input)
            self._cache['modal'] = cached
        return cached  # type: ignore[return-value]


@dataclass(frozen=True, eq=False)
class ModalParameters:
    """Modal data of the oscillatory modes, sorted by frequency.

    Attributes
    ----------
    natural_frequency : ndarray
        omega_i = |lambda_i| [rad/s].
    damping_ratio : ndarray
        zeta_i = -Re(lambda_i) / |lambda_i| [-].
    input_gain : ndarray
        b_bar_i [m/(s^2 V)] in the thesis's normalisation, where mode i contributes
        W_i(L) eta_i to the tip with W_i(L) = 2 (-1)^i (A.21), and
        eta_i'' + 2 zeta_i omega_i eta_i' + omega_i^2 eta_i = b_bar_i u.
        It is read from the tip-output residues, so it is defined for any model.
    """

    natural_frequency: NDArray[np.float64]
    damping_ratio: NDArray[np.float64]
    input_gain: NDArray[np.float64]


def modal_parameters(
    a: NDArray[np.float64], b: NDArray[np.float64], tip_row: NDArray[np.float64]
) -> ModalParameters:
    """Modal parameters of x' = A x + B u from its eigenvalues and tip residues.

    For a conjugate pair lambda, conj(lambda) with tip residue r, the pair contributes
    (2 Re(r) s - 2 Re(r conj(lambda))) / (s^2 + 2 zeta omega s + omega^2) to the tip
    transfer function; the constant term equals W_i(L) b_bar_i = 2 (-1)^i b_bar_i.

    Parameters
    ----------
    a : ndarray, shape (n, n)
    b : ndarray, shape (n, 1)
    tip_row : ndarray, shape (n,)
        The tip-displacement output row [m per state unit].
    """
    eigenvalues, right = np.linalg.eig(a)
    left_b = np.linalg.solve(right, b[:, 0].astype(complex))
    residues = (tip_row @ right) * left_b
    return _modal_parameters_from_residues(eigenvalues, residues)


def _modal_parameters_from_residues(
    eigenvalues: NDArray[np.complex128], residues: NDArray[np.complex128]
) -> ModalParameters:
    """:class:`ModalParameters` from the eigenvalues and the tip-output residues."""
    upper = np.flatnonzero(eigenvalues.imag > 1e-9 * np.maximum(1.0, np.abs(eigenvalues)))
    order = upper[np.argsort(np.abs(eigenvalues[upper]))]
    lam = eigenvalues[order]
    omega = np.abs(lam)
    zeta = -lam.real / omega
    constant = -2.0 * np.real(residues[order] * np.conj(lam))
    signs = np.array([(-1.0) ** (i + 1) for i in range(lam.size)])
    gains = constant / (2.0 * signs)
    return ModalParameters(
        natural_frequency=omega, damping_ratio=zeta, input_gain=gains)
