"""Compiled kd-tree over particle positions: build, radius update, refit and leaf walks.

Node layout
-----------
Nodes are numbered in depth-first preorder, root 0. A node holding ``c > leaf_size``
particles is split along the widest axis of its particles' bounding box at the quantile
that gives each child a whole number of leaves (about the median; :func:`split_count`),
so the topology depends only on ``n`` and ``leaf_size``, every leaf holds close to
``leaf_size`` particles, and :func:`subtree_size` gives each subtree's node count without
building it. Consequences the walks rely on:

- the left child of an internal node ``i`` is ``i + 1``, and ``node_next[i]`` (``i`` plus its
  subtree size) is the node a depth-first walk goes to when it skips ``i``'s subtree, so a
  walk needs no stack: open an internal node -> ``i + 1``, otherwise -> ``node_next[i]``;
- children have larger indices than their parent, so a loop from the last node down to the
  root is a bottom-up pass (radius maxima here; masses, centres of mass and multipoles for
  gravity, which adds its own ``(nnodes,)`` / ``(nnodes, 3)`` arrays indexed the same way);
- every node's particles are the contiguous range ``perm[node_start : node_start +
  node_count]`` of tree positions, and leaves appear in preorder in the order of their
  ranges, so a walk that visits leaves in preorder sees particles in ascending tree order.

Rounding
--------
Box-to-box and point-to-box distances are formed with the operations that
:func:`ashfall.neighbours._periodic.separation` applies to particle pairs (difference, then
the periodic image), and floating point rounding is monotonic, so a node that the walk
prunes never holds a pair that the exact test would accept, even at round-off. The pair
tests themselves round exactly as ``separation`` does.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from numba import njit, prange

from ashfall.neighbours._periodic import min_image

#: Default particles per leaf. Larger leaves share one tree walk among more particles but
#: test more candidate pairs; 12 was the fastest for ~58 neighbours in 3D
#: (benchmarks/bench_neighbours.py).
DEFAULT_LEAF_SIZE = 12

# Splits are done level by level, in parallel across the nodes of a level, until a level has
# this many unsplit nodes; each of those subtrees is then built depth first by one thread,
# which keeps its particles in cache. A fixed number keeps the tree independent of the
# thread count (it is anyway, each node's partition being the same sequential operation).
_TOP_LEVEL_NODES = 256

# Candidate-leaf buffers start at this size and double when full.
_CANDIDATE_BUFFER = 256

#: Candidate leaves kept per leaf by the first walk; a leaf with more is walked a second
#: time to list them. For ~58 neighbours in a uniform 3D box ~50 is typical and 99.9% of
#: leaves have under 64; the outskirts of clustered sets can have thousands.
STORED_CANDIDATES = 128

# Leaves handed to a thread at a time, sharing one set of candidate buffers.
_CHUNK = 8

# Relative margin by which the scatter reach boxes are grown, far above the ~1e-16 relative
# rounding of separations and squared distances, far below anything that costs work.
_REACH_SLACK = 1e-12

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


class Tree(NamedTuple):
    """A kd-tree over particle positions; arrays are indexed by node or tree position.

    Attributes
    ----------
    ndim : int
        Number of dimensions split (coordinates beyond ``ndim`` are zero by convention).
    leaf_size : int
        Maximum number of particles in a leaf.
    perm : ndarray of int64, shape (n,)
        Particle index at each tree position; node ``i`` holds particles
        ``perm[node_start[i] : node_start[i] + node_count[i]]``.
    xt : ndarray of float64, shape (3, n)
        Positions in tree order, one row per axis (``x[perm].T``), as built or refitted.
    node_lo, node_hi : ndarray of float64, shape (nnodes, 3)
        Bounding box of each node's particles.
    node_start, node_count : ndarray of int64, shape (nnodes,)
        Range of each node's particles in ``perm``.
    node_left, node_right : ndarray of int64, shape (nnodes,)
        Children, -1 for leaves; ``node_left[i] == i + 1`` for internal nodes.
    node_parent : ndarray of int64, shape (nnodes,)
        Parent of each node, -1 for the root.
    node_next : ndarray of int64, shape (nnodes,)
        First node after ``i``'s subtree in preorder (``nnodes`` past the end): where a
        stackless walk continues when it does not open ``i``.
    node_hmax : ndarray of float64, shape (nnodes,)
        Largest search radius of the node's particles (zero until :meth:`update_radius`).
    node_reach_lo, node_reach_hi : ndarray of float64, shape (nnodes, 3)
        Bounding box of the search spheres of the node's particles, slightly grown (the
        node box until :meth:`update_radius`): only points inside it can be scatter
        neighbours of the node's particles.
    leaves : ndarray of int64, shape (nleaves,)
        Node index of every leaf, in preorder (ascending ``node_start``).
    period : ndarray of float64, shape (3,)
        Period of each axis of the box the tree was built in, 0 for open axes.
    """

    ndim: int
    leaf_size: int
    perm: np.ndarray
    xt: np.ndarray
    node_lo: np.ndarray
    node_hi: np.ndarray
    node_start: np.ndarray
    node_count: np.ndarray
    node_left: np.ndarray
    node_right: np.ndarray
    node_parent: np.ndarray
    node_next: np.ndarray
    leaves: np.ndarray
    period: np.ndarray
    node_hmax: np.ndarray
    node_reach_lo: np.ndarray
    node_reach_hi: np.ndarray

    @property
    def n(self) -> int:
        """Number of particles."""
        return self.perm.shape[0]

    @property
    def nnodes(self) -> int:
        """Number of nodes."""
        return self.node_start.shape[0]

    @property
    def nleaves(self) -> int:
        """Number of leaves."""
        return self.leaves.shape[0]

    def update_radius(self, search_radius: np.ndarray) -> None:
        """Set ``node_hmax`` and the reach boxes from per-particle search radii, in place,
        without rebuilding.

        Parameters
        ----------
        search_radius : ndarray of float64, shape (n,)
            Search radius of each particle (particle order), finite and non-negative.
        """
        radius = np.ascontiguousarray(search_radius, dtype=np.float64)
        if radius.shape != (self.n,):
            raise ValueError(f"search_radius has shape {radius.shape}, expected ({self.n},)")
        if self.n > 0 and not (np.isfinite(radius).all() and radius.min() >= 0.0):
            raise ValueError("search radii must be finite and non-negative")
        _update_node_radius(
            self.xt,
            self.perm,
            radius,
            self.leaves,
            self.node_start,
            self.node_count,
            self.node_left,
            self.node_right,
            self.period,
            self.node_hmax,
            self.node_reach_lo,
            self.node_reach_hi,
        )

    def refit(self, x: np.ndarray) -> None:
        """Take new positions and recompute the node boxes, in place, keeping the topology.

        Cheaper than a rebuild and exact, but boxes grow as particles mix, so rebuild every
        few steps. Periodic positions must stay within one period. Resets the radii (as
        after a build): :func:`find_neighbours` sets them again.

        Parameters
        ----------
        x : ndarray of float64, shape (n, 3)
            New positions (particle order).
        """
        x = _check_positions(x, self.ndim)
        if x.shape[0] != self.n:
            raise ValueError(f"x has {x.shape[0]} particles, the tree {self.n}")
        _refit_boxes(
            x,
            self.perm,
            self.leaves,
            self.node_start,
            self.node_count,
            self.node_left,
            self.node_right,
            self.xt,
            self.node_lo,
            self.node_hi,
        )
        _check_extent(self.node_lo, self.node_hi, self.period)
        self.node_hmax[:] = 0.0
        self.node_reach_lo[:] = self.node_lo
        self.node_reach_hi[:] = self.node_hi


def build_tree(x: np.ndarray, ndim: int, box, leaf_size: int = DEFAULT_LEAF_SIZE) -> Tree:
    """Build a kd-tree over particle positions.

    Parameters
    ----------
    x : ndarray of float64, shape (n, 3)
        Positions. Only the first ``ndim`` axes are split; along periodic axes the positions
        must lie within one period (``box.wrap`` ensures it).
    ndim : int
        Number of dimensions, 1 to 3, equal to ``box.ndim``.
    box : ashfall.state.box.Box
        Domain; its periods are stored in the tree for the walks.
    leaf_size : int, optional
        Maximum number of particles per leaf.

    Returns
    -------
    Tree
        The tree, with zero radii until :meth:`Tree.update_radius` is called.
    """
    if ndim not in (1, 2, 3):
        raise ValueError(f"ndim must be 1, 2 or 3, got {ndim}")
    if ndim != box.ndim:
        raise ValueError(f"ndim = {ndim} but box.ndim = {box.ndim}")
    if leaf_size < 1:
        raise ValueError(f"leaf_size must be at least 1, got {leaf_size}")
    x = _check_positions(x, ndim)
    period = np.ascontiguousarray(box.period_array(), dtype=np.float64)
    (
        perm,
        xt,
        node_lo,
        node_hi,
        node_start,
        node_count,
        node_left,
        node_right,
        node_parent,
        node_next,
        leaves,
    ) = _build(x, ndim, leaf_size)
    tree = Tree(
        ndim,
        leaf_size,
        perm,
        xt,
        node_lo,
        node_hi,
        node_start,
        node_count,
        node_left,
        node_right,
        node_parent,
        node_next,
        leaves,
        period,
        np.zeros(node_start.shape[0], dtype=np.float64),
        node_lo.copy(),
        node_hi.copy(),
    )
    _check_extent(node_lo, node_hi, period)
    return tree


def _check_positions(x: np.ndarray, ndim: int) -> np.ndarray:
    x = np.ascontiguousarray(x, dtype=np.float64)
    if x.ndim != 2 or x.shape[1] != 3:
        raise ValueError(f"x must have shape (n, 3), got {x.shape}")
    if not np.isfinite(x).all():
        raise ValueError("positions contain NaN or infinity")
    return x


def _check_extent(node_lo: np.ndarray, node_hi: np.ndarray, period: np.ndarray) -> None:
    # min_image and the box walks assume |x_a - x_b| <= 1.5 periods; positions within one
    # period is the checkable form of that.
    if node_lo.shape[0] == 0:
        return
    extent = node_hi[0] - node_lo[0]
    for axis in range(3):
        if period[axis] > 0.0 and extent[axis] > period[axis]:
            raise ValueError(
                f"positions span {extent[axis]:g} along periodic axis {axis}, more than the "
                f"period {period[axis]:g}; wrap them into the box first (Box.wrap)"
            )


@njit(cache=True)
def subtree_size(count, leaf_size):
    """Number of nodes in the subtree of a node holding ``count`` particles.

    Parameters
    ----------
    count : int
        Particles in the node (at least 1).
    leaf_size : int
        Maximum particles per leaf.

    Returns
    -------
    int
        Nodes in the subtree, the node itself included.
    """
    # Splits give each child a whole number of leaves (see split_count), so a node with
    # ceil(count / leaf_size) leaves has one fewer internal nodes.
    return 2 * ((count + leaf_size - 1) // leaf_size) - 1


@njit(cache=True)
def split_count(count, leaf_size):
    """Particles given to the left child of a node holding ``count > leaf_size`` of them.

    The node will have L = ceil(count / leaf_size) leaves; the left child gets
    floor(L / 2) of them and the matching share of particles, floor(count * floor(L/2) / L),
    which needs exactly floor(L/2) leaves, as the right child needs the rest. Leaves so end
    up with between (1 - 1/L) leaf_size and leaf_size particles, not the leaf_size / 2 to
    leaf_size of halving, and the node counts follow from ``count`` alone.

    Parameters
    ----------
    count : int
        Particles in the node.
    leaf_size : int
        Maximum particles per leaf.

    Returns
    -------
    int
        Particles of the left child (the lower values along the split axis).
    """
    nleaves = (count + leaf_size - 1) // leaf_size
    return count * (nleaves // 2) // nleaves


@njit(cache=True)
def _swap_rows(xs, perm, i, j):
    for k in range(3):
        t = xs[i, k]
        xs[i, k] = xs[j, k]
        xs[j, k] = t
    p = perm[i]
    perm[i] = perm[j]
    perm[j] = p


@njit(cache=True)
def _select(xs, perm, lo, hi, kth, axis):
    """Reorder rows lo..hi-1 of xs and perm so that row kth has the value it would have
    sorted on ``axis``, with no larger value before it and no smaller one after it."""
    # Hoare partition around a median-of-three pivot (Wirth's select): equal keys are
    # swapped evenly to both sides, which keeps lattices (many equal coordinates) and
    # presorted input linear on average.
    left = lo
    right = hi - 1
    while left < right:
        mid = (left + right) >> 1
        a = xs[left, axis]
        b = xs[mid, axis]
        c = xs[right, axis]
        pivot = max(min(a, b), min(max(a, b), c))
        i = left
        j = right
        while i <= j:
            while xs[i, axis] < pivot:
                i += 1
            while xs[j, axis] > pivot:
                j -= 1
            if i <= j:
                _swap_rows(xs, perm, i, j)
                i += 1
                j -= 1
        if kth <= j:
            right = j
        elif kth >= i:
            left = i
        else:
            break


@njit(cache=True)
def _split_node(
    xs,
    perm,
    ndim,
    node,
    start,
    count,
    leaf_size,
    node_lo,
    node_hi,
    node_start,
    node_count,
    node_left,
    node_right,
    node_parent,
    node_next,
):
    """Fill in one node and partition its particles; returns the left child's particle
    count, or 0 if the node is a leaf."""
    # All three axes, so that the boxes hold the particles even if unused coordinates are
    # not zero; min/max rather than branches, which random data mispredicts.
    for k in range(3):
        lo = xs[start, k]
        hi = lo
        for p in range(start + 1, start + count):
            lo = min(lo, xs[p, k])
            hi = max(hi, xs[p, k])
        node_lo[node, k] = lo
        node_hi[node, k] = hi
    node_start[node] = start
    node_count[node] = count
    node_next[node] = node + subtree_size(count, leaf_size)
    if count <= leaf_size:
        node_left[node] = -1
        node_right[node] = -1
        return 0
    axis = 0
    for k in range(1, ndim):
        if node_hi[node, k] - node_lo[node, k] > node_hi[node, axis] - node_lo[node, axis]:
            axis = k
    count_left = split_count(count, leaf_size)
    _select(xs, perm, start, start + count, start + count_left, axis)
    left = node + 1
    right = left + subtree_size(count_left, leaf_size)
    node_left[node] = left
    node_right[node] = right
    node_parent[left] = node
    node_parent[right] = node
    return count_left


@njit(cache=True)
def _build_subtree(
    xs,
    perm,
    ndim,
    root,
    start,
    count,
    leaf_size,
    node_lo,
    node_hi,
    node_start,
    node_count,
    node_left,
    node_right,
    node_parent,
    node_next,
):
    """Build the subtree of ``root`` (holding tree positions start..start+count-1) depth
    first."""
    # Leaf counts halve (rounded up) at each level, so the depth, and the stack, stay
    # below 66.
    stack_node = np.empty(130, dtype=np.int64)
    stack_start = np.empty(130, dtype=np.int64)
    stack_count = np.empty(130, dtype=np.int64)
    stack_node[0] = root
    stack_start[0] = start
    stack_count[0] = count
    top = 1
    while top > 0:
        top -= 1
        node = stack_node[top]
        s = stack_start[top]
        c = stack_count[top]
        count_left = _split_node(
            xs,
            perm,
            ndim,
            node,
            s,
            c,
            leaf_size,
            node_lo,
            node_hi,
            node_start,
            node_count,
            node_left,
            node_right,
            node_parent,
            node_next,
        )
        if count_left > 0:
            stack_node[top] = node_right[node]
            stack_start[top] = s + count_left
            stack_count[top] = c - count_left
            stack_node[top + 1] = node + 1
            stack_start[top + 1] = s
            stack_count[top + 1] = count_left
            top += 2


@njit(parallel=True, cache=True)
def _build(x, ndim, leaf_size):
    """Build the tree arrays; see :class:`Tree` for their meaning.

    Parameters
    ----------
    x : ndarray of float64, shape (n, 3)
    ndim, leaf_size : int

    Returns
    -------
    tuple
        perm, xt, node_lo, node_hi, node_start, node_count, node_left, node_right,
        node_parent, node_next, leaves.
    """
    n = x.shape[0]
    # Positions are permuted along with perm so that partitions read contiguous memory.
    xs = x.copy()
    perm = np.arange(n, dtype=np.int64)
    nnodes = subtree_size(n, leaf_size) if n > 0 else 0
    node_lo = np.zeros((nnodes, 3), dtype=np.float64)
    node_hi = np.zeros((nnodes, 3), dtype=np.float64)
    node_start = np.zeros(nnodes, dtype=np.int64)
    node_count = np.zeros(nnodes, dtype=np.int64)
    node_left = np.full(nnodes, -1, dtype=np.int64)
    node_right = np.full(nnodes, -1, dtype=np.int64)
    node_parent = np.full(nnodes, -1, dtype=np.int64)
    node_next = np.zeros(nnodes, dtype=np.int64)

    nfront = 1 if n > 0 else 0
    front_node = np.zeros(1, dtype=np.int64)
    front_start = np.zeros(1, dtype=np.int64)
    front_count = np.full(1, n, dtype=np.int64)
    while 0 < nfront < _TOP_LEVEL_NODES:
        count_left = np.empty(nfront, dtype=np.int64)
        for f in prange(nfront):
            count_left[f] = _split_node(
                xs,
                perm,
                ndim,
                front_node[f],
                front_start[f],
                front_count[f],
                leaf_size,
                node_lo,
                node_hi,
                node_start,
                node_count,
                node_left,
                node_right,
                node_parent,
                node_next,
            )
        nsplit = 0
        for f in range(nfront):
            if count_left[f] > 0:
                nsplit += 1
        next_node = np.empty(2 * nsplit, dtype=np.int64)
        next_start = np.empty(2 * nsplit, dtype=np.int64)
        next_count = np.empty(2 * nsplit, dtype=np.int64)
        g = 0
        for f in range(nfront):
            cl = count_left[f]
            if cl > 0:
                node = front_node[f]
                next_node[g] = node + 1
                next_start[g] = front_start[f]
                next_count[g] = cl
                next_node[g + 1] = node_right[node]
                next_start[g + 1] = front_start[f] + cl
                next_count[g + 1] = front_count[f] - cl
                g += 2
        front_node = next_node
        front_start = next_start
        front_count = next_count
        nfront = 2 * nsplit
    for f in prange(nfront):
        _build_subtree(
            xs,
            perm,
            ndim,
            front_node[f],
            front_start[f],
            front_count[f],
            leaf_size,
            node_lo,
            node_hi,
            node_start,
            node_count,
            node_left,
            node_right,
            node_parent,
            node_next,
        )

    nleaves = (nnodes + 1) // 2
    leaves = np.empty(nleaves, dtype=np.int64)
    k = 0
    for node in range(nnodes):
        if node_left[node] < 0:
            leaves[k] = node
            k += 1
    # Positions in tree order, one row per axis, for pair loops that vectorise
    xt = np.empty((3, n), dtype=np.float64)
    for p in prange(n):
        for axis in range(3):
            xt[axis, p] = xs[p, axis]
    return (
        perm,
        xt,
        node_lo,
        node_hi,
        node_start,
        node_count,
        node_left,
        node_right,
        node_parent,
        node_next,
        leaves,
    )


@njit(parallel=True, cache=True)
def _update_node_radius(
    xt,
    perm,
    radius,
    leaves,
    node_start,
    node_count,
    node_left,
    node_right,
    period,
    node_hmax,
    node_reach_lo,
    node_reach_hi,
):
    """Set node_hmax and the reach boxes from radii (leaves in parallel, then bottom-up)."""
    for k in prange(leaves.shape[0]):
        node = leaves[k]
        s = node_start[node]
        e = s + node_count[node]
        rmax = 0.0
        for p in range(s, e):
            rmax = max(rmax, radius[perm[p]])
        node_hmax[node] = rmax
        for axis in range(3):
            lo = np.inf
            hi = -np.inf
            for p in range(s, e):
                rb = radius[perm[p]]
                v = xt[axis, p]
                slack = _REACH_SLACK * (rb + abs(v) + period[axis])
                lo = min(lo, v - rb - slack)
                hi = max(hi, v + rb + slack)
            node_reach_lo[node, axis] = lo
            node_reach_hi[node, axis] = hi
    for node in range(node_start.shape[0] - 1, -1, -1):
        left = node_left[node]
        if left >= 0:
            right = node_right[node]
            node_hmax[node] = max(node_hmax[left], node_hmax[right])
            for axis in range(3):
                node_reach_lo[node, axis] = min(
                    node_reach_lo[left, axis], node_reach_lo[right, axis]
                )
                node_reach_hi[node, axis] = max(
                    node_reach_hi[left, axis], node_reach_hi[right, axis]
                )


@njit(parallel=True, cache=True)
def _refit_boxes(
    x, perm, leaves, node_start, node_count, node_left, node_right, xt, node_lo, node_hi
):
    """Copy x into tree order (xt) and recompute the leaf boxes, then the others bottom-up."""
    for k in prange(leaves.shape[0]):
        node = leaves[k]
        s = node_start[node]
        for axis in range(3):
            lo = np.inf
            hi = -np.inf
            for p in range(s, s + node_count[node]):
                v = x[perm[p], axis]
                xt[axis, p] = v
                lo = min(lo, v)
                hi = max(hi, v)
            node_lo[node, axis] = lo
            node_hi[node, axis] = hi
    for node in range(node_start.shape[0] - 1, -1, -1):
        left = node_left[node]
        if left >= 0:
            right = node_right[node]
            for axis in range(3):
                node_lo[node, axis] = min(node_lo[left, axis], node_lo[right, axis])
                node_hi[node, axis] = max(node_hi[left, axis], node_hi[right, axis])


@njit(parallel=True, cache=True)
def tree_order_radii(x, radius, perm, xt):
    """Squared radii in tree order, and a check that x is what the tree was built from.

    Parameters
    ----------
    x : ndarray of float64, shape (n, 3)
        Positions (particle order).
    radius : ndarray of float64, shape (n,)
        Search radii (particle order).
    perm, xt : Tree arrays

    Returns
    -------
    rs2 : ndarray of float64, shape (n,)
        ``radius[perm] ** 2``.
    nmoved : int
        Particles whose position differs from the tree's copy.
    """
    n = perm.shape[0]
    rs2 = np.empty(n, dtype=np.float64)
    moved = np.zeros(n, dtype=np.uint8)
    for p in prange(n):
        a = perm[p]
        rs2[p] = radius[a] * radius[a]
        if x[a, 0] != xt[0, p] or x[a, 1] != xt[1, p] or x[a, 2] != xt[2, p]:
            moved[p] = 1
    return rs2, moved.sum()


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
):
    """Rows of a leaf's particles, each tested against all candidate particles (copied into
    contiguous buffers so that the pair loop vectorises). See :func:`leaf_rows`."""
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
    for pa in range(leaf_start, leaf_start + node_count[leaf]):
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
    return m * node_count[leaf]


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
    sparse = strategy == SPARSE
    if strategy == AUTO and ncand > sparse_trial:
        # Cost one particle's sparse row (written where the rows go, then overwritten)
        _, trial_tests, trial_visits = _particle_row_sparse(
            start,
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
        dense_cost = m * (count + _COPY_COST)
        sparse_cost = count * (_VISIT_COST * trial_visits + _SCALAR_PAIR_COST * trial_tests)
        sparse = sparse_cost < dense_cost
    if sparse:
        pos = out_start
        ntests = 0
        nvisits = 0
        for pa in range(start, start + count):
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
):
    """Rows of the leaves of chunks first_chunk..last_chunk-1 (chunks of ``_CHUNK`` leaves,
    in parallel) into ``scratch``, the leaves of chunk c one after another from
    ``chunk_start[c - first_chunk]``; fills ``row_len`` and columns 1 and 2 of ``cost``
    (nodes visited by per-particle walks, pair tests). See :func:`leaf_rows`."""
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
            )
            pos += nwritten
            cost[k, 1] = nvisits
            cost[k, 2] = ntests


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
    every entry is written at a cursor that advances for the own phase only."""
    nleaves = leaves.shape[0]
    for chunk in prange(first_chunk, last_chunk):
        first_leaf = leaves[chunk * _CHUNK]
        last_leaf = leaves[min(nleaves, (chunk + 1) * _CHUNK) - 1]
        read = chunk_start[chunk - first_chunk]
        write = read
        for p in range(node_start[first_leaf], node_start[last_leaf] + node_count[last_leaf]):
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
