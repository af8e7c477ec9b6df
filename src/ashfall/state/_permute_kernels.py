"""Compiled gathers that reorder particle arrays (:meth:`ParticleState.permute`)."""

from __future__ import annotations

import numpy as np
from numba import njit, prange


@njit(parallel=True, cache=True)
def take_rows(values, order, out):
    """``out[i] = values[order[i]]``, row by row, in parallel (gather: each output row is
    written once, by its own iteration). numpy's fancy indexing does the same on one thread,
    which made the every-step reorder a serial part of the step."""
    for i in prange(order.shape[0]):
        src = order[i]
        for k in range(values.shape[1]):
            out[i, k] = values[src, k]


def permuted(values: np.ndarray, order: np.ndarray) -> np.ndarray:
    """A new C-contiguous array of the rows ``values[order]`` (any shape (n, ...))."""
    values = np.ascontiguousarray(values)
    out = np.empty((order.shape[0],) + values.shape[1:], dtype=values.dtype)
    take_rows(values.reshape(values.shape[0], -1), order, out.reshape(order.shape[0], -1))
    return out


def check_order(order: np.ndarray, n: int) -> np.ndarray:
    """``order`` as int64, checked to hold n indices in 0..n-1 (a permutation is what the
    callers pass; the range check is what keeps the gather in bounds)."""
    order = np.ascontiguousarray(order, dtype=np.int64)
    if order.shape != (n,):
        raise ValueError(f"order has shape {order.shape}, expected ({n},)")
    outside = count_outside(order, n)
    if outside > 0:
        raise ValueError(f"order holds {outside} indices outside 0..{n - 1}")
    return order


@njit(parallel=True, cache=True)
def count_outside(order, n):
    """Entries of ``order`` outside 0..n-1 (a parallel sum)."""
    outside = 0
    for i in prange(order.shape[0]):
        outside += np.int64(order[i] < 0 or order[i] >= n)
    return outside
