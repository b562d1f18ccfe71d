"""Estimators of the lumped unknown dynamics Fw of the one-mode beam model, Chapter 5.

A façade over :mod:`beam_estimation.unknown_dynamics_model` (the nominal model (5.3), the
bound of Lemma 5.1, the shared sampled interface), :mod:`beam_estimation.usde` (5.4)-(5.5),
:mod:`beam_estimation.eso` (5.20)-(5.21) and :mod:`beam_estimation.rbfnn` (5.13)-(5.19).
"""

from beam_estimation.eso import ExtendedStateObserver
from beam_estimation.rbfnn import RBFNetworkEstimator, THESIS_RBF_CENTRES
from beam_estimation.unknown_dynamics_model import NominalModel, usde_error_bound
from beam_estimation.usde import USDE

__all__ = ['ExtendedStateObserver', 'NominalModel', 'RBFNetworkEstimator',
           'THESIS_RBF_CENTRES', 'USDE', 'usde_error_bound']
