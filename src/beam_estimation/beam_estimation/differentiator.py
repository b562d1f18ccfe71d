"""First-order robust exact differentiator of Levant, (3.3), in two discretisations.

For a signal f with |f''| <= Lb and sigma = z0 - f, (3.3) is z0' = -alpha1 |sigma|^(1/2)
sign(sigma) + z1, z1' = -alpha2 sign(sigma), with Levant's gains alpha1 = 1.5 Lb^(1/2),
alpha2 = 1.1 Lb by default. ``'explicit'`` is the Euler form the thesis simulates;
``'implicit'`` (default) the backward-Euler step of the set-valued system, solved in closed
form, which does not chatter. Derivations: docs/estimation-one-mode-and-unknown-dynamics.md.

Time convention (shared by the estimators of this package): call k advances the state from
t_k-1 to t_k and then uses the sample f_k; at k = 0 nothing is advanced and the state
starts at z0 = f_0, z1 = ``initial_derivative`` (0: a beam released from rest).

The per-sample law is one compiled kernel, :func:`levant_step`; ``step`` calls it once and
``batch`` calls it in a compiled loop.
"""

from __future__ import annotations

from dataclasses import dataclass
import math

from beam_msgs_py.checks import finite_number, one_of, positive_number
import numba
import numpy as np
from numpy.typing import ArrayLike, NDArray

VARIANTS = ('implicit', 'explicit')
"""The discretisations of (3.3) that :class:`LevantDifferentiator` implements."""

LEVANT_ALPHA1_FACTOR = 1.5
"""alpha1 = 1.5 Lb^(1/2) by default (Levant 1998)."""

LEVANT_ALPHA2_FACTOR = 1.1
"""alpha2 = 1.1 Lb by default (Levant 1998)."""

# Slots of the state array: z0, z1, f_(k-1), k, in the sliding set (0/1), refused samples.
Z0, Z1, PREVIOUS, INDEX, SLIDING, REJECTED = range(6)
STATE_SIZE = 6
# Slots of the parameter array.
TAU, TAU_ALPHA1, TAU_ALPHA2, WIDTH, ALPHA1, INITIAL_DERIVATIVE, IMPLICIT = range(7)


@numba.njit(cache=True, error_model='numpy')
def levant_step(state: NDArray[np.float64], params: NDArray[np.float64], f: float) -> bool:
    """Advance ``state`` by the sample f_k; False (state kept, refusal counted) if refused."""
    if not math.isfinite(f):
        state[REJECTED] += 1.0
        return False
    if state[INDEX] == 0.0:
        state[Z0] = f
        state[Z1] = params[INITIAL_DERIVATIVE]
        state[PREVIOUS] = f
        state[INDEX] = 1.0
        return True
    z0 = state[Z0]
    z1 = state[Z1]
    tau_alpha2 = params[TAU_ALPHA2]
    if params[IMPLICIT] != 0.0:
        width = params[WIDTH]
        tau_alpha1 = params[TAU_ALPHA1]
        p = z0 + params[TAU] * z1 - f
        excess = abs(p) - width
        if excess <= 0.0:
            new_z0 = f
            new_z1 = z1 - tau_alpha2 * (p / width)
            sliding = 1.0
        else:
            root = 2.0 * excess / (tau_alpha1 + math.sqrt(tau_alpha1 * tau_alpha1
                                                          + 4.0 * excess))
            sign = 1.0 if p > 0.0 else -1.0
            new_z0 = f + sign * root * root
            new_z1 = z1 - tau_alpha2 * sign
            sliding = 0.0
    else:
        sigma = z0 - state[PREVIOUS]
        sign = 1.0 if sigma > 0.0 else (-1.0 if sigma < 0.0 else 0.0)
        new_z0 = z0 + params[TAU] * (-params[ALPHA1] * math.sqrt(abs(sigma)) * sign + z1)
        new_z1 = z1 - tau_alpha2 * sign
        sliding = 0.0
    if not (math.isfinite(new_z0) and math.isfinite(new_z1)):
        state[REJECTED] += 1.0
        return False
    state[Z0] = new_z0
    state[Z1] = new_z1
    state[PREVIOUS] = f
    state[SLIDING] = sliding
    state[INDEX] += 1.0
    return True


@numba.njit(cache=True, error_model='numpy')
def levant_batch(state: NDArray[np.float64], params: NDArray[np.float64],
                 samples: NDArray[np.float64], out: NDArray[np.float64]) -> None:
    """:func:`levant_step` over ``samples``; row k of ``out`` is [z0, z1] after sample k."""
    for k in range(samples.shape[0]):
        levant_step(state, params, samples[k])
        out[k, 0] = state[Z0]
        out[k, 1] = state[Z1]


@dataclass(frozen=True)
class DifferentiatorSettings:
    """Settings of a :class:`LevantDifferentiator`, apart from the sample period.

    Attributes
    ----------
    lipschitz_bound : float
        Lb >= sup |f''| [signal unit / s^2], e.g. m/s^2 for a tip displacement in m.
    alpha1 : float or None
        Gain of the |sigma|^(1/2) term [signal unit^(1/2) / s]; None: 1.5 Lb^(1/2).
    alpha2 : float or None
        Gain of the sign term [signal unit / s^2]; None: 1.1 Lb.
    variant : str
        One of :data:`VARIANTS`.
    """

    lipschitz_bound: float
    alpha1: float | None = None
    alpha2: float | None = None
    variant: str = 'implicit'


class LevantDifferentiator:
    """Streaming first-order Levant differentiator (3.3) of a sampled signal f.

    Parameters
    ----------
    sample_period_s : float
        tau [s], > 0.
    lipschitz_bound : float
        Lb >= sup |f''| [signal unit / s^2], > 0.
    alpha1, alpha2 : float or None
        Overrides of the default gains 1.5 Lb^(1/2) and 1.1 Lb (both > 0).
    variant : str
        ``'implicit'`` (chattering-free, default) or ``'explicit'`` (the thesis's Euler form).
    signal_unit : str
        Unit of f used in :attr:`channel_names`, e.g. ``'m'``.
    initial_derivative : float
        z1 at k = 0 [signal unit / s].

    Attributes
    ----------
    channel_names : tuple of str
        ``('x1_hat_<unit>', 'x2_hat_<unit>_per_s')``: the estimate of f and of f'.
    kernel_state, kernel_params : ndarray
        The state and the constants :func:`levant_step` works on (slots named above).
    """

    def __init__(self, sample_period_s: float, lipschitz_bound: float,
                 alpha1: float | None = None, alpha2: float | None = None,
                 variant: str = 'implicit', *, signal_unit: str = 'm',
                 initial_derivative: float = 0.0) -> None:
        self.sample_period_s = positive_number('sample_period_s', sample_period_s)
        self.lipschitz_bound = positive_number('lipschitz_bound', lipschitz_bound)
        self.alpha1 = (LEVANT_ALPHA1_FACTOR * math.sqrt(self.lipschitz_bound)
                       if alpha1 is None else positive_number('alpha1', alpha1))
        self.alpha2 = (LEVANT_ALPHA2_FACTOR * self.lipschitz_bound
                       if alpha2 is None else positive_number('alpha2', alpha2))
        self.variant = one_of('variant', variant, VARIANTS)
        self.initial_derivative = finite_number('initial_derivative', initial_derivative)
        self.channel_names: tuple[str, ...] = (
            f'x1_hat_{signal_unit}', f'x2_hat_{signal_unit}_per_s')
        tau = self.sample_period_s
        self.kernel_params = np.array([tau, tau * self.alpha1, tau * self.alpha2,
                                tau * tau * self.alpha2, self.alpha1, self.initial_derivative,
                                1.0 if self.variant == 'implicit' else 0.0])
        self.kernel_state = np.zeros(STATE_SIZE)
        self.reset()

    @classmethod
    def from_settings(cls, sample_period_s: float, settings: DifferentiatorSettings,
                      **kwargs: object) -> LevantDifferentiator:
        """Build from a :class:`DifferentiatorSettings`; ``kwargs`` go to the constructor."""
        return cls(sample_period_s, settings.lipschitz_bound, settings.alpha1,
                   settings.alpha2, settings.variant, **kwargs)  # type: ignore[arg-type]

    def reset(self, keep_parameters: bool = False) -> None:
        """Forget the signal: the next sample is k = 0 (the refusal count is kept).

        Parameters
        ----------
        keep_parameters : bool
            Accepted for the common estimator interface; the differentiator has no
            estimated parameters, so it changes nothing.
        """
        del keep_parameters
        rejected = self.kernel_state[REJECTED]
        self.kernel_state[:] = 0.0
        self.kernel_state[Z1] = self.initial_derivative
        self.kernel_state[REJECTED] = rejected

    @property
    def rejected_updates(self) -> int:
        """Samples refused because the input or the update was not finite (state kept)."""
        return int(self.kernel_state[REJECTED])

    @property
    def sample_index(self) -> int:
        """Accepted samples since the last reset."""
        return int(self.kernel_state[INDEX])

    @property
    def in_sliding_set(self) -> bool:
        """Whether the last implicit step ended in the discrete sliding set."""
        return bool(self.kernel_state[SLIDING])

    @property
    def state(self) -> NDArray[np.float64]:
        """[z0, z1] after the last accepted sample [signal unit, signal unit / s]."""
        return self.kernel_state[:2].copy()

    def step(self, f: float) -> NDArray[np.float64]:
        """Process the sample f_k [signal unit] at t_k.

        Returns
        -------
        ndarray, shape (2,)
            [x1_hat, x2_hat]: the estimates of f(t_k) and f'(t_k) [signal unit,
            signal unit / s], as named by :attr:`channel_names`.
        """
        levant_step(self.kernel_state, self.kernel_params, float(f))
        return self.kernel_state[:2].copy()

    def batch(self, f: ArrayLike) -> NDArray[np.float64]:
        """Samples f_0..f_N-1 (N,) -> (N, 2) estimates; identical to repeated :meth:`step`."""
        samples = np.ascontiguousarray(np.asarray(f, dtype=float).reshape(-1))
        out = np.empty((samples.size, 2))
        levant_batch(self.kernel_state, self.kernel_params, samples, out)
        return out
