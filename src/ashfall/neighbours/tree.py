"""Compiled kd-tree over particle positions: the data structure, its build, radii and refit.

What every walk of the tree shares lives here: :class:`Tree` (node boxes, particle ranges,
the permutation to tree order, the links of a stackless walk), :func:`build_tree`,
:meth:`Tree.update_radius` (the per-node search radii and reach boxes that the neighbour
walks prune with), :meth:`Tree.refit`, and :func:`tree_order_radii` (per-particle data put
into tree order, with the check that the positions are those the tree holds). The walks are
elsewhere: node-box distances and the leaf walks in :mod:`ashfall.neighbours.walk`, the
neighbour pair tests in :mod:`ashfall.neighbours.pairs`, the assembly of the CSR rows in
:mod:`ashfall.neighbours.rows`, and their orchestration in :mod:`ashfall.neighbours.search`.

A new walk over the same tree (gravity with multipoles, ray tracing with source groups)
adds nothing here: it keeps its node data in its own module, as arrays of shape
``(nnodes,)`` or ``(nnodes, k)`` indexed by node and filled by a bottom-up pass like
``_update_node_radius`` (children have larger indices than their parents, below), and walks
with the distances and the walk pattern of :mod:`ashfall.neighbours.walk`. Only data that
every walk needs, and that build and refit must keep consistent, belongs in :class:`Tree`.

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
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from numba import njit, prange

#: Default particles per leaf. Larger leaves share one tree walk among more particles but
#: test more candidate pairs; 12 was the fastest for ~58 neighbours in 3D
#: (benchmarks/bench_neighbours.py).
DEFAULT_LEAF_SIZE = 12

# Splits are done level by level, in parallel across the nodes of a level, until a level has
# this many unsplit nodes; each of those subtrees is then built depth first by one thread,
# which keeps its particles in cache. A fixed number keeps the tree independent of the
# thread count (it is anyway, each node's partition being the same sequential operation).
_TOP_LEVEL_NODES = 256

# Bottom-up passes run in parallel over the subtrees of at most this fraction of the
# particles (then serially over the few nodes above them); parallel reductions over the
# particles split them into this many blocks.
_BOTTOM_UP_SUBTREES = 64
_REDUCE_BLOCKS = 64

# Relative margin by which the scatter reach boxes are grown, far above the ~1e-16 relative
# rounding of separations and squared distances, far below anything that costs work.
_REACH_SLACK = 1e-12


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
        if self.n > 0:
            nonfinite, rmin, _ = finite_range(radius)
            if nonfinite > 0 or rmin < 0.0:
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
            self.node_next,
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
            self.node_next,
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
    if x.shape[0] > 0 and finite_range(x.reshape(-1))[0] > 0:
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
    # (in parallel: the serial copies were a tenth of a two-thread build)
    xs = np.empty_like(x)
    perm = np.empty(n, dtype=np.int64)
    for p in prange(n):
        perm[p] = p
        for axis in range(3):
            xs[p, axis] = x[p, axis]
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
    node_next,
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
    roots, above = bottom_up_order(node_count, node_left, node_next)
    for r in prange(roots.shape[0]):
        for node in range(node_next[roots[r]] - 1, roots[r] - 1, -1):
            _merge_radius(node, node_left, node_right, node_hmax, node_reach_lo, node_reach_hi)
    for k in range(above.shape[0] - 1, -1, -1):
        _merge_radius(above[k], node_left, node_right, node_hmax, node_reach_lo, node_reach_hi)


@njit(cache=True)
def _merge_radius(node, node_left, node_right, node_hmax, node_reach_lo, node_reach_hi):
    """An internal node's radius and reach box from its children's (nothing for a leaf)."""
    left = node_left[node]
    if left >= 0:
        right = node_right[node]
        node_hmax[node] = max(node_hmax[left], node_hmax[right])
        for axis in range(3):
            node_reach_lo[node, axis] = min(node_reach_lo[left, axis], node_reach_lo[right, axis])
            node_reach_hi[node, axis] = max(node_reach_hi[left, axis], node_reach_hi[right, axis])


@njit(cache=True)
def bottom_up_order(node_count, node_left, node_next):
    """The nodes split for a parallel bottom-up pass: ``roots``, the subtrees of at most
    1/_BOTTOM_UP_SUBTREES of the particles (or leaves) that cover the tree, in preorder, and
    ``above``, the nodes above them, in preorder. Each subtree ``roots[r]`` is the index range
    ``roots[r]..node_next[roots[r]] - 1`` (preorder), so a pass from its last node down to its
    root is bottom-up within it, and the subtrees are disjoint; ``above`` in reverse is
    bottom-up for the rest (children have larger indices than their parents)."""
    nnodes = node_count.shape[0]
    if nnodes == 0:
        return np.zeros(0, dtype=np.int64), np.zeros(0, dtype=np.int64)
    limit = max(1, node_count[0] // _BOTTOM_UP_SUBTREES)
    roots = np.empty(nnodes, dtype=np.int64)
    above = np.empty(nnodes, dtype=np.int64)
    nroots = 0
    nabove = 0
    node = 0
    while node < nnodes:
        if node_left[node] < 0 or node_count[node] <= limit:
            roots[nroots] = node
            nroots += 1
            node = node_next[node]
        else:
            above[nabove] = node
            nabove += 1
            node += 1
    return roots[:nroots].copy(), above[:nabove].copy()


@njit(parallel=True, cache=True)
def finite_range(values):
    """Number of non-finite entries of a 1-D array, and the minimum and maximum of the finite
    ones (inf and -inf if none), in parallel over blocks: the checks of every search and
    build, which numpy makes in serial passes."""
    n = values.shape[0]
    nonfinite = np.zeros(_REDUCE_BLOCKS, dtype=np.int64)
    lo = np.full(_REDUCE_BLOCKS, np.inf)
    hi = np.full(_REDUCE_BLOCKS, -np.inf)
    for b in prange(_REDUCE_BLOCKS):
        bad = 0
        block_lo = np.inf
        block_hi = -np.inf
        for i in range(b * n // _REDUCE_BLOCKS, (b + 1) * n // _REDUCE_BLOCKS):
            v = values[i]
            if np.isfinite(v):
                block_lo = min(block_lo, v)
                block_hi = max(block_hi, v)
            else:
                bad += 1
        nonfinite[b] = bad
        lo[b] = block_lo
        hi[b] = block_hi
    return nonfinite.sum(), lo.min(), hi.max()


@njit(parallel=True, cache=True)
def _refit_boxes(
    x,
    perm,
    leaves,
    node_start,
    node_count,
    node_left,
    node_right,
    node_next,
    xt,
    node_lo,
    node_hi,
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
    roots, above = bottom_up_order(node_count, node_left, node_next)
    for r in prange(roots.shape[0]):
        for node in range(node_next[roots[r]] - 1, roots[r] - 1, -1):
            _merge_box(node, node_left, node_right, node_lo, node_hi)
    for k in range(above.shape[0] - 1, -1, -1):
        _merge_box(above[k], node_left, node_right, node_lo, node_hi)


@njit(cache=True)
def _merge_box(node, node_left, node_right, node_lo, node_hi):
    """An internal node's box from its children's (nothing for a leaf)."""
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
    nmoved = 0
    for p in prange(n):
        a = perm[p]
        rs2[p] = radius[a] * radius[a]
        nmoved += np.int64(x[a, 0] != xt[0, p] or x[a, 1] != xt[1, p] or x[a, 2] != xt[2, p])
    return rs2, nmoved
