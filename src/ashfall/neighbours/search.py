"""Neighbour lists from the kd-tree: the public entry, validation and the passes' orchestration.

:func:`find_neighbours` checks its inputs, sets the tree's radii and runs the compiled passes
in order: the leaf walks (:mod:`ashfall.neighbours.walk`), the pair tests in blocks that fit
the scratch (:mod:`ashfall.neighbours.pairs`), and the assembly of the CSR rows
(:mod:`ashfall.neighbours.rows`). :class:`NeighbourWorkspace` holds the buffers successive
searches reuse; :class:`NeighbourList` is the result. With an ``active`` mask (the particles
whose block time step ends) only the leaves holding an active particle are walked and only
the active particles' rows are filled, the rows the full search gives them; the others are
empty.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ashfall.neighbours.pairs import _SPARSE_TRIAL_FACTOR, AUTO, block_rows
from ashfall.neighbours.rows import (
    block_compact,
    block_keep_own_phase,
    is_identity,
    particle_order_offsets,
    rows_to_particle_order,
    rows_to_particle_order_by_phase,
)
from ashfall.neighbours.tree import Tree, finite_range, tree_order_radii
from ashfall.neighbours.walk import (
    _CHUNK,
    active_leaf_boxes,
    candidate_particles,
    merge_candidates,
    scatter_candidates,
    split_active_candidates,
    walk_active,
    walk_all,
)

# Scratch for rows before compaction, in int32 entries (16 MiB, small enough for glibc to
# recycle between calls instead of mapping fresh pages). Chunks of leaves are given room
# for their exact bound (leaf particles times candidate particles), so this sets how many
# are processed per parallel pass, not a limit on the result.
_SCRATCH_ENTRIES = 4 * 1024 * 1024
# growth of a workspace buffer beyond what one search needed, so that a list that lengthens
# a little from step to step does not reallocate every step
_WORKSPACE_SLACK = 1.1
# phases a list can tell apart (ParticleState.phase: gas 0, dust 1, sinks 2; room to spare)
_PHASES = 8


class NeighbourWorkspace:
    """Buffers that successive neighbour searches reuse.

    A list of 10^6 particles with 60-130 neighbours each holds 0.25-0.5 GB of indices; fresh
    arrays of that size are mapped page by page by the operating system on first write,
    which cost more than the copies themselves (sys time of a few tenths of a second per
    step at 10^6 particles). A search given a workspace writes into its buffers instead,
    growing them only when a list is longer than any before.

    A search writes the rows in tree order into ``tree_indices`` and copies them into
    ``indices`` in particle order; where the particles are stored in tree order (the tree's
    permutation the identity, as a simulation that reorders them every step keeps them) the
    list is ``tree_indices`` itself and ``indices`` is not allocated, which halves the
    memory of the list (0.32 kB per particle of int32 indices at 80 neighbours).

    The :class:`NeighbourList` returned by a search with a workspace is a view into it: it
    is valid until the next search with the same workspace. A simulation holds one list at
    a time, so one workspace serves it.
    """

    def __init__(self) -> None:
        self.scratch = np.empty(0, dtype=np.int32)
        self.tree_indices = np.empty(0, dtype=np.int32)
        self.indices = np.empty(0, dtype=np.int32)

    def take(self, name: str, size: int) -> np.ndarray:
        """Buffer ``name`` with at least ``size`` entries (its contents are undefined)."""
        buffer = getattr(self, name)
        if buffer.shape[0] < size:
            buffer = np.empty(int(_WORKSPACE_SLACK * size) + 1, dtype=np.int32)
            setattr(self, name, buffer)
        return buffer

    @property
    def nbytes(self) -> int:
        """Bytes held by the buffers."""
        return self.scratch.nbytes + self.tree_indices.nbytes + self.indices.nbytes


@dataclass(frozen=True)
class NeighbourList:
    """Neighbours of every particle in compressed sparse row form.

    The neighbours of particle ``a`` are ``indices[indptr[a]:indptr[a + 1]]``, without ``a``
    itself, each once, in ascending order of their position in the tree (``Tree.perm``):
    deterministic and independent of the thread count, and ascending indices if the
    particle arrays are stored in that order (``perm`` the identity).

    A list searched with the particles' phases (``phase``, gas and dust of a two-fluid run)
    is split by phase: the neighbours of ``a``'s own phase come first in its row and end at
    ``same_end[a]``, those of the other phases follow from ``other_start[a]`` (equal to
    ``same_end[a]``), each part in the order above. Loops over one phase (density, pressure
    forces) then stop at ``same_end`` and loops over the other (drag) start at
    ``other_start``, instead of walking the whole row and skipping about half of it. Without
    the split (a single-phase run, or no ``phase`` given) ``same_end`` is ``indptr[1:]`` and
    ``other_start`` is ``indptr[:-1]`` (views): each bounds the whole row, and the loops'
    phase tests do the selection, so they give the same result either way.

    The rows of the phases in ``own_phase_only`` hold their own phase only (their other
    part is empty): the modules of the run read no other phase from them (the two-fluid
    drag gathers the dust's gas partners from the gas rows), and the list is that much
    shorter.

    Parameters
    ----------
    indptr : ndarray of int64, shape (n + 1,)
        Row offsets, ``indptr[0] == 0``.
    indices : ndarray of int32, shape (nnz,)
        Neighbour particle indices.
    same_end, other_start : ndarray of int64, shape (n,), optional
        End of the own-phase part and start of the other phases' part of each row (both
        the split where the rows are split); the whole rows by default.
    own_phase_only : tuple of int, optional
        Phases whose rows hold their own phase only.
    """

    indptr: np.ndarray
    indices: np.ndarray
    same_end: np.ndarray | None = None
    other_start: np.ndarray | None = None
    own_phase_only: tuple = ()

    def __post_init__(self):
        # frozen: the defaults are set through object.__setattr__
        if self.same_end is None:
            object.__setattr__(self, "same_end", self.indptr[1:])
        if self.other_start is None:
            object.__setattr__(self, "other_start", self.indptr[:-1])

    @property
    def n(self) -> int:
        """Number of particles (rows)."""
        return self.indptr.shape[0] - 1

    @property
    def nnz(self) -> int:
        """Total number of neighbour entries."""
        return int(self.indptr[-1])

    def counts(self) -> np.ndarray:
        """Number of neighbours of each particle, int64 array of shape (n,)."""
        return np.diff(self.indptr)

    def row(self, a: int) -> np.ndarray:
        """Neighbours of particle ``a`` (a view into ``indices``)."""
        return self.indices[self.indptr[a] : self.indptr[a + 1]]


def find_neighbours(
    tree: Tree,
    x: np.ndarray,
    search_radius: np.ndarray,
    box,
    symmetric: bool = True,
    workspace: NeighbourWorkspace | None = None,
    phase: np.ndarray | None = None,
    own_phase_only: tuple = (),
    active: np.ndarray | None = None,
) -> NeighbourList:
    """All pairs closer than the search radius, minimum image along periodic axes.

    Particle ``b != a`` is a neighbour of ``a`` if ``|r_ab| < search_radius[a]``
    (``symmetric=False``, gather) or ``|r_ab| < max(search_radius[a], search_radius[b])``
    (``symmetric=True``, gather and scatter, as grad-h SPH forces need; the list is then
    symmetric). Distances are rounded exactly as ``_periodic.separation`` rounds them.
    Sets the tree's radii (``node_hmax``, reach boxes) from ``search_radius``.

    Parameters
    ----------
    tree : Tree
        Built from these positions (:func:`build_tree`, or refitted to them with
        :meth:`Tree.refit`).
    x : ndarray of float64, shape (n, 3)
        Positions, wrapped into the box along periodic axes.
    search_radius : ndarray of float64, shape (n,)
        Search radius of each particle, e.g. ``kernel_radius * h * (1 + skin)``.
    box : ashfall.state.box.Box
        Domain; must have the periods the tree was built with.
    symmetric : bool, optional
        Include pairs within either particle's radius (True) or within ``a``'s only.
    workspace : NeighbourWorkspace, optional
        Buffers to write into (the list is then a view into them, valid until the next
        search with this workspace); fresh arrays if None.
    phase : ndarray of int8, shape (n,), optional
        Phase of each particle (``ParticleState.phase``): where it holds more than one
        phase, every row is split into its own phase and the others (see
        :class:`NeighbourList`).
    own_phase_only : tuple of int, optional
        With ``phase``: phases (0 to 7) whose rows keep their own phase only.
    active : ndarray of bool, shape (n,), optional
        The particles whose rows are wanted (those whose block time step ends now). Their
        rows are exactly those of the search without ``active`` (same entries, same order,
        same phase split; in symmetric mode they include every particle, active or not,
        whose own radius reaches them); the rows of the others are empty. The work is that
        of the leaves holding an active particle (one walk each, with the box and radius of
        its active particles, that finds the scatter candidates too, and the pair tests of
        the active particles alone) plus O(n) passes over flat arrays; the radii of all
        particles are still needed, for scatter. None: all particles.

    Returns
    -------
    NeighbourList
        CSR list with ``n`` rows (empty rows for the inactive particles with ``active``).

    Raises
    ------
    ValueError
        If a radius is negative or not finite, or not below half the period of a periodic
        axis (the minimum image would miss images), if the shapes or the box do not match
        the tree, if ``active`` is not a boolean array of shape (n,), or if ``x`` differs
        from the positions the tree was built or refitted with. All checks come before any
        search work.
    """
    active = _check_active(active, tree.n)
    xt, rs2 = _prepare(tree, x, search_radius, box)
    if phase is not None:
        phase = np.ascontiguousarray(phase, dtype=np.int8)
        if phase.shape != (tree.n,):
            raise ValueError(f"phase has shape {phase.shape}, expected ({tree.n},)")
        if tree.n == 0 or phase.min() == phase.max():
            phase = None  # one phase: nothing to split
    if phase is None:
        own_phase_only = ()
    own_only = np.zeros(_PHASES, dtype=np.uint8)
    for ph in own_phase_only:
        if not 0 <= int(ph) < _PHASES:
            raise ValueError(f"own_phase_only holds phase {ph}; phases are 0 to {_PHASES - 1}")
        own_only[int(ph)] = 1
    same_end = None if phase is None else np.empty(tree.n, dtype=np.int64)
    indptr, indices, _ = _neighbour_rows(
        tree,
        xt,
        rs2,
        bool(symmetric),
        workspace=workspace,
        phase=phase,
        same_end=same_end,
        own_only=own_only,
        active_t=_tree_order_active(tree, active),
    )
    return NeighbourList(
        indptr, indices, same_end, same_end, tuple(sorted(int(p) for p in own_phase_only))
    )


def neighbour_search_cost(
    tree: Tree,
    x: np.ndarray,
    search_radius: np.ndarray,
    box,
    symmetric: bool = True,
    active: np.ndarray | None = None,
) -> dict:
    """Machine-independent cost of :func:`find_neighbours`, per particle.

    Runs the search and reports the work it did, for scaling tests and for tuning
    ``leaf_size``.

    Parameters
    ----------
    tree, x, search_radius, box, symmetric, active
        As for :func:`find_neighbours`.

    Returns
    -------
    dict
        Per particle: ``node_visits``, tree nodes tested (by the walk of each leaf, shared
        by its particles, and by per-particle walks where those are used);
        ``candidate_leaves``, candidate leaves of the particle's leaf divided by the leaf's
        particles; ``pair_tests``, pair distances computed; ``neighbours``, the mean row
        length. All are divided by ``n``, the number of particles, with ``active`` too (so
        that costs with and without it compare directly). Also ``n`` and ``nleaves``, and
        ``walked_leaves``, the leaves walked (all, or those holding an active particle).
    """
    active = _check_active(active, tree.n)
    xt, rs2 = _prepare(tree, x, search_radius, box)
    indptr, _, cost = _neighbour_rows(
        tree, xt, rs2, bool(symmetric), active_t=_tree_order_active(tree, active)
    )
    n = max(tree.n, 1)
    total = cost.sum(axis=0)
    return {
        "n": tree.n,
        "nleaves": tree.nleaves,
        "walked_leaves": cost.shape[0],
        "node_visits": (total[0] + total[1]) / n,
        "candidate_leaves": total[3] / n,
        "pair_tests": total[2] / n,
        "neighbours": indptr[-1] / n,
    }


def _check_active(active, n: int):
    """``active`` as a contiguous bool array of shape (n,), or None; a clear error
    otherwise."""
    if active is None:
        return None
    active = np.asarray(active)
    if active.dtype != np.bool_ or active.shape != (n,):
        raise ValueError(
            f"active must be a boolean array of shape ({n},), got dtype {active.dtype} and "
            f"shape {active.shape}"
        )
    return np.ascontiguousarray(active)


def _tree_order_active(tree: Tree, active):
    """The active mask in tree order as uint8 (what the compiled passes read), or None
    where every particle is active: the full search gives those rows, a little faster than
    the walks from the active particles (which find scatter candidates without the
    transpose, opening a few more nodes)."""
    if active is None or active.all():
        return None
    return active[tree.perm].view(np.uint8)


def _prepare(tree: Tree, x: np.ndarray, search_radius: np.ndarray, box):
    """Validate the inputs, set the node radii and return positions (3, n) and squared
    radii (n,) in tree order."""
    n = tree.n
    x = np.ascontiguousarray(x, dtype=np.float64)
    if x.shape != (n, 3):
        raise ValueError(f"x has shape {x.shape}, the tree expects ({n}, 3)")
    radius = np.ascontiguousarray(search_radius, dtype=np.float64)
    if radius.shape != (n,):
        raise ValueError(f"search_radius has shape {radius.shape}, expected ({n},)")
    period = np.ascontiguousarray(box.period_array(), dtype=np.float64)
    if box.ndim != tree.ndim or not np.array_equal(period, tree.period):
        raise ValueError(
            f"box (ndim {box.ndim}, periods {period}) differs from the one the tree was "
            f"built with (ndim {tree.ndim}, periods {tree.period})"
        )
    if n > 0:
        nonfinite, rmin, rmax = finite_range(radius)
        if nonfinite > 0 or rmin < 0.0:
            raise ValueError("search radii must be finite and non-negative")
        for axis in range(3):
            if period[axis] > 0.0 and rmax >= 0.5 * period[axis]:
                raise ValueError(
                    f"search radius {rmax:g} is not below half the period "
                    f"{0.5 * period[axis]:g} of periodic axis {axis}: the minimum image "
                    "would miss neighbours; use a larger box or smaller radii"
                )
    rs2, nmoved = tree_order_radii(x, radius, tree.perm, tree.xt)
    if nmoved > 0:
        raise ValueError(
            f"{nmoved} particles are not where the tree has them: rebuild the tree "
            "(build_tree) or refit it (Tree.refit) after moving particles"
        )
    tree.update_radius(radius)
    return tree.xt, rs2


def _one_radius(rs2: np.ndarray) -> bool:
    """Whether every particle has the same (finite) squared radius."""
    _, lo, hi = finite_range(rs2)
    return bool(lo == hi)


def _neighbour_rows(
    tree: Tree,
    xt: np.ndarray,
    rs2: np.ndarray,
    symmetric: bool,
    scratch_entries: int = _SCRATCH_ENTRIES,
    strategy: int = AUTO,
    workspace: NeighbourWorkspace | None = None,
    phase: np.ndarray | None = None,
    same_end: np.ndarray | None = None,
    own_only: np.ndarray | None = None,
    active_t: np.ndarray | None = None,
):
    """The CSR neighbour list of all particles, or of the active ones; see
    :func:`find_neighbours`.

    1. One tree walk per leaf lists its gather candidates: the leaves within the leaf's
       largest radius. In symmetric mode the scatter candidates (leaves whose particles may
       reach into the leaf) are the transpose of that relation, filtered by reach boxes.
    2. The leaves are processed in blocks whose rows fit in a scratch buffer at their exact
       bound (leaf particles times candidate particles); per leaf, either every particle is
       tested against all candidate particles (vectorised) or, where that is estimated to
       cost more, each particle walks the tree with its own radius.
    3. Each block is compacted into a tree-ordered list, finally permuted into particle
       order, unless the particles are stored in tree order (``tree.perm`` the identity):
       the tree-ordered list is then returned as it is. Every leaf writes only its own
       rows, so the result is race-free and independent of the number of threads.

    With ``active_t`` only the leaves holding an active particle take part: step 1 is one
    walk per such leaf (:func:`~ashfall.neighbours.walk.walk_active`) from the box and
    radius of its active particles, gather and scatter candidates in one pass (the
    transpose of step 1 would need the walks of every leaf), and step 2 computes the rows
    of the active particles alone; the other rows stay empty.

    Parameters
    ----------
    tree : Tree
        With its radii set (:meth:`Tree.update_radius`) to these.
    xt : ndarray of float64, shape (3, n)
        Positions in tree order, one row per axis (``tree.xt``).
    rs2 : ndarray of float64, shape (n,)
        Squared search radii in tree order.
    symmetric : bool
        Pairs within max(r_a, r_b) (True) or within r_a (False).
    scratch_entries : int, optional
        Scratch size aimed at (int32 entries); one leaf may need more.
    strategy : int, optional
        ``pairs.AUTO`` (per leaf by cost), ``pairs.DENSE`` or ``pairs.SPARSE``; the result is
        the same.
    workspace : NeighbourWorkspace, optional
        Buffers to reuse; fresh ones (kept only for this call) if None.
    phase : ndarray of int8, shape (n,), optional
        Split every row by phase (own phase first) as it is moved to particle order.
    same_end : ndarray of int64, shape (n,), optional
        Out, with ``phase``: the end of each row's own-phase part.
    own_only : ndarray of uint8, optional
        With ``phase``, indexed by phase: 1 where the rows keep their own phase only.
    active_t : ndarray of uint8, shape (n,), optional
        1 for the particles whose rows are wanted, in tree order; all if None.

    Returns
    -------
    indptr : ndarray of int64, shape (n + 1,)
    indices : ndarray of int32, shape (indptr[-1],)
    cost : ndarray of int64, shape (nleaves, 4)
        Per leaf walked (all, or those holding an active particle): nodes visited by its
        walk, nodes visited by per-particle walks, pair distances computed, candidate
        leaves.
    """
    n = tree.n
    period = tree.period
    if symmetric and n > 0 and _one_radius(rs2):
        # With one radius for all, scatter adds nothing to gather: skip the transpose
        symmetric = False
    if active_t is not None:
        leaves, box_lo, box_hi, radius2, nactive = active_leaf_boxes(
            tree.leaves, tree.node_start, tree.node_count, xt, rs2, active_t
        )
        nleaves = leaves.shape[0]
        cost = np.zeros((nleaves, 4), dtype=np.int64)
        cand_indptr, cand_indices, flags = walk_active(
            leaves,
            box_lo,
            box_hi,
            radius2,
            tree.node_lo,
            tree.node_hi,
            tree.node_hmax,
            tree.node_reach_lo,
            tree.node_reach_hi,
            tree.node_next,
            period,
            symmetric,
            cost,
        )
        only_scatter, scat_indptr, scat_entries = split_active_candidates(cand_indptr, flags)
        scat_indices = cand_indices[scat_entries]
        # rows only for the active particles: the scratch bound is theirs
        rows_bound = nactive
    else:
        leaves = tree.leaves
        nleaves = tree.nleaves
        cost = np.zeros((nleaves, 4), dtype=np.int64)
        cand_indptr, cand_indices = walk_all(
            leaves,
            tree.node_lo,
            tree.node_hi,
            tree.node_hmax,
            tree.node_next,
            period,
            cost,
        )
        if symmetric:
            scat_indptr, scat_indices = scatter_candidates(
                tree.leaves,
                cand_indptr,
                cand_indices,
                tree.node_lo,
                tree.node_hi,
                tree.node_reach_lo,
                tree.node_reach_hi,
                period,
            )
            cand_indptr, cand_indices, only_scatter = merge_candidates(
                cand_indptr, cand_indices, scat_indptr, scat_indices
            )
        else:
            scat_indptr = np.zeros(nleaves + 1, dtype=np.int64)
            scat_indices = np.zeros(0, dtype=np.int32)
            only_scatter = np.zeros(cand_indices.shape[0], dtype=np.uint8)
        rows_bound = tree.node_count[leaves]
    ncand = np.diff(cand_indptr)
    cost[:, 3] = ncand
    sparse_trial = int(_SPARSE_TRIAL_FACTOR * np.median(ncand)) if nleaves > 0 else 0
    ncand_particles = candidate_particles(cand_indptr, cand_indices, tree.node_count)
    # Scratch needed by each chunk of leaves: its rows are bounded by leaf particles (the
    # active ones in an active search) times candidate particles
    leaf_bound = rows_bound * ncand_particles
    nchunks = (nleaves + _CHUNK - 1) // _CHUNK
    chunk_end = np.cumsum(np.add.reduceat(leaf_bound, np.arange(0, nleaves, _CHUNK)))
    row_len = np.zeros(n, dtype=np.int64)
    tree_indptr = np.zeros(n + 1, dtype=np.int64)
    if workspace is None:
        workspace = NeighbourWorkspace()
    tree_indices = workspace.tree_indices
    # rows of the phases in own_only lose their other phases in the scratch, before the
    # compaction: neither copy of the list holds them
    keep_own = phase is not None and own_only is not None and bool(own_only.any())
    first = 0
    # tree positions whose tree_indptr is set; an active search's blocks cover the
    # positions between their leaves too (empty rows)
    p_done = 0
    while first < nchunks:
        # A block of chunks ends before the chunk whose bound would overflow the scratch
        # (but holds at least one chunk).
        before = chunk_end[first - 1] if first > 0 else 0
        last = int(np.searchsorted(chunk_end, before + scratch_entries, side="right"))
        last = max(last, first + 1)
        chunk_start = np.empty(last - first, dtype=np.int64)
        chunk_start[0] = 0
        chunk_start[1:] = chunk_end[first : last - 1] - before
        need = int(chunk_end[last - 1] - before)
        scratch = workspace.take("scratch", need)
        block_rows(
            first,
            last,
            chunk_start,
            leaves,
            cand_indptr,
            cand_indices,
            only_scatter,
            scat_indptr,
            scat_indices,
            ncand_particles,
            xt,
            rs2,
            tree.perm,
            tree.node_lo,
            tree.node_hi,
            tree.node_hmax,
            tree.node_start,
            tree.node_count,
            tree.node_left,
            tree.node_next,
            period,
            symmetric,
            strategy,
            sparse_trial,
            scratch,
            row_len,
            cost,
            active_t,
        )
        if keep_own:
            block_keep_own_phase(
                first,
                last,
                chunk_start,
                leaves,
                tree.node_start,
                tree.node_count,
                tree.perm,
                phase,
                own_only,
                scratch,
                row_len,
            )
        last_leaf = leaves[min(nleaves, last * _CHUNK) - 1]
        p0 = p_done
        p1 = n if last == nchunks else tree.node_start[last_leaf] + tree.node_count[last_leaf]
        p_done = p1
        np.cumsum(row_len[p0:p1], out=tree_indptr[p0 + 1 : p1 + 1])
        tree_indptr[p0 + 1 : p1 + 1] += tree_indptr[p0]
        total = int(tree_indptr[p1])
        if tree_indices.shape[0] < total:
            # Grow to the total extrapolated from the leaves done so far, to copy rarely
            estimate = int(1.05 * total * nchunks / last) + 1
            grown = np.empty(max(total, estimate), dtype=np.int32)
            grown[: tree_indptr[p0]] = tree_indices[: tree_indptr[p0]]
            tree_indices = workspace.tree_indices = grown
        block_compact(
            first,
            last,
            chunk_start,
            leaves,
            tree.node_start,
            tree.node_count,
            tree_indptr,
            scratch,
            tree_indices,
        )
        first = last
    if is_identity(tree.perm):
        # particles stored in tree order: the tree-ordered rows are the list, and one copy of
        # it is held instead of two (the rows split by phase in place)
        indices = tree_indices[: tree_indptr[-1]]
        if phase is not None:
            rows_to_particle_order_by_phase(
                tree.perm, tree_indptr, indices, phase, tree_indptr, indices, same_end
            )
        return tree_indptr, indices, cost
    indptr = np.empty(n + 1, dtype=np.int64)
    particle_order_offsets(tree.perm, row_len, indptr)
    indices = workspace.take("indices", int(indptr[-1]))[: indptr[-1]]
    if phase is None:
        rows_to_particle_order(tree.perm, tree_indptr, tree_indices, indptr, indices)
    else:
        # the split is made by the copy into particle order: no pass of its own
        rows_to_particle_order_by_phase(
            tree.perm, tree_indptr, tree_indices, phase, indptr, indices, same_end
        )
    return indptr, indices, cost
