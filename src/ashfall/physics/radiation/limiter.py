"""The Levermore & Pomraning (1981) flux limiter and Eddington factor (docs/radiation.md, eqs. 3-5).

Pure functions of numbers, inlined into the compiled loops; with ``NUMBA_DISABLE_JIT=1`` they
can be called from plain Python.
"""

from __future__ import annotations

from numba import njit


@njit(inline="always", cache=True)
def knudsen_ratio(grad_e, kappa, rho, energy_density):
    """R = |grad E| / (kappa rho E) (Levermore & Pomraning 1981, ApJ 248, 321; Whitehouse &
    Bate 2004, MNRAS 353, 1078; docs/radiation.md eq. 3).

    Parameters
    ----------
    grad_e : float
        |grad E|, energy density per length.
    kappa : float
        Rosseland (flux) mean opacity, area per mass.
    rho : float
        Gas density.
    energy_density : float
        Radiation energy density E = rho xi.

    Returns
    -------
    float
        R >= 0; 0 where E <= 0 (no radiation: nothing to limit).
    """
    if energy_density <= 0.0:
        return 0.0
    return grad_e / (kappa * rho * energy_density)


@njit(inline="always", cache=True)
def lp_lambda(R):
    """Flux limiter lambda(R) = (2 + R) / (6 + 3R + R^2) (Levermore & Pomraning 1981;
    Whitehouse & Bate 2004, eq. 12; docs/radiation.md eq. 4).

    lambda -> 1/3 as R -> 0 (diffusion) and lambda -> 1/R as R -> inf (free streaming,
    |F| -> cE).
    """
    return (2.0 + R) / (6.0 + R * (3.0 + R))


@njit(inline="always", cache=True)
def eddington_factor(lam, R):
    """Eddington factor f = lambda + lambda^2 R^2 (Whitehouse & Bate 2004, eq. 11;
    docs/radiation.md eq. 5): 1/3 in the diffusion limit, 1 for free streaming."""
    return lam + lam * lam * R * R
