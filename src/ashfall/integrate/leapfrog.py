"""Kick-drift-kick leapfrog (Price et al. 2018, PASA 35, e031, eqs. 68-70).

Written per particle set (``active``) so that block time steps can later kick each time-step
bin with its own dt without changing the callers. The updates are compiled loops over the
particles: numpy's masked ``values[active] += ...`` gathers, copies and scatters, which costs
several times the update itself and runs on one thread.
"""

from __future__ import annotations

import numpy as np
from numba import njit, prange


@njit(parallel=True, cache=True)
def _axpy_active(values, rates, dt, active):
    """values[a] += dt * rates[a] for the active particles a (rows of 2D arrays)."""
    for a in prange(values.shape[0]):
        if active[a]:
            for k in range(values.shape[1]):
                values[a, k] += dt * rates[a, k]


def as_rows(array: np.ndarray) -> np.ndarray:
    """A (n, k) view of a particle array of shape (n,) or (n, k)."""
    return array.reshape(array.shape[0], -1)


def _update(values: np.ndarray, rates: np.ndarray, dt: float, active: np.ndarray) -> None:
    if values.flags.c_contiguous and rates.flags.c_contiguous and values.dtype == np.float64:
        _axpy_active(as_rows(values), as_rows(rates), float(dt), active)
    else:
        values[active] += dt * rates[active]


def kick(values: np.ndarray, rates: np.ndarray, dt: float, active: np.ndarray) -> None:
    """values += dt * rates on the active particles, in place."""
    _update(values, rates, dt, active)


def drift(x: np.ndarray, v: np.ndarray, dt: float, active: np.ndarray) -> None:
    """x += dt * v on the active particles, in place."""
    _update(x, v, dt, active)
