"""Density and smoothing length, solved together (Price 2012, J. Comput. Phys. 231, 759, sec. 2.3).

For each particle the pair rho_a = sum_b m_b W(r_ab, h_a) (eq. 10) and
h_a = h_fact (m_a / rho_a)^(1/d) (eq. 11) is solved by Newton-Raphson on
f(h) = rho_sum(h) - rho_h(h) (Price & Monaghan 2007, MNRAS 374, 1347, eqs. 11-13), which also
gives the grad-h term Omega_a = 1 - (dh/drho) sum_b m_b dW_ab(h_a)/dh (Price 2012, eq. 26).
"""

from __future__ import annotations

import numpy as np
from numba import njit, prange

from ashfall.kernels._shapes import NORMS, RADII, shape_derivative, shape_value
from ashfall.neighbours._periodic import separation

#: Neighbour lists are built out to (1 + SKIN) kernel radii, so that h may grow by that much
#: during the density iteration without a new search.
SKIN = 0.05
#: Newton-Raphson iterations before a particle falls back to bisection.
_MAX_NEWTON = 30
#: Bisection steps after that (each halves the bracket).
_MAX_BISECT = 60


@njit(inline="always", cache=True)
def _rho_sum(a, h, x, m, phase, indptr, same_end, indices, period, kid, ndim, norm, radius):
    """sum_b m_b W(r_ab, h) and sum_b m_b dW_ab/dh over the neighbours of a's own phase (gas
    or dust: each phase has its own density in two-fluid runs, Laibe & Price 2012a, eq. 5),
    including the self term. The row is read up to ``same_end[a]``: a list split by phase
    (NeighbourList) holds the own phase there; the phase test covers an unsplit one."""
    hinv = 1.0 / h
    hinv_d = hinv**ndim
    f0 = shape_value(0.0, kid, ndim)
    rho = m[a] * norm * f0 * hinv_d
    drhodh = -m[a] * norm * ndim * f0 * hinv_d * hinv
    r2max = (radius * h) ** 2
    phase_a = phase[a]
    for k in range(indptr[a], same_end[a]):
        b = indices[k]
        if phase[b] != phase_a:
            continue
        _, _, _, r2 = separation(x, a, b, period)
        if r2 < r2max:
            q = np.sqrt(r2) * hinv
            # branch-free in q (shape_value, shape_derivative): the piece of the kernel a
            # neighbour falls in is a coin toss that a branch mispredicts
            f = shape_value(q, kid, ndim)
            df = shape_derivative(q, kid, ndim)
            rho += m[b] * norm * f * hinv_d
            drhodh -= m[b] * norm * (ndim * f + q * df) * hinv_d * hinv
    return rho, drhodh


@njit(parallel=True, cache=True)
def solve_density_kernel(
    x,
    m,
    phase,
    h,
    rho,
    omega,
    search_radius,
    indptr,
    same_end,
    indices,
    period,
    kid,
    ndim,
    hfact,
    tol,
    active,
    iterations,
    outside,
):
    """Solve for h, rho and Omega of the particles in ``active``, in place (gather form).

    Parameters
    ----------
    x : ndarray (n, 3)
        Positions.
    phase : ndarray of int8 (n,)
        Phase of each particle (ParticleState.phase): densities sum over one phase only.
    m, h, rho, omega : ndarray (n,)
        Masses; smoothing lengths (initial guess in, solution out); density and Omega (out).
    search_radius : ndarray (n,)
        Radius the neighbour list of each particle was built with.
    indptr, same_end, indices : ndarray
        Neighbour list (CSR; NeighbourList) holding at least every b with
        r_ab < search_radius[a]; the sums read each row up to same_end[a].
    period : ndarray (3,)
        Box period per axis, 0 for open axes.
    kid, ndim : int
        Kernel id and dimension.
    hfact, tol : float
        h_fact and the relative tolerance |dh|/h at which the iteration stops.
    active : ndarray of int64
        Indices of the particles to solve for (all of them with global time steps; those
        whose step ends now with block steps). The others keep h, rho and Omega.
    iterations : ndarray of int (n,)
        Out: iterations used per particle.
    outside : ndarray of uint8 (n,)
        Out: 1 where the solution needs neighbours beyond the search radius (the caller grows
        the radius and solves again).
    """
    norm = NORMS[kid, ndim - 1]
    radius = RADII[kid]
    for i in prange(active.shape[0]):
        a = active[i]
        ha = h[a]
        rho_h_coef = m[a] * hfact**ndim
        it = 0
        converged = False
        # Newton-Raphson on f(h) = rho_sum(h) - m (hfact/h)^d; bracket kept for bisection
        h_lo = 0.0
        h_hi = 1e300
        omega_last = 1.0
        # beyond h_cap the list misses neighbours: stop there and let the caller search wider
        h_cap = search_radius[a] / radius
        capped = False
        while it < _MAX_NEWTON:
            it += 1
            rs, drs = _rho_sum(
                a, ha, x, m, phase, indptr, same_end, indices, period, kid, ndim, norm, radius
            )
            rho_h = rho_h_coef / ha**ndim
            func = rs - rho_h
            if func > 0.0:
                h_hi = min(h_hi, ha)
            else:
                h_lo = max(h_lo, ha)
            dfunc = drs + ndim * rho_h / ha
            omega_last = 1.0 + ha / (ndim * rho_h) * drs
            h_new = ha - func / dfunc if dfunc > 0.0 else 2.0 * ha
            # keep the step inside the bracket and within a factor of two
            h_new = min(max(h_new, 0.5 * ha), 2.0 * ha)
            # a step below the tolerance has converged: at a root met to round-off it lands on
            # the bracket's own end (h_new == ha == h_lo), which must not trigger the fallback
            # (it doubled h and cost ~25 iterations back wherever particles stood still)
            if abs(h_new - ha) >= tol * ha and (h_new <= h_lo or h_new >= h_hi):
                h_new = 0.5 * (h_lo + h_hi) if h_hi < 1e300 else 2.0 * ha
            if h_new > h_cap:
                if ha >= h_cap:
                    capped = True
                    break
                h_new = h_cap
            dh = abs(h_new - ha) / ha
            ha = h_new
            if dh < tol:
                converged = True
                break
        if not converged and not capped:
            h_lo = 0.0 if h_lo >= h_hi else h_lo
            for _ in range(_MAX_BISECT):
                it += 1
                if h_hi >= 1e300:
                    h_hi = 2.0 * ha
                ha = 0.5 * (h_lo + h_hi)
                rs, drs = _rho_sum(
                    a, ha, x, m, phase, indptr, same_end, indices, period, kid, ndim, norm, radius
                )
                if rs - rho_h_coef / ha**ndim > 0.0:
                    h_hi = ha
                else:
                    h_lo = ha
                if (h_hi - h_lo) < tol * ha:
                    break
            rs, drs = _rho_sum(
                a, ha, x, m, phase, indptr, same_end, indices, period, kid, ndim, norm, radius
            )
            omega_last = 1.0 + ha / (ndim * (rho_h_coef / ha**ndim)) * drs
        # Omega from the last evaluation: it differs from Omega(h_final) by O(tol)
        h[a] = ha
        rho[a] = rho_h_coef / ha**ndim
        omega[a] = omega_last
        iterations[a] = it
        outside[a] = 1 if capped or radius * ha > search_radius[a] else 0


def solve_density(state, nbrs, kernel, hfact, box, tol, search_radius, active=None):
    """Solve h, rho, Omega in place for every particle, or for the indices ``active``.

    Returns
    -------
    iterations : ndarray of int32 (n,)
        Iterations per particle.
    outside : ndarray of bool (n,)
        Particles whose kernel reaches past their neighbour search radius.
    """
    n = state.n
    iterations = np.zeros(n, dtype=np.int32)
    outside = np.zeros(n, dtype=np.uint8)
    if active is None:
        active = np.arange(n, dtype=np.int64)
    solve_density_kernel(
        state.x,
        state.m,
        state.phase(),
        state.h,
        state.rho,
        state.omega,
        search_radius,
        nbrs.indptr,
        nbrs.same_end,
        nbrs.indices,
        box.period_array(),
        kernel.kid,
        kernel.ndim,
        float(hfact),
        float(tol),
        active,
        iterations,
        outside,
    )
    return iterations, outside.astype(bool)


def grown_search_radius(search_radius, outside, kernel_reach, skin):
    """Search radii for a second search: 1.5 times wider where the solve ran out of neighbours,
    and at least the kernel reach (times the skin) everywhere."""
    wider = np.where(outside, 1.5 * search_radius, search_radius)
    return np.maximum(wider, kernel_reach * skin)


def initial_density(state, box, kernel, hfact, tol=1e-8):
    """Solve h, rho and Omega of a new particle set in place (for setups that need the SPH
    density before the run starts, e.g. to set u from a target pressure)."""
    from ashfall.neighbours import build_tree, find_neighbours

    skin = 1.05
    search_radius = kernel.radius * state.h * skin
    while True:
        tree = build_tree(state.x, kernel.ndim, box)
        nbrs = find_neighbours(tree, state.x, search_radius, box, symmetric=False)
        _, outside = solve_density(state, nbrs, kernel, hfact, box, tol, search_radius)
        if not outside.any():
            return
        search_radius = grown_search_radius(search_radius, outside, kernel.radius * state.h, skin)
