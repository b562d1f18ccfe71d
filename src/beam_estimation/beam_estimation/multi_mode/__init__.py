"""Multi-mode input/output parameter estimation of Ch. 4, (4.2)-(4.27).

The tip transfer function (4.4) filtered by 1/Lambda(s) is the regression y = Theta^T Psi
(4.7)-(4.8) (:mod:`.parameterisation`); :class:`IORegressor` computes Psi from the samples
(:mod:`.regressor`); :class:`MultiModeEstimator` (:mod:`.estimator`) runs the adaptive law
(4.20), the gradient law (4.26) or least squares (4.27) on it (:mod:`.laws`, numba kernels
with LAPACK from :mod:`.lapack`) and extracts omega_i, zeta_i and b_bar_i by (4.9)-(4.11)
(:mod:`.extraction`). Gains and settings are in :mod:`.gains`. The design (time
convention, output hold, integrals, gains of 1e22-1e24, the exact and implicit updates,
freezing) is described in docs/estimation-multi-mode.md.
"""

from beam_estimation.multi_mode.estimator import compile_kernels, MultiModeEstimator
from beam_estimation.multi_mode.extraction import (
    extract_modal_parameters,
    MAX_DAMPING_RATIO,
    ModalEstimate,
    ModalExtractor,
    quartic_factors,
    quartic_factors_one,
)
from beam_estimation.multi_mode.gains import (
    AdaptiveGains,
    EstimatorSettings,
    GradientGains,
    LeastSquaresGains,
    MethodGains,
    thesis_gains,
)
from beam_estimation.multi_mode.parameterisation import (
    default_tip_mode_shape_values,
    filter_coefficients,
    MAX_MODES,
    METHODS,
    parameter_count,
    parameter_names,
    parameters_from_transfer_function,
    transfer_function_from_parameters,
)
from beam_estimation.multi_mode.regressor import HOLD_ORDERS, IORegressor
from beam_estimation.multi_mode.side_by_side import batch_side_by_side, MultiModeSideBySide

__all__ = [
    'AdaptiveGains', 'EstimatorSettings', 'GradientGains', 'HOLD_ORDERS', 'IORegressor',
    'LeastSquaresGains', 'MAX_DAMPING_RATIO', 'MAX_MODES', 'METHODS', 'MethodGains',
    'ModalEstimate', 'ModalExtractor', 'MultiModeEstimator', 'MultiModeSideBySide',
    'batch_side_by_side', 'compile_kernels',
    'default_tip_mode_shape_values', 'extract_modal_parameters', 'filter_coefficients',
    'parameter_count', 'parameter_names', 'parameters_from_transfer_function',
    'quartic_factors', 'quartic_factors_one', 'thesis_gains',
    'transfer_function_from_parameters',
]
