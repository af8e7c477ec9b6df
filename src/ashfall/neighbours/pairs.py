"""Neighbour pair tests: the rows of each leaf's particles from its candidate leaves.

The second pass of the neighbour search: given each leaf's candidate leaves
(:mod:`ashfall.neighbours.walk`), :func:`block_rows` writes the neighbour rows of a block of
leaves into a scratch buffer, in parallel over chunks of leaves. Per leaf
(:func:`leaf_rows`), a cost model chooses between testing every particle of the leaf
against all candidate particles, copied into contiguous buffers so that the pair loop
vectorises ('dense'), and walking the tree once per particle with its own radius, merged
with the leaf's scatter candidates ('sparse'); both give the same rows. The rows are
compacted, split by phase and moved to particle order by :mod:`ashfall.neighbours.rows`.

The pair criterion here is the neighbour search's own (``|r_ab| < r_a``, or ``max(r_a,
r_b)``). A walk with another criterion (gravity's near-field pairs, a ray's particles) does
not go through this module: it keeps its pair loop in its own module, and may reuse the
pattern of :func:`_gather_candidates` (copy the candidates, then a branch-free loop).
"""

from __future__ import annotations

import numpy as np
from numba import njit, prange

from ashfall.neighbours._periodic import min_image
from ashfall.neighbours.walk import _CHUNK, point_box_gap2

# Cost model choosing, per leaf, between testing every particle of the leaf against all
# particles of the leaf's candidate leaves (vectorised; 'dense') and walking the tree once
# per particle with its own radius (scalar; 'sparse'), in units of one vectorised pair
# test. Measured on an Intel Xeon (AVX2 code): ~0.6 ns per vectorised pair test, ~3 ns per
# candidate particle copied, ~8 ns per node visited and ~3 ns per scalar pair test.
_COPY_COST = 5
_VISIT_COST = 13
_SCALAR_PAIR_COST = 5

# Only leaves with more candidate leaves than this many times the median are costed for
# the sparse method (a trial walk for one particle): leaves that are large compared with
# their neighbours' (sparse outskirts beside dense regions) are where it pays.
_SPARSE_TRIAL_FACTOR = 2.0

#: Values of the ``strategy`` argument of the pair pass: choose per leaf by cost, or force
#: one method (both give identical rows; forcing is for tests).
AUTO, DENSE, SPARSE = 0, 1, 2


@njit(inline="always", cache=True)
def _image_shift(d_lo, d_hi, period):
    """The shift min_image applies to every separation in [d_lo, d_hi] along one axis.

    Returns
    -------
    shift : float
        Subtracting it from a separation does what min_image does (``period``, ``-period``
        or 0).
    uniform : bool
        False if min_image treats part of the interval differently from the rest (the
        interval reaches past +-period/2); ``shift`` is then meaningless.
    """
    if period > 0.0:
        half = 0.5 * period
        if d_lo > half:
            return period, True
        if d_hi < -half:
            return -period, True
        if d_lo < -half or d_hi > half:
            return 0.0, False
    return 0.0, True


@njit(inline="always", cache=True)
def _leaf_shift(leaf, other, node_lo, node_hi, period):
    """Shifts per axis (see :func:`_image_shift`) for all pairs between two nodes, and
    whether min_image treats all of them alike."""
    sx, ux = _image_shift(
        node_lo[leaf, 0] - node_hi[other, 0], node_hi[leaf, 0] - node_lo[other, 0], period[0]
    )
    sy, uy = _image_shift(
        node_lo[leaf, 1] - node_hi[other, 1], node_hi[leaf, 1] - node_lo[other, 1], period[1]
    )
    sz, uz = _image_shift(
        node_lo[leaf, 2] - node_hi[other, 2], node_hi[leaf, 2] - node_lo[other, 2], period[2]
    )
    return sx, sy, sz, ux and uy and uz


@njit(cache=True)
def _gather_candidates(
    leaf,
    cand,
    only_scatter,
    ncand,
    xt,
    rs2,
    perm,
    node_lo,
    node_hi,
    node_start,
    node_count,
    period,
    symmetric,
    cx,
    cr,
    cshift,
    cid,
):
    """Copy the particles of a leaf's candidate leaves into contiguous buffers.

    Parameters
    ----------
    leaf : int
        The leaf whose particles are searched for.
    cand : ndarray of int32, shape (>= ncand,)
        Candidate leaves in preorder.
    only_scatter : ndarray of uint8, shape (>= ncand,)
        1 for candidates that are not gather candidates (symmetric mode).
    ncand : int
    xt : ndarray of float64, shape (3, n)
        Positions in tree order.
    rs2 : ndarray of float64, shape (n,)
        Squared search radii in tree order.
    cx, cshift : ndarray of float64, shape (3, >= m)
        Out: candidate positions, and the periodic shifts to subtract from their
        separations (filled only where ``mode`` is 1).
    cr : ndarray of float64, shape (>= m,)
        Out: squared candidate radii (zero in gather mode, where they do not count).
    cid : ndarray of int32, shape (>= m,)
        Out: candidate particle indices (particle order).

    Returns
    -------
    m : int
        Candidate particles copied.
    self_slot : int
        Buffer position of the leaf's first particle, -1 if the leaf is not a candidate.
    mode : int
        0: no candidate needs a periodic shift; 1: shifts are needed, uniform per
        candidate leaf; 2: for some candidate min_image must decide pair by pair.
    """
    # Pass 1: does any candidate need a periodic shift, or a per-pair min_image?
    mode = 0
    if period[0] > 0.0 or period[1] > 0.0 or period[2] > 0.0:
        for k in range(ncand):
            sx, sy, sz, uniform = _leaf_shift(leaf, cand[k], node_lo, node_hi, period)
            if not uniform:
                mode = 2
                break
            if sx != 0.0 or sy != 0.0 or sz != 0.0:
                mode = 1
    # Pass 2: copy runs of candidate leaves adjacent in tree order (and alike in shift),
    # one fused loop per run: short loops per leaf would cost more than the copying.
    weight = 1.0 if symmetric else 0.0
    m = 0
    self_slot = -1
    leaf_start = node_start[leaf]
    sx = sy = sz = 0.0
    k = 0
    while k < ncand:
        other = cand[k]
        if mode == 1:
            sx, sy, sz, _ = _leaf_shift(leaf, other, node_lo, node_hi, period)
        if only_scatter[k]:
            # Its particles can only be scatter neighbours: keep those whose own sphere
            # reaches the leaf's box (in clustered distributions most do not).
            for p in range(node_start[other], node_start[other] + node_count[other]):
                if point_box_gap2(xt, p, node_lo, node_hi, leaf, period) < rs2[p]:
                    cx[0, m] = xt[0, p]
                    cx[1, m] = xt[1, p]
                    cx[2, m] = xt[2, p]
                    cr[m] = rs2[p]
                    cid[m] = perm[p]
                    cshift[0, m] = sx
                    cshift[1, m] = sy
                    cshift[2, m] = sz
                    m += 1
            k += 1
            continue
        run_start = node_start[other]
        run_end = run_start + node_count[other]
        k += 1
        while k < ncand and node_start[cand[k]] == run_end and not only_scatter[k]:
            nxt = cand[k]
            if mode == 1:
                tx, ty, tz, _ = _leaf_shift(leaf, nxt, node_lo, node_hi, period)
                if tx != sx or ty != sy or tz != sz:
                    break
            run_end += node_count[nxt]
            k += 1
        if run_start <= leaf_start < run_end:
            self_slot = m + leaf_start - run_start
        for p in range(run_start, run_end):
            j = m + p - run_start
            cx[0, j] = xt[0, p]
            cx[1, j] = xt[1, p]
            cx[2, j] = xt[2, p]
            cr[j] = weight * rs2[p]
            cid[j] = perm[p]
        if mode == 1:
            for j in range(m, m + run_end - run_start):
                cshift[0, j] = sx
                cshift[1, j] = sy
                cshift[2, j] = sz
        m += run_end - run_start
    return m, self_slot, mode


@njit(cache=True)
def _leaf_rows_dense(
    leaf,
    cand,
    only_scatter,
    ncand,
    xt,
    rs2,
    perm,
    node_lo,
    node_hi,
    node_start,
    node_count,
    period,
    symmetric,
    cx,
    cr,
    cshift,
    cid,
    hit,
    out,
    out_start,
    row_len,
    active_t,
):
    """Rows of a leaf's particles, each tested against all candidate particles (copied into
    contiguous buffers so that the pair loop vectorises); the inactive particles get empty
    rows where ``active_t`` is given (None: all). See :func:`leaf_rows`."""
    m, self_slot, mode = _gather_candidates(
        leaf,
        cand,
        only_scatter,
        ncand,
        xt,
        rs2,
        perm,
        node_lo,
        node_hi,
        node_start,
        node_count,
        period,
        symmetric,
        cx,
        cr,
        cshift,
        cid,
    )
    px = period[0]
    py = period[1]
    pz = period[2]
    pos = out_start
    leaf_start = node_start[leaf]
    nrows = node_count[leaf]
    for pa in range(leaf_start, leaf_start + node_count[leaf]):
        # a branch numba removes where active_t is None: the full search runs the same code
        # as without masks
        if active_t is not None:
            if not active_t[pa]:
                row_len[pa] = 0
                nrows -= 1
                continue
        xa = xt[0, pa]
        ya = xt[1, pa]
        za = xt[2, pa]
        ra2 = rs2[pa]
        # No branches on the pair's outcome, so that the loops vectorise; separations are
        # rounded as separation() rounds them (x_a - x_b, then the image shift).
        if mode == 0:
            for j in range(m):
                dx = xa - cx[0, j]
                dy = ya - cx[1, j]
                dz = za - cx[2, j]
                hit[j] = dx * dx + dy * dy + dz * dz < max(ra2, cr[j])
        elif mode == 1:
            for j in range(m):
                dx = (xa - cx[0, j]) - cshift[0, j]
                dy = (ya - cx[1, j]) - cshift[1, j]
                dz = (za - cx[2, j]) - cshift[2, j]
                hit[j] = dx * dx + dy * dy + dz * dz < max(ra2, cr[j])
        else:
            for j in range(m):
                dx = min_image(xa - cx[0, j], px)
                dy = min_image(ya - cx[1, j], py)
                dz = min_image(za - cx[2, j], pz)
                hit[j] = dx * dx + dy * dy + dz * dz < max(ra2, cr[j])
        if self_slot >= 0:
            hit[self_slot + pa - leaf_start] = 0
        # Branch-free compaction: every candidate is written, the hits advance the end.
        nrow = 0
        for j in range(m):
            out[pos + nrow] = cid[j]
            nrow += hit[j]
        row_len[pa] = nrow
        pos += nrow
    return m * nrows


@njit(inline="always", cache=True)
def _pairs_with_leaf(
    pa, other, xt, rs2, perm, node_start, node_count, period, weight, out, pos, nrow
):
    """Append to the row at out[pos:] the particles of leaf ``other`` that are neighbours of
    the particle at tree position pa (branch-free compaction); returns the new row length."""
    xa = xt[0, pa]
    ya = xt[1, pa]
    za = xt[2, pa]
    ra2 = rs2[pa]
    for pb in range(node_start[other], node_start[other] + node_count[other]):
        dx = min_image(xa - xt[0, pb], period[0])
        dy = min_image(ya - xt[1, pb], period[1])
        dz = min_image(za - xt[2, pb], period[2])
        out[pos + nrow] = perm[pb]
        nrow += (dx * dx + dy * dy + dz * dz < max(ra2, weight * rs2[pb])) & (pb != pa)
    return nrow


@njit(cache=True)
def _particle_row_sparse(
    pa,
    scat,
    s0,
    s1,
    xt,
    rs2,
    perm,
    node_lo,
    node_hi,
    node_hmax,
    node_start,
    node_count,
    node_left,
    node_next,
    period,
    weight,
    out,
    pos,
):
    """Row of one particle from a walk with its own radius (gather), merged in preorder with
    its leaf's scatter candidates ``scat[s0:s1]``, each kept if the particle lies within the
    candidate's largest radius of its box.

    Returns
    -------
    nrow, ntests, nvisits : int
        Row length, pair distances computed, nodes and scatter candidates tested.
    """
    nnodes = node_next.shape[0]
    ra2 = rs2[pa]
    nrow = 0
    ntests = 0
    nvisits = 0
    s = s0
    node = 0
    while node < nnodes:
        nvisits += 1
        if point_box_gap2(xt, pa, node_lo, node_hi, node, period) < ra2:
            if node_left[node] < 0:
                # Scatter candidates before this leaf in preorder come first
                while s < s1 and scat[s] < node:
                    other = scat[s]
                    nvisits += 1
                    reach2 = node_hmax[other] * node_hmax[other]
                    if point_box_gap2(xt, pa, node_lo, node_hi, other, period) < reach2:
                        nrow = _pairs_with_leaf(
                            pa,
                            other,
                            xt,
                            rs2,
                            perm,
                            node_start,
                            node_count,
                            period,
                            weight,
                            out,
                            pos,
                            nrow,
                        )
                        ntests += node_count[other]
                    s += 1
                if s < s1 and scat[s] == node:
                    s += 1
                nrow = _pairs_with_leaf(
                    pa, node, xt, rs2, perm, node_start, node_count, period, weight, out, pos, nrow
                )
                ntests += node_count[node]
                node = node_next[node]
            else:
                node += 1
        else:
            node = node_next[node]
    while s < s1:
        other = scat[s]
        nvisits += 1
        reach2 = node_hmax[other] * node_hmax[other]
        if point_box_gap2(xt, pa, node_lo, node_hi, other, period) < reach2:
            nrow = _pairs_with_leaf(
                pa, other, xt, rs2, perm, node_start, node_count, period, weight, out, pos, nrow
            )
            ntests += node_count[other]
        s += 1
    return nrow, ntests, nvisits


@njit(cache=True)
def leaf_rows(
    k,
    leaves,
    cand_indptr,
    cand_indices,
    cand_only_scatter,
    scat_indptr,
    scat_indices,
    m,
    xt,
    rs2,
    perm,
    node_lo,
    node_hi,
    node_hmax,
    node_start,
    node_count,
    node_left,
    node_next,
    period,
    symmetric,
    strategy,
    sparse_trial,
    cx,
    cr,
    cshift,
    cid,
    hit,
    out,
    out_start,
    row_len,
    active_t,
):
    """Neighbour rows of the particles of one leaf, written one after another into ``out``.

    Parameters
    ----------
    k : int
        Leaf index (the leaf is node ``leaves[k]``).
    leaves : Tree array
    cand_indptr, cand_indices : CSR lists by leaf index
        Candidate leaves (gather, and in symmetric mode scatter too), ascending.
    cand_only_scatter : ndarray of uint8, shape (cand_indptr[-1],)
        1 for the candidates that are scatter candidates only.
    scat_indptr, scat_indices : CSR lists by leaf index
        Scatter candidates alone (empty lists in gather mode).
    m : int
        Particles in the leaf's candidate leaves.
    xt : ndarray of float64, shape (3, n)
        Positions in tree order.
    rs2 : ndarray of float64, shape (n,)
        Squared search radii in tree order.
    perm, node_*, period : Tree arrays (radii set)
    symmetric : bool
        Pairs within max(r_a, r_b) (True) or within r_a (False).
    strategy : int
        AUTO, DENSE or SPARSE; all give the same rows.
    sparse_trial : int
        With AUTO, leaves with more candidate leaves than this are costed for SPARSE.
    cx, cr, cshift, cid, hit : buffers of capacity at least ``m`` (see
        :func:`_gather_candidates`)
    out : ndarray of int32
        Rows are written from ``out[out_start]`` on, in tree order of the leaf's particles;
        ``node_count[leaf] * m`` entries must fit.
    row_len : ndarray of int64, shape (n,)
        Out: row length at each tree position of the leaf.
    active_t : ndarray of uint8, shape (n,), or None
        1 for the particles whose rows are wanted, in tree order; the others get empty rows
        and cost nothing. None: all particles (numba compiles that case without the mask's
        branches).

    Returns
    -------
    ntests, nvisits, nwritten : int
        Pair distances computed, nodes visited by per-particle walks, and entries written
        (the sum of the rows' lengths).
    """
    leaf = leaves[k]
    start = node_start[leaf]
    count = node_count[leaf]
    ncand = cand_indptr[k + 1] - cand_indptr[k]
    weight = 1.0 if symmetric else 0.0
    nactive = count
    first = start
    if active_t is not None:
        nactive = 0
        first = -1
        for pa in range(start, start + count):
            if active_t[pa]:
                nactive += 1
                if first < 0:
                    first = pa
    sparse = strategy == SPARSE
    if strategy == AUTO and ncand > sparse_trial and nactive > 0:
        # Cost one particle's sparse row (written where the rows go, then overwritten)
        _, trial_tests, trial_visits = _particle_row_sparse(
            first,
            scat_indices,
            scat_indptr[k],
            scat_indptr[k + 1],
            xt,
            rs2,
            perm,
            node_lo,
            node_hi,
            node_hmax,
            node_start,
            node_count,
            node_left,
            node_next,
            period,
            weight,
            out,
            out_start,
        )
        dense_cost = m * (nactive + _COPY_COST)
        sparse_cost = nactive * (_VISIT_COST * trial_visits + _SCALAR_PAIR_COST * trial_tests)
        sparse = sparse_cost < dense_cost
    if sparse:
        pos = out_start
        ntests = 0
        nvisits = 0
        for pa in range(start, start + count):
            if active_t is not None:
                if not active_t[pa]:
                    row_len[pa] = 0
                    continue
            nrow, tests, visits = _particle_row_sparse(
                pa,
                scat_indices,
                scat_indptr[k],
                scat_indptr[k + 1],
                xt,
                rs2,
                perm,
                node_lo,
                node_hi,
                node_hmax,
                node_start,
                node_count,
                node_left,
                node_next,
                period,
                weight,
                out,
                pos,
            )
            row_len[pa] = nrow
            pos += nrow
            ntests += tests
            nvisits += visits
        return ntests, nvisits, pos - out_start
    cand = cand_indices[cand_indptr[k] : cand_indptr[k + 1]]
    only_scatter = cand_only_scatter[cand_indptr[k] : cand_indptr[k + 1]]
    ntests = _leaf_rows_dense(
        leaf,
        cand,
        only_scatter,
        ncand,
        xt,
        rs2,
        perm,
        node_lo,
        node_hi,
        node_start,
        node_count,
        period,
        symmetric,
        cx,
        cr,
        cshift,
        cid,
        hit,
        out,
        out_start,
        row_len,
        active_t,
    )
    nwritten = 0
    for pa in range(start, start + count):
        nwritten += row_len[pa]
    return ntests, 0, nwritten


@njit(parallel=True, cache=True)
def block_rows(
    first_chunk,
    last_chunk,
    chunk_start,
    leaves,
    cand_indptr,
    cand_indices,
    cand_only_scatter,
    scat_indptr,
    scat_indices,
    ncand_particles,
    xt,
    rs2,
    perm,
    node_lo,
    node_hi,
    node_hmax,
    node_start,
    node_count,
    node_left,
    node_next,
    period,
    symmetric,
    strategy,
    sparse_trial,
    scratch,
    row_len,
    cost,
    active_t,
):
    """Rows of the leaves of chunks first_chunk..last_chunk-1 (chunks of ``_CHUNK`` leaves,
    in parallel) into ``scratch``, the leaves of chunk c one after another from
    ``chunk_start[c - first_chunk]``; fills ``row_len`` and columns 1 and 2 of ``cost``
    (nodes visited by per-particle walks, pair tests). ``leaves`` may be any ascending
    subset of the tree's leaves (those holding active particles), the candidate lists and
    ``cost`` indexed like it; ``active_t`` (tree order, or None for all) selects the rows
    written. See :func:`leaf_rows`."""
    nleaves = leaves.shape[0]
    for chunk in prange(first_chunk, last_chunk):
        k0 = chunk * _CHUNK
        k1 = min(nleaves, k0 + _CHUNK)
        width = 1
        for k in range(k0, k1):
            width = max(width, ncand_particles[k])
        cx = np.empty((3, width), dtype=np.float64)
        cshift = np.empty((3, width), dtype=np.float64)
        cr = np.empty(width, dtype=np.float64)
        cid = np.empty(width, dtype=np.int32)
        hit = np.empty(width, dtype=np.uint8)
        # Leaves write compactly one after another (each within the chunk's bound), so the
        # scratch memory touched is little more than the result.
        pos = chunk_start[chunk - first_chunk]
        for k in range(k0, k1):
            ntests, nvisits, nwritten = leaf_rows(
                k,
                leaves,
                cand_indptr,
                cand_indices,
                cand_only_scatter,
                scat_indptr,
                scat_indices,
                ncand_particles[k],
                xt,
                rs2,
                perm,
                node_lo,
                node_hi,
                node_hmax,
                node_start,
                node_count,
                node_left,
                node_next,
                period,
                symmetric,
                strategy,
                sparse_trial,
                cx,
                cr,
                cshift,
                cid,
                hit,
                scratch,
                pos,
                row_len,
                active_t,
            )
            pos += nwritten
            cost[k, 1] = nvisits
            cost[k, 2] = ntests
