"""The multi-mode estimator of Ch. 4: Theta_hat of (4.8) by (4.20), (4.26) or (4.27), and
omega_i, zeta_i, b_bar_i by (4.9)-(4.11), one sample at a time or over arrays."""

from __future__ import annotations

import math

from beam_msgs_py.checks import one_of, positive_number, positive_tuple, same_length
import numpy as np
from numpy.typing import ArrayLike, NDArray

from beam_estimation.multi_mode import layout as at
from beam_estimation.multi_mode.extraction import ModalExtractor
from beam_estimation.multi_mode.gains import (
    AdaptiveGains,
    EstimatorSettings,
    GAIN_TYPES,
    GradientGains,
    MethodGains,
    thesis_gains,
)
from beam_estimation.multi_mode.laws import layer_count, run_samples
from beam_estimation.multi_mode.layout import Packer
from beam_estimation.multi_mode.parameterisation import (
    check_modes,
    FloatArray,
    METHODS,
    parameter_names,
)
from beam_estimation.multi_mode.regressor import pack_regressor

IntArray = NDArray[np.int64]


class MultiModeEstimator:
    """Online estimate of Theta of (4.8) and of omega_i, zeta_i, b_bar_i, Ch. 4.

    Parameters
    ----------
    n_modes : int
        Number of modes n, 1..3.
    sample_period_s : float
        dt [s], > 0.
    filter_pole_rad_s : float
        lambda of Lambda(s) = (s + lambda)^(2n) [rad/s], > 0; 100 in Section 4.4.1.
    method : str
        ``'adaptive'`` (4.20), ``'gradient'`` (4.26) or ``'ls'`` (4.27).
    gains : AdaptiveGains, GradientGains or LeastSquaresGains, optional
        Of the type that matches ``method``; None: :func:`thesis_gains`.
    settings : EstimatorSettings
        l, Theta_hat(0), output hold, freezing policy, W_i(L), extraction schedule.

    Attributes
    ----------
    channel_names : tuple of str
        Theta_hat in (4.8) order, then ``omega{i}_rad_per_s``, ``zeta{i}``,
        ``b_bar{i}_m_per_s2_V`` for i = 1..n, then ``lambda_min_P`` (lambda_min(P) of
        (4.12)), ``excitation_level`` (the monitored lambda_min), ``modal_valid`` (1 or 0)
        and ``adaptation_frozen`` (1 or 0).
    """

    def __init__(self, n_modes: int, sample_period_s: float, filter_pole_rad_s: float = 100.0,
                 method: str = 'adaptive', gains: MethodGains | None = None,
                 settings: EstimatorSettings = EstimatorSettings()) -> None:
        n = check_modes(n_modes)
        one_of('method', method, METHODS)
        if not isinstance(settings, EstimatorSettings):
            raise ValueError(
                f'settings must be an EstimatorSettings, got {type(settings).__name__}')
        dt = self.sample_period_s = positive_number('sample_period_s', sample_period_s)
        self.filter_pole_rad_s = positive_number('filter_pole_rad_s', filter_pole_rad_s)
        self.n_modes, self.method, self.settings = n, method, settings
        p = self.parameter_count = 4 * n - 1
        gains = thesis_gains(method, n) if gains is None else gains
        expected = GAIN_TYPES[method]
        if not isinstance(gains, expected):
            raise ValueError(f'gains must be a {expected.__name__} for method {method!r}, '
                             f'got {type(gains).__name__}')
        self.gains = gains
        theta0 = (np.zeros(p) if settings.initial_parameters is None
                  else np.array(settings.initial_parameters, dtype=float))
        if theta0.shape != (p,):
            raise ValueError(f'settings.initial_parameters needs {p} entries, '
                             f'got {theta0.size}')
        shapes = settings.tip_mode_shape_values
        if shapes is not None and len(shapes) != n:
            raise ValueError(
                f'settings.tip_mode_shape_values needs {n} entries, got {len(shapes)}')
        self._extractor = ModalExtractor(n, self.filter_pole_rad_s, shapes)
        ints = Packer(at.INT_HEADER, np.int64)
        config = Packer(at.CONFIG_HEADER)
        state = Packer(at.STATE_HEADER)
        entries, decay = pack_regressor(n, dt, self.filter_pole_rad_s,
                                        settings.output_hold_order, ints, config, state)
        decays = [math.exp(-settings.forgetting_rate_per_s * dt)]
        monitor = settings.monitor_forgetting_rate_per_s
        if monitor is not None:
            decays.append(math.exp(-monitor * dt))
        levels = len(decays)
        inverse_gamma = np.ones(p)
        gradient = np.zeros(p)
        initial_memory = None
        adaptation = 0.0
        symmetric = True
        if isinstance(gains, AdaptiveGains):
            gamma = np.array(positive_tuple('gains.adaptation_gain', gains.adaptation_gain))
            if gamma.size not in (1, p):
                raise ValueError(f'gains.adaptation_gain needs 1 or {p} entries, '
                                 f'got {gamma.size}')
            inverse_gamma = 1.0 / np.broadcast_to(gamma, (p,))
            symmetric = bool(np.all(inverse_gamma == inverse_gamma[0]))
            adaptation = float(gamma[0]) * dt
            initial_memory = 1.0 / self._vector('gains.initial_gain', gains.initial_gain)
            decays.append(math.exp(-gains.gain_forgetting_rate_per_s * dt))
        elif isinstance(gains, GradientGains):
            gradient = self._vector('gains.adaptation_gain', gains.adaptation_gain)
        else:
            initial_memory = 1.0 / self._vector('gains.initial_covariance',
                                                gains.initial_covariance)
            decays.append(1.0)
        entries.update({
            at.METHOD: at.METHOD_CODES[method], at.LEVELS: levels,
            at.MEMORY: levels if initial_memory is not None else -1,
            at.SYMMETRIC: int(symmetric), at.MODAL_EVERY: settings.modal_every_n_samples,
            at.O_DECAYS: config.add(decays), at.O_INVERSE_GAMMA: config.add(inverse_gamma),
            at.O_GRADIENT: config.add(gradient), at.O_K: config.add(self._extractor.k),
            at.O_SHAPES: config.add(self._extractor.shapes),
            at.O_OUTER: state.add(np.zeros((p + 1) * p)),
            at.O_STACK: state.add(np.zeros(len(decays) * (p + 1) * p)),
            at.O_THETA: state.add(theta0), at.O_MODAL: state.add(np.zeros(3 * n)),
            at.O_EXTRACTED_THETA: state.add(np.zeros(p)),
            at.O_EXTRACTED_MODAL: state.add(np.zeros(3 * n + 1))})
        self.bind(ints.array()[None, :], config.array()[None, :], state.array()[None, :])
        for key, value in entries.items():
            self._ints[key] = value
        self._config[at.F_DECAY] = decay
        self._config[at.F_HALF_DT] = 0.5 * dt
        self._config[at.F_DT] = dt
        self._config[at.F_ADAPTATION] = adaptation
        self._config[at.F_THRESHOLD] = settings.freeze_threshold
        self._initial_memory = initial_memory
        self._theta0 = theta0
        self.channel_names: tuple[str, ...] = (
            parameter_names(n)
            + tuple(f'omega{i}_rad_per_s' for i in range(1, n + 1))
            + tuple(f'zeta{i}' for i in range(1, n + 1))
            + tuple(f'b_bar{i}_m_per_s2_V' for i in range(1, n + 1))
            + ('lambda_min_P', 'excitation_level', 'modal_valid', 'adaptation_frozen'))
        self._row = np.empty((1, 1, len(self.channel_names)))
        self._one_y = np.empty(1)
        self._one_u = np.empty(1)
        self.reset()

    def kernel_arrays(self) -> tuple[IntArray, FloatArray, FloatArray]:
        """(ints, config, state): the flat arrays the kernels take (see :mod:`.layout`)."""
        return self._ints, self._config, self._state

    def bind(self, ints: IntArray, config: FloatArray, state: FloatArray) -> None:
        """Keep the kernel arrays in rows (1, width) of larger arrays (the rows of laws run
        side by side), which must hold this estimator's values at the front."""
        self._rows = (ints, config, state)

    # The flat arrays are views of the rows, not attributes of their own, so that a copy or
    # a pickle of the estimator keeps one state.
    @property
    def _ints(self) -> IntArray:
        return self._rows[0][0]

    @property
    def _config(self) -> FloatArray:
        return self._rows[1][0]

    @property
    def _state(self) -> FloatArray:
        return self._rows[2][0]

    def shares_filters_with(self, other: MultiModeEstimator) -> bool:
        """Whether the filters and P, Q, the monitor of ``other`` are set up as ours (the
        condition for running side by side in one kernel call)."""
        mine, theirs = self._ints, other._ints
        if (mine[at.N], mine[at.HOLD], mine[at.LEVELS]) != (
                theirs[at.N], theirs[at.HOLD], theirs[at.LEVELS]):
            return False
        order, width = int(mine[at.ORDER]), int(mine[at.HOLD]) + 1
        regions = [(at.O_COUPLING, order * order), (at.O_INPUT, order),
                   (at.O_HOLD_TABLE, width * order * width),
                   (at.O_PSI_COEF, self.parameter_count * order),
                   (at.O_DECAYS, int(mine[at.LEVELS]))]
        same = bool(self._config[at.F_DECAY] == other._config[at.F_DECAY]
                    and self._config[at.F_HALF_DT] == other._config[at.F_HALF_DT])
        for offset, count in regions:
            a, b = int(mine[offset]), int(theirs[offset])
            same = same and np.array_equal(self._config[a:a + count],
                                           other._config[b:b + count])
        return same

    def _vector(self, name: str, values: tuple[float, ...]) -> FloatArray:
        items = np.array(positive_tuple(name, values))
        if items.shape != (self.parameter_count,):
            raise ValueError(f'{name} needs {self.parameter_count} entries, got {items.size}')
        return items

    def _view(self, offset: int, size: int) -> FloatArray:
        start = int(self._ints[offset])
        return self._state[start:start + size]

    def reset(self, keep_parameters: bool = False) -> None:
        """Restart at k = 0: zero filters, P = Q = 0, H^-1 = H(0)^-1, Gamma2^-1 = Gamma2(0)^-1.

        Parameters
        ----------
        keep_parameters : bool
            Keep Theta_hat and the last valid modal values instead of restoring Theta_hat(0);
            the least-squares prior is then centred on the kept Theta_hat.
        """
        n, p = self.n_modes, self.parameter_count
        ints = self._ints
        theta = self._view(at.O_THETA, p).copy()
        modal = self._view(at.O_MODAL, 3 * n).copy()
        valid = int(ints[at.MODAL_VALID])
        order, hold = 2 * n, self.settings.output_hold_order
        layers = int(layer_count(ints))
        for offset, size in ((at.O_CHAIN, 2 * order), (at.O_LAGS, hold), (at.O_PSI, p),
                             (at.O_OUTER, (p + 1) * p), (at.O_STACK, layers * (p + 1) * p),
                             (at.O_EXTRACTED_THETA, p), (at.O_EXTRACTED_MODAL, 3 * n + 1)):
            self._view(offset, size)[:] = 0.0
        if not keep_parameters:
            theta, modal, valid = self._theta0.copy(), np.zeros(3 * n), 0
        self._view(at.O_THETA, p)[:] = theta
        stack = self._view(at.O_STACK, layers * (p + 1) * p).reshape(layers, p + 1, p)
        memory = int(ints[at.MEMORY])
        if memory >= 0:
            assert self._initial_memory is not None
            stack[memory, np.arange(p), np.arange(p)] = self._initial_memory
            if self.method == 'ls':
                stack[memory, p] = self._initial_memory * theta      # Gamma2^-1 Theta_hat
        self._state[at.S_LAMBDA_P] = self._state[at.S_LEVEL] = 0.0
        ints[at.SAMPLE] = ints[at.HAS_EXTRACTED] = 0
        ints[at.FROZEN] = int(0.0 < self.settings.freeze_threshold)
        extracted, ok = self._extractor.one(theta)
        if ok:
            modal, valid = np.array(extracted), 1
        self._view(at.O_MODAL, 3 * n)[:] = modal
        ints[at.MODAL_VALID] = valid

    @property
    def sample_index(self) -> int:
        """Index k of the next sample."""
        return int(self._ints[at.SAMPLE])

    @property
    def rejected_updates(self) -> int:
        """Samples refused (non-finite y or u, or filters or memories that would overflow:
        nothing changes) plus parameter updates refused (a non-finite Theta_hat, or a law's
        system LAPACK cannot solve: Theta_hat is kept). Not cleared by :meth:`reset`."""
        return int(self._ints[at.REJECTED])

    @property
    def modal_valid(self) -> bool:
        """Whether the last extraction succeeded (else the last valid values repeat)."""
        return bool(self._ints[at.MODAL_VALID])

    @property
    def frozen(self) -> bool:
        """Whether adaptation was frozen at the last sample."""
        return bool(self._ints[at.FROZEN])

    @property
    def lambda_min_p(self) -> float:
        """lambda_min(P) after the last accepted sample."""
        return float(self._state[at.S_LAMBDA_P])

    @property
    def excitation_level(self) -> float:
        """The monitored lambda_min after the last accepted sample."""
        return float(self._state[at.S_LEVEL])

    @property
    def parameters(self) -> FloatArray:
        """Theta_hat (4n - 1,) in (4.8) order."""
        return self._view(at.O_THETA, self.parameter_count).copy()

    def _stack(self) -> FloatArray:
        p = self.parameter_count
        layers = int(layer_count(self._ints))
        return self._view(at.O_STACK, layers * (p + 1) * p).reshape(layers, p + 1, p)

    @property
    def auxiliary_matrices(self) -> tuple[FloatArray, FloatArray]:
        """(P, Q) of (4.12) after the last accepted sample."""
        p = self.parameter_count
        stack = self._stack()
        return stack[0, :p].copy(), stack[0, p].copy()

    @property
    def inverse_gain(self) -> FloatArray | None:
        """H^-1 of (4.18) (adaptive), Gamma2^-1 of (4.27) (ls), None (gradient)."""
        memory = int(self._ints[at.MEMORY])
        return None if memory < 0 else self._stack()[memory, :self.parameter_count].copy()

    @property
    def output(self) -> FloatArray:
        """The last published vector (see :attr:`channel_names`)."""
        n = self.n_modes
        return np.concatenate([self.parameters, self._view(at.O_MODAL, 3 * n),
                               [self.lambda_min_p, self.excitation_level,
                                float(self.modal_valid), float(self.frozen)]])

    def step(self, y: float, u: float) -> FloatArray:
        """Process sample k and return the published vector (see :attr:`channel_names`).

        Parameters
        ----------
        y : float
            Tip displacement y_k [m] at t_k.
        u : float
            Piezo voltage [V] held over [t_(k-1), t_k) (unused at k = 0).
        """
        self._one_y[0] = y
        self._one_u[0] = u
        run_samples(*self._rows, self._one_y, self._one_u, self._row)
        return self._row[0, 0].copy()

    def step_list(self, y: float, u: float) -> list[float]:
        """:meth:`step` as a new list of floats (for a node, which packs floats)."""
        self._one_y[0] = y
        self._one_u[0] = u
        run_samples(*self._rows, self._one_y, self._one_u, self._row)
        return self._row[0, 0].tolist()

    def batch(self, y: ArrayLike, u: ArrayLike) -> FloatArray:
        """Outputs (N, len(channel_names)) for samples y (N,) [m], u (N,) [V]: the kernel of
        :meth:`step`, sample after sample."""
        ys, us = (np.ascontiguousarray(values) for values in same_length(y, u))
        out = np.empty((1, ys.size, len(self.channel_names)))
        run_samples(*self._rows, ys, us, out)
        return out[0]


def compile_kernels() -> None:
    """Compile (or load from numba's cache) every multi-mode kernel: run once at setup so
    that the first node start-up does not pay for the compilation."""
    from beam_estimation.multi_mode.extraction import extract_modal_parameters, quartic_factors
    from beam_estimation.multi_mode.regressor import IORegressor

    estimator = MultiModeEstimator(2, 1e-3)
    estimator.step(0.0, 0.0)
    estimator.batch([1e-3, 2e-3], [0.1, 0.1])
    IORegressor(1, 1e-3).batch([0.0, 1e-3], [0.0, 0.1])
    extract_modal_parameters(np.zeros((1, 7)), 2)
    quartic_factors([1.0], [2.0], [1.0], [0.5])
