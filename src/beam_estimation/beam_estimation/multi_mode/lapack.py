"""LAPACK on the small graded matrices of the multi-mode laws, callable from numba kernels.

The routines are scipy's public Cython LAPACK (:mod:`scipy.linalg.cython_lapack`): their
addresses (numba's ``get_cython_function_address``) are registered with LLVM under a name
(``llvmlite.binding.add_symbol``) that the kernels call as external functions, so that the
kernels can be cached. The same routines as ``scipy.linalg.lapack.dposv``/``dgesv``/
``dsygv``/``dgeev``, without a Python call per matrix.
Symmetric matrices are passed as they are (a C-ordered exactly symmetric matrix is its own
Fortran transpose), so the lower triangle LAPACK reads holds the same numbers.
"""

from __future__ import annotations

import math
from typing import Any

import llvmlite.binding
import numba
from numba import types
from numba.extending import get_cython_function_address
import numpy as np
from numpy.typing import NDArray


def _bind(name: str, arguments: int) -> Any:
    """LAPACK routine ``name`` (all arguments pointers, Fortran convention)."""
    symbol = f'beam_estimation_multi_mode_{name}'
    llvmlite.binding.add_symbol(
        symbol, get_cython_function_address('scipy.linalg.cython_lapack', name))
    return types.ExternalFunction(symbol, types.void(*([types.voidptr] * arguments)))


# dposv(uplo, n, nrhs, a, lda, b, ldb, info)
_dposv = _bind('dposv', 8)
# dgesv(n, nrhs, a, lda, ipiv, b, ldb, info)
_dgesv = _bind('dgesv', 8)
# dsygv(itype, jobz, uplo, n, a, lda, b, ldb, w, work, lwork, info)
_dsygv = _bind('dsygv', 12)

_LOWER = ord('L')
_NO_VECTORS = ord('N')


@numba.njit(cache=True)
def spd_solve(matrix: NDArray[np.float64], right: NDArray[np.float64]
              ) -> tuple[NDArray[np.float64], int]:
    """(A^-1 b, info) for symmetric positive definite A (p, p) by Cholesky (dposv, lower
    triangle); info != 0: not positive definite to working precision. Inputs are kept."""
    size = matrix.shape[0]
    a = matrix.copy()
    b = right.copy()
    uplo = np.array([_LOWER], dtype=np.uint8)
    ints = np.array([size, 1, 0], dtype=np.int32)           # n = lda = ldb, nrhs, info
    _dposv(uplo.ctypes, ints[0:].ctypes, ints[1:].ctypes, a.ctypes, ints[0:].ctypes,
           b.ctypes, ints[0:].ctypes, ints[2:].ctypes)
    return b, int(ints[2])


@numba.njit(cache=True)
def scaled_solve(matrix: NDArray[np.float64], right: NDArray[np.float64]
                 ) -> tuple[NDArray[np.float64], int]:
    """(A^-1 b, info) for a general graded A (p, p): LU with partial pivoting (dgesv) of the
    Jacobi-scaled D A D, D = diag(A)^-1/2, x = D (D A D)^-1 D b. info != 0 where A is
    singular or its diagonal is not positive."""
    size = matrix.shape[0]
    scale = np.empty(size)
    for i in range(size):
        if not matrix[i, i] > 0.0:
            return right.copy(), -1
        scale[i] = 1.0 / math.sqrt(matrix[i, i])
    a = np.empty((size, size))                  # Fortran order: a[j, i] = (D A D)[i, j]
    for i in range(size):
        for j in range(size):
            a[j, i] = matrix[i, j] * (scale[i] * scale[j])
    b = scale * right
    pivots = np.zeros(size, dtype=np.int32)
    ints = np.array([size, 1, 0], dtype=np.int32)
    _dgesv(ints[0:].ctypes, ints[1:].ctypes, a.ctypes, ints[0:].ctypes, pivots.ctypes,
           b.ctypes, ints[0:].ctypes, ints[2:].ctypes)
    return scale * b, int(ints[2])


@numba.njit(cache=True)
def smallest_eigenvalue(matrix: NDArray[np.float64]) -> float:
    """lambda_min of a symmetric positive semi-definite, strongly graded matrix (p, p).

    1 / lambda_max(P^-1), from the pencil (I, P): dsygv factors P = L L^T and takes the
    eigenvalues of L^-1 L^-T. Its accuracy follows the condition of the Jacobi-scaled P,
    not that of P. 0 where P is not positive definite to working precision.
    """
    size = matrix.shape[0]
    a = np.eye(size)
    b = matrix.copy()
    eigenvalues = np.zeros(size)
    work_size = 3 * size - 1
    work = np.zeros(work_size)
    chars = np.array([_NO_VECTORS, _LOWER], dtype=np.uint8)
    ints = np.array([1, size, work_size, 0], dtype=np.int32)    # itype, n, lwork, info
    _dsygv(ints[0:].ctypes, chars[0:].ctypes, chars[1:].ctypes, ints[1:].ctypes, a.ctypes,
           ints[1:].ctypes, b.ctypes, ints[1:].ctypes, eigenvalues.ctypes, work.ctypes,
           ints[2:].ctypes, ints[3:].ctypes)
    if ints[3] != 0:
        return 0.0
    largest = eigenvalues[size - 1]
    value = 1.0 / largest if largest > 0.0 else 0.0
    return value if math.isfinite(value) else 0.0


# dgeev(jobvl, jobvr, n, a, lda, wr, wi, vl, ldvl, vr, ldvr, work, lwork, info)
_dgeev = _bind('dgeev', 14)


@numba.njit(cache=True)
def eigenvalues(matrix: NDArray[np.float64]) -> tuple[NDArray[np.float64],
                                                      NDArray[np.float64], int]:
    """(real parts, imaginary parts, info) of the eigenvalues of a general real matrix
    (p, p) (dgeev, no vectors); info != 0: not converged."""
    size = matrix.shape[0]
    a = matrix.T.copy()                          # Fortran order
    real = np.zeros(size)
    imag = np.zeros(size)
    unused = np.zeros(1)
    work_size = 8 * size
    work = np.zeros(work_size)
    chars = np.array([_NO_VECTORS], dtype=np.uint8)
    ints = np.array([size, 1, work_size, 0], dtype=np.int32)   # n, ldv, lwork, info
    _dgeev(chars.ctypes, chars.ctypes, ints[0:].ctypes, a.ctypes, ints[0:].ctypes,
           real.ctypes, imag.ctypes, unused.ctypes, ints[1:].ctypes, unused.ctypes,
           ints[1:].ctypes, work.ctypes, ints[2:].ctypes, ints[3:].ctypes)
    return real, imag, int(ints[3])


# dgeqr2(m, n, a, lda, tau, work, info); dorm2r(side, trans, m, n, k, a, lda, tau, c, ldc,
# work, info); dtrtrs(uplo, trans, diag, n, nrhs, a, lda, b, ldb, info): the unblocked
# Householder QR least squares (what dgels does for small matrices, without its
# workspace queries).
_dgeqr2 = _bind('dgeqr2', 7)
_dorm2r = _bind('dorm2r', 12)
_dtrtrs = _bind('dtrtrs', 10)


@numba.njit(cache=True)
def least_squares(matrix: NDArray[np.float64], right: NDArray[np.float64]
                  ) -> tuple[NDArray[np.float64], int]:
    """(x, info) minimising ||A x - b|| for a full-rank A (m, n), m >= n, by Householder QR
    (dgeqr2, dorm2r, dtrtrs); info > 0: R is singular (A rank deficient)."""
    rows, columns = matrix.shape
    a = matrix.T.copy()                          # Fortran order
    b = right.copy()
    tau = np.zeros(columns)
    work = np.zeros(rows + columns)
    chars = np.array([ord('L'), ord('T'), ord('U'), ord('N')], dtype=np.uint8)
    ints = np.array([rows, columns, 1, 0], dtype=np.int32)       # m, n, nrhs, info
    _dgeqr2(ints[0:].ctypes, ints[1:].ctypes, a.ctypes, ints[0:].ctypes, tau.ctypes,
            work.ctypes, ints[3:].ctypes)
    _dorm2r(chars[0:].ctypes, chars[1:].ctypes, ints[0:].ctypes, ints[2:].ctypes,
            ints[1:].ctypes, a.ctypes, ints[0:].ctypes, tau.ctypes, b.ctypes,
            ints[0:].ctypes, work.ctypes, ints[3:].ctypes)
    _dtrtrs(chars[2:].ctypes, chars[3:].ctypes, chars[3:].ctypes, ints[1:].ctypes,
            ints[2:].ctypes, a.ctypes, ints[0:].ctypes, b.ctypes, ints[0:].ctypes,
            ints[3:].ctypes)
    return b[:columns].copy(), int(ints[3])
