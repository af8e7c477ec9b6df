"""Compiled kernel shape functions f(q) and df/dq, with W(r, h) = C_d f(r/h) / h^d.

Support radii follow Phantom (Price et al. 2018, PASA 35, e031, sec. 2.1.6): 2h for the cubic
and the Wendland kernels, 3h for the quintic. The Wendland functions are those of
Dehnen & Aly (2012, MNRAS 425, 1068, Table 1), with their 1D forms in one dimension, evaluated
at r = q/2 so that their support is 2h.
"""

from __future__ import annotations

import numpy as np
from numba import njit

CUBIC, QUINTIC, WENDLAND2, WENDLAND4, WENDLAND6 = 0, 1, 2, 3, 4


@njit(inline="always", cache=True)
def kernel_shape(q, kid, ndim):
    """Shape function f(q) and its derivative df/dq (zero outside the support).

    Parameters
    ----------
    q : float
        r / h.
    kid : int
        Kernel id (CUBIC, QUINTIC, WENDLAND2, WENDLAND4, WENDLAND6).
    ndim : int
        Dimension; only the Wendland functions depend on it.
    """
    if kid == CUBIC:
        # M4 B-spline, Monaghan & Lattanzio (1985) eq. 21; Price et al. (2018) eq. 17
        if q < 1.0:
            return 1.0 - 1.5 * q * q + 0.75 * q * q * q, -3.0 * q + 2.25 * q * q
        elif q < 2.0:
            t = 2.0 - q
            return 0.25 * t * t * t, -0.75 * t * t
        return 0.0, 0.0
    elif kid == QUINTIC:
        # M6 B-spline, Price et al. (2018) eq. 19
        if q >= 3.0:
            return 0.0, 0.0
        t3 = 3.0 - q
        t3_4 = t3 * t3 * t3 * t3
        f = t3_4 * t3
        df = -5.0 * t3_4
        if q < 2.0:
            t2 = 2.0 - q
            t2_4 = t2 * t2 * t2 * t2
            f -= 6.0 * t2_4 * t2
            df += 30.0 * t2_4
            if q < 1.0:
                t1 = 1.0 - q
                t1_4 = t1 * t1 * t1 * t1
                f += 15.0 * t1_4 * t1
                df -= 75.0 * t1_4
        return f, df
    # Wendland kernels in r = q/2, Dehnen & Aly (2012) Table 1; d/dq = 0.5 d/dr
    r = 0.5 * q
    if r >= 1.0:
        return 0.0, 0.0
    s = 1.0 - r
    if ndim == 1:
        if kid == WENDLAND2:
            s2 = s * s
            return s2 * s * (1.0 + 3.0 * r), 0.5 * (-12.0 * r * s2)
        elif kid == WENDLAND4:
            s4 = s * s * s * s
            return s4 * s * (1.0 + 5.0 * r + 8.0 * r * r), 0.5 * (-14.0 * r * s4 * (1.0 + 4.0 * r))
        else:
            s6 = s * s * s * s * s * s
            f = s6 * s * (1.0 + 7.0 * r + 19.0 * r * r + 21.0 * r * r * r)
            df = -6.0 * r * s6 * (3.0 + 18.0 * r + 35.0 * r * r)
            return f, 0.5 * df
    if kid == WENDLAND2:
        s3 = s * s * s
        return s3 * s * (1.0 + 4.0 * r), 0.5 * (-20.0 * r * s3)
    elif kid == WENDLAND4:
        s5 = s * s * s * s * s
        f = s5 * s * (1.0 + 6.0 * r + 35.0 / 3.0 * r * r)
        df = -(56.0 / 3.0) * r * s5 * (1.0 + 5.0 * r)
        return f, 0.5 * df
    s7 = s * s * s * s * s * s * s
    f = s7 * s * (1.0 + 8.0 * r + 25.0 * r * r + 32.0 * r * r * r)
    df = -22.0 * r * s7 * (1.0 + 7.0 * r + 16.0 * r * r)
    return f, 0.5 * df


@njit(inline="always", cache=True)
def shape_value(q, kid, ndim):
    """f(q) of :func:`kernel_shape` (zero outside the support) without a branch on q, in the
    truncated powers of :func:`shape_derivative`; equal to it to round-off."""
    if kid == CUBIC:
        t2 = max(2.0 - q, 0.0)
        t1 = max(1.0 - q, 0.0)
        return 0.25 * t2 * t2 * t2 - t1 * t1 * t1
    elif kid == QUINTIC:
        t3 = max(3.0 - q, 0.0)
        t2 = max(2.0 - q, 0.0)
        t1 = max(1.0 - q, 0.0)
        s3 = t3 * t3
        s2 = t2 * t2
        s1 = t1 * t1
        return s3 * s3 * t3 - 6.0 * s2 * s2 * t2 + 15.0 * s1 * s1 * t1
    r = 0.5 * q
    s = max(1.0 - r, 0.0)
    if ndim == 1:
        if kid == WENDLAND2:
            return s * s * s * (1.0 + 3.0 * r)
        elif kid == WENDLAND4:
            return s * s * s * s * s * (1.0 + 5.0 * r + 8.0 * r * r)
        s6 = s * s * s * s * s * s
        return s6 * s * (1.0 + 7.0 * r + 19.0 * r * r + 21.0 * r * r * r)
    if kid == WENDLAND2:
        return s * s * s * s * (1.0 + 4.0 * r)
    elif kid == WENDLAND4:
        return s * s * s * s * s * s * (1.0 + 6.0 * r + 35.0 / 3.0 * r * r)
    s7 = s * s * s * s * s * s * s
    return s7 * s * (1.0 + 8.0 * r + 25.0 * r * r + 32.0 * r * r * r)


@njit(inline="always", cache=True)
def shape_derivative(q, kid, ndim):
    """df/dq of :func:`kernel_shape` (zero outside the support) without a branch on q.

    Each piece of the B-splines is written with a truncated power (t)_+ = max(t, 0)
    (Monaghan & Lattanzio 1985; Price et al. 2018, eqs. 17 and 19: f = sum_k c_k (k - q)_+^p),
    and the Wendland functions carry the factor (1 - q/2)_+^p, so one expression holds on the
    whole range of q. In a pair loop the branch on q, taken one way or the other about as
    often, is mispredicted; this form lets the compiler select instead. Equal to the df/dq of
    :func:`kernel_shape` to round-off.
    """
    if kid == CUBIC:
        t2 = max(2.0 - q, 0.0)
        t1 = max(1.0 - q, 0.0)
        return -0.75 * t2 * t2 + 3.0 * t1 * t1
    elif kid == QUINTIC:
        t3 = max(3.0 - q, 0.0)
        t2 = max(2.0 - q, 0.0)
        t1 = max(1.0 - q, 0.0)
        t3 *= t3
        t2 *= t2
        t1 *= t1
        return -5.0 * t3 * t3 + 30.0 * t2 * t2 - 75.0 * t1 * t1
    r = 0.5 * q
    s = max(1.0 - r, 0.0)
    if ndim == 1:
        if kid == WENDLAND2:
            return -6.0 * r * s * s
        elif kid == WENDLAND4:
            s4 = s * s * s * s
            return -7.0 * r * s4 * (1.0 + 4.0 * r)
        s6 = s * s * s * s * s * s
        return -3.0 * r * s6 * (3.0 + 18.0 * r + 35.0 * r * r)
    if kid == WENDLAND2:
        return -10.0 * r * s * s * s
    elif kid == WENDLAND4:
        s5 = s * s * s * s * s
        return -(28.0 / 3.0) * r * s5 * (1.0 + 5.0 * r)
    s7 = s * s * s * s * s * s * s
    return -11.0 * r * s7 * (1.0 + 7.0 * r + 16.0 * r * r)


#: Normalisation C_d of each kernel, rows indexed by kernel id, columns by ndim - 1,
#: for W = C_d f(q) / h^d. Wendland values are Dehnen & Aly's sigma divided by 2^d
#: because their support radius is 2h here.
NORMS = np.array(
    [
        [2.0 / 3.0, 10.0 / (7.0 * np.pi), 1.0 / np.pi],
        [1.0 / 120.0, 7.0 / (478.0 * np.pi), 1.0 / (120.0 * np.pi)],
        [5.0 / 4.0 / 2.0, 7.0 / np.pi / 4.0, 21.0 / (2.0 * np.pi) / 8.0],
        [3.0 / 2.0 / 2.0, 9.0 / np.pi / 4.0, 495.0 / (32.0 * np.pi) / 8.0],
        [55.0 / 32.0 / 2.0, 78.0 / (7.0 * np.pi) / 4.0, 1365.0 / (64.0 * np.pi) / 8.0],
    ]
)

RADII = np.array([2.0, 3.0, 2.0, 2.0, 2.0])
