"""The flat state of the multi-mode kernels: three arrays and the indices into them.

A regressor or estimator is ``ints`` (int64: sizes, counters, offsets), ``config`` (float:
coefficients fixed at construction) and ``state`` (float: what a sample changes). The
numba kernels take these three arrays, so that a call from Python passes three arguments
and pickling, copying and resetting are those of plain arrays. The names below are indices
into ``ints`` (sizes, counters, offsets of arrays), ``config`` (``F_*``) and ``state``
(``S_*``); :class:`Packer` assigns the offsets.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

# Sizes and counters in ``ints``.
N, P, ORDER, HOLD, METHOD, LEVELS, MEMORY, SYMMETRIC, MODAL_EVERY = range(9)
SAMPLE, MODAL_VALID, FROZEN, REJECTED, HAS_EXTRACTED = range(9, 14)
# Offsets in ``config``.
O_COUPLING, O_INPUT, O_HOLD_TABLE, O_PSI_COEF, O_DECAYS = range(14, 19)
O_INVERSE_GAMMA, O_GRADIENT, O_K, O_SHAPES = range(19, 23)
# Offsets in ``state``.
O_CHAIN, O_LAGS, O_PSI, O_OUTER, O_STACK, O_THETA, O_MODAL = range(23, 30)
O_EXTRACTED_THETA, O_EXTRACTED_MODAL = range(30, 32)
# Offset in ``ints``.
O_PSI_INDEX = 32
INT_HEADER = 33

# Scalars in ``config``.
F_DECAY, F_HALF_DT, F_DT, F_ADAPTATION, F_THRESHOLD = range(5)
CONFIG_HEADER = 5

# Scalars in ``state``.
S_LAMBDA_P, S_LEVEL = range(2)
STATE_HEADER = 2

ADAPTIVE, GRADIENT, LEAST_SQUARES = range(3)
METHOD_CODES = {'adaptive': ADAPTIVE, 'gradient': GRADIENT, 'ls': LEAST_SQUARES}


class Packer:
    """Builds one flat array from a header of scalars and appended arrays."""

    def __init__(self, header: int, dtype: type = np.float64) -> None:
        self._parts: list[NDArray] = [np.zeros(header, dtype=dtype)]
        self._size = header
        self._dtype = dtype

    def add(self, values: ArrayLike) -> int:
        """Append ``values`` (flattened); returns their offset."""
        array: NDArray = np.ascontiguousarray(values, dtype=self._dtype).reshape(-1)
        offset = self._size
        self._parts.append(array)
        self._size += array.size
        return offset

    def array(self) -> NDArray:
        """The flat array (a new one)."""
        return np.concatenate(self._parts)
