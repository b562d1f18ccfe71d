"""The controllers' public names in one place: settings, the laws and their results.

The code lives in :mod:`beam_control.settings`, :mod:`beam_control.laws`,
:mod:`beam_control.adaptive`, :mod:`beam_control.filters` and :mod:`beam_control.results`;
docs/control-design.md describes the design.
"""

from beam_control.laws import VibrationController
from beam_control.results import ControlBatch, ControlStep
from beam_control.settings import (
    ADAPTIVE_WARMUP_FILTER_CONSTANTS,
    ControllerSettings,
    ESTIMATOR_LAWS,
    LAWS,
    MAX_ADAPTATION_GAIN,
    MAX_SURFACE_GAIN,
    one_mode_model_from_modal,
    RUNTIME_GAINS,
)

__all__ = [
    'ADAPTIVE_WARMUP_FILTER_CONSTANTS', 'ControlBatch', 'ControllerSettings', 'ControlStep',
    'ESTIMATOR_LAWS', 'LAWS', 'MAX_ADAPTATION_GAIN', 'MAX_SURFACE_GAIN',
    'one_mode_model_from_modal', 'RUNTIME_GAINS', 'VibrationController',
]
