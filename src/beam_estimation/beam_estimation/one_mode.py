"""The one-mode estimator of Ch. 3: settings, estimator and differentiator chain.

A façade over :mod:`beam_estimation.one_mode_gains` (settings, filter coefficients),
:mod:`beam_estimation.one_mode_estimator` (the adaptive law (3.5)-(3.9)) and
:mod:`beam_estimation.one_mode_chain` (differentiator + estimator on the tip signal).
"""

from beam_estimation.one_mode_chain import OneModeChain
from beam_estimation.one_mode_estimator import exact_adaptation_step, OneModeEstimator
from beam_estimation.one_mode_gains import (
    ESTIMATE_CHANNELS,
    FILTER_METHODS,
    filter_weights,
    LAWS,
    OneModeGains,
    TIP_MODE_SHAPE,
    WARMUP_FILTER_CONSTANTS,
)

__all__ = ['ESTIMATE_CHANNELS', 'exact_adaptation_step', 'FILTER_METHODS', 'filter_weights',
           'LAWS', 'OneModeChain', 'OneModeEstimator', 'OneModeGains', 'TIP_MODE_SHAPE',
           'WARMUP_FILTER_CONSTANTS']
