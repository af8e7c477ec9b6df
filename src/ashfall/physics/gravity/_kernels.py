"""Compiled kernels of self-gravity: softening functions, node multipoles, the tree walk.

Softening with the cubic spline (M4) kernel, support 2h, in 3D: Price & Monaghan (2007,
MNRAS 374, 1347), appendix A; docs/gravity.md eqs. G1-G3. The node moments
are built bottom-up on the engine's kd-tree (:mod:`ashfall.neighbours.tree`): mass, centre of
mass and the traceless quadrupole about it (docs/gravity.md eq. G6). The walk is the tree's
stackless preorder walk (``node_next``), in gather form: each active particle writes only its
own row.
"""

from __future__ import annotations

import numpy as np
from numba import njit, prange

#: support radius of the softening kernel in units of h (cubic spline)
SOFTENING_RADIUS = 2.0


@njit(inline="always", cache=True)
def soft_force(r, h):
    """dphi/dr of the cubic-spline-softened potential of a unit mass (positive, -> 1/r^2).

    Price & Monaghan (2007), appendix A; docs/gravity.md eq. G2.
    """
    q = r / h
    if q >= 2.0:
        return 1.0 / (r * r)
    q2 = q * q
    if q < 1.0:
        f = q * (4.0 / 3.0 - q2 * (6.0 / 5.0 - 0.5 * q))
    else:
        f = q * (8.0 / 3.0 + q * (-3.0 + q * (6.0 / 5.0 - q / 6.0))) - 1.0 / (15.0 * q2)
    return f / (h * h)


@njit(inline="always", cache=True)
def soft_potential(r, h):
    """phi(r, h) of a unit mass, the cubic-spline-softened -1/r.

    Price & Monaghan (2007), appendix A; docs/gravity.md eq. G1. phi(0, h) = -7 / (5 h).
    """
    q = r / h
    if q >= 2.0:
        return -1.0 / r
    q2 = q * q
    if q < 1.0:
        f = q2 * (2.0 / 3.0 + q2 * (-3.0 / 10.0 + q / 10.0)) - 7.0 / 5.0
    else:
        f = q2 * (4.0 / 3.0 + q * (-1.0 + q * (3.0 / 10.0 - q / 30.0))) - 8.0 / 5.0
        f += 1.0 / (15.0 * q)
    return f / h


@njit(inline="always", cache=True)
def soft_dphidh(r, h):
    """d phi(r, h) / dh = -(phi~(q) + q phi~'(q)) / h^2, zero for q >= 2.

    Price & Monaghan (2007), appendix A; docs/gravity.md eq. G3.
    """
    q = r / h
    if q >= 2.0:
        return 0.0
    q2 = q * q
    if q < 1.0:
        f = -2.0 * q2 + q2 * q2 * (1.5 - 0.6 * q) + 7.0 / 5.0
    else:
        f = q2 * (-4.0 + q * (4.0 + q * (-1.5 + 0.2 * q))) + 8.0 / 5.0
    return f / (h * h)


@njit(inline="always", cache=True)
def cubic_dwdr(r, h):
    """dW/dr of the 3D cubic spline, W = f(q) / (pi h^3) (Monaghan & Lattanzio 1985)."""
    q = r / h
    if q >= 2.0:
        return 0.0
    if q < 1.0:
        df = -3.0 * q + 2.25 * q * q
    else:
        t = 2.0 - q
        df = -0.75 * t * t
    return df / (np.pi * h * h * h * h)


@njit(parallel=True, cache=True)
def zeta_kernel(x, m, h, rho, phase, indptr, same_end, indices, active, zeta):
    """zeta_a = (dh_a/drho_a) sum_b m_b dphi_ab(h_a)/dh_a over a's own-phase neighbours and
    a itself, with dh/drho = -h/(3 rho) (Price & Monaghan 2007, sec. 3; docs/gravity.md eq. G5).

    Written for the rows ``active`` only.
    """
    for k in prange(active.shape[0]):
        a = active[k]
        ha = h[a]
        s = m[a] * soft_dphidh(0.0, ha)
        for j in range(indptr[a], same_end[a]):
            b = indices[j]
            if phase[b] != phase[a]:
                continue
            dx = x[a, 0] - x[b, 0]
            dy = x[a, 1] - x[b, 1]
            dz = x[a, 2] - x[b, 2]
            r = np.sqrt(dx * dx + dy * dy + dz * dz)
            s += m[b] * soft_dphidh(r, ha)
        zeta[a] = -ha / (3.0 * rho[a]) * s


@njit(cache=True)
def _leaf_moments(node, xt, mt, ht, node_start, node_count, mass, com, quad, hmax):
    s = node_start[node]
    e = s + node_count[node]
    mtot = 0.0
    cx = 0.0
    cy = 0.0
    cz = 0.0
    hm = 0.0
    for p in range(s, e):
        mp = mt[p]
        mtot += mp
        cx += mp * xt[0, p]
        cy += mp * xt[1, p]
        cz += mp * xt[2, p]
        hm = max(hm, ht[p])
    if mtot > 0.0:
        cx /= mtot
        cy /= mtot
        cz /= mtot
    else:
        cx = xt[0, s]
        cy = xt[1, s]
        cz = xt[2, s]
    mass[node] = mtot
    com[node, 0] = cx
    com[node, 1] = cy
    com[node, 2] = cz
    hmax[node] = hm
    for i in range(6):
        quad[node, i] = 0.0
    for p in range(s, e):
        dx = xt[0, p] - cx
        dy = xt[1, p] - cy
        dz = xt[2, p] - cz
        _add_quad(quad, node, mt[p], dx, dy, dz)


@njit(inline="always", cache=True)
def _add_quad(quad, node, mp, dx, dy, dz):
    """Q += m (3 d d - |d|^2 I), stored as xx, xy, xz, yy, yz, zz."""
    d2 = dx * dx + dy * dy + dz * dz
    quad[node, 0] += mp * (3.0 * dx * dx - d2)
    quad[node, 1] += mp * 3.0 * dx * dy
    quad[node, 2] += mp * 3.0 * dx * dz
    quad[node, 3] += mp * (3.0 * dy * dy - d2)
    quad[node, 4] += mp * 3.0 * dy * dz
    quad[node, 5] += mp * (3.0 * dz * dz - d2)


@njit(cache=True)
def _merge_moments(node, node_left, node_right, mass, com, quad, hmax):
    """An internal node's moments from its children's (parallel-axis theorem, eq. G6)."""
    left = node_left[node]
    if left < 0:
        return
    right = node_right[node]
    ml = mass[left]
    mr = mass[right]
    mtot = ml + mr
    for k in range(3):
        if mtot > 0.0:
            com[node, k] = (ml * com[left, k] + mr * com[right, k]) / mtot
        else:
            com[node, k] = com[left, k]
    mass[node] = mtot
    hmax[node] = max(hmax[left], hmax[right])
    for i in range(6):
        quad[node, i] = quad[left, i] + quad[right, i]
    for child in (left, right):
        _add_quad(
            quad,
            node,
            mass[child],
            com[child, 0] - com[node, 0],
            com[child, 1] - com[node, 1],
            com[child, 2] - com[node, 2],
        )


@njit(parallel=True, cache=True)
def node_moments(
    xt,
    mt,
    ht,
    leaves,
    node_start,
    node_count,
    node_left,
    node_right,
    node_next,
    roots,
    above,
    mass,
    com,
    quad,
    hmax,
):
    """Mass, centre of mass, traceless quadrupole and largest h of every node, bottom-up.

    Leaves in parallel, then the disjoint subtrees ``roots`` in parallel (each from its last
    node down to its root, children having larger indices than parents), then the nodes
    ``above`` them in reverse preorder: the pattern of the tree's own bottom-up passes
    (:func:`ashfall.neighbours.tree._bottom_up_order`). ``xt``, ``mt``, ``ht`` are in tree
    order.
    """
    for k in prange(leaves.shape[0]):
        _leaf_moments(leaves[k], xt, mt, ht, node_start, node_count, mass, com, quad, hmax)
    for r in prange(roots.shape[0]):
        root = roots[r]
        for node in range(node_next[root] - 1, root - 1, -1):
            _merge_moments(node, node_left, node_right, mass, com, quad, hmax)
    for k in range(above.shape[0] - 1, -1, -1):
        _merge_moments(above[k], node_left, node_right, mass, com, quad, hmax)


@njit(parallel=True, cache=True)
def walk_kernel(
    x,
    m,
    h,
    zeta_omega,
    phase,
    xt,
    mt,
    ht,
    zot,
    phaset,
    perm,
    node_lo,
    node_hi,
    node_left,
    node_next,
    node_start,
    node_count,
    mass,
    com,
    quad,
    hmax,
    theta,
    G,
    active,
    accel,
    phi,
):
    """Acceleration and potential of the particles ``active`` by a walk of the whole tree.

    A node is taken whole, as a point mass with its quadrupole (docs/gravity.md eq. G7),
    when its largest side s and the distance r from the particle to its centre of mass
    satisfy s < theta r (Barnes & Hut 1986) *and* the particle lies outside the node's box
    grown by the softening radius 2 max(h_a, h_max,node), so that every pair inside the node
    is Newtonian. Otherwise the node is opened; the particles of an opened leaf interact
    pairwise: softened with the average of the two kernels' forces and potentials within
    2 max(h_a, h_b) (Price & Monaghan 2007, sec. 3; docs/gravity.md eq. G4), plus the
    adaptive-softening correction with zeta/Omega of both (the same section; G4) for pairs of the
    same phase. theta = 0 opens every node: the direct sum. The self term phi(0, h_a) enters
    the potential. Gather form: ``accel[a]`` and ``phi[a]`` are written (not added) for the
    active rows only.
    """
    nnodes = node_next.shape[0]
    theta2 = theta * theta
    for k in prange(active.shape[0]):
        a = active[k]
        xa = x[a, 0]
        ya = x[a, 1]
        za = x[a, 2]
        ha = h[a]
        zoa = zeta_omega[a]
        pa = phase[a]
        ax = 0.0
        ay = 0.0
        az = 0.0
        pot = m[a] * soft_potential(0.0, ha)
        node = 0
        while node < nnodes:
            # Barnes-Hut: node size against the distance to its centre of mass
            dx = xa - com[node, 0]
            dy = ya - com[node, 1]
            dz = za - com[node, 2]
            r2 = dx * dx + dy * dy + dz * dz
            size = max(
                node_hi[node, 0] - node_lo[node, 0],
                max(node_hi[node, 1] - node_lo[node, 1], node_hi[node, 2] - node_lo[node, 2]),
            )
            # the centre of mass's offset from the box centre added to the size: a node
            # whose mass sits at one side of its box is opened at a larger distance
            # (Barnes 1994; Salmon & Warren 1994)
            ox = com[node, 0] - 0.5 * (node_lo[node, 0] + node_hi[node, 0])
            oy = com[node, 1] - 0.5 * (node_lo[node, 1] + node_hi[node, 1])
            oz = com[node, 2] - 0.5 * (node_lo[node, 2] + node_hi[node, 2])
            reach = size + theta * np.sqrt(ox * ox + oy * oy + oz * oz)
            accept = reach * reach < theta2 * r2
            if accept:
                # outside the box grown by the softening radius of every pair it holds
                soft = SOFTENING_RADIUS * max(ha, hmax[node])
                bx = max(node_lo[node, 0] - xa, 0.0, xa - node_hi[node, 0])
                by = max(node_lo[node, 1] - ya, 0.0, ya - node_hi[node, 1])
                bz = max(node_lo[node, 2] - za, 0.0, za - node_hi[node, 2])
                accept = bx * bx + by * by + bz * bz >= soft * soft
            if accept:
                rinv2 = 1.0 / r2
                rinv = np.sqrt(rinv2)
                mr3 = mass[node] * rinv2 * rinv
                qxx = quad[node, 0]
                qxy = quad[node, 1]
                qxz = quad[node, 2]
                qyy = quad[node, 3]
                qyz = quad[node, 4]
                qzz = quad[node, 5]
                qx = qxx * dx + qxy * dy + qxz * dz
                qy = qxy * dx + qyy * dy + qyz * dz
                qz = qxz * dx + qyz * dy + qzz * dz
                rqr = dx * qx + dy * qy + dz * qz
                rinv5 = rinv2 * rinv2 * rinv
                rinv7 = rinv5 * rinv2
                ax += -mr3 * dx + qx * rinv5 - 2.5 * rqr * rinv7 * dx
                ay += -mr3 * dy + qy * rinv5 - 2.5 * rqr * rinv7 * dy
                az += -mr3 * dz + qz * rinv5 - 2.5 * rqr * rinv7 * dz
                pot += -mass[node] * rinv - 0.5 * rqr * rinv5
                node = node_next[node]
            elif node_left[node] < 0:
                s = node_start[node]
                for p in range(s, s + node_count[node]):
                    if perm[p] == a:
                        continue
                    dx = xa - xt[0, p]
                    dy = ya - xt[1, p]
                    dz = za - xt[2, p]
                    r = np.sqrt(dx * dx + dy * dy + dz * dz)
                    hb = ht[p]
                    mb = mt[p]
                    fr = 0.5 * (soft_force(r, ha) + soft_force(r, hb))
                    pot += 0.5 * mb * (soft_potential(r, ha) + soft_potential(r, hb))
                    if phaset[p] == pa and r < SOFTENING_RADIUS * max(ha, hb):
                        fr += 0.5 * (zoa * cubic_dwdr(r, ha) + zot[p] * cubic_dwdr(r, hb))
                    # coincident particles exert no force on each other (the softened force
                    # vanishes at r = 0)
                    f = -mb * fr / r if r > 0.0 else 0.0
                    ax += f * dx
                    ay += f * dy
                    az += f * dz
                node = node_next[node]
            else:
                node += 1
        accel[a, 0] = G * ax
        accel[a, 1] = G * ay
        accel[a, 2] = G * az
        phi[a] = G * pot
