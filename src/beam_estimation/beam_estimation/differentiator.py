"""First-order robust exact differentiator of Levant, (3.3), in two discretisations.

The continuous differentiator (3.3), for a signal f whose second derivative is bounded,
|f''| <= Lb, with sigma = z0 - f, is

    z0' = -alpha1 |sigma|^(1/2) sign(sigma) + z1,
    z1' = -alpha2 sign(sigma),

(the thesis writes the second line as -alpha2 sign(z1 - z0'), which has the sign of sigma,
so it is the same system). Levant's gains alpha1 = 1.5 Lb^(1/2), alpha2 = 1.1 Lb are the
defaults. Theorem 3.1: with noise |f - f0| <= eps the errors settle in finite time to
|z0 - f0| <= mu1 eps and |z1 - f0'| <= mu2 eps^(1/2); sampled at period tau without noise
the derivative error is O(tau).

Two discretisations are offered (:data:`VARIANTS`):

``'explicit'``
    Explicit Euler, the form the thesis simulates,
    z_k = z_k-1 + tau F(z_k-1, f_k-1). The sign function switches every sample once the
    sliding set is reached, so z1 chatters with an amplitude of order alpha2 tau. The
    estimate at t_k uses the samples up to f_k-1.

``'implicit'`` (default)
    Backward (implicit) Euler of the set-valued system, z_k = z_k-1 + tau F(z_k, f_k) with
    sign(0) = [-1, 1], as in Brogliato, Polyakov and Efimov, "The implicit discretization
    of the super-twisting sliding-mode control algorithm", IEEE TAC 65(8), 2020, and
    Seeber and Andritsch, "Proper implicit discretization of the super-twisting
    controller", Automatica 173, 2025. It has a unique solution in closed form. With
    s in Sign(sigma_k), sigma_k = z0_k - f_k and the prediction
    p = z0_k-1 + tau z1_k-1 - f_k, the two lines give

        z1_k = z1_k-1 - tau alpha2 s,
        sigma_k + (tau alpha1 |sigma_k|^(1/2) + tau^2 alpha2) s = p.

    The left side is a strictly increasing (maximal monotone) function of sigma_k, so:

    - if |p| <= tau^2 alpha2 (the discrete sliding set): sigma_k = 0, z0_k = f_k and
      s = p / (tau^2 alpha2), a value in [-1, 1];
    - otherwise sign(sigma_k) = sign(p) = s and r = |sigma_k|^(1/2) solves the quadratic
      r^2 + tau alpha1 r - (|p| - tau^2 alpha2) = 0, whose positive root is
      r = 2 (|p| - tau^2 alpha2) / (tau alpha1 + ((tau alpha1)^2 + 4 (|p| - tau^2 alpha2))^(1/2))
      (written without cancellation); then z0_k = f_k + s r^2.

    In the sliding set z1_k = (f_k - f_k-1) / tau, the backward difference: no chattering,
    error tau |f''| / 2 (a half-sample lag, see :class:`~beam_estimation.one_mode.OneModeChain`),
    and for f = c0 + c1 t it reaches z1 = c1 exactly in finite time. The estimate at t_k
    uses f_k.

Time convention (shared by the estimators of this package): call k advances the state from
t_k-1 to t_k and then uses the sample f_k; at k = 0 nothing is advanced and the state
starts at z0 = f_0, z1 = ``initial_derivative`` (0: a beam released from rest).
"""

from __future__ import annotations

from dataclasses import dataclass
import math

import numpy as np
from numpy.typing import ArrayLike, NDArray

VARIANTS = ('implicit', 'explicit')
"""The discretisations of (3.3) that :class:`LevantDifferentiator` implements."""

LEVANT_ALPHA1_FACTOR = 1.5
"""alpha1 = 1.5 Lb^(1/2) by default (Levant 1998)."""

LEVANT_ALPHA2_FACTOR = 1.1
"""alpha2 = 1.1 Lb by default (Levant 1998)."""


def _positive(name: str, value: float) -> float:
    value = float(value)
    if not (math.isfinite(value) and value > 0.0):
        raise ValueError(f'{name} must be finite and > 0, got {value}')
    return value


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
    rejected_updates : int
        Samples refused because the input or the update was not finite; a refused sample
        leaves the state as it was.
    """

    def __init__(self, sample_period_s: float, lipschitz_bound: float,
                 alpha1: float | None = None, alpha2: float | None = None,
                 variant: str = 'implicit', *, signal_unit: str = 'm',
                 initial_derivative: float = 0.0) -> None:
        self.sample_period_s = _positive('sample_period_s', sample_period_s)
        self.lipschitz_bound = _positive('lipschitz_bound', lipschitz_bound)
        self.alpha1 = (LEVANT_ALPHA1_FACTOR * math.sqrt(self.lipschitz_bound)
                       if alpha1 is None else _positive('alpha1', alpha1))
        self.alpha2 = (LEVANT_ALPHA2_FACTOR * self.lipschitz_bound
                       if alpha2 is None else _positive('alpha2', alpha2))
        if variant not in VARIANTS:
            raise ValueError(f'variant must be one of {list(VARIANTS)}, got {variant!r}')
        self.variant = variant
        if not math.isfinite(float(initial_derivative)):
            raise ValueError(f'initial_derivative must be finite, got {initial_derivative}')
        self.initial_derivative = float(initial_derivative)
        self.channel_names: tuple[str, ...] = (
            f'x1_hat_{signal_unit}', f'x2_hat_{signal_unit}_per_s')
        tau = self.sample_period_s
        self._tau_alpha1 = tau * self.alpha1
        self._tau_alpha2 = tau * self.alpha2
        self._sliding_width = tau * tau * self.alpha2
        self.rejected_updates = 0
        self.reset()

    @classmethod
    def from_settings(cls, sample_period_s: float, settings: DifferentiatorSettings,
                      **kwargs: object) -> LevantDifferentiator:
        """Build from a :class:`DifferentiatorSettings`; ``kwargs`` go to the constructor."""
        return cls(sample_period_s, settings.lipschitz_bound, settings.alpha1,
                   settings.alpha2, settings.variant, **kwargs)  # type: ignore[arg-type]

    def reset(self, keep_parameters: bool = False) -> None:
        """Forget the signal: the next sample is k = 0.

        Parameters
        ----------
        keep_parameters : bool
            Accepted for the common estimator interface; the differentiator has no
            estimated parameters, so it changes nothing.
        """
        del keep_parameters
        self._z0 = 0.0
        self._z1 = self.initial_derivative
        self._previous = 0.0
        self.sample_index = 0
        self.in_sliding_set = False

    @property
    def state(self) -> NDArray[np.float64]:
        """[z0, z1] after the last accepted sample [signal unit, signal unit / s]."""
        return np.array([self._z0, self._z1])

    def _advance(self, f: float) -> None:
        """Process the sample f_k (scalar core shared by :meth:`step` and :meth:`batch`)."""
        if not math.isfinite(f):
            self.rejected_updates += 1
            return
        if self.sample_index == 0:
            self._z0 = f
            self._z1 = self.initial_derivative
            self._previous = f
            self.sample_index = 1
            return
        z0 = self._z0
        z1 = self._z1
        if self.variant == 'implicit':
            p = z0 + self.sample_period_s * z1 - f
            excess = abs(p) - self._sliding_width
            if excess <= 0.0:
                new_z0 = f
                new_z1 = z1 - self._tau_alpha2 * (p / self._sliding_width)
                sliding = True
            else:
                root = 2.0 * excess / (self._tau_alpha1 + math.sqrt(
                    self._tau_alpha1 * self._tau_alpha1 + 4.0 * excess))
                sign = 1.0 if p > 0.0 else -1.0
                new_z0 = f + sign * root * root
                new_z1 = z1 - self._tau_alpha2 * sign
                sliding = False
        else:
            sigma = z0 - self._previous
            sign = (sigma > 0.0) - (sigma < 0.0)
            new_z0 = z0 + self.sample_period_s * (
                -self.alpha1 * math.sqrt(abs(sigma)) * sign + z1)
            new_z1 = z1 - self._tau_alpha2 * sign
            sliding = False
        if not (math.isfinite(new_z0) and math.isfinite(new_z1)):
            self.rejected_updates += 1
            return
        self._z0 = new_z0
        self._z1 = new_z1
        self._previous = f
        self.in_sliding_set = sliding
        self.sample_index += 1

    def step(self, f: float) -> NDArray[np.float64]:
        """Process the sample f_k [signal unit] at t_k.

        Returns
        -------
        ndarray, shape (2,)
            [x1_hat, x2_hat]: the estimates of f(t_k) and f'(t_k) [signal unit,
            signal unit / s], as named by :attr:`channel_names`.
        """
        self._advance(float(f))
        return np.array([self._z0, self._z1])

    def batch(self, f: ArrayLike) -> NDArray[np.float64]:
        """Samples f_0..f_N-1 (N,) -> (N, 2) estimates; identical to repeated :meth:`step`."""
        samples = np.asarray(f, dtype=float).reshape(-1)
        z0, z1, _ = self._advance_all(samples.tolist())
        out = np.empty((samples.size, 2))
        out[:, 0] = z0
        out[:, 1] = z1
        return out

    def _advance_all(self, samples: list[float]) -> tuple[list[float], list[float], list[int]]:
        """:meth:`_advance` over many samples, with the same arithmetic in one tight loop.

        Returns z0 and z1 after each sample and the positions of the refused samples.
        """
        z0s: list[float] = []
        z1s: list[float] = []
        refused: list[int] = []
        z0, z1, previous = self._z0, self._z1, self._previous
        index, sliding = self.sample_index, self.in_sliding_set
        tau = self.sample_period_s
        tau_alpha1, tau_alpha2, width = self._tau_alpha1, self._tau_alpha2, self._sliding_width
        tau_alpha1_sq = tau_alpha1 * tau_alpha1
        alpha1 = self.alpha1
        implicit = self.variant == 'implicit'
        isfinite, sqrt = math.isfinite, math.sqrt
        append0, append1 = z0s.append, z1s.append
        for position, value in enumerate(samples):
            if not isfinite(value):
                refused.append(position)
            elif index == 0:
                z0, z1, previous, index = value, self.initial_derivative, value, 1
            else:
                if implicit:
                    p = z0 + tau * z1 - value
                    excess = abs(p) - width
                    if excess <= 0.0:
                        new_z0 = value
                        new_z1 = z1 - tau_alpha2 * (p / width)
                        new_sliding = True
                    else:
                        root = 2.0 * excess / (tau_alpha1 + sqrt(tau_alpha1_sq + 4.0 * excess))
                        sign = 1.0 if p > 0.0 else -1.0
                        new_z0 = value + sign * root * root
                        new_z1 = z1 - tau_alpha2 * sign
                        new_sliding = False
                else:
                    sigma = z0 - previous
                    step_sign = (sigma > 0.0) - (sigma < 0.0)
                    new_z0 = z0 + tau * (-alpha1 * sqrt(abs(sigma)) * step_sign + z1)
                    new_z1 = z1 - tau_alpha2 * step_sign
                    new_sliding = False
                if isfinite(new_z0) and isfinite(new_z1):
                    z0, z1, previous, sliding = new_z0, new_z1, value, new_sliding
                    index += 1
                else:
                    refused.append(position)
            append0(z0)
            append1(z1)
        self._z0, self._z1, self._previous = z0, z1, previous
        self.sample_index, self.in_sliding_set = index, sliding
        self.rejected_updates += len(refused)
        return z0s, z1s, refused
