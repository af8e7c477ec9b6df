"""Compiled particle loops of the radiation module (gather form, race-free).

Every loop over particles writes only to its own particle ``a``; a ``mask`` argument
(uint8, 1 = compute) lets the implicit solver revisit only the particles whose inputs changed.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit, prange

from ashfall.kernels._shapes import NORMS, RADII, kernel_shape, shape_derivative
from ashfall.neighbours._periodic import separation
from ashfall.physics.radiation.formulas import (
    eddington_contraction,
    exchange_rate,
    gas_energy_implicit,
    harmonic_diffusion,
    pair_weight,
    radiation_timestep,
    solve_local_implicit,
)
from ashfall.physics.radiation.limiter import eddington_factor, knudsen_ratio, lp_lambda
from ashfall.physics.radiation.opacity import rosseland_opacity


@njit(parallel=True, cache=True)
def particle_factors(h, kid, ndim, h_inv, grad_norm):
    """1/h and C_d/h^(d+1), so that dW/dr(r, h) = grad_norm * df/dq(r/h)."""
    norm = NORMS[kid, ndim - 1]
    for a in prange(h.shape[0]):
        hi = 1.0 / h[a]
        h_inv[a] = hi
        g = norm * hi * hi
        if ndim >= 2:
            g *= hi
        if ndim == 3:
            g *= hi
        grad_norm[a] = g


@njit(parallel=True, cache=True)
def opacity_kernel(rho, u, cv, model, constants, planck_ratio, kappa_r, kappa_p):
    """Rosseland and Planck mean opacities of every particle at T = u / c_v
    (docs/radiation.md eqs. 20-22)."""
    for a in prange(rho.shape[0]):
        k = rosseland_opacity(model, rho[a], u[a] / cv, constants)
        kappa_r[a] = k
        kappa_p[a] = planck_ratio * k


@njit(inline="always", cache=True)
def _add_velocity_gradient(v, a, b, w_r, dx, dy, dz, d00, d01, d02, d10, d11, d12, d20, d21, d22):
    """The pair b's term of the difference-form velocity gradient sum of a (Price 2012,
    eq. 31): d_ij += (v_b - v_a)_j w_r r_i, returned as the nine updated sums."""
    dvx = v[b, 0] - v[a, 0]
    dvy = v[b, 1] - v[a, 1]
    dvz = v[b, 2] - v[a, 2]
    return (
        d00 + dvx * w_r * dx,
        d01 + dvy * w_r * dx,
        d02 + dvz * w_r * dx,
        d10 + dvx * w_r * dy,
        d11 + dvy * w_r * dy,
        d12 + dvz * w_r * dy,
        d20 + dvx * w_r * dz,
        d21 + dvy * w_r * dz,
        d22 + dvz * w_r * dz,
    )


@njit(inline="always", cache=True)
def _store_velocity_gradient(dvdx, a, norm, d00, d01, d02, d10, d11, d12, d20, d21, d22):
    """dvdx[a, 3*i + j] = d_ij norm, norm = 1/(Omega_a rho_a)."""
    dvdx[a, 0] = d00 * norm
    dvdx[a, 1] = d01 * norm
    dvdx[a, 2] = d02 * norm
    dvdx[a, 3] = d10 * norm
    dvdx[a, 4] = d11 * norm
    dvdx[a, 5] = d12 * norm
    dvdx[a, 6] = d20 * norm
    dvdx[a, 7] = d21 * norm
    dvdx[a, 8] = d22 * norm


@njit(parallel=True, cache=True)
def gradient_kernel(
    x,
    v,
    m,
    rho,
    omega,
    xi,
    h_inv,
    grad_norm,
    phase,
    indptr,
    indices,
    period,
    kid,
    ndim,
    want_dvdx,
    mask,
    grad_e,
    dvdx,
):
    """grad E and, if ``want_dvdx``, the velocity gradient of every masked particle.

    grad E_a = 1/(Omega_a rho_a) sum_b m_b (E_b - E_a) grad_a W_ab(h_a), E = rho xi, and
    d v_j/d x_i = 1/(Omega_a rho_a) sum_b m_b (v_b - v_a)_j d_i W_ab(h_a)
    (docs/radiation.md eq. 7; the difference form of Price 2012, J. Comput. Phys. 231, 759,
    eq. 31). The normalisation Omega rho = -(1/d) sum_b m_b r_ab dW/dr makes the gradient
    exact for a linear field in 1D, and on any lattice with cubic symmetry. Sums run over the
    particle's own phase (``ParticleState.phase``: gas and boundary particles together).
    ``dvdx[a, 3*i + j]`` holds d v_j/d x_i.
    """
    n = x.shape[0]
    radius = RADII[kid]
    for a in prange(n):
        if mask[a] == 0:
            continue
        ha_inv = h_inv[a]
        g_a = grad_norm[a]
        e_a = rho[a] * xi[a]
        gx = 0.0
        gy = 0.0
        gz = 0.0
        d00 = 0.0
        d01 = 0.0
        d02 = 0.0
        d10 = 0.0
        d11 = 0.0
        d12 = 0.0
        d20 = 0.0
        d21 = 0.0
        d22 = 0.0
        for k in range(indptr[a], indptr[a + 1]):
            b = indices[k]
            if phase[b] != phase[a]:
                continue
            dx, dy, dz, r2 = separation(x, a, b, period)
            if r2 == 0.0:
                continue
            r = math.sqrt(r2)
            q = r * ha_inv
            if q >= radius:
                continue
            _, df = kernel_shape(q, kid, ndim)
            # grad_a W_ab = (dW/dr) r_hat_ab, r_hat_ab = (x_a - x_b) / r
            w_r = m[b] * g_a * df / r
            de = rho[b] * xi[b] - e_a
            gx += de * w_r * dx
            gy += de * w_r * dy
            gz += de * w_r * dz
            if want_dvdx:
                d00, d01, d02, d10, d11, d12, d20, d21, d22 = _add_velocity_gradient(
                    v, a, b, w_r, dx, dy, dz, d00, d01, d02, d10, d11, d12, d20, d21, d22
                )
        norm = 1.0 / (omega[a] * rho[a])
        grad_e[a, 0] = gx * norm
        grad_e[a, 1] = gy * norm
        grad_e[a, 2] = gz * norm
        if want_dvdx:
            _store_velocity_gradient(dvdx, a, norm, d00, d01, d02, d10, d11, d12, d20, d21, d22)


@njit(parallel=True, cache=True)
def limiter_kernel(
    rho,
    xi,
    kappa_r,
    grad_e,
    dvdx,
    use_limiter,
    want_work,
    c,
    mask,
    lam,
    edd,
    diff_coef,
    work,
    flux,
):
    """Per particle: R, lambda, f, D = c lambda / (kappa_R rho), the work coefficient
    (grad v) : f and the flux F = -D grad E (docs/radiation.md eqs. 1-6, 10)."""
    for a in prange(rho.shape[0]):
        if mask[a] == 0:
            continue
        gx = grad_e[a, 0]
        gy = grad_e[a, 1]
        gz = grad_e[a, 2]
        g = math.sqrt(gx * gx + gy * gy + gz * gz)
        rho_a = rho[a]
        if use_limiter:
            R = knudsen_ratio(g, kappa_r[a], rho_a, rho_a * xi[a])
        else:
            R = 0.0
        lam_a = lp_lambda(R)
        f_a = eddington_factor(lam_a, R)
        lam[a] = lam_a
        edd[a] = f_a
        d_a = c * lam_a / (kappa_r[a] * rho_a)
        diff_coef[a] = d_a
        flux[a, 0] = -d_a * gx
        flux[a, 1] = -d_a * gy
        flux[a, 2] = -d_a * gz
        if want_work:
            if g > 0.0:
                nx = gx / g
                ny = gy / g
                nz = gz / g
            else:
                nx = 0.0
                ny = 0.0
                nz = 0.0
            divv = dvdx[a, 0] + dvdx[a, 4] + dvdx[a, 8]
            work[a] = eddington_contraction(dvdx, a, nx, ny, nz, f_a, divv)
        else:
            work[a] = 0.0


@njit(parallel=True, cache=True)
def rate_kernel(
    x,
    m,
    rho,
    omega,
    xi,
    diff_coef,
    work,
    h_inv,
    grad_norm,
    phase,
    indptr,
    indices,
    period,
    kid,
    ndim,
    mask,
    dxidt,
):
    """d xi_a/dt = sum_b w_ab (E_b - E_a) - xi_a (grad v : f)_a for masked particles.

    The diffusion term in the second-derivative form of CM99 (see formulas.py), the pair weight
    :func:`~ashfall.physics.radiation.formulas.pair_weight` (docs/radiation.md eqs. 8, 10).
    """
    n = x.shape[0]
    radius = RADII[kid]
    for a in prange(n):
        if mask[a] == 0:
            continue
        ha_inv = h_inv[a]
        rho_a = rho[a]
        e_a = rho_a * xi[a]
        d_a = diff_coef[a]
        omega_a = omega[a]
        total = 0.0
        for k in range(indptr[a], indptr[a + 1]):
            b = indices[k]
            if phase[b] != phase[a]:
                continue
            _, _, _, r2 = separation(x, a, b, period)
            if r2 == 0.0:
                continue
            r = math.sqrt(r2)
            qa = r * ha_inv
            qb = r * h_inv[b]
            if qa >= radius and qb >= radius:
                continue
            _, dfa = kernel_shape(qa, kid, ndim)
            _, dfb = kernel_shape(qb, kid, ndim)
            w = pair_weight(
                m[b],
                rho_a,
                rho[b],
                d_a,
                diff_coef[b],
                grad_norm[a] * dfa / r,
                grad_norm[b] * dfb / r,
                omega_a,
                omega[b],
            )
            total += w * (rho[b] * xi[b] - e_a)
        dxidt[a] = total - xi[a] * work[a]


@njit(parallel=True, cache=True)
def diffusion_sums_kernel(
    x,
    m,
    rho,
    omega,
    xi,
    diff_coef,
    h_inv,
    grad_norm,
    phase,
    indptr,
    indices,
    period,
    kid,
    ndim,
    mask,
    sum_e,
    sum_w,
):
    """The two sums of the implicit diffusion term, for masked particles:
    sum_e[a] = sum_b w_ab E_b and sum_w[a] = rho_a sum_b w_ab, so that the diffusion rate is
    sum_e - sum_w xi_a (Whitehouse, Bate & Monaghan 2005, eq. 22: the "numerator" and
    "denominator"; docs/radiation.md eq. 14). With xi = 1, sum_e is the off-diagonal row sum
    of the operator, which bounds its spectral radius (Gershgorin)."""
    n = x.shape[0]
    radius = RADII[kid]
    for a in prange(n):
        if mask[a] == 0:
            continue
        ha_inv = h_inv[a]
        rho_a = rho[a]
        d_a = diff_coef[a]
        omega_a = omega[a]
        se = 0.0
        sw = 0.0
        for k in range(indptr[a], indptr[a + 1]):
            b = indices[k]
            if phase[b] != phase[a]:
                continue
            _, _, _, r2 = separation(x, a, b, period)
            if r2 == 0.0:
                continue
            r = math.sqrt(r2)
            qa = r * ha_inv
            qb = r * h_inv[b]
            if qa >= radius and qb >= radius:
                continue
            _, dfa = kernel_shape(qa, kid, ndim)
            _, dfb = kernel_shape(qb, kid, ndim)
            w = pair_weight(
                m[b],
                rho_a,
                rho[b],
                d_a,
                diff_coef[b],
                grad_norm[a] * dfa / r,
                grad_norm[b] * dfb / r,
                omega_a,
                omega[b],
            )
            se += w * rho[b] * xi[b]
            sw += w
        sum_e[a] = se
        sum_w[a] = sw * rho_a


#: Columns of the per-particle rows that the one-pass kernels (:func:`explicit_pass_kernel`,
#: :func:`pair_cache_kernel`) gather from: a neighbour's inputs in one or two cache lines
#: instead of one line in each of eight arrays. Built by :func:`pair_inputs_kernel`.
IN_H_INV, IN_GRAD_OMEGA, IN_RHO_INV, IN_ENERGY, IN_MASS, IN_V = 3, 4, 5, 6, 7, 8
PAIR_INPUT_COLUMNS = 11


@njit(parallel=True, cache=True)
def pair_inputs_kernel(x, v, m, rho, omega, xi, h_inv, grad_norm, out):
    """Per particle, in one row: x (3), 1/h, C_d/(h^(d+1) Omega), 1/rho, E = rho xi, m, v (3)."""
    for a in prange(x.shape[0]):
        out[a, 0] = x[a, 0]
        out[a, 1] = x[a, 1]
        out[a, 2] = x[a, 2]
        out[a, IN_H_INV] = h_inv[a]
        out[a, IN_GRAD_OMEGA] = grad_norm[a] / omega[a]
        out[a, IN_RHO_INV] = 1.0 / rho[a]
        out[a, IN_ENERGY] = rho[a] * xi[a]
        out[a, IN_MASS] = m[a]
        out[a, IN_V] = v[a, 0]
        out[a, IN_V + 1] = v[a, 1]
        out[a, IN_V + 2] = v[a, 2]


@njit(inline="always", cache=True)
def _pair_terms(inputs, a, b, period, kid, ndim, radius):
    """What the positions fix for the pair (a, b), from :func:`pair_inputs_kernel`'s rows,
    without a branch on the distance: (in_reach, dx, dy, dz, w_a, geometry) with
    in_reach = 1 inside either support (0 outside, or for coincident particles, where the
    other terms are 0), dx = x_a - x_b (minimum image), w_a = m_b C_a df_a/(h_a^(d+1) Omega_a r)
    so that m_b grad_a W_ab(h_a) / Omega_a = w_a (dx, dy, dz), zero outside a's support, and
    geometry the g_ab of :func:`~ashfall.physics.radiation.formulas.pair_geometry`
    (docs/radiation.md eq. 8) in the grouping -1/2 m_b (1/r) (1/rho_a 1/rho_b) (C_a df_a /
    Omega_a + C_b df_b / Omega_b), equal to it to round-off."""
    # the rows start with x: the separation of rows a, b is that of the positions
    dx, dy, dz, r2 = separation(inputs, a, b, period)
    if r2 == 0.0:
        return 0, 0.0, 0.0, 0.0, 0.0, 0.0
    r = math.sqrt(r2)
    r_inv = 1.0 / r
    qa = r * inputs[a, IN_H_INV]
    qb = r * inputs[b, IN_H_INV]
    in_reach = 1 if (qa < radius or qb < radius) else 0
    term_a = inputs[a, IN_GRAD_OMEGA] * shape_derivative(qa, kid, ndim)
    term_b = inputs[b, IN_GRAD_OMEGA] * shape_derivative(qb, kid, ndim)
    m_b = inputs[b, IN_MASS]
    geometry = (
        -0.5 * m_b * r_inv * (inputs[a, IN_RHO_INV] * inputs[b, IN_RHO_INV]) * (term_a + term_b)
    )
    return in_reach, dx, dy, dz, m_b * term_a * r_inv, geometry


@njit(parallel=True, cache=True, fastmath={"contract"})
def pair_cache_kernel(
    inputs,
    phase,
    indptr,
    same_end,
    indices,
    period,
    kid,
    ndim,
    want_dvdx,
    cache_end,
    cache_b,
    grad_vec,
    geometry,
    grad_e,
    dvdx,
):
    """What the positions fix, per pair (a, b) that enters the radiation sums, for the implicit
    solver's sweeps (positions, h, rho and Omega do not change during the solve), and in the
    same pass the gradients of the starting state.

    The pairs of particle a go into the neighbour list's own slots, packed at the front of its
    row: slots ``indptr[a]`` to ``cache_end[a]`` (other phase, r = 0 and pairs outside both
    supports left out), ``cache_b`` the neighbour. One pass, no counting pass before it;
    beyond ``cache_end[a]`` the row holds at most one rejected pair and is never read. Reads
    the rows of :func:`pair_inputs_kernel`. Per pair:

    grad_vec = m_b dW/dr(r_ab, h_a) (x_a - x_b) / (r_ab Omega_a rho_a), so that
    grad E_a = sum grad_vec (E_b - E_a) (docs/radiation.md eq. 7, as :func:`gradient_kernel`;
    zero outside a's own support), geometry = g_ab of
    :func:`~ashfall.physics.radiation.formulas.pair_geometry` (eq. 8) (both to round-off, as
    :func:`explicit_pass_kernel` takes them), and ``grad_e`` and,
    if ``want_dvdx``, ``dvdx`` of every particle for energies ``xi``. 36 bytes per pair.
    """
    n = inputs.shape[0]
    radius = RADII[kid]
    for a in prange(n):
        norm_a = inputs[a, IN_RHO_INV]
        e_a = inputs[a, IN_ENERGY]
        vxa = inputs[a, IN_V]
        vya = inputs[a, IN_V + 1]
        vza = inputs[a, IN_V + 2]
        gx = 0.0
        gy = 0.0
        gz = 0.0
        d00 = 0.0
        d01 = 0.0
        d02 = 0.0
        d10 = 0.0
        d11 = 0.0
        d12 = 0.0
        d20 = 0.0
        d21 = 0.0
        d22 = 0.0
        slot = indptr[a]
        for k in range(indptr[a], same_end[a]):
            b = indices[k]
            if phase[b] != phase[a]:
                continue
            in_reach, dx, dy, dz, w_r, g = _pair_terms(inputs, a, b, period, kid, ndim, radius)
            w_r *= norm_a
            cx = w_r * dx
            cy = w_r * dy
            cz = w_r * dz
            cache_b[slot] = b
            geometry[slot] = g
            grad_vec[slot, 0] = cx
            grad_vec[slot, 1] = cy
            grad_vec[slot, 2] = cz
            slot += in_reach
            de = inputs[b, IN_ENERGY] - e_a
            gx += de * cx
            gy += de * cy
            gz += de * cz
            if want_dvdx:
                dvx = inputs[b, IN_V] - vxa
                dvy = inputs[b, IN_V + 1] - vya
                dvz = inputs[b, IN_V + 2] - vza
                d00 += dvx * cx
                d01 += dvy * cx
                d02 += dvz * cx
                d10 += dvx * cy
                d11 += dvy * cy
                d12 += dvz * cy
                d20 += dvx * cz
                d21 += dvy * cz
                d22 += dvz * cz
        cache_end[a] = slot
        grad_e[a, 0] = gx
        grad_e[a, 1] = gy
        grad_e[a, 2] = gz
        if want_dvdx:
            _store_velocity_gradient(dvdx, a, 1.0, d00, d01, d02, d10, d11, d12, d20, d21, d22)


@njit(parallel=True, cache=True, fastmath={"contract"})
def explicit_pass_kernel(
    inputs,
    phase,
    indptr,
    same_end,
    indices,
    period,
    kid,
    ndim,
    want_dvdx,
    grad_e,
    dvdx,
    cache_end,
    cache_b,
    geometry,
):
    """:func:`gradient_kernel` for every particle (its grad E and dv/dx, to round-off) and, in
    the same pass, the pair geometry g_ab of every pair that enters the sums, packed at the
    front of each particle's row of the neighbour list as in :func:`pair_cache_kernel`
    (``cache_b`` the neighbour, slots ``indptr[a]`` to ``cache_end[a]``; 12 bytes per slot),
    so that the explicit rate (:func:`cached_rate_kernel`) needs no second pass of kernel
    evaluations. Reads the rows of :func:`pair_inputs_kernel`; the pairs are taken without a
    branch on their distance (:func:`_pair_terms`: a pair outside both supports adds zero and
    its slot is overwritten by the next), and multiply-adds may be fused."""
    n = inputs.shape[0]
    radius = RADII[kid]
    for a in prange(n):
        e_a = inputs[a, IN_ENERGY]
        vxa = inputs[a, IN_V]
        vya = inputs[a, IN_V + 1]
        vza = inputs[a, IN_V + 2]
        gx = 0.0
        gy = 0.0
        gz = 0.0
        d00 = 0.0
        d01 = 0.0
        d02 = 0.0
        d10 = 0.0
        d11 = 0.0
        d12 = 0.0
        d20 = 0.0
        d21 = 0.0
        d22 = 0.0
        slot = indptr[a]
        for k in range(indptr[a], same_end[a]):
            b = indices[k]
            if phase[b] != phase[a]:
                continue
            in_reach, dx, dy, dz, w_r, g = _pair_terms(inputs, a, b, period, kid, ndim, radius)
            cache_b[slot] = b
            geometry[slot] = g
            slot += in_reach
            de = inputs[b, IN_ENERGY] - e_a
            gx += de * w_r * dx
            gy += de * w_r * dy
            gz += de * w_r * dz
            if want_dvdx:
                dvx = inputs[b, IN_V] - vxa
                dvy = inputs[b, IN_V + 1] - vya
                dvz = inputs[b, IN_V + 2] - vza
                d00 += dvx * w_r * dx
                d01 += dvy * w_r * dx
                d02 += dvz * w_r * dx
                d10 += dvx * w_r * dy
                d11 += dvy * w_r * dy
                d12 += dvz * w_r * dy
                d20 += dvx * w_r * dz
                d21 += dvy * w_r * dz
                d22 += dvz * w_r * dz
        cache_end[a] = slot
        # 1/(Omega_a rho_a) of eq. 7 (C_a / h_a^(d+1) is in w_r's inputs row, see _pair_terms)
        norm = inputs[a, IN_RHO_INV]
        grad_e[a, 0] = gx * norm
        grad_e[a, 1] = gy * norm
        grad_e[a, 2] = gz * norm
        if want_dvdx:
            _store_velocity_gradient(dvdx, a, norm, d00, d01, d02, d10, d11, d12, d20, d21, d22)


@njit(parallel=True, cache=True)
def cached_rate_kernel(
    rho, xi, diff_coef, work, cache_start, cache_end, cache_b, geometry, mask, dxidt
):
    """:func:`rate_kernel` from cached pair geometry (:func:`explicit_pass_kernel` or
    :func:`pair_cache_kernel`; the geometry equal to rate_kernel's to round-off):
    d xi_a/dt = sum_b w_ab (E_b - E_a) - xi_a W_a,
    w_ab = 4 D_a D_b/(D_a + D_b) g_ab (docs/radiation.md eqs. 8, 10)."""
    for a in prange(rho.shape[0]):
        if mask[a] == 0:
            continue
        e_a = rho[a] * xi[a]
        d_a = diff_coef[a]
        total = 0.0
        for k in range(cache_start[a], cache_end[a]):
            b = cache_b[k]
            w = harmonic_diffusion(d_a, diff_coef[b]) * geometry[k]
            total += w * (rho[b] * xi[b] - e_a)
        dxidt[a] = total - xi[a] * work[a]


@njit(parallel=True, cache=True)
def energy_density_kernel(rho, xi, out):
    """E = rho xi of every particle (the gathered value of the gradient sweeps)."""
    for a in prange(rho.shape[0]):
        out[a] = rho[a] * xi[a]


@njit(parallel=True, cache=True, fastmath={"contract"})
def cached_gradient_kernel(energy, cache_start, cache_end, cache_b, grad_vec, mask, grad_e):
    """grad E of masked particles from the cache of :func:`pair_cache_kernel`
    (docs/radiation.md eq. 7), ``energy`` = rho xi: the same sum as :func:`gradient_kernel`
    without the kernel evaluations, bit for bit the pass's own ``grad_e`` (a pair outside
    a's support adds (E_b - E_a) * 0; multiply-adds fused as there)."""
    for a in prange(energy.shape[0]):
        if mask[a] == 0:
            continue
        e_a = energy[a]
        gx = 0.0
        gy = 0.0
        gz = 0.0
        for k in range(cache_start[a], cache_end[a]):
            de = energy[cache_b[k]] - e_a
            gx += de * grad_vec[k, 0]
            gy += de * grad_vec[k, 1]
            gz += de * grad_vec[k, 2]
        grad_e[a, 0] = gx
        grad_e[a, 1] = gy
        grad_e[a, 2] = gz


@njit(parallel=True, cache=True)
def cached_sums_kernel(
    rho,
    xi,
    diff_coef,
    cache_start,
    cache_end,
    cache_b,
    geometry,
    want_row_sum,
    mask,
    sum_e,
    sum_w,
    row_sum,
):
    """:func:`diffusion_sums_kernel` from the cached pair geometry of :func:`pair_cache_kernel`:
    w_ab = 4 D_a D_b/(D_a + D_b) g_ab (docs/radiation.md eqs. 8, 14), bit for bit the weight
    that :func:`cached_rate_kernel` uses (and that of :func:`rate_kernel` to round-off). With
    ``want_row_sum`` also row_sum[a] = sum_b w_ab rho_b, the sum_e of xi = 1 (the Gershgorin
    bound of eq. 17) in the same pass."""
    for a in prange(rho.shape[0]):
        if mask[a] == 0:
            continue
        d_a = diff_coef[a]
        se = 0.0
        sw = 0.0
        s1 = 0.0
        for k in range(cache_start[a], cache_end[a]):
            b = cache_b[k]
            w = harmonic_diffusion(d_a, diff_coef[b]) * geometry[k]
            wr = w * rho[b]
            se += wr * xi[b]
            sw += w
            if want_row_sum:
                s1 += wr
        sum_e[a] = se
        sum_w[a] = sw * rho[a]
        if want_row_sum:
            row_sum[a] = s1


@njit(parallel=True, cache=True)
def local_update_kernel(
    xi_old,
    u_old,
    xi_iter,
    u_iter,
    sum_e,
    sum_w,
    work,
    rho,
    kappa_p,
    cv,
    a_rad,
    c,
    dt,
    dt_exchange,
    exchange,
    mask,
    xi_new,
    u_new,
):
    """One backward-Euler update of (xi, u) per masked particle with neighbours fixed.

    Whitehouse, Bate & Monaghan (2005, eq. 22; docs/radiation.md eqs. 14-15). The diffusion
    enters through ``sum_e`` and ``sum_w``; a positive work coefficient (expansion) is taken
    implicitly, a negative one (compression, a source) from the current iterate, which keeps
    every term of the update non-negative. Unmasked particles keep their iterate.

    ``dt`` multiplies the diffusion sums and the work term, ``dt_exchange[a]`` (an array) the
    exchange of particle a: both are the step on global steps; on block steps the sums and
    the work come scaled by each pair's and each particle's own step (``dt`` = 1) and a
    partner's exchange step is 0.
    """
    cv4 = cv * cv * cv * cv
    for a in prange(rho.shape[0]):
        if mask[a] == 0:
            xi_new[a] = xi_iter[a]
            u_new[a] = u_iter[a]
            continue
        w_a = work[a]
        source = xi_old[a] + dt * sum_e[a]
        chi = 1.0 + dt * sum_w[a]
        if w_a > 0.0:
            chi += dt * w_a
        else:
            source -= dt * w_a * xi_iter[a]
        beta = dt_exchange[a] * c * kappa_p[a] * rho[a] if exchange else 0.0
        q = a_rad / (cv4 * rho[a])
        u1, xi1, _ = solve_local_implicit(source, chi, beta, u_old[a], q)
        xi_new[a] = xi1
        u_new[a] = u1


@njit(parallel=True, cache=True)
def residual_kernel(
    xi_old,
    u_old,
    xi_iter,
    u_iter,
    sum_e,
    sum_w,
    work,
    rho,
    kappa_p,
    cv,
    a_rad,
    c,
    dt,
    dt_exchange,
    exchange,
    mask,
    xi_cons,
    residual,
):
    """Backward-Euler residuals of the current iterate and its conservative form, for masked
    particles (docs/radiation.md eqs. 11, 14, 16).

    xi_cons = xi_old + dt (sum_e - (sum_w + W) xi) - (u - u_old) is the radiation energy that
    makes the step conserve energy exactly: the diffusion sums are antisymmetric in
    m_a w_ab, and the gas gains what the radiation loses. ``residual`` is the larger of
    |xi_cons - xi| / xi and |u - u_old - dt X(xi, u)| / u, X the exchange rate: the relative
    amount by which the iterate fails the backward-Euler equations with every neighbour at its
    current value.
    """
    for a in prange(rho.shape[0]):
        if mask[a] == 0:
            continue
        xi_a = xi_iter[a]
        u_a = u_iter[a]
        du = u_a - u_old[a]
        value = xi_old[a] + dt * (sum_e[a] - (sum_w[a] + work[a]) * xi_a) - du
        xi_cons[a] = value
        res = abs(value - xi_a) / max(abs(xi_a), 1e-300)
        if exchange:
            x_rate = exchange_rate(c, kappa_p[a], rho[a], xi_a, u_a, a_rad, cv)
            res_u = abs(du - dt_exchange[a] * x_rate) / max(abs(u_a), 1e-300)
            if res_u > res:
                res = res_u
        residual[a] = res


@njit(parallel=True, cache=True)
def chebyshev_kernel(
    mask,
    accelerate,
    omega,
    xi_prev,
    xi_jacobi,
    u_old,
    rho,
    kappa_p,
    cv,
    a_rad,
    c,
    dt_exchange,
    exchange,
    u_jacobi,
):
    """Chebyshev semi-iteration xi_new = xi_prev + omega (J(xi) - xi_prev) for masked particles
    that were also updated in the sweep before (``accelerate``), in place in ``xi_jacobi``
    (Golub & Varga 1961, Numerische Mathematik 3, 147; docs/radiation.md eq. 17).

    Only xi is extrapolated: u then follows from the particle's own backward-Euler gas
    equation (:func:`~ashfall.physics.radiation.formulas.gas_energy_implicit`), so that the
    local exchange stays solved exactly. Extrapolating u as well breaks that equation by
    beta |delta xi|, beta = dt c kappa_P rho >> 1 for a stiff exchange, and the iteration
    stalls. A particle that rejoins the iteration takes the plain Jacobi value; the result is
    kept at or above a tenth of the Jacobi value, so xi and u stay positive."""
    cv4 = cv * cv * cv * cv
    for a in prange(mask.shape[0]):
        if mask[a] == 0 or accelerate[a] == 0:
            continue
        xi = xi_prev[a] + omega * (xi_jacobi[a] - xi_prev[a])
        xi = max(xi, 0.1 * xi_jacobi[a])
        xi_jacobi[a] = xi
        if exchange:
            beta = dt_exchange[a] * c * kappa_p[a] * rho[a]
            u_jacobi[a] = gas_energy_implicit(xi, beta, u_old[a], a_rad / (cv4 * rho[a]))


@njit(parallel=True, cache=True)
def jacobi_radius_kernel(sum_one, sum_w, dt, mask, out):
    """Gershgorin bound of the Jacobi iteration's spectral radius per particle,
    dt sum_b w_ab rho_b / (1 + dt rho_a sum_b w_ab) (docs/radiation.md eq. 17); ``sum_one`` is
    :func:`diffusion_sums_kernel`'s sum_e for xi = 1."""
    for a in prange(mask.shape[0]):
        out[a] = dt * sum_one[a] / (1.0 + dt * sum_w[a]) if mask[a] else 0.0


@njit(parallel=True, cache=True)
def spread_kernel(flags, indptr, indices, allowed, mask):
    """mask[a] = 1 where ``allowed[a]`` and a or one of its neighbours is flagged: the
    particles whose neighbour sums see a changed value."""
    for a in prange(flags.shape[0]):
        if allowed[a] == 0:
            mask[a] = 0
            continue
        hit = flags[a]
        if hit == 0:
            for k in range(indptr[a], indptr[a + 1]):
                if flags[indices[k]] != 0:
                    hit = 1
                    break
        mask[a] = hit


@njit(parallel=True, cache=True)
def force_kernel(
    x,
    m,
    rho,
    omega,
    xi,
    lam,
    grad_e,
    h_inv,
    grad_norm,
    phase,
    indptr,
    indices,
    period,
    kid,
    ndim,
    active,
    accel,
):
    """Radiation pressure acceleration -(lambda/rho) grad E = kappa_R F / c (Whitehouse & Bate
    2004; docs/radiation.md eq. 9), added into ``accel`` for active particles, in two parts:

    the isotropic pressure P = E/3 of the diffusion limit in the symmetric SPH form
    -sum_b m_b [P_a/(Omega_a rho_a^2) grad_a W_ab(h_a) + P_b/(Omega_b rho_b^2) grad_a W_ab(h_b)]
    (the conjugate of the work term's isotropic part xi div v / 3 with the difference-form
    velocity gradient, eq. 10: together they conserve momentum and energy pair by pair, as
    Phantom adds P_rad = E/3 to the gas pressure), and the limiter's correction
    -((lambda_a - 1/3)/rho_a) grad E_a with (grad E)_a of eq. 7, zero in the diffusion limit.
    """
    n = x.shape[0]
    radius = RADII[kid]
    third = 1.0 / 3.0
    for a in prange(n):
        if active[a] == 0:
            continue
        ha_inv = h_inv[a]
        p_a = third * xi[a] / (omega[a] * rho[a])  # P_a / (Omega_a rho_a^2)
        fx = 0.0
        fy = 0.0
        fz = 0.0
        for k in range(indptr[a], indptr[a + 1]):
            b = indices[k]
            if phase[b] != phase[a]:
                continue
            dx, dy, dz, r2 = separation(x, a, b, period)
            if r2 == 0.0:
                continue
            r = math.sqrt(r2)
            qa = r * ha_inv
            qb = r * h_inv[b]
            if qa >= radius and qb >= radius:
                continue
            _, dfa = kernel_shape(qa, kid, ndim)
            _, dfb = kernel_shape(qb, kid, ndim)
            p_b = third * xi[b] / (omega[b] * rho[b])
            # grad_a W_ab(h) = dW/dr(r, h) (x_a - x_b) / r
            s = m[b] * (p_a * grad_norm[a] * dfa + p_b * grad_norm[b] * dfb) / r
            fx += s * dx
            fy += s * dy
            fz += s * dz
        rest = (lam[a] - third) / rho[a]
        accel[a, 0] -= fx + rest * grad_e[a, 0]
        accel[a, 1] -= fy + rest * grad_e[a, 1]
        accel[a, 2] -= fz + rest * grad_e[a, 2]


@njit(parallel=True, cache=True)
def timestep_kernel(h, diff_coef, courant, active, out):
    """dt_rad of every particle (docs/radiation.md eq. 13); inf for inactive particles."""
    for a in prange(h.shape[0]):
        out[a] = radiation_timestep(courant, h[a], diff_coef[a]) if active[a] else np.inf


@njit(cache=True)
def _explicit_rate(
    x,
    v,
    m,
    rho,
    omega,
    xi,
    h_inv,
    grad_norm,
    phase,
    indptr,
    indices,
    period,
    kid,
    ndim,
    want_work,
    use_limiter,
    c,
    kappa_r,
    active,
    ones,
    grad_e,
    dvdx,
    lam,
    edd,
    diff_coef,
    work,
    flux,
    rate,
):
    """One evaluation of the explicit dxi/dt (diffusion and work terms, docs/radiation.md eqs.
    8, 10) at fixed positions: grad E, the limiter and D, then the rate; a stage of the Heun
    substeps of :func:`subcycle_driver`."""
    gradient_kernel(
        x,
        v,
        m,
        rho,
        omega,
        xi,
        h_inv,
        grad_norm,
        phase,
        indptr,
        indices,
        period,
        kid,
        ndim,
        False,
        ones,
        grad_e,
        dvdx,
    )
    limiter_kernel(
        rho,
        xi,
        kappa_r,
        grad_e,
        dvdx,
        use_limiter,
        want_work,
        c,
        ones,
        lam,
        edd,
        diff_coef,
        work,
        flux,
    )
    rate_kernel(
        x,
        m,
        rho,
        omega,
        xi,
        diff_coef,
        work,
        h_inv,
        grad_norm,
        phase,
        indptr,
        indices,
        period,
        kid,
        ndim,
        active,
        rate,
    )


@njit(cache=True)
def subcycle_driver(
    x,
    v,
    m,
    rho,
    omega,
    h,
    h_inv,
    grad_norm,
    phase,
    indptr,
    indices,
    period,
    kid,
    ndim,
    want_work,
    use_limiter,
    c,
    a_rad,
    cv,
    model,
    constants,
    planck_ratio,
    zeta,
    exchange,
    active,
    dt,
    xi,
    u,
    kappa_r,
    kappa_p,
    lam,
    edd,
    flux,
):
    """Explicit radiation sub-cycled over dt with the positions fixed: Heun (RK2) steps of
    the diffusion and work terms (docs/radiation.md eqs. 8, 10) of at most dt_rad (eq. 13),
    each followed by the exchange by backward Euler (eq. 15) and new opacities. One compiled
    loop: a Python loop would spend more time calling the kernels than in them. Updates xi, u,
    the opacities, lambda, f and the flux in place; returns the number of substeps."""
    n = x.shape[0]
    ones = np.ones(n, dtype=np.uint8)
    grad_e = np.zeros((n, 3))
    dvdx = np.zeros((n, 9))
    diff_coef = np.empty(n)
    work = np.zeros(n)
    rate0 = np.zeros(n)
    rate1 = np.zeros(n)
    xi_start = np.empty(n)
    steps = np.empty(n)
    zeros = np.zeros(n)
    xi_new = np.empty(n)
    u_new = np.empty(n)
    if want_work:
        gradient_kernel(
            x,
            v,
            m,
            rho,
            omega,
            xi,
            h_inv,
            grad_norm,
            phase,
            indptr,
            indices,
            period,
            kid,
            ndim,
            True,
            ones,
            grad_e,
            dvdx,
        )
    done = 0.0
    substeps = 0
    while done < dt * (1.0 - 1e-14):
        _explicit_rate(
            x,
            v,
            m,
            rho,
            omega,
            xi,
            h_inv,
            grad_norm,
            phase,
            indptr,
            indices,
            period,
            kid,
            ndim,
            want_work,
            use_limiter,
            c,
            kappa_r,
            active,
            ones,
            grad_e,
            dvdx,
            lam,
            edd,
            diff_coef,
            work,
            flux,
            rate0,
        )
        timestep_kernel(h, diff_coef, zeta, active, steps)
        tau = min(steps.min(), dt - done)
        for a in range(n):
            xi_start[a] = xi[a]
            xi[a] += tau * rate0[a]
        _explicit_rate(
            x,
            v,
            m,
            rho,
            omega,
            xi,
            h_inv,
            grad_norm,
            phase,
            indptr,
            indices,
            period,
            kid,
            ndim,
            want_work,
            use_limiter,
            c,
            kappa_r,
            active,
            ones,
            grad_e,
            dvdx,
            lam,
            edd,
            diff_coef,
            work,
            flux,
            rate1,
        )
        for a in range(n):
            xi[a] = xi_start[a] + 0.5 * tau * (rate0[a] + rate1[a])
        if exchange:
            local_update_kernel(
                xi,
                u,
                xi,
                u,
                zeros,
                zeros,
                zeros,
                rho,
                kappa_p,
                cv,
                a_rad,
                c,
                tau,
                np.full(n, tau),
                True,
                active,
                xi_new,
                u_new,
            )
            for a in range(n):
                xi[a] = xi_new[a]
                u[a] = u_new[a]
            opacity_kernel(rho, u, cv, model, constants, planck_ratio, kappa_r, kappa_p)
        done += tau
        substeps += 1
    return substeps


@njit(parallel=True, cache=True)
def linear_system_kernel(
    xi_old,
    u_old,
    xi_iter,
    u_iter,
    sum_w,
    work,
    rho,
    kappa_p,
    diff_coef,
    cache_start,
    cache_end,
    cache_b,
    geometry,
    cv,
    a_rad,
    c,
    dt,
    dt_exchange,
    exchange,
    active,
    data,
    diag,
    rhs,
):
    """The backward-Euler equations (docs/radiation.md eq. 14) of every particle at once,
    linearised about the current iterate, as a sparse system M xi = rhs in CSR form on the
    pair cache (docs eq. 24): the Newton step of Whitehouse, Bate & Monaghan (2005, eq. 22)
    with all neighbours implicit instead of held fixed.

    Row a (gas): diag_a xi_a + sum_b data_k xi_b = rhs_a with data_k = -dt w_ab rho_b,
    diag_a = chi_a + beta_a / (1 + 4 beta_a q_a u_a^3), the exchange eliminated with
    q u^4 linearised about the iterate, u = (u0 + beta xi + 3 beta q u_k^4)/(1 + 4 beta q u_k^3)
    (the compressional work source taken from the iterate, as in
    :func:`local_update_kernel`). Other particles keep their xi: data = 0, diag = 1,
    rhs = xi."""
    cv4 = cv * cv * cv * cv
    for a in prange(rho.shape[0]):
        start = cache_start[a]
        stop = cache_end[a]
        if active[a] == 0:
            for k in range(start, stop):
                data[k] = 0.0
            diag[a] = 1.0
            rhs[a] = xi_iter[a]
            continue
        d_a = diff_coef[a]
        for k in range(start, stop):
            b = cache_b[k]
            data[k] = -dt * harmonic_diffusion(d_a, diff_coef[b]) * geometry[k] * rho[b]
        w_a = work[a]
        chi = 1.0 + dt * sum_w[a]
        source = xi_old[a]
        if w_a > 0.0:
            chi += dt * w_a
        else:
            source -= dt * w_a * xi_iter[a]
        if exchange:
            beta = dt_exchange[a] * c * kappa_p[a] * rho[a]
            q = a_rad / (cv4 * rho[a])
            u_k = u_iter[a]
            slope = 4.0 * beta * q * u_k * u_k * u_k
            u_const = (u_old[a] + 0.75 * slope * u_k) / (1.0 + slope)
            # beta q u^4 ~ beta q u_k^4 + slope (u - u_k), u = u_const + beta xi / (1 + slope)
            chi += beta / (1.0 + slope)
            source += 0.25 * slope * u_k + slope * (u_const - u_k)
        diag[a] = chi
        rhs[a] = source


@njit(parallel=True, cache=True)
def gas_update_kernel(xi, u_old, rho, kappa_p, cv, a_rad, c, dt_exchange, active, u_out):
    """u of every gas particle from its own backward-Euler gas equation
    u = u0 + beta (xi - q u^4) for given xi (docs/radiation.md eq. 15;
    :func:`~ashfall.physics.radiation.formulas.gas_energy_implicit`)."""
    cv4 = cv * cv * cv * cv
    for a in prange(rho.shape[0]):
        if active[a] == 0:
            continue
        beta = dt_exchange[a] * c * kappa_p[a] * rho[a]
        u_out[a] = gas_energy_implicit(xi[a], beta, u_old[a], a_rad / (cv4 * rho[a]))


@njit(parallel=True, cache=True, fastmath={"contract"})
def cached_velocity_gradient_kernel(v, cache_start, cache_end, cache_b, grad_vec, dvdx):
    """dv_j/dx_i of every particle from the cache of :func:`pair_cache_kernel`
    (docs/radiation.md eq. 7 for A = v), bit for bit the ``dvdx`` that pass computes
    (multiply-adds fused as there), for
    velocities that changed since the cache was built (the kick between the derivatives and
    the implicit solve)."""
    for a in prange(v.shape[0]):
        d00 = 0.0
        d01 = 0.0
        d02 = 0.0
        d10 = 0.0
        d11 = 0.0
        d12 = 0.0
        d20 = 0.0
        d21 = 0.0
        d22 = 0.0
        vax = v[a, 0]
        vay = v[a, 1]
        vaz = v[a, 2]
        for k in range(cache_start[a], cache_end[a]):
            b = cache_b[k]
            cx = grad_vec[k, 0]
            cy = grad_vec[k, 1]
            cz = grad_vec[k, 2]
            dvx = v[b, 0] - vax
            dvy = v[b, 1] - vay
            dvz = v[b, 2] - vaz
            d00 += dvx * cx
            d01 += dvy * cx
            d02 += dvz * cx
            d10 += dvx * cy
            d11 += dvy * cy
            d12 += dvz * cy
            d20 += dvx * cz
            d21 += dvy * cz
            d22 += dvz * cz
        dvdx[a, 0] = d00
        dvdx[a, 1] = d01
        dvdx[a, 2] = d02
        dvdx[a, 3] = d10
        dvdx[a, 4] = d11
        dvdx[a, 5] = d12
        dvdx[a, 6] = d20
        dvdx[a, 7] = d21
        dvdx[a, 8] = d22


@njit(parallel=True, cache=True)
def pair_step_kernel(cache_start, cache_end, cache_b, stepping, dt, geometry, out):
    """The pair geometry of the split update on block steps (docs/timesteps.md), each pair
    over its own step: out_k = min(dt_a, dt_b) g_ab for a pair with a stepping member
    (``stepping``, uint8), 0 for a pair of two non-stepping particles (left alone). A pair's
    two slots get the same factor, so m_a w_ab dt_ab stays symmetric and the pair's exchange
    of radiation energy antisymmetric (Whitehouse, Bate & Monaghan 2005, eq. 22, with dt_ab
    in place of the global dt)."""
    for a in prange(cache_start.shape[0] - 1):
        dt_a = dt[a]
        own = stepping[a]
        for k in range(cache_start[a], cache_end[a]):
            b = cache_b[k]
            if own == 0 and stepping[b] == 0:
                out[k] = 0.0
            else:
                out[k] = geometry[k] * min(dt_a, dt[b])
