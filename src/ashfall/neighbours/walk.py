"""Walks of the kd-tree: node-box distances and the leaf walks of the neighbour search.

The first pass of the neighbour search lives here: one stackless walk per leaf
(:func:`walk_all`) lists the leaves within the leaf's largest search radius of its box (its
gather candidates); :func:`scatter_candidates` transposes those lists into the leaves whose
particles may reach into each leaf, :func:`merge_candidates` joins the two, and
:func:`candidate_particles` counts the particles each leaf will be tested against. The pair
tests that turn candidates into neighbours are in :mod:`ashfall.neighbours.pairs`.

A search for the active particles alone (block time steps) walks only the leaves holding one
(:func:`active_leaf_boxes`), each with the box and largest radius of its active particles:
:func:`walk_active` finds gather and scatter candidates in one walk, opening a node that is
within that radius of the box or within its own largest radius of it with a reach box that
meets it, since the transpose of :func:`scatter_candidates` would need the walks of every
leaf.

The distances between a point or a node box and a node box (:func:`point_box_gap2`,
:func:`box_box_gap2`) are what any walk of the tree prunes with. A new walk (a gravity
opening criterion over the node multipoles, a ray through node boxes) imports them and walks
the same way, ``node + 1`` to open a node and ``node_next[node]`` to skip its subtree (see
the node layout in :mod:`ashfall.neighbours.tree`), in a module of its own beside its node
data; a helper that more than one walk needs (another distance, an interval test) is added
here.

Rounding
--------
Box-to-box and point-to-box distances are formed with the operations that
:func:`ashfall.neighbours._periodic.separation` applies to particle pairs (difference, then
the periodic image), and floating point rounding is monotonic, so a node that the walk
prunes never holds a pair that the exact test would accept, even at round-off. The pair
tests themselves round exactly as ``separation`` does.
"""

from __future__ import annotations

import numpy as np
from numba import njit, prange

# Candidate-leaf buffers start at this size and double when full.
_CANDIDATE_BUFFER = 256

#: Candidate leaves kept per leaf by the first walk; a leaf with more is walked a second
#: time to list them. For ~58 neighbours in a uniform 3D box ~50 is typical and 99.9% of
#: leaves have under 64; the outskirts of clustered sets can have thousands.
STORED_CANDIDATES = 128

# Leaves handed to a thread at a time, sharing one set of candidate buffers; the pair pass
# and the row assembly hand out the same chunks (their blocks are whole chunks).
_CHUNK = 8


@njit(inline="always", cache=True)
def _interval_gap(d_lo, d_hi, period):
    """Smallest |d| over the interval [d_lo, d_hi] of separations and its periodic images.

    The images d -/+ period are formed with the operations min_image uses, so the result
    never exceeds the |d| that separation() computes for any pair in the interval.
    """
    gap = max(0.0, d_lo, -d_hi)
    if period > 0.0:
        gap = min(gap, max(0.0, d_lo - period, period - d_hi))
        gap = min(gap, max(0.0, d_lo + period, -(d_hi + period)))
    return gap


@njit(inline="always", cache=True)
def box_box_gap2(lo, hi, a, b, period):
    """Squared distance between the boxes of nodes a and b, minimum image on periodic axes.

    Parameters
    ----------
    lo, hi : ndarray of float64, shape (nnodes, 3)
        Node boxes (``Tree.node_lo``, ``Tree.node_hi``).
    a, b : int
        Node indices.
    period : ndarray of float64, shape (3,)

    Returns
    -------
    float
        A lower bound, exact to round-off in the conservative direction, on the squared
        minimum-image distance of any particle of ``a`` from any particle of ``b``.
    """
    gx = _interval_gap(lo[a, 0] - hi[b, 0], hi[a, 0] - lo[b, 0], period[0])
    gy = _interval_gap(lo[a, 1] - hi[b, 1], hi[a, 1] - lo[b, 1], period[1])
    gz = _interval_gap(lo[a, 2] - hi[b, 2], hi[a, 2] - lo[b, 2], period[2])
    return gx * gx + gy * gy + gz * gz


@njit(inline="always", cache=True)
def point_box_gap2(xt, p, lo, hi, b, period):
    """Squared distance of the particle at tree position p from the box of node b; a
    conservative lower bound like :func:`box_box_gap2`."""
    gx = _interval_gap(xt[0, p] - hi[b, 0], xt[0, p] - lo[b, 0], period[0])
    gy = _interval_gap(xt[1, p] - hi[b, 1], xt[1, p] - lo[b, 1], period[1])
    gz = _interval_gap(xt[2, p] - hi[b, 2], xt[2, p] - lo[b, 2], period[2])
    return gx * gx + gy * gy + gz * gz


@njit(inline="always", cache=True)
def _reaches(node_lo, node_hi, leaf, reach_lo, reach_hi, node, period):
    """Whether the box of ``leaf`` meets the reach box of ``node`` (periodic images too)."""
    for axis in range(3):
        gap = _interval_gap(
            node_lo[leaf, axis] - reach_hi[node, axis],
            node_hi[leaf, axis] - reach_lo[node, axis],
            period[axis],
        )
        if gap > 0.0:
            return False
    return True


@njit(cache=True)
def _walk_leaf(leaf, node_lo, node_hi, node_hmax, node_next, period, cand, node, ncand):
    """Walk the tree for a leaf from ``node`` on, appending to ``cand`` the leaves closer to
    the leaf's box than the leaf's largest search radius, until the walk ends or ``cand``
    is full.

    Returns
    -------
    node : int
        Where to resume (``nnodes`` when the walk is complete).
    ncand : int
        Candidate leaves now in ``cand``, in preorder.
    nvisits : int
        Nodes whose box was tested.
    """
    # The buffer is grown by the caller: reallocating it inside this loop would stop LLVM
    # from keeping the tree arrays' pointers in registers (an 8x slower walk).
    nnodes = node_next.shape[0]
    capacity = cand.shape[0]
    radius2 = node_hmax[leaf] * node_hmax[leaf]
    # The leaf's box and the periods in locals: stores into cand could alias the arrays,
    # so LLVM would otherwise reload them at every node.
    lo0, lo1, lo2 = node_lo[leaf, 0], node_lo[leaf, 1], node_lo[leaf, 2]
    hi0, hi1, hi2 = node_hi[leaf, 0], node_hi[leaf, 1], node_hi[leaf, 2]
    p0, p1, p2 = period[0], period[1], period[2]
    nvisits = 0
    while node < nnodes and ncand < capacity:
        nvisits += 1
        gx = _interval_gap(lo0 - node_hi[node, 0], hi0 - node_lo[node, 0], p0)
        gy = _interval_gap(lo1 - node_hi[node, 1], hi1 - node_lo[node, 1], p1)
        gz = _interval_gap(lo2 - node_hi[node, 2], hi2 - node_lo[node, 2], p2)
        nxt = node_next[node]
        if gx * gx + gy * gy + gz * gz < radius2:
            # A leaf is a node whose subtree is itself
            if nxt == node + 1:
                cand[ncand] = node
                ncand += 1
            node = node + 1
        else:
            node = nxt
    return node, ncand, nvisits


@njit(cache=True)
def _leaf_candidates(leaf, node_lo, node_hi, node_hmax, node_next, period, cand):
    """All candidate leaves of a leaf (see :func:`_walk_leaf`), growing ``cand`` as needed.

    Returns
    -------
    cand : ndarray of int32
        ``cand`` or a larger copy, holding the candidates in preorder.
    ncand, nvisits : int
    """
    nnodes = node_next.shape[0]
    node, ncand, nvisits = _walk_leaf(
        leaf, node_lo, node_hi, node_hmax, node_next, period, cand, 0, 0
    )
    while node < nnodes:
        bigger = np.empty(2 * cand.shape[0], dtype=np.int32)
        bigger[:ncand] = cand[:ncand]
        cand = bigger
        node, ncand, more = _walk_leaf(
            leaf, node_lo, node_hi, node_hmax, node_next, period, cand, node, ncand
        )
        nvisits += more
    return cand, ncand, nvisits


@njit(parallel=True, cache=True)
def walk_all(leaves, node_lo, node_hi, node_hmax, node_next, period, cost):
    """Gather candidates of every leaf: the leaves within the leaf's largest radius of its
    box, one tree walk per leaf, in parallel over chunks of leaves.

    Parameters
    ----------
    leaves, node_*, period : Tree arrays (radii set)
    cost : ndarray of int64, shape (nleaves, 3)
        Out: column 0, nodes visited by the walk.

    Returns
    -------
    indptr : ndarray of int64, shape (nleaves + 1,)
    indices : ndarray of int32, shape (indptr[-1],)
        CSR lists of candidate leaves (node indices, ascending) by leaf index.
    """
    nleaves = leaves.shape[0]
    store = np.empty((nleaves, STORED_CANDIDATES), dtype=np.int32)
    ncand = np.zeros(nleaves, dtype=np.int64)
    nchunks = (nleaves + _CHUNK - 1) // _CHUNK
    for chunk in prange(nchunks):
        cand = np.empty(_CANDIDATE_BUFFER, dtype=np.int32)
        for k in range(chunk * _CHUNK, min(nleaves, (chunk + 1) * _CHUNK)):
            cand, nc, nvisits = _leaf_candidates(
                leaves[k], node_lo, node_hi, node_hmax, node_next, period, cand
            )
            for j in range(min(nc, STORED_CANDIDATES)):
                store[k, j] = cand[j]
            ncand[k] = nc
            cost[k, 0] = nvisits
    indptr = np.zeros(nleaves + 1, dtype=np.int64)
    for k in range(nleaves):
        indptr[k + 1] = indptr[k] + ncand[k]
    indices = np.empty(indptr[nleaves], dtype=np.int32)
    for chunk in prange(nchunks):
        cand = np.empty(_CANDIDATE_BUFFER, dtype=np.int32)
        for k in range(chunk * _CHUNK, min(nleaves, (chunk + 1) * _CHUNK)):
            if ncand[k] <= STORED_CANDIDATES:
                for j in range(ncand[k]):
                    indices[indptr[k] + j] = store[k, j]
            else:
                # Rare; walking again is cheaper than sizing every leaf's store for it
                cand, nc, _ = _leaf_candidates(
                    leaves[k], node_lo, node_hi, node_hmax, node_next, period, cand
                )
                for j in range(nc):
                    indices[indptr[k] + j] = cand[j]
    return indptr, indices


@njit(parallel=True, cache=True)
def scatter_candidates(
    leaves, cand_indptr, cand_indices, node_lo, node_hi, node_reach_lo, node_reach_hi, period
):
    """Scatter candidates: for each leaf A, the leaves B != A that list A as a gather
    candidate and whose reach box meets A's box (so a particle of B may reach into A).

    A transpose of the gather lists, so that no walk needs the large radii of scatter
    (which, in clustered distributions, open most of the tree).

    Parameters
    ----------
    leaves, node_*, period : Tree arrays (radii set)
    cand_indptr, cand_indices : CSR gather candidates (:func:`walk_all`)

    Returns
    -------
    indptr : ndarray of int64, shape (nleaves + 1,)
    indices : ndarray of int32, shape (indptr[-1],)
        CSR lists of scatter candidates (node indices, ascending) by leaf index.
    """
    nleaves = leaves.shape[0]
    nnodes = node_lo.shape[0]
    leaf_index = np.full(nnodes, -1, dtype=np.int64)
    for k in range(nleaves):
        leaf_index[leaves[k]] = k
    # Which gather entries B -> A transpose into scatter entries, in parallel
    keep = np.zeros(cand_indices.shape[0], dtype=np.uint8)
    for kb in prange(nleaves):
        b = leaves[kb]
        for e in range(cand_indptr[kb], cand_indptr[kb + 1]):
            a = cand_indices[e]
            if a != b and _reaches(node_lo, node_hi, a, node_reach_lo, node_reach_hi, b, period):
                keep[e] = 1
    counts = np.zeros(nleaves + 1, dtype=np.int64)
    for e in range(cand_indices.shape[0]):
        if keep[e]:
            counts[leaf_index[cand_indices[e]] + 1] += 1
    indptr = np.cumsum(counts)
    fill = indptr[:-1].copy()
    indices = np.empty(indptr[nleaves], dtype=np.int32)
    # B ascending, so every list comes out ascending
    for kb in range(nleaves):
        b = leaves[kb]
        for e in range(cand_indptr[kb], cand_indptr[kb + 1]):
            if keep[e]:
                ka = leaf_index[cand_indices[e]]
                indices[fill[ka]] = b
                fill[ka] += 1
    return indptr, indices


@njit(parallel=True, cache=True)
def merge_candidates(a_indptr, a_indices, b_indptr, b_indices):
    """Union of two CSR lists of ascending node indices, row by row, ascending.

    Returns
    -------
    indptr : ndarray of int64, shape (nrows + 1,)
    indices : ndarray of int32, shape (indptr[-1],)
    only_b : ndarray of uint8, shape (indptr[-1],)
        1 for entries found in the second list only.
    """
    nrows = a_indptr.shape[0] - 1
    counts = np.zeros(nrows, dtype=np.int64)
    no_flags = np.zeros(0, dtype=np.uint8)
    for k in prange(nrows):
        counts[k] = _merge_row(
            a_indices,
            a_indptr[k],
            a_indptr[k + 1],
            b_indices,
            b_indptr[k],
            b_indptr[k + 1],
            a_indices,
            no_flags,
            -1,
        )
    indptr = np.zeros(nrows + 1, dtype=np.int64)
    for k in range(nrows):
        indptr[k + 1] = indptr[k] + counts[k]
    indices = np.empty(indptr[nrows], dtype=np.int32)
    only_b = np.empty(indptr[nrows], dtype=np.uint8)
    for k in prange(nrows):
        _merge_row(
            a_indices,
            a_indptr[k],
            a_indptr[k + 1],
            b_indices,
            b_indptr[k],
            b_indptr[k + 1],
            indices,
            only_b,
            indptr[k],
        )
    return indptr, indices, only_b


@njit(cache=True)
def _merge_row(a, a0, a1, b, b0, b1, out, only_b, out_start):
    """Merge ascending a[a0:a1] and b[b0:b1] without duplicates into out (and flag the
    entries of b alone in only_b) from out_start, or only count if out_start < 0; returns
    the merged length."""
    i = a0
    j = b0
    n = 0
    while i < a1 or j < b1:
        from_b = 0
        if j >= b1 or (i < a1 and a[i] < b[j]):
            v = a[i]
            i += 1
        elif i >= a1 or b[j] < a[i]:
            v = b[j]
            j += 1
            from_b = 1
        else:
            v = a[i]
            i += 1
            j += 1
        if out_start >= 0:
            out[out_start + n] = v
            only_b[out_start + n] = from_b
        n += 1
    return n


@njit(parallel=True, cache=True)
def candidate_particles(cand_indptr, cand_indices, node_count):
    """Particles in each leaf's candidate leaves, shape (nleaves,)."""
    nleaves = cand_indptr.shape[0] - 1
    m = np.zeros(nleaves, dtype=np.int64)
    for k in prange(nleaves):
        for e in range(cand_indptr[k], cand_indptr[k + 1]):
            m[k] += node_count[cand_indices[e]]
    return m


# Flags of the candidates of an active search (:func:`walk_active`): a gather candidate
# (within the active particles' largest radius of their box) and a scatter candidate (some
# particle of it may reach into that box).
GATHER, SCATTER = 1, 2


@njit(parallel=True, cache=True)
def active_leaf_boxes(leaves, node_start, node_count, xt, rs2, active_t):
    """The leaves holding an active particle, with the box and the largest squared search
    radius of their active particles.

    Parameters
    ----------
    leaves, node_start, node_count : Tree arrays
    xt : ndarray of float64, shape (3, n)
        Positions in tree order.
    rs2 : ndarray of float64, shape (n,)
        Squared search radii in tree order.
    active_t : ndarray of uint8, shape (n,)
        1 for the active particles, in tree order.

    Returns
    -------
    active_leaves : ndarray of int64, shape (nactive_leaves,)
        Node index of each leaf holding an active particle, in preorder.
    box_lo, box_hi : ndarray of float64, shape (nactive_leaves, 3)
        Bounding box of each such leaf's active particles.
    radius2 : ndarray of float64, shape (nactive_leaves,)
        Largest squared search radius of its active particles.
    nactive : ndarray of int64, shape (nactive_leaves,)
        Its active particles.
    """
    nleaves = leaves.shape[0]
    count = np.zeros(nleaves, dtype=np.int64)
    for k in prange(nleaves):
        s = node_start[leaves[k]]
        for p in range(s, s + node_count[leaves[k]]):
            count[k] += active_t[p]
    slot = np.empty(nleaves, dtype=np.int64)
    m = 0
    for k in range(nleaves):
        slot[k] = m
        m += count[k] > 0
    active_leaves = np.empty(m, dtype=np.int64)
    box_lo = np.empty((m, 3), dtype=np.float64)
    box_hi = np.empty((m, 3), dtype=np.float64)
    radius2 = np.zeros(m, dtype=np.float64)
    nactive = np.empty(m, dtype=np.int64)
    for k in prange(nleaves):
        if count[k] == 0:
            continue
        j = slot[k]
        leaf = leaves[k]
        active_leaves[j] = leaf
        nactive[j] = count[k]
        s = node_start[leaf]
        for axis in range(3):
            lo = np.inf
            hi = -np.inf
            for p in range(s, s + node_count[leaf]):
                if active_t[p]:
                    lo = min(lo, xt[axis, p])
                    hi = max(hi, xt[axis, p])
            box_lo[j, axis] = lo
            box_hi[j, axis] = hi
        for p in range(s, s + node_count[leaf]):
            if active_t[p]:
                radius2[j] = max(radius2[j], rs2[p])
    return active_leaves, box_lo, box_hi, radius2, nactive


@njit(cache=True)
def _walk_active_leaf(
    leaf,
    box_lo,
    box_hi,
    radius2,
    node_lo,
    node_hi,
    node_hmax,
    node_reach_lo,
    node_reach_hi,
    node_next,
    period,
    symmetric,
    cand,
    flag,
    node,
    ncand,
):
    """Walk the tree for the active particles of a leaf (their box ``box_lo``..``box_hi``
    and largest squared radius ``radius2``) from ``node`` on, appending to ``cand`` the
    leaves that are gather candidates (closer to the box than the radius; the leaf itself
    always) or, if ``symmetric``, scatter candidates (other leaves closer to the box than
    their own largest radius, with a reach box that meets it), their ``GATHER`` and
    ``SCATTER`` bits in ``flag``, until the walk ends or ``cand`` is full.

    A node is opened if either test passes for it: ``node_hmax`` and the reach boxes bound
    those of every leaf below, so a scatter candidate is never pruned. It is the walk of
    :func:`_walk_leaf` and the transpose of :func:`scatter_candidates` in one pass, from the
    active particles alone: no walk of the inactive leaves is needed to find the scatter
    candidates of the active ones.

    Returns
    -------
    node, ncand, nvisits : int
        As for :func:`_walk_leaf`.
    """
    nnodes = node_next.shape[0]
    capacity = cand.shape[0]
    lo0, lo1, lo2 = box_lo[0], box_lo[1], box_lo[2]
    hi0, hi1, hi2 = box_hi[0], box_hi[1], box_hi[2]
    p0, p1, p2 = period[0], period[1], period[2]
    nvisits = 0
    while node < nnodes and ncand < capacity:
        nvisits += 1
        gx = _interval_gap(lo0 - node_hi[node, 0], hi0 - node_lo[node, 0], p0)
        gy = _interval_gap(lo1 - node_hi[node, 1], hi1 - node_lo[node, 1], p1)
        gz = _interval_gap(lo2 - node_hi[node, 2], hi2 - node_lo[node, 2], p2)
        gap2 = gx * gx + gy * gy + gz * gz
        nxt = node_next[node]
        is_leaf = nxt == node + 1
        # the leaf's own subtree is always opened, even for zero radii, so that the pairs
        # within the leaf are tested
        bits = GATHER if gap2 < radius2 or (node <= leaf and leaf < nxt) else 0
        if symmetric and (bits == 0 or is_leaf) and node != leaf:
            reach2 = node_hmax[node] * node_hmax[node]
            if (
                gap2 < reach2
                and _interval_gap(lo0 - node_reach_hi[node, 0], hi0 - node_reach_lo[node, 0], p0)
                <= 0.0
                and _interval_gap(lo1 - node_reach_hi[node, 1], hi1 - node_reach_lo[node, 1], p1)
                <= 0.0
                and _interval_gap(lo2 - node_reach_hi[node, 2], hi2 - node_reach_lo[node, 2], p2)
                <= 0.0
            ):
                bits |= SCATTER
        if bits != 0:
            if is_leaf:
                cand[ncand] = node
                flag[ncand] = bits
                ncand += 1
            node = node + 1
        else:
            node = nxt
    return node, ncand, nvisits


@njit(cache=True)
def _active_leaf_candidates(
    j,
    active_leaves,
    box_lo,
    box_hi,
    radius2,
    node_lo,
    node_hi,
    node_hmax,
    node_reach_lo,
    node_reach_hi,
    node_next,
    period,
    symmetric,
    cand,
    flag,
):
    """All candidates of active leaf ``j`` (see :func:`_walk_active_leaf`), growing ``cand``
    and ``flag`` as needed; returns them, their number and the nodes visited."""
    nnodes = node_next.shape[0]
    node = 0
    ncand = 0
    nvisits = 0
    while True:
        node, ncand, more = _walk_active_leaf(
            active_leaves[j],
            box_lo[j],
            box_hi[j],
            radius2[j],
            node_lo,
            node_hi,
            node_hmax,
            node_reach_lo,
            node_reach_hi,
            node_next,
            period,
            symmetric,
            cand,
            flag,
            node,
            ncand,
        )
        nvisits += more
        if node >= nnodes:
            return cand, flag, ncand, nvisits
        bigger = np.empty(2 * cand.shape[0], dtype=np.int32)
        bigger[:ncand] = cand[:ncand]
        cand = bigger
        bigger_flag = np.empty(2 * flag.shape[0], dtype=np.uint8)
        bigger_flag[:ncand] = flag[:ncand]
        flag = bigger_flag


@njit(parallel=True, cache=True)
def walk_active(
    active_leaves,
    box_lo,
    box_hi,
    radius2,
    node_lo,
    node_hi,
    node_hmax,
    node_reach_lo,
    node_reach_hi,
    node_next,
    period,
    symmetric,
    cost,
):
    """Candidates of the leaves holding active particles (:func:`active_leaf_boxes`), one
    walk per such leaf (:func:`_walk_active_leaf`), in parallel over chunks of them.

    For a leaf whose particles are all active the candidates are those of :func:`walk_all`
    merged with those of :func:`scatter_candidates` (:func:`merge_candidates`); for a leaf
    with fewer active particles, the box and radius of those alone, a subset of the leaf's,
    select a subset that still holds every neighbour of the active particles.

    Parameters
    ----------
    active_leaves, box_lo, box_hi, radius2 : from :func:`active_leaf_boxes`
    node_*, period : Tree arrays (radii set)
    symmetric : bool
        Also list scatter candidates.
    cost : ndarray of int64, shape (nactive_leaves, >= 1)
        Out: column 0, nodes visited by the walk.

    Returns
    -------
    indptr : ndarray of int64, shape (nactive_leaves + 1,)
    indices : ndarray of int32, shape (indptr[-1],)
        CSR lists of candidate leaves (node indices, ascending) by active leaf.
    flags : ndarray of uint8, shape (indptr[-1],)
        ``GATHER`` and ``SCATTER`` bits of each candidate.
    """
    nleaves = active_leaves.shape[0]
    store = np.empty((nleaves, STORED_CANDIDATES), dtype=np.int32)
    store_flag = np.empty((nleaves, STORED_CANDIDATES), dtype=np.uint8)
    ncand = np.zeros(nleaves, dtype=np.int64)
    nchunks = (nleaves + _CHUNK - 1) // _CHUNK
    for chunk in prange(nchunks):
        cand = np.empty(_CANDIDATE_BUFFER, dtype=np.int32)
        flag = np.empty(_CANDIDATE_BUFFER, dtype=np.uint8)
        for j in range(chunk * _CHUNK, min(nleaves, (chunk + 1) * _CHUNK)):
            cand, flag, nc, nvisits = _active_leaf_candidates(
                j,
                active_leaves,
                box_lo,
                box_hi,
                radius2,
                node_lo,
                node_hi,
                node_hmax,
                node_reach_lo,
                node_reach_hi,
                node_next,
                period,
                symmetric,
                cand,
                flag,
            )
            for e in range(min(nc, STORED_CANDIDATES)):
                store[j, e] = cand[e]
                store_flag[j, e] = flag[e]
            ncand[j] = nc
            cost[j, 0] = nvisits
    indptr = np.zeros(nleaves + 1, dtype=np.int64)
    for j in range(nleaves):
        indptr[j + 1] = indptr[j] + ncand[j]
    indices = np.empty(indptr[nleaves], dtype=np.int32)
    flags = np.empty(indptr[nleaves], dtype=np.uint8)
    for chunk in prange(nchunks):
        cand = np.empty(_CANDIDATE_BUFFER, dtype=np.int32)
        flag = np.empty(_CANDIDATE_BUFFER, dtype=np.uint8)
        for j in range(chunk * _CHUNK, min(nleaves, (chunk + 1) * _CHUNK)):
            if ncand[j] <= STORED_CANDIDATES:
                for e in range(ncand[j]):
                    indices[indptr[j] + e] = store[j, e]
                    flags[indptr[j] + e] = store_flag[j, e]
            else:
                # Rare; walking again is cheaper than sizing every leaf's store for it
                cand, flag, nc, _ = _active_leaf_candidates(
                    j,
                    active_leaves,
                    box_lo,
                    box_hi,
                    radius2,
                    node_lo,
                    node_hi,
                    node_hmax,
                    node_reach_lo,
                    node_reach_hi,
                    node_next,
                    period,
                    symmetric,
                    cand,
                    flag,
                )
                for e in range(nc):
                    indices[indptr[j] + e] = cand[e]
                    flags[indptr[j] + e] = flag[e]
    return indptr, indices, flags


@njit(parallel=True, cache=True)
def split_active_candidates(indptr, flags):
    """From the flags of :func:`walk_active`: which candidates are scatter candidates only
    (uint8, per entry), and the CSR offsets (by active leaf) and entry positions of the
    scatter candidates alone, the lists the per-particle walks merge with."""
    nrows = indptr.shape[0] - 1
    only_scatter = np.empty(flags.shape[0], dtype=np.uint8)
    counts = np.zeros(nrows, dtype=np.int64)
    for j in prange(nrows):
        for e in range(indptr[j], indptr[j + 1]):
            only_scatter[e] = flags[e] == SCATTER
            counts[j] += (flags[e] & SCATTER) != 0
    scat_indptr = np.zeros(nrows + 1, dtype=np.int64)
    for j in range(nrows):
        scat_indptr[j + 1] = scat_indptr[j] + counts[j]
    entries = np.empty(scat_indptr[nrows], dtype=np.int64)
    for j in prange(nrows):
        s = scat_indptr[j]
        for e in range(indptr[j], indptr[j + 1]):
            if flags[e] & SCATTER:
                entries[s] = e
                s += 1
    return only_scatter, scat_indptr, entries
