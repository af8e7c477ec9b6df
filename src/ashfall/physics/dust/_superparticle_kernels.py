"""Compiled particle loops of the super-particle dust module (gather form, race-free).

Every loop runs over particles ``a`` in ``prange`` and writes only row ``a``. A dust row
interpolates the gas at its position with the gas particles' smoothing lengths,
W(|x_a - x_b|, h_b) (docs/dust.md eq. S1); a gas row collects the back-reaction of the grains
within its own kernel, with the same W(|x_a - x_b|, h_b), so that every impulse a grain gives
to the gas is received in full (eq. S5). Boundary particles count as gas (``phase`` 0) for the
interpolation and receive nothing; sinks (phase 2) take no part. Equation numbers S1-S7 are
those of docs/dust.md, section "Super-particles".
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit, prange

from ashfall.kernels._shapes import NORMS, RADII, kernel_shape
from ashfall.neighbours._periodic import separation
from ashfall.physics.dust.drag import DRAG_CONSTANT_K, DRAG_CONSTANT_TS, drag_stopping_time
from ashfall.physics.dust.formulas import gas_adiabatic_index, relaxation_weight

GAS, DUST = 0, 1


@njit(inline="always", cache=True)
def _gas_weight(a, b, x, h, period, kid, ndim, norm, radius):
    """W(|x_a - x_b|, h_b), the kernel of gas particle b at grain a (zero outside)."""
    _, _, _, r2 = separation(x, a, b, period)
    hb = h[b]
    q = math.sqrt(r2) / hb
    if q >= radius:
        return 0.0
    f, _ = kernel_shape(q, kid, ndim)
    return norm * f / hb**ndim


@njit(inline="always", cache=True)
def _gas_mass_weight(a, b, phase, m, x, h, period, kid, ndim, norm, radius):
    """m_b W(|x_a - x_b|, h_b) of neighbour b at grain a where b is gas (eq. S1), else 0."""
    if phase[b] != GAS:
        return 0.0
    return m[b] * _gas_weight(a, b, x, h, period, kid, ndim, norm, radius)


@njit(inline="always", cache=True)
def _grain_weight(a, b, phase, rho_gas, x, h, period, kid, ndim, norm, radius):
    """W(|x_b - x_a|, h_a), the kernel of gas particle a at neighbour b, where b is a grain
    with gas at its position (rho_g(x_b) > 0), else 0: the weight of a's share of b's drag
    (eqs. S5, S6)."""
    if phase[b] != DUST or not rho_gas[b] > 0.0:
        return 0.0
    return _gas_weight(b, a, x, h, period, kid, ndim, norm, radius)


@njit(inline="always", cache=True)
def grain_stopping_time(drag, grain_size, rho_gas, rho_dust, sound_speed, gamma, dv2):
    """Stopping time t_d of a grain in the gas interpolated at its position (eq. S2).

    The time of the dust equation dv_d/dt = -(v_d - v_g)/t_d: the single-grain time of
    :func:`ashfall.physics.dust.drag.stopping_time` with rho_dust = 0 for the physical laws
    (Epstein, Stokes; t_d = rho_grain s/(rho_g v_th f) in Epstein), rho_d/K for
    ``constant_k`` (so that the mixture relaxes on rho_g rho_d/(K rho), eq. D10) and the
    fixed t_s for ``constant_ts``. Infinite without gas. ``drag`` is the tuple of
    :meth:`ashfall.physics.dust.drag.DragConstants.as_tuple`.
    """
    if not rho_gas > 0.0:
        return math.inf
    law = drag[0]
    if law == DRAG_CONSTANT_K:
        drag_coefficient = drag[4]
        if drag_coefficient <= 0.0:
            return math.inf
        return rho_dust / drag_coefficient
    if law == DRAG_CONSTANT_TS:
        return drag[5]
    return drag_stopping_time(drag, grain_size, rho_gas, 0.0, sound_speed, dv2, gamma)


@njit(parallel=True, cache=True)
def gas_at_grains_kernel(
    phase,
    x,
    m,
    h,
    indptr,
    indices,
    period,
    kid,
    ndim,
    v,
    rho,
    sound_speed,
    pressure,
    accel,
    rho_gas,
    v_gas,
    cs_gas,
    gamma_gas,
    a_gas,
):
    """Gas density, velocity, sound speed, adiabatic index and acceleration at every grain (S1).

    rho_g(x_a) = sum_b m_b W(x_a - x_b, h_b) and, for q = v, c_s, gamma = rho c_s^2/P, a,
    q_g(x_a) = sum_b m_b q_b W(x_a - x_b, h_b) / rho_g(x_a) over the gas neighbours b: the
    SPH density of the gas at the grain, and mass-weighted (Shepard-normalised) averages that
    are exact for uniform fields. Gas rows are set to zero; a grain without gas neighbours gets
    rho_g = 0 and its own velocity (no drag).
    """
    n = x.shape[0]
    norm = NORMS[kid, ndim - 1]
    radius = RADII[kid]
    for a in prange(n):
        rho_sum = 0.0
        vx = 0.0
        vy = 0.0
        vz = 0.0
        cs = 0.0
        gam = 0.0
        ax = 0.0
        ay = 0.0
        az = 0.0
        if phase[a] == DUST:
            for k in range(indptr[a], indptr[a + 1]):
                b = np.int64(indices[k])
                w = _gas_mass_weight(a, b, phase, m, x, h, period, kid, ndim, norm, radius)
                if w == 0.0:
                    continue
                rho_sum += w
                vx += w * v[b, 0]
                vy += w * v[b, 1]
                vz += w * v[b, 2]
                cs += w * sound_speed[b]
                gam += w * gas_adiabatic_index(rho[b], pressure[b], sound_speed[b])
                ax += w * accel[b, 0]
                ay += w * accel[b, 1]
                az += w * accel[b, 2]
        rho_gas[a] = rho_sum
        if rho_sum > 0.0:
            inv = 1.0 / rho_sum
            v_gas[a, 0] = vx * inv
            v_gas[a, 1] = vy * inv
            v_gas[a, 2] = vz * inv
            cs_gas[a] = cs * inv
            gamma_gas[a] = gam * inv
            a_gas[a, 0] = ax * inv
            a_gas[a, 1] = ay * inv
            a_gas[a, 2] = az * inv
        else:
            for i in range(3):
                v_gas[a, i] = v[a, i] if phase[a] == DUST else 0.0
                a_gas[a, i] = 0.0
            cs_gas[a] = 0.0
            gamma_gas[a] = 1.0


@njit(parallel=True, cache=True)
def stopping_time_kernel(
    phase,
    v,
    rho,
    grain_size,
    rho_gas,
    v_gas,
    cs_gas,
    gamma_gas,
    drag,
    out_stopping_time,
):
    """t_d of every grain from the interpolated gas (eq. S2); inf for gas rows and bare grains.

    ``rho`` is the particle's own SPH density, which for a grain is the dust density rho_d
    (the density sum runs over one phase), used by ``constant_k``; ``grain_size`` is per
    particle so that a grown size enters here; ``drag`` the tuple of
    :meth:`~ashfall.physics.dust.drag.DragConstants.as_tuple` (its grain size unused).
    """
    n = v.shape[0]
    for a in prange(n):
        t_d = math.inf
        if phase[a] == DUST:
            dvx = v[a, 0] - v_gas[a, 0]
            dvy = v[a, 1] - v_gas[a, 1]
            dvz = v[a, 2] - v_gas[a, 2]
            t_d = grain_stopping_time(
                drag,
                grain_size[a],
                rho_gas[a],
                rho[a],
                cs_gas[a],
                gamma_gas[a],
                dvx * dvx + dvy * dvy + dvz * dvz,
            )
        out_stopping_time[a] = t_d


@njit(inline="always", cache=True)
def _dust_to_gas(a, rho, rho_gas, back_reaction):
    """epsilon_a = rho_d / rho_g at grain a with back-reaction (eq. S4), else 0."""
    if not back_reaction or not rho_gas[a] > 0.0:
        return 0.0
    return rho[a] / rho_gas[a]


@njit(parallel=True, cache=True)
def explicit_rates_kernel(
    phase,
    active,
    x,
    m,
    h,
    indptr,
    indices,
    period,
    kid,
    ndim,
    v,
    rho,
    rho_gas,
    v_gas,
    grain_stopping_time,
    back_reaction,
    accel,
    dudt,
):
    """Drag acceleration of grains and gas and the drag heating of the gas (eqs. S3, S5, S6).

    Grain a: dv_a/dt = -(v_a - v_g(x_a))/t_a. Gas b (with back-reaction):
    dv_b/dt = sum_a m_a W(x_a - x_b, h_b) (v_a - v_g(x_a)) / (rho_g(x_a) t_a),
    du_b/dt = sum_a m_a W(x_a - x_b, h_b) |v_a - v_g(x_a)|^2 / (rho_g(x_a) t_a).
    Gas b receives the share m_b W_ab / rho_g(x_a) of grain a's force, and these shares sum to
    one over b (eq. S1), so sum m dv/dt = 0 and sum m (v . dv/dt + du/dt) = 0 to round-off.
    """
    n = x.shape[0]
    norm = NORMS[kid, ndim - 1]
    radius = RADII[kid]
    for a in prange(n):
        ax = 0.0
        ay = 0.0
        az = 0.0
        heat = 0.0
        if active[a] and phase[a] == DUST:
            rate = 1.0 / grain_stopping_time[a]
            ax = -(v[a, 0] - v_gas[a, 0]) * rate
            ay = -(v[a, 1] - v_gas[a, 1]) * rate
            az = -(v[a, 2] - v_gas[a, 2]) * rate
        elif active[a] and phase[a] == GAS and back_reaction:
            for k in range(indptr[a], indptr[a + 1]):
                b = np.int64(indices[k])
                w = _grain_weight(a, b, phase, rho_gas, x, h, period, kid, ndim, norm, radius)
                if w == 0.0:
                    continue
                f = m[b] * w / (rho_gas[b] * grain_stopping_time[b])
                dvx = v[b, 0] - v_gas[b, 0]
                dvy = v[b, 1] - v_gas[b, 1]
                dvz = v[b, 2] - v_gas[b, 2]
                ax += f * dvx
                ay += f * dvy
                az += f * dvz
                heat += f * (dvx * dvx + dvy * dvy + dvz * dvz)
        accel[a, 0] = ax
        accel[a, 1] = ay
        accel[a, 2] = az
        dudt[a] = heat


@njit(parallel=True, cache=True)
def grain_impulse_kernel(
    phase,
    active,
    v,
    rho,
    rho_gas,
    v_gas,
    relative_acceleration,
    grain_stopping_time,
    back_reaction,
    dt,
    dv_total,
    dv_drag,
):
    """Velocity change of every grain over dt: exact for frozen gas and forcing (eq. S7).

    With Delta v = v_d - v_g(x_d), the non-drag relative acceleration Delta a (removed from the
    kicks, so that the leapfrog moves the grain with the gas's acceleration) and
    Lambda = (1 + epsilon)/t_d, the relative velocity obeys dDelta v/dt = Delta a - Lambda Delta v,
    whose solution over dt gives
        Delta v(dt) - Delta v = (Delta a - Lambda Delta v) E,  E = (1 - exp(-Lambda dt))/Lambda;
    the grain takes the share 1/(1 + epsilon) of that change beyond the free part Delta a dt
    (the gas takes the rest, eq. S5):
        dv_total = Delta a dt + [(Delta a - Lambda Delta v) E - Delta a dt] / (1 + epsilon),
        dv_drag = dv_total - Delta a dt (the drag impulse per unit grain mass).
    E <= 1/Lambda: stable and exact for any Lambda dt, e.g. t_d << dt, where the grain reaches
    the terminal velocity v_g + Delta a / Lambda within the step.
    """
    n = v.shape[0]
    for a in prange(n):
        for i in range(3):
            dv_total[a, i] = 0.0
            dv_drag[a, i] = 0.0
        if not active[a] or phase[a] != DUST:
            continue
        t_d = grain_stopping_time[a]
        if not t_d < math.inf:
            for i in range(3):
                dv_total[a, i] = relative_acceleration[a, i] * dt
            continue
        eps = _dust_to_gas(a, rho, rho_gas, back_reaction)
        rate = (1.0 + eps) / t_d
        weight = relaxation_weight(dt, rate)
        share = 1.0 / (1.0 + eps)
        for i in range(3):
            da = relative_acceleration[a, i]
            relax = (da - rate * (v[a, i] - v_gas[a, i])) * weight
            drag = (relax - da * dt) * share
            dv_drag[a, i] = drag
            dv_total[a, i] = da * dt + drag


@njit(parallel=True, cache=True)
def gas_impulse_kernel(
    phase,
    active,
    x,
    m,
    h,
    indptr,
    indices,
    period,
    kid,
    ndim,
    rho_gas,
    dv_drag,
    dv_gas,
):
    """Back-reaction of the grains' drag impulses on each gas particle (eq. S5).

    dv_b = -sum_a m_a W(x_a - x_b, h_b) dv_drag_a / rho_g(x_a): gas b takes the share
    m_b W_ab / rho_g(x_a) of grain a's impulse -m_a dv_drag_a. Gas b's neighbour list holds
    every grain within its kernel (the list is symmetric), so the shares of a grain sum to one
    and momentum is conserved to round-off.
    """
    n = x.shape[0]
    norm = NORMS[kid, ndim - 1]
    radius = RADII[kid]
    for a in prange(n):
        dvx = 0.0
        dvy = 0.0
        dvz = 0.0
        if active[a] and phase[a] == GAS:
            for k in range(indptr[a], indptr[a + 1]):
                b = np.int64(indices[k])
                w = _grain_weight(a, b, phase, rho_gas, x, h, period, kid, ndim, norm, radius)
                if w == 0.0:
                    continue
                f = m[b] * w / rho_gas[b]
                dvx -= f * dv_drag[b, 0]
                dvy -= f * dv_drag[b, 1]
                dvz -= f * dv_drag[b, 2]
        dv_gas[a, 0] = dvx
        dv_gas[a, 1] = dvy
        dv_gas[a, 2] = dvz


@njit(parallel=True, cache=True)
def grain_work_kernel(
    phase,
    x,
    v_old,
    v_new,
    m,
    h,
    indptr,
    indices,
    period,
    kid,
    ndim,
    rho_gas,
    dv_drag,
    work,
):
    """Kinetic energy that the drag impulses of grain a remove, W_a (eq. S6).

    W_a = -m_a dv_drag_a . (vbar_a - vbar_g(x_a)), vbar = (v + v')/2 and vbar_g its gas
    interpolation (eq. S1): the exact change m (v'^2 - v^2)/2 = m (v' - v) . vbar of the grain
    and of its gas shares due to the drag, with the sign that makes W_a the heat released.
    """
    n = x.shape[0]
    norm = NORMS[kid, ndim - 1]
    radius = RADII[kid]
    for a in prange(n):
        total = 0.0
        if phase[a] == DUST and rho_gas[a] > 0.0:
            gx = 0.0
            gy = 0.0
            gz = 0.0
            for k in range(indptr[a], indptr[a + 1]):
                b = np.int64(indices[k])
                w = _gas_mass_weight(a, b, phase, m, x, h, period, kid, ndim, norm, radius)
                if w == 0.0:
                    continue
                gx += w * (v_old[b, 0] + v_new[b, 0])
                gy += w * (v_old[b, 1] + v_new[b, 1])
                gz += w * (v_old[b, 2] + v_new[b, 2])
            inv = 0.5 / rho_gas[a]
            total = -m[a] * (
                dv_drag[a, 0] * (0.5 * (v_old[a, 0] + v_new[a, 0]) - gx * inv)
                + dv_drag[a, 1] * (0.5 * (v_old[a, 1] + v_new[a, 1]) - gy * inv)
                + dv_drag[a, 2] * (0.5 * (v_old[a, 2] + v_new[a, 2]) - gz * inv)
            )
        work[a] = total


@njit(parallel=True, cache=True)
def gas_heating_kernel(
    phase, active, x, m, h, indptr, indices, period, kid, ndim, rho_gas, work, du
):
    """Drag heat of each gas particle: du_b = sum_a W(x_a - x_b, h_b) W_a / rho_g(x_a) (S6).

    Gas b takes the same share m_b W_ab / rho_g(x_a) of grain a's dissipated energy W_a as of
    its impulse, so sum m du = sum W_a: kinetic plus thermal energy is conserved to round-off
    (with no forcing Delta a; with it, up to the work Delta a dt . vbar of the free part).
    """
    n = x.shape[0]
    norm = NORMS[kid, ndim - 1]
    radius = RADII[kid]
    for a in prange(n):
        heat = 0.0
        if active[a] and phase[a] == GAS:
            for k in range(indptr[a], indptr[a + 1]):
                b = np.int64(indices[k])
                w = _grain_weight(a, b, phase, rho_gas, x, h, period, kid, ndim, norm, radius)
                if w == 0.0:
                    continue
                heat += w * work[b] / rho_gas[b]
        du[a] = heat


# --- block steps: the grain-gas pairs with a stepping member, each over its own step --------


@njit(inline="always", cache=True)
def _pair_included(a, b, stepping, dt):
    """(included, dt_ab): a grain-gas pair is treated on block steps if one of its members
    steps, over min(dt_a, dt_b) (docs/timesteps.md)."""
    if not (stepping[a] or stepping[b]):
        return False, 0.0
    return True, min(dt[a], dt[b])


@njit(inline="always", cache=True)
def _grain_drag(a, dt, v, rho, rho_gas, v_gas, relative_acceleration, t_d, back_reaction):
    """The drag impulse per unit mass of grain a over dt, beyond the free change Delta a dt:
    dv_drag of :func:`grain_impulse_kernel` (eq. S7), zero for a grain without gas."""
    if not t_d[a] < math.inf:
        return 0.0, 0.0, 0.0
    eps = _dust_to_gas(a, rho, rho_gas, back_reaction)
    rate = (1.0 + eps) / t_d[a]
    weight = relaxation_weight(dt, rate)
    share = 1.0 / (1.0 + eps)
    out_x = 0.0
    out_y = 0.0
    out_z = 0.0
    for i in range(3):
        da = relative_acceleration[a, i]
        relax = (da - rate * (v[a, i] - v_gas[a, i])) * weight
        drag = (relax - da * dt) * share
        if i == 0:
            out_x = drag
        elif i == 1:
            out_y = drag
        else:
            out_z = drag
    return out_x, out_y, out_z


@njit(parallel=True, cache=True)
def block_grain_impulse_kernel(
    phase,
    active,
    stepping,
    dt,
    x,
    m,
    h,
    indptr,
    indices,
    period,
    kid,
    ndim,
    v,
    rho,
    rho_gas,
    v_gas,
    relative_acceleration,
    grain_stopping_time,
    back_reaction,
    dv_total,
    dv_drag,
):
    """:func:`grain_impulse_kernel` on block steps: grain a's drag impulse split into the
    shares m_b W(x_a - x_b, h_b)/rho_g(x_a) of its gas neighbours b (eq. S1; they sum to one),
    each share that of the pair (a, b) over the pair's step min(dt_a, dt_b), for the pairs with
    a stepping member only; the free change Delta a dt_a of a stepping grain is its own
    (per-particle) term. With every particle stepping over one dt the shares add up to the
    impulse of :func:`grain_impulse_kernel`."""
    n = x.shape[0]
    norm = NORMS[kid, ndim - 1]
    radius = RADII[kid]
    for a in prange(n):
        tx = 0.0
        ty = 0.0
        tz = 0.0
        if active[a] and phase[a] == DUST and rho_gas[a] > 0.0:
            inv = 1.0 / rho_gas[a]
            for k in range(indptr[a], indptr[a + 1]):
                b = np.int64(indices[k])
                included, dt_ab = _pair_included(a, b, stepping, dt)
                if not included:
                    continue
                w = _gas_mass_weight(a, b, phase, m, x, h, period, kid, ndim, norm, radius)
                if w == 0.0:
                    continue
                gx, gy, gz = _grain_drag(
                    a,
                    dt_ab,
                    v,
                    rho,
                    rho_gas,
                    v_gas,
                    relative_acceleration,
                    grain_stopping_time,
                    back_reaction,
                )
                share = w * inv
                tx += share * gx
                ty += share * gy
                tz += share * gz
        dv_drag[a, 0] = tx
        dv_drag[a, 1] = ty
        dv_drag[a, 2] = tz
        free = stepping[a] and active[a] and phase[a] == DUST
        for i in range(3):
            dv_total[a, i] = dv_drag[a, i]
            if free:
                dv_total[a, i] += relative_acceleration[a, i] * dt[a]


@njit(inline="always", cache=True)
def _gas_share(
    a,
    b,
    stepping,
    dt,
    phase,
    x,
    m,
    h,
    period,
    kid,
    ndim,
    norm,
    radius,
    v,
    rho,
    rho_gas,
    v_gas,
    relative_acceleration,
    grain_stopping_time,
    back_reaction,
):
    """Gas a's part of grain b's impulse over the pair's step: its weight
    f = m_b W_ab / rho_g(x_b) and grain b's impulse (0 and no impulse for a pair without a
    stepping member or outside the kernel)."""
    included, dt_ab = _pair_included(a, b, stepping, dt)
    if not included:
        return 0.0, 0.0, 0.0, 0.0
    w = _grain_weight(a, b, phase, rho_gas, x, h, period, kid, ndim, norm, radius)
    if w == 0.0:
        return 0.0, 0.0, 0.0, 0.0
    gx, gy, gz = _grain_drag(
        b, dt_ab, v, rho, rho_gas, v_gas, relative_acceleration, grain_stopping_time, back_reaction
    )
    return m[b] * w / rho_gas[b], gx, gy, gz


@njit(parallel=True, cache=True)
def block_gas_impulse_kernel(
    phase,
    active,
    stepping,
    dt,
    x,
    m,
    h,
    indptr,
    indices,
    period,
    kid,
    ndim,
    v,
    rho,
    rho_gas,
    v_gas,
    relative_acceleration,
    grain_stopping_time,
    back_reaction,
    v_new,
    du,
):
    """The back-reaction on block steps (eqs. S5, S6): gas b takes, of each pair (a, b) with
    a stepping member, the opposite of grain a's share (:func:`block_grain_impulse_kernel`,
    the same share recomputed here bit for bit), dv_b = -m_a W_ab dv_ab/rho_g(x_a), so that
    momentum is conserved to round-off; and the pair's heat,
    du_b = -(m_a W_ab/rho_g(x_a)) dv_ab . (vbar_a - vbar_b), vbar = (v + v')/2 with the
    velocities ``v_new`` after the update, which is the kinetic energy that the pair's
    impulses remove (m (v'^2 - v^2)/2 = m (v' - v) . vbar), so that kinetic plus thermal
    energy is conserved to round-off too (up to the work of the free part, as on global
    steps). ``v_new`` holds the grains' new velocities and the gas's old ones on entry; the
    gas rows of ``v_new`` are written here (gas reads only grains' rows, race-free)."""
    n = x.shape[0]
    norm = NORMS[kid, ndim - 1]
    radius = RADII[kid]
    for a in prange(n):
        heat = 0.0
        if active[a] and phase[a] == GAS:
            # two passes: the impulses first (the heat needs the gas's new velocity)
            dvx = 0.0
            dvy = 0.0
            dvz = 0.0
            for k in range(indptr[a], indptr[a + 1]):
                b = np.int64(indices[k])
                f, gx, gy, gz = _gas_share(
                    a,
                    b,
                    stepping,
                    dt,
                    phase,
                    x,
                    m,
                    h,
                    period,
                    kid,
                    ndim,
                    norm,
                    radius,
                    v,
                    rho,
                    rho_gas,
                    v_gas,
                    relative_acceleration,
                    grain_stopping_time,
                    back_reaction,
                )
                if f == 0.0:
                    continue
                dvx -= f * gx
                dvy -= f * gy
                dvz -= f * gz
            nx = v[a, 0] + dvx
            ny = v[a, 1] + dvy
            nz = v[a, 2] + dvz
            for k in range(indptr[a], indptr[a + 1]):
                b = np.int64(indices[k])
                f, gx, gy, gz = _gas_share(
                    a,
                    b,
                    stepping,
                    dt,
                    phase,
                    x,
                    m,
                    h,
                    period,
                    kid,
                    ndim,
                    norm,
                    radius,
                    v,
                    rho,
                    rho_gas,
                    v_gas,
                    relative_acceleration,
                    grain_stopping_time,
                    back_reaction,
                )
                if f == 0.0:
                    continue
                heat -= f * (
                    gx * 0.5 * (v[b, 0] + v_new[b, 0] - v[a, 0] - nx)
                    + gy * 0.5 * (v[b, 1] + v_new[b, 1] - v[a, 1] - ny)
                    + gz * 0.5 * (v[b, 2] + v_new[b, 2] - v[a, 2] - nz)
                )
            v_new[a, 0] = nx
            v_new[a, 1] = ny
            v_new[a, 2] = nz
        du[a] = heat


@njit(parallel=True, cache=True)
def gas_drag_time_kernel(
    phase, rows, x, m, h, indptr, indices, period, kid, ndim, rho_gas, grain_stopping_time, out
):
    """The shortest t_d of the grains within each gas particle's kernel (the rows ``rows``
    only): the explicit back-reaction's time-step criterion of the gas on block steps."""
    n = x.shape[0]
    norm = NORMS[kid, ndim - 1]
    radius = RADII[kid]
    for a in prange(n):
        if not rows[a] or phase[a] != GAS:
            continue
        shortest = math.inf
        for k in range(indptr[a], indptr[a + 1]):
            b = np.int64(indices[k])
            w = _grain_weight(a, b, phase, rho_gas, x, h, period, kid, ndim, norm, radius)
            if w == 0.0:
                continue
            shortest = min(shortest, grain_stopping_time[b])
        out[a] = shortest
