"""Assembly of the CSR neighbour rows: own-phase filtering, compaction, particle order.

The last passes of the neighbour search, after the pair tests
(:mod:`ashfall.neighbours.pairs`) have written a block of leaves' rows into the scratch:
:func:`block_keep_own_phase` drops the other phases from the rows of the phases that keep
their own phase only, :func:`block_compact` copies the block's rows to their places in the
tree-ordered list, and once all blocks are done :func:`rows_to_particle_order` (or
:func:`rows_to_particle_order_by_phase`, which splits each row into its own phase and the
others on the way) moves the rows to particle order. Where the particles are stored in tree
order (:func:`is_identity` of the tree's permutation) the tree-ordered list is the list and
is not copied: :func:`rows_to_particle_order_by_phase` then splits its rows in place.

These passes know nothing of the pair criterion, only of rows in tree order; a new walk
that produces per-particle lists in tree order (gravity's near-field pairs, say) can
assemble them with the same functions.
"""

from __future__ import annotations

import numpy as np
from numba import njit, prange

from ashfall.neighbours.walk import _CHUNK


@njit(parallel=True, cache=True)
def block_keep_own_phase(
    first_chunk,
    last_chunk,
    chunk_start,
    leaves,
    node_start,
    node_count,
    perm,
    phase,
    own_only,
    scratch,
    row_len,
):
    """Drop the other phases' entries from the rows of the phases flagged in ``own_only``
    (indexed by phase), in ``scratch``, before the rows are compacted: each chunk's rows
    close up in place (an entry moves only towards the chunk's start) and ``row_len`` is
    set to what is kept. No branch on the phase (see :func:`rows_to_particle_order_by_phase`):
    every entry is written at a cursor that advances for the own phase only. ``leaves`` may
    be an ascending subset of the tree's leaves (those of an active search)."""
    nleaves = leaves.shape[0]
    for chunk in prange(first_chunk, last_chunk):
        read = chunk_start[chunk - first_chunk]
        write = read
        for k in range(chunk * _CHUNK, min(nleaves, (chunk + 1) * _CHUNK)):
            leaf = leaves[k]
            for p in range(node_start[leaf], node_start[leaf] + node_count[leaf]):
                phase_a = phase[perm[p]]
                length = row_len[p]
                if own_only[phase_a]:
                    kept = 0
                    for j in range(read, read + length):
                        b = scratch[j]
                        scratch[write + kept] = b
                        kept += np.int64(phase[b] == phase_a)
                    row_len[p] = kept
                    write += kept
                else:
                    if write != read:
                        for j in range(length):
                            scratch[write + j] = scratch[read + j]
                    write += length
                read += length


@njit(parallel=True, cache=True)
def block_compact(
    first_chunk,
    last_chunk,
    chunk_start,
    leaves,
    node_start,
    node_count,
    tree_indptr,
    scratch,
    tree_indices,
):
    """Copy the rows of chunks first_chunk..last_chunk-1 from scratch to their places in
    tree order."""
    nleaves = leaves.shape[0]
    for chunk in prange(first_chunk, last_chunk):
        first_leaf = leaves[chunk * _CHUNK]
        last_leaf = leaves[min(nleaves, (chunk + 1) * _CHUNK) - 1]
        dst = tree_indptr[node_start[first_leaf]]
        length = tree_indptr[node_start[last_leaf] + node_count[last_leaf]] - dst
        src = chunk_start[chunk - first_chunk]
        for j in range(length):
            tree_indices[dst + j] = scratch[src + j]


@njit(parallel=True, cache=True)
def is_identity(perm):
    """Whether ``perm[p] == p`` for every tree position p: the particles are stored in tree
    order, and the rows in tree order are already in particle order."""
    moved = 0
    for p in prange(perm.shape[0]):
        moved += np.int64(perm[p] != p)
    return moved == 0


# blocks of the parallel prefix sum of :func:`particle_order_offsets`
_SCAN_BLOCKS = 64


@njit(parallel=True, cache=True)
def particle_order_offsets(perm, row_len, indptr):
    """Row offsets in particle order: ``indptr[a + 1] - indptr[a] = row_len[p]`` for
    ``a = perm[p]``, ``indptr[0] = 0``, in parallel (a prefix sum by blocks; numpy's scatter
    and cumsum ran on one thread). ``perm`` is a permutation, so each particle's length is
    written once."""
    n = perm.shape[0]
    counts = np.empty(n, dtype=np.int64)
    for p in prange(n):
        counts[perm[p]] = row_len[p]
    nblocks = min(_SCAN_BLOCKS, max(n, 1))
    base = np.zeros(nblocks + 1, dtype=np.int64)
    for b in prange(nblocks):
        total = 0
        for a in range(b * n // nblocks, (b + 1) * n // nblocks):
            total += counts[a]
        base[b + 1] = total
    for b in range(nblocks):
        base[b + 1] += base[b]
    indptr[0] = 0
    for b in prange(nblocks):
        total = base[b]
        for a in range(b * n // nblocks, (b + 1) * n // nblocks):
            total += counts[a]
            indptr[a + 1] = total


@njit(parallel=True, cache=True)
def rows_to_particle_order(perm, tree_indptr, tree_indices, indptr, indices):
    """Move rows from tree order to particle order (row of tree position p -> row perm[p])."""
    for p in prange(perm.shape[0]):
        src = tree_indptr[p]
        dst = indptr[perm[p]]
        for j in range(tree_indptr[p + 1] - src):
            indices[dst + j] = tree_indices[src + j]


# rows split per parallel task by :func:`rows_to_particle_order_by_phase` (one buffer each)
_SPLIT_ROWS = 256


@njit(parallel=True, cache=True)
def rows_to_particle_order_by_phase(
    perm, tree_indptr, tree_indices, phase, indptr, indices, same_end
):
    """:func:`rows_to_particle_order`, each row split into [own phase | other phases].

    Row a's neighbours of a's own phase come first, indices[indptr[a]:same_end[a]], then
    those of the other phases, indices[same_end[a]:indptr[a + 1]], each part in the order of
    the unsplit row (stable): a sum over one part adds its terms in the same order as a sum
    over the whole row that skips the other part.

    With ``perm`` the identity, ``indices`` may be ``tree_indices`` itself (the split in
    place): an entry is read before any write can reach it, the own-phase cursor never
    passing the entry being read, and each parallel task holds whole rows.
    """
    n = perm.shape[0]
    for task in prange((n + _SPLIT_ROWS - 1) // _SPLIT_ROWS):
        first = task * _SPLIT_ROWS
        last = min(n, first + _SPLIT_ROWS)
        longest = 0
        for p in range(first, last):
            longest = max(longest, tree_indptr[p + 1] - tree_indptr[p])
        others = np.empty(longest, dtype=indices.dtype)
        for p in range(first, last):
            a = perm[p]
            phase_a = phase[a]
            same = indptr[a]
            count = 0
            # the phases alternate at random along a row (tree order): a branch on the phase
            # is mispredicted at every other entry (the split ran 3 times slower). Instead
            # each entry is written to both parts and only its own part's cursor advances;
            # an entry of the other phase written at `same` stays inside the row (it is
            # still to be placed after the own part) and is overwritten later.
            for j in range(tree_indptr[p], tree_indptr[p + 1]):
                b = tree_indices[j]
                own = np.int64(phase[b] == phase_a)
                indices[same] = b
                others[count] = b
                same += own
                count += 1 - own
            same_end[a] = same
            for j in range(count):
                indices[same + j] = others[j]
