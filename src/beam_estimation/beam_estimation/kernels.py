"""Compile every per-sample kernel of the estimators once, into numba's cache.

The kernels compile at their first call (seconds to a minute each; see
docs/estimation-one-mode-and-unknown-dynamics.md and docs/estimation-multi-mode.md).
``make setup`` runs ``python -m beam_estimation.kernels`` and so pays that once, and no node
or test pays it at its first sample.
"""

from __future__ import annotations

import sys
import time

import numpy as np


def compile_kernels() -> float:
    """Run each estimator's ``step`` and ``batch`` once; returns the seconds it took."""
    from beam_estimation.differentiator import DifferentiatorSettings
    from beam_estimation.multi_mode import compile_kernels as compile_multi_mode_kernels
    from beam_estimation.one_mode import OneModeChain, OneModeEstimator
    from beam_estimation.unknown_dynamics import (
        ExtendedStateObserver,
        RBFNetworkEstimator,
        USDE,
    )
    from beam_estimation.velocity import VelocitySource

    start = time.perf_counter()
    zeros = np.zeros(2)
    for source in ('euler', 'levant'):
        velocity = VelocitySource(1e-3, source)
        velocity.step(0.0)
        velocity.advance(0.0)
        velocity.batch(zeros)
    chain = OneModeChain(1e-3, 1.0, DifferentiatorSettings(1.0))
    chain.step(0.0, 0.0)
    chain.batch(zeros, zeros)
    estimator = OneModeEstimator(1e-3, 1.0)
    estimator.step(0.0, 0.0, 0.0)
    estimator.batch(zeros, zeros, zeros)
    for build in (USDE, ExtendedStateObserver, RBFNetworkEstimator):
        sampled = build(1e-3)
        sampled.step(0.0, 0.0, 0.0)
        sampled.batch(zeros, zeros, zeros)
    ExtendedStateObserver(1e-3, use_measured_velocity=True).step(0.0, 0.0, 0.0)
    compile_multi_mode_kernels()
    return time.perf_counter() - start


def main() -> int:
    """Entry point of ``python -m beam_estimation.kernels``."""
    print(f'estimator kernels ready in {compile_kernels():.1f} s')
    return 0


if __name__ == '__main__':
    sys.exit(main())
