"""Simplified fluid force on the submerged part of the beam, (2.57)-(2.68).

The total fluid force (2.68) per unit length is F_z = m_a w_tt + b_s w_t: an added mass
m_a (2.57)-(2.58) and a squeeze-film damping b_s (2.65)-(2.67). Both act only on the
wetted region. The beam hangs with its free end down, so the wetted region is
``L - submerged_length_m <= x <= L`` (see :class:`~beam_plant.properties.FluidProperties`),
and both terms are zero for the dry beam (``submerged_length_m == 0``).
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike, NDArray

from beam_plant.properties import BeamSetup


def added_mass_per_length(setup: BeamSetup) -> float:
    """Added fluid mass per unit length m_a = C_a rho_d A, (2.58).

    Parameters
    ----------
    setup : BeamSetup
        Beam cross-section A [m^2] and fluid data C_a [-], rho_d [kg/m^3].

    Returns
    -------
    float
        m_a [kg/m] on the wetted region; 0 when the beam is dry.
    """
    fluid = setup.fluid
    if fluid.submerged_length_m <= 0.0:
        return 0.0
    return fluid.added_mass_coefficient * fluid.density * setup.beam.area


def squeeze_film_damping_per_length(setup: BeamSetup) -> float:
    """Squeeze-film damping per unit length b_s of (2.67), from the first term of (2.65).

    The first (n = 1) term of (2.65), kept in (2.66), is the force on the whole length L,
    F_s(s) = 96 mu L b^3 / (pi^4 w0^3) * s z(s) / (1 + s / alpha_1). Per unit length this is
    b_s = 96 mu b^3 / (pi^4 w0^3), with b the beam width and w0 the mean gap.

    The first-order lag 1 / (1 + s / alpha_1) of (2.66) is dropped, as (2.67) does, which
    turns the force into the pure damping F_s = b_s w_t. With (2.63),
    alpha_1 = w0^2 P0 pi^2 / (12 mu b^2) is about 1e6 rad/s for the defaults (P0 near
    1e5 Pa), far above the modes of the beam, so the lag is negligible.

    Parameters
    ----------
    setup : BeamSetup
        Beam width b [m] (``setup.beam.width``), viscosity mu [Pa s] and gap w0 [m].

    Returns
    -------
    float
        b_s [N s/m^2] on the wetted region; 0 when the beam is dry.
    """
    fluid = setup.fluid
    if fluid.submerged_length_m <= 0.0:
        return 0.0
    width = setup.beam.width
    return 96.0 * fluid.viscosity * width ** 3 / (math.pi ** 4 * fluid.gap_m ** 3)


def wet_fraction(x_lo: ArrayLike, x_hi: ArrayLike, setup: BeamSetup) -> NDArray[np.float64]:
    """Fraction of each interval [x_lo, x_hi] that lies in the wetted region.

    The wetted region is ``L - submerged_length_m <= x <= L``. The result is the exact
    overlap length divided by the interval length: 1.0 (exactly) for an interval inside
    the region, 0.0 (exactly) for one outside it, and the covered share for one that
    straddles a boundary. A degenerate interval (x_lo == x_hi) gives 1.0 if the point lies
    in the closed wetted region and 0.0 otherwise. Everything is 0 for a dry beam.

    Parameters
    ----------
    x_lo, x_hi : array_like
        Interval ends [m], broadcast against each other; ``x_lo <= x_hi`` elementwise.
    setup : BeamSetup
        Beam length L [m] and submerged length [m].

    Returns
    -------
    ndarray
        Wetted fraction [-] in [0, 1], of the broadcast shape of the inputs.

    Raises
    ------
    ValueError
        If some x_lo > x_hi or an end is not finite.
    """
    lo, hi = np.broadcast_arrays(np.asarray(x_lo, dtype=float), np.asarray(x_hi, dtype=float))
    if not (np.all(np.isfinite(lo)) and np.all(np.isfinite(hi))):
        raise ValueError('wet_fraction needs finite interval ends')
    if np.any(lo > hi):
        raise ValueError('wet_fraction needs x_lo <= x_hi elementwise')
    length = setup.beam.length
    submerged = setup.fluid.submerged_length_m
    fraction = np.zeros(lo.shape)
    if submerged <= 0.0:
        return fraction
    wet_start = length - submerged
    width = hi - lo
    proper = width > 0.0
    overlap = np.minimum(hi, length) - np.maximum(lo, wet_start)
    fraction[proper] = np.clip(overlap[proper], 0.0, None) / width[proper]
    point = ~proper
    fraction[point] = ((lo[point] >= wet_start) & (lo[point] <= length)).astype(float)
    return np.clip(fraction, 0.0, 1.0)
