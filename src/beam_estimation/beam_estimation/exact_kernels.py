"""Compiled forms of :mod:`beam_estimation.exact_steps` for the per-sample kernels.

The functions of ``exact_steps`` are plain ``math`` on floats; here the same functions are
compiled by numba, so that the one-mode kernel calls the very code the Ch. 6 controller
calls from Python. ``adaptation_step_2x2`` calls ``exp_or_inf`` and ``phi1``; it is compiled
with those two names bound to their compiled forms (numba resolves a callee through the
function's globals, and a plain Python function cannot be called from compiled code).
"""

from __future__ import annotations

import types
from typing import Any, Callable

import numba

from beam_estimation import exact_steps

exp_or_inf = numba.njit(cache=True)(exact_steps.exp_or_inf)
phi1 = numba.njit(cache=True)(exact_steps.phi1)
lambda_min_2x2 = numba.njit(cache=True)(exact_steps.lambda_min_2x2)
forgetting_trapezoid = numba.njit(cache=True)(exact_steps.forgetting_trapezoid)


def _calling_compiled(function: Callable[..., Any], **compiled: Any) -> Callable[..., Any]:
    """``function`` itself (same code object), its named callees replaced by compiled ones."""
    namespace = dict(function.__globals__, **compiled)
    return types.FunctionType(function.__code__, namespace, function.__name__,
                              function.__defaults__, function.__closure__)


adaptation_step_2x2 = numba.njit(cache=True)(_calling_compiled(
    exact_steps.adaptation_step_2x2, exp_or_inf=exp_or_inf, phi1=phi1))
