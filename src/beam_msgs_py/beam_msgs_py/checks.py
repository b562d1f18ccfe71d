"""Validators for settings and parameters: one definition each, shared by every package.

Each returns the checked value as a plain Python type or raises ``ValueError`` naming the
setting and the value it got.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
import math
import numbers
from typing import cast

import numpy as np
from numpy.typing import ArrayLike, NDArray


def finite_number(name: str, value: object) -> float:
    """``value`` as a finite float (bool and non-numbers are refused)."""
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        raise ValueError(f'{name} must be a finite number, got {value!r}')
    number = float(value)
    if not math.isfinite(number):
        raise ValueError(f'{name} must be finite, got {value!r}')
    return number


def positive_number(name: str, value: object) -> float:
    """``value`` as a finite float > 0."""
    number = finite_number(name, value)
    if number <= 0.0:
        raise ValueError(f'{name} must be > 0, got {value!r}')
    return number


def nonnegative_number(name: str, value: object) -> float:
    """``value`` as a finite float >= 0."""
    number = finite_number(name, value)
    if number < 0.0:
        raise ValueError(f'{name} must be >= 0, got {value!r}')
    return number


def integer_in_range(name: str, value: object, low: int, high: int) -> int:
    """``value`` as an int in ``low..high`` (bool refused)."""
    if isinstance(value, bool) or not isinstance(value, numbers.Integral) or not (
            low <= int(value) <= high):
        raise ValueError(f'{name} must be an integer in {low}..{high}, got {value!r}')
    return int(value)


def finite_tuple(name: str, value: object, size: int | None = None) -> tuple[float, ...]:
    """``value`` as a tuple of finite floats, of ``size`` entries when given."""
    try:
        items = tuple(cast(Iterable[object], value))
    except TypeError:
        raise ValueError(f'{name} must be a sequence of numbers, got {value!r}') from None
    if size is not None and len(items) != size:
        raise ValueError(f'{name} must have {size} entries, got {value!r}')
    return tuple(finite_number(name, item) for item in items)


def finite_pair(name: str, value: object) -> tuple[float, float]:
    """``value`` as a pair of finite floats."""
    first, second = finite_tuple(name, value, 2)
    return first, second


def positive_tuple(name: str, value: object, size: int | None = None) -> tuple[float, ...]:
    """``value`` as a non-empty tuple of finite floats > 0; a scalar counts as one entry."""
    items = (value,) if isinstance(value, numbers.Real) else value
    numbers_ = finite_tuple(name, items, size)
    if not numbers_ or any(item <= 0.0 for item in numbers_):
        raise ValueError(f'{name} must hold finite numbers > 0, got {value!r}')
    return numbers_


def positive_vector(name: str, value: ArrayLike, size: int) -> NDArray[np.float64]:
    """``value`` as a float array of shape (size,), finite and > 0; a scalar is broadcast."""
    array = np.array(value, dtype=float)
    if array.ndim == 0:
        array = np.full(size, float(array))
    if array.shape != (size,):
        raise ValueError(f'{name} must be a scalar or have shape ({size},), got {array.shape}')
    if not np.all(np.isfinite(array) & (array > 0.0)):
        raise ValueError(f'{name} must be finite and > 0, got {array.tolist()}')
    return array


def one_of(name: str, value: object, choices: Sequence[str]) -> str:
    """``value`` if it is one of ``choices``."""
    if value not in choices:
        raise ValueError(f'{name} must be one of {", ".join(map(repr, choices))}, '
                         f'got {value!r}')
    return str(value)


def same_length(y: ArrayLike, u: ArrayLike) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Output and input samples as flat float arrays of one length."""
    ys = np.asarray(y, dtype=float).reshape(-1)
    us = np.asarray(u, dtype=float).reshape(-1)
    if ys.shape != us.shape:
        raise ValueError(f'y and u must have the same length, got {ys.size} and {us.size}')
    return ys, us
