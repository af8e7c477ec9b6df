"""Compiled loops of the block time steps: bins, predictions, kicks and the limiter.

Integer times count units of ``block / 2**max_bins``; a particle in bin ``k`` takes steps
of ``2**(max_bins - k)`` units (``block / 2**k``). See :mod:`ashfall.integrate.blocks`.
"""

from __future__ import annotations

import numpy as np
from numba import njit, prange

from ashfall.kernels._shapes import RADII
from ashfall.neighbours._periodic import separation


@njit(cache=True)
def bin_of(dt, block, max_bins):
    """The shallowest bin k whose step ``block / 2**k`` is not above ``dt``;
    ``max_bins + 1`` where even the deepest bin's step is too long (the time step has
    collapsed). A step within round-off of ``dt`` counts as not above it."""
    k = 0
    step = block
    while step > dt * (1.0 + 1e-12) and k <= max_bins:
        step *= 0.5
        k += 1
    return k


@njit(parallel=True, cache=True)
def bins_from_criteria(dt_crit, idx, block, max_bins, out):
    """out[a] = bin_of(dt_crit[a]) for the particles a in ``idx``."""
    for i in prange(idx.shape[0]):
        a = idx[i]
        out[a] = bin_of(dt_crit[a], block, max_bins)


@njit(parallel=True, cache=True)
def neighbour_limit(idx, bins, x, h, indptr, indices, period, kid, shift, out):
    """The deepest bin each particle in ``idx`` may sit above: max over its SPH neighbours b
    (|r_ab| < R max(h_a, h_b)) of bins[b] - shift (Saitoh & Makino 2009, ApJ 697, L99:
    no particle's step more than 2**shift times its neighbours'). The explicit pair test
    makes the result the same for any list that holds every such pair."""
    radius = RADII[kid]
    for i in prange(idx.shape[0]):
        a = idx[i]
        limit = 0
        ha = h[a]
        for k in range(indptr[a], indptr[a + 1]):
            b = indices[k]
            if bins[b] - shift <= limit:
                continue
            _, _, _, r2 = separation(x, a, b, period)
            reach = radius * (ha if ha > h[b] else h[b])
            if r2 < reach * reach:
                limit = bins[b] - shift
        out[a] = limit


@njit(cache=True)
def wake_requirements(idx, bins, x, h, indptr, indices, period, kid, shift, required):
    """required[b] = max(required[b], bins[a] - shift) over the active particles a in ``idx``
    and their SPH neighbours b: the bins the neighbours of a particle whose step dropped
    must reach (Saitoh & Makino 2009). A scatter over the rows of the active particles
    only (the inactive ones have none), so it runs serially: a deterministic loop of a few
    operations per pair."""
    radius = RADII[kid]
    for i in range(idx.shape[0]):
        a = idx[i]
        need = bins[a] - shift
        if need <= 0:
            continue
        ha = h[a]
        for k in range(indptr[a], indptr[a + 1]):
            b = indices[k]
            if required[b] >= need:
                continue
            _, _, _, r2 = separation(x, a, b, period)
            reach = radius * (ha if ha > h[b] else h[b])
            if r2 < reach * reach:
                required[b] = need


@njit(parallel=True, cache=True)
def drift_all(x, v_half, dt):
    """x += dt v_half for every particle: in kick-drift-kick the position moves with the
    half-step velocity through the whole step, so drifting it in pieces is exact."""
    for a in prange(x.shape[0]):
        for k in range(3):
            x[a, k] += dt * v_half[a, k]


@njit(parallel=True, cache=True)
def predict(values, half, rate, ti, ti_begin, ti_end, unit, kicked):
    """values = half + rate (t - t_begin - dt/2): the value of every kicked particle at
    integer time ``ti`` predicted from its half-step value and the rate of its step's start
    (Price et al. 2018, PASA 35, e031, sec. 2.3.4). At the end of a step it is the usual
    half + rate dt/2."""
    for a in prange(values.shape[0]):
        if not kicked[a]:
            continue
        lag = 0.5 * unit * (2 * ti - ti_begin[a] - ti_end[a])
        for k in range(values.shape[1]):
            values[a, k] = half[a, k] + lag * rate[a, k]


@njit(parallel=True, cache=True)
def close_kick(values, half, rate, idx, ti_begin, ti_end, unit, kicked):
    """values = half + rate dt/2 for the particles in ``idx``: the last half kick of their
    step, with the rate just computed at its end."""
    for i in prange(idx.shape[0]):
        a = idx[i]
        if not kicked[a]:
            continue
        half_dt = 0.5 * unit * (ti_end[a] - ti_begin[a])
        for k in range(values.shape[1]):
            values[a, k] = half[a, k] + half_dt * rate[a, k]


@njit(parallel=True, cache=True)
def open_kick(half, values, rate, idx, ti_begin, ti_end, unit, kicked):
    """half = values + rate dt/2 for the particles in ``idx``: the first half kick of the
    step that starts now; boundary particles keep their velocity."""
    for i in prange(idx.shape[0]):
        a = idx[i]
        if not kicked[a]:
            for k in range(values.shape[1]):
                half[a, k] = values[a, k]
            continue
        half_dt = 0.5 * unit * (ti_end[a] - ti_begin[a])
        for k in range(values.shape[1]):
            half[a, k] = values[a, k] + half_dt * rate[a, k]


@njit(cache=True)
def start_steps(idx, bins, wanted, limit, dt_step, block, ti, max_bins, ti_begin, ti_end):
    """Bins of the particles in ``idx``, whose steps start at integer time ``ti``.

    The bin is the deepest of: the one the criteria want, the neighbours' limit ``limit``,
    and the one whose step is at most twice the last step ``dt_step`` (0: no last step);
    then deep enough that ``ti`` lies on its grid (a step starts on a multiple of its own
    length). Returns the deepest bin asked for: ``max_bins + 1`` where the time step has
    collapsed (the caller names the particle)."""
    deepest = 0
    for i in range(idx.shape[0]):
        a = idx[i]
        k = wanted[a]
        if limit[a] > k:
            k = limit[a]
        if dt_step[a] > 0.0:
            grow = bin_of(2.0 * dt_step[a], block, max_bins)
            if grow > k:
                k = grow
        if k > deepest:
            deepest = k
        if k > max_bins:
            continue
        while ti % (np.int64(1) << (max_bins - k)) != 0:
            k += 1
        bins[a] = k
        ti_begin[a] = ti
        ti_end[a] = ti + (np.int64(1) << (max_bins - k))
    return deepest


@njit(cache=True)
def wake(required, bins, ti, max_bins, ti_begin, ti_end, woken, old_end):
    """Deepen the bins that the neighbours' limit ``required`` asks for.

    A particle whose step starts now (``ti_begin == ti``) just takes the deeper bin. An
    inactive one is woken: its step is cut to end at the first point of its new bin's grid
    after ``ti`` (Saitoh & Makino 2009, ApJ 697, L99), never after its old end. Returns
    how many were woken; their indices go to ``woken`` and their old ends to ``old_end``
    (for :func:`rekick`)."""
    count = 0
    for b in range(required.shape[0]):
        k = required[b]
        if k <= bins[b]:
            continue
        if k > max_bins:
            k = max_bins
        bins[b] = k
        step = np.int64(1) << (max_bins - k)
        if ti_begin[b] == ti:
            ti_end[b] = ti + step
            continue
        end = (ti // step + 1) * step
        if end < ti_end[b]:
            woken[count] = b
            old_end[count] = ti_end[b]
            ti_end[b] = end
            count += 1
    return count


@njit(parallel=True, cache=True)
def rekick(half, rate, idx, old_end, ti_end, unit, kicked):
    """half += rate (dt_new - dt_old)/2 for woken particles: their first half kick redone
    for the shortened step, with the rate of its start."""
    for i in prange(idx.shape[0]):
        a = idx[i]
        if not kicked[a]:
            continue
        delta = 0.5 * unit * (ti_end[a] - old_end[i])
        for k in range(half.shape[1]):
            half[a, k] += delta * rate[a, k]


@njit(parallel=True, cache=True)
def predict_density(rho, h, omega, divv, omega_rate, dt, ndim):
    """rho *= exp(-div v dt), h *= exp(div v dt / ndim): density and smoothing length drifted
    with the velocity divergence of their last evaluation (continuity equation; Springel
    2005, MNRAS 364, 1105, sec. 5), keeping rho = m (h_fact / h)^ndim. Inactive particles
    so enter the active particles' sums with the density they have now, not the one of
    their step's start; the active ones start their density iteration from it. Omega, which
    a uniform compression leaves alone, moves on at the rate of its last two evaluations
    (``omega_rate``): left at its value of the step's start, it costs the energy a first-order
    error (docs/timesteps.md)."""
    for a in prange(rho.shape[0]):
        shrink = divv[a] * dt
        rho[a] *= np.exp(-shrink)
        h[a] *= np.exp(shrink / ndim)
        omega[a] += omega_rate[a] * dt


@njit(parallel=True, cache=True)
def omega_rates(idx, omega, t, omega_eval, t_eval, omega_rate):
    """The rate of Omega between the last two evaluations of each particle in ``idx`` (0
    at its first), then the evaluation's Omega and time recorded for the next."""
    for i in prange(idx.shape[0]):
        a = idx[i]
        span = t - t_eval[a]
        if t_eval[a] >= 0.0 and span > 0.0:
            omega_rate[a] = (omega[a] - omega_eval[a]) / span
        else:
            omega_rate[a] = 0.0
        omega_eval[a] = omega[a]
        t_eval[a] = t


@njit(cache=True)
def mark_rows(idx, indptr, indices, reached):
    """reached[b] = True for every neighbour b in the rows of the particles ``idx`` (serial:
    rows share neighbours, and this is a few operations per pair of the stepping rows)."""
    for j in range(idx.shape[0]):
        a = idx[j]
        for k in range(indptr[a], indptr[a + 1]):
            reached[indices[k]] = True
