"""Physical data of the beam, the piezo patch, the strain gauge and the fluid.

Source: the thesis (Bin Wang, PhD thesis, 2022), Table 1.1 (material properties of the
beam: rho, A, E, I, C, L) and Table 1.2 (material data of the piezo ceramics: E_p, d31,
r_a). Each value is defined once, as the default of its field below. Where the thesis gives
no value (patch and gauge positions, fluid gap, added-mass coefficient), the default is a
documented choice, and every value is a field that a caller can override.
"""

from __future__ import annotations

from dataclasses import dataclass, field
import math


@dataclass(frozen=True)
class BeamProperties:
    """Steel cantilever beam; the defaults are Table 1.1 of the thesis.

    Attributes
    ----------
    density : float
        rho [kg/m^3].
    area : float
        Cross-section A [m^2].
    youngs_modulus : float
        E [N/m^2].
    inertia : float
        Second moment of area I [m^4].
    kelvin_voigt : float
        Kelvin-Voigt damping factor C [N s/m^2]; retardation time C/E [s].
    length : float
        L [m].
    """

    density: float = 7723.13
    area: float = 8.0e-5
    youngs_modulus: float = 1.93e11
    inertia: float = 6.67e-12
    kelvin_voigt: float = 9.8e7
    length: float = 0.36

    def __post_init__(self) -> None:
        for name in ('density', 'area', 'youngs_modulus', 'inertia', 'length'):
            if not getattr(self, name) > 0.0:
                raise ValueError(f'BeamProperties.{name} must be > 0, got {getattr(self, name)}')
        if self.kelvin_voigt < 0.0:
            raise ValueError(f'BeamProperties.kelvin_voigt must be >= 0, got {self.kelvin_voigt}')

    @property
    def mass_per_length(self) -> float:
        """rho*A [kg/m]."""
        return self.density * self.area

    @property
    def flexural_rigidity(self) -> float:
        """E*I [N m^2]."""
        return self.youngs_modulus * self.inertia

    @property
    def damping_rigidity(self) -> float:
        """C*I, the Kelvin-Voigt coefficient of w_xxxxt in (2.16) [N m^2 s]."""
        return self.kelvin_voigt * self.inertia

    @property
    def thickness(self) -> float:
        """h = sqrt(12 I / A) of a rectangular section [m] (about 1.000 mm)."""
        return math.sqrt(12.0 * self.inertia / self.area)

    @property
    def width(self) -> float:
        """b = A / h [m] (about 80 mm)."""
        return self.area / self.thickness


@dataclass(frozen=True)
class PiezoPatch:
    """Piezo actuator and its position, (2.18)-(2.21); E_p, d31, r_a are Table 1.2.

    The patch covers ``start_m <= x <= end_m`` (x from the clamp). The thesis does not give
    the position; the default puts the 61 mm patch 10 mm from the clamp.

    Attributes
    ----------
    start_m, end_m : float
        x_a and x_b [m].
    youngs_modulus : float
        E_p [N/m^2].
    d31 : float
        Transverse piezoelectric coefficient [C/N = m/V].
    moment_arm : float
        r_a [m].
    """

    start_m: float = 0.010
    end_m: float = 0.071
    youngs_modulus: float = 7.06e10
    d31: float = -1.8e-10
    moment_arm: float = 0.001

    def __post_init__(self) -> None:
        if not 0.0 <= self.start_m < self.end_m:
            raise ValueError(
                f'PiezoPatch needs 0 <= start_m < end_m, got {self.start_m}, {self.end_m}')

    @property
    def moment_per_volt(self) -> float:
        """r_a d31 E_p, the bending moment per applied volt of (2.18) [N m/V]."""
        return self.moment_arm * self.d31 * self.youngs_modulus


@dataclass(frozen=True)
class StrainGauge:
    """Strain gauge position.

    The simulated gauge reads the surface bending strain (h/2) w''(x); for a static tip load
    this inverts exactly to (2.27), w(L) = 2 L^3 eps / (3 L1 h) with L1 = L - x.

    Attributes
    ----------
    position_m : float
        x of the gauge from the clamp [m].
    max_strain : float
        Largest |strain| [-] the gauge reads linearly (the plant's validity guard counts
        samples beyond it; the model itself does not use it). The default, 1e-3 (1000
        microstrain), is a conservative linear range of a foil gauge and lies below the
        yield strain of a mild steel (250 MPa / 193 GPa = 1.3e-3).
    """

    position_m: float = 0.09
    max_strain: float = 1.0e-3

    def __post_init__(self) -> None:
        if not (math.isfinite(self.max_strain) and self.max_strain > 0.0):
            raise ValueError(f'StrainGauge.max_strain must be > 0, got {self.max_strain}')


SECTION_WIDTH_M = 0.08
"""Nominal width b of the 80 mm x 1 mm section (A of Table 1.1 over h = 1 mm) [m]."""


@dataclass(frozen=True)
class FluidProperties:
    """Water and the submerged length, (2.57)-(2.58) and (2.66)-(2.67).

    The beam hangs with its free end down, so ``submerged_length_m`` counts from the free
    end: the wetted region is ``L - submerged_length_m <= x <= L``.

    Attributes
    ----------
    submerged_length_m : float
        Submersion depth measured from the free end, 0..L [m]. 0 is the dry beam.
    density : float
        rho_d [kg/m^3].
    added_mass_coefficient : float
        C_a of (2.58), m_a = C_a rho_d A [-]. The thesis gives no value. The default,
        pi b^2 / (4 A) = 62.8 for the 80 mm x 1 mm section, makes (2.58) equal the classic
        potential-flow added mass of a plate, rho_d pi b^2 / 4, and gives the strong
        frequency drop of Table 4.2.
    viscosity : float
        Dynamic viscosity mu [Pa s] of (2.65)-(2.66).
    gap_m : float
        Mean gap w0 between the beam and the tank wall [m] of (2.66).
    """

    submerged_length_m: float = 0.0
    density: float = 1000.0
    added_mass_coefficient: float = (
        math.pi * SECTION_WIDTH_M ** 2 / (4.0 * BeamProperties.area))
    viscosity: float = 1.0e-3
    gap_m: float = 0.01

    def __post_init__(self) -> None:
        if self.submerged_length_m < 0.0:
            raise ValueError(
                f'FluidProperties.submerged_length_m must be >= 0, got {self.submerged_length_m}')
        for name in ('density', 'added_mass_coefficient', 'viscosity'):
            if getattr(self, name) < 0.0:
                raise ValueError(f'FluidProperties.{name} must be >= 0')
        if not self.gap_m > 0.0:
            raise ValueError(f'FluidProperties.gap_m must be > 0, got {self.gap_m}')


@dataclass(frozen=True)
class BeamSetup:
    """Everything a physical model is built from."""

    beam: BeamProperties = field(default_factory=BeamProperties)
    piezo: PiezoPatch = field(default_factory=PiezoPatch)
    gauge: StrainGauge = field(default_factory=StrainGauge)
    fluid: FluidProperties = field(default_factory=FluidProperties)

    def __post_init__(self) -> None:
        length = self.beam.length
        if self.piezo.end_m > length:
            raise ValueError(f'piezo patch end {self.piezo.end_m} m lies beyond L = {length} m')
        if not 0.0 <= self.gauge.position_m < length:
            raise ValueError(
                f'gauge position {self.gauge.position_m} m must lie in [0, L = {length} m)')
        if self.fluid.submerged_length_m > length:
            raise ValueError(
                f'submerged length {self.fluid.submerged_length_m} m exceeds L = {length} m')
