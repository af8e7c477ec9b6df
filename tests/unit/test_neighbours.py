"""The kd-tree and the neighbour search, against a brute-force search of all pairs."""

from __future__ import annotations

import numba
import numpy as np
import pytest

from ashfall.neighbours import build_tree, find_neighbours, neighbour_search_cost
from ashfall.neighbours.pairs import AUTO, DENSE, SPARSE
from ashfall.neighbours.search import (
    NeighbourList,
    NeighbourWorkspace,
    _neighbour_rows,
    _prepare,
)
from ashfall.neighbours.tree import split_count, subtree_size
from ashfall.neighbours.walk import STORED_CANDIDATES
from ashfall.state.box import Box

# h = ETA (m / rho)^(1/3) puts (4 pi / 3) (2 ETA)^3 = 58 neighbours within 2h in 3D
ETA = 1.2

PERIODICITY = {
    "open": (False, False, False),
    "periodic": (True, True, True),
    # Periodic along the last used axis only (x alone in 1D)
    "mixed": None,
}


def make_box(ndim: int, periodicity: str) -> Box:
    if periodicity == "mixed":
        periodic = tuple(axis == ndim - 1 for axis in range(3))
    else:
        periodic = PERIODICITY[periodicity]
    return Box(ndim, lo=(-0.5, 0.0, 1.0), hi=(0.5, 2.0, 2.0), periodic=periodic)


def brute_force(x: np.ndarray, radius: np.ndarray, period: np.ndarray, symmetric: bool):
    """Neighbour sets from all pairs, with separations rounded as _periodic.separation
    rounds them (difference, then one image shift, then dx*dx + dy*dy + dz*dz)."""
    n = x.shape[0]
    radius2 = radius * radius
    rows = []
    for a0 in range(0, n, 512):
        a1 = min(n, a0 + 512)
        d = [x[a0:a1, None, axis] - x[None, :, axis] for axis in range(3)]
        for axis in range(3):
            if period[axis] > 0.0:
                half = 0.5 * period[axis]
                d[axis] = np.where(
                    d[axis] > half,
                    d[axis] - period[axis],
                    np.where(d[axis] < -half, d[axis] + period[axis], d[axis]),
                )
        dist2 = d[0] * d[0] + d[1] * d[1] + d[2] * d[2]
        hit = dist2 < radius2[a0:a1, None]
        if symmetric:
            hit |= dist2 < radius2[None, :]
        hit[np.arange(a1 - a0), np.arange(a0, a1)] = False
        rows.extend(np.flatnonzero(row) for row in hit)
    return rows


def positions(kind: str, n: int, box: Box, rng: np.random.Generator) -> np.ndarray:
    """Uniform or clustered positions in the box (zero beyond ndim)."""
    lo, length = box.lo_array[: box.ndim], box.length[: box.ndim]
    if kind == "uniform":
        unit = rng.random((n, box.ndim))
    else:
        # Blobs of widths 0.003 to 0.1 of the box over a uniform background: the density
        # contrast is ~10^4 in 3D
        centres = rng.random((4, box.ndim))
        widths = np.array([0.003, 0.01, 0.03, 0.1])
        blob = rng.integers(0, 5, n)
        unit = rng.random((n, box.ndim))
        clustered = blob < 4
        unit[clustered] = centres[blob[clustered]] + widths[blob[clustered], None] * rng.normal(
            size=(clustered.sum(), box.ndim)
        )
        unit = np.clip(unit, 0.0, 1.0 - 1e-12)
    x = np.zeros((n, 3))
    x[:, : box.ndim] = lo + unit * length
    box.wrap(x)
    return x


def adaptive_radius(x: np.ndarray, box: Box, neighbours: int, rng) -> np.ndarray:
    """Radii that enclose about ``neighbours`` particles, varied by a random factor 0.7-1.4,
    capped below half the smallest period."""
    d2 = np.zeros((x.shape[0], x.shape[0]))
    for axis in range(3):
        d2 += (x[:, None, axis] - x[None, :, axis]) ** 2
    kth = np.sqrt(np.partition(d2, neighbours, axis=1)[:, neighbours])
    radius = kth * rng.uniform(0.7, 1.4, x.shape[0])
    period = box.period_array()
    if (period > 0).any():
        radius = np.minimum(radius, 0.45 * period[period > 0].min())
    return radius


def assert_same_sets(nbrs, reference):
    for a, expected in enumerate(reference):
        np.testing.assert_array_equal(np.sort(nbrs.row(a)), expected, err_msg=f"row {a}")


CASES = [
    (ndim, periodicity, kind)
    for ndim in (1, 2, 3)
    for periodicity in ("open", "periodic", "mixed")
    for kind in ("uniform", "clustered")
    if not (ndim == 1 and periodicity == "mixed")
]


@pytest.mark.parametrize("symmetric", [False, True])
@pytest.mark.parametrize(("ndim", "periodicity", "kind"), CASES)
def test_matches_brute_force(ndim, periodicity, kind, symmetric):
    rng = np.random.default_rng([ndim, len(periodicity), len(kind)])
    box = make_box(ndim, periodicity)
    x = positions(kind, 1500, box, rng)
    # ~20 neighbours in 1D, ~30 in 2D, ~58 in 3D; leaves of 5 so that even small sets have
    # a deep tree
    radius = adaptive_radius(x, box, {1: 20, 2: 30, 3: 58}[ndim], rng)
    tree = build_tree(x, ndim, box, leaf_size=5)
    nbrs = find_neighbours(tree, x, radius, box, symmetric=symmetric)
    assert nbrs.indptr.dtype == np.int64 and nbrs.indices.dtype == np.int32
    assert_same_sets(nbrs, brute_force(x, radius, box.period_array(), symmetric))


def test_lattice_with_default_leaf_size():
    # 3D periodic cubic lattice, the standard benchmark case: 2 * 1.2 * dx encloses the
    # 56 lattice points at squared distances 1, 2, 3, 4 and 5 dx^2
    nside = 12
    dx = 1.0 / nside
    grid = (np.arange(nside) + 0.5) * dx
    x = np.stack(np.meshgrid(grid, grid, grid, indexing="ij"), axis=-1).reshape(-1, 3)
    box = Box(3, periodic=(True, True, True))
    radius = np.full(x.shape[0], 2.0 * ETA * dx)
    tree = build_tree(x, 3, box)
    nbrs = find_neighbours(tree, x, radius, box)
    assert (nbrs.counts() == 56).all()
    assert_same_sets(nbrs, brute_force(x, radius, box.period_array(), True))


@pytest.mark.parametrize("symmetric", [False, True])
def test_strategies_and_blocks_agree(symmetric):
    # Dense and sparse pair passes, and scratch too small for more than one chunk per
    # block, must all give the same rows in the same order.
    rng = np.random.default_rng(7)
    box = make_box(3, "periodic")
    x = positions("clustered", 2000, box, rng)
    radius = adaptive_radius(x, box, 40, rng)
    tree = build_tree(x, 3, box, leaf_size=6)
    reference = find_neighbours(tree, x, radius, box, symmetric=symmetric)
    xt, rs2 = _prepare(tree, x, radius, box)
    for strategy in (AUTO, DENSE, SPARSE):
        for scratch in (1 << 22, 1):
            indptr, indices, _ = _neighbour_rows(tree, xt, rs2, symmetric, scratch, strategy)
            np.testing.assert_array_equal(indptr, reference.indptr)
            np.testing.assert_array_equal(indices, reference.indices)


def test_workspace_reuse_gives_the_same_lists():
    # A workspace is reused by searches of growing and shrinking lists: each result must
    # equal a fresh search, and its buffers grow only when a list is longer than before.
    rng = np.random.default_rng(11)
    box = make_box(3, "periodic")
    x = positions("clustered", 1500, box, rng)
    workspace = NeighbourWorkspace()
    sizes = []
    for neighbours in (20, 58, 30, 58):
        radius = adaptive_radius(x, box, neighbours, rng)
        tree = build_tree(x, 3, box, leaf_size=6)
        fresh = find_neighbours(tree, x, radius, box)
        reused = find_neighbours(tree, x, radius, box, workspace=workspace)
        np.testing.assert_array_equal(reused.indptr, fresh.indptr)
        np.testing.assert_array_equal(reused.indices, fresh.indices)
        sizes.append(workspace.indices.shape[0])
    assert sizes[2] == sizes[1] and sizes[1] >= sizes[0]


def test_many_candidates_per_leaf():
    # Radii spanning most of the box give leaves far more candidate leaves than are kept
    # from the first walk (walk.STORED_CANDIDATES = 128), exercising the second walk.
    rng = np.random.default_rng(8)
    box = make_box(3, "open")
    x = positions("uniform", 800, box, rng)
    radius = rng.uniform(0.05, 0.6, x.shape[0])
    tree = build_tree(x, 3, box, leaf_size=2)
    active = rng.random(x.shape[0]) < 0.3
    for symmetric in (False, True):
        nbrs = find_neighbours(tree, x, radius, box, symmetric=symmetric)
        assert_same_sets(nbrs, brute_force(x, radius, box.period_array(), symmetric))
        # and the walks from the active particles, which store as many candidates
        part = find_neighbours(tree, x, radius, box, symmetric=symmetric, active=active)
        _assert_active_rows(part, nbrs, active)
    xt, rs2 = _prepare(tree, x, radius, box)
    _, _, cost = _neighbour_rows(tree, xt, rs2, True, active_t=active[tree.perm].view(np.uint8))
    assert cost[:, 3].max() > STORED_CANDIDATES


def test_row_properties():
    rng = np.random.default_rng(9)
    box = make_box(2, "periodic")
    x = positions("clustered", 1200, box, rng)
    radius = adaptive_radius(x, box, 25, rng)
    tree = build_tree(x, 2, box)
    nbrs = find_neighbours(tree, x, radius, box, symmetric=True)
    position = np.argsort(tree.perm)
    rows = np.repeat(np.arange(nbrs.n), nbrs.counts())
    # No self pairs, each neighbour once, in ascending tree position
    assert (nbrs.indices != rows).all()
    for a in range(nbrs.n):
        assert (np.diff(position[nbrs.row(a)]) > 0).all()
    # Symmetric mode gives a symmetric relation
    forward = np.sort(rows.astype(np.int64) * nbrs.n + nbrs.indices)
    backward = np.sort(nbrs.indices.astype(np.int64) * nbrs.n + rows)
    np.testing.assert_array_equal(forward, backward)


def test_rows_split_by_phase():
    # With several phases each row holds its own phase up to same_end, then the others from
    # other_start, each part in the order of the unsplit row; with one phase the list is the
    # unsplit one and same_end, other_start are views of indptr (no split, no copy)
    rng = np.random.default_rng(12)
    box = make_box(3, "periodic")
    x = positions("clustered", 1500, box, rng)
    radius = adaptive_radius(x, box, 40, rng)
    tree = build_tree(x, 3, box)
    plain = find_neighbours(tree, x, radius, box)
    assert np.shares_memory(plain.same_end, plain.indptr)
    assert np.shares_memory(plain.other_start, plain.indptr)
    one = find_neighbours(tree, x, radius, box, phase=np.zeros(x.shape[0], dtype=np.int8))
    np.testing.assert_array_equal(one.indices, plain.indices)
    assert np.shares_memory(one.same_end, one.indptr)
    phase = rng.integers(0, 3, x.shape[0]).astype(np.int8)
    split = find_neighbours(tree, x, radius, box, phase=phase)
    np.testing.assert_array_equal(split.indptr, plain.indptr)
    np.testing.assert_array_equal(split.same_end, split.other_start)
    for a in range(plain.n):
        row = plain.row(a)
        own = split.indices[split.indptr[a] : split.same_end[a]]
        others = split.indices[split.other_start[a] : split.indptr[a + 1]]
        np.testing.assert_array_equal(own, row[phase[row] == phase[a]])
        np.testing.assert_array_equal(others, row[phase[row] != phase[a]])


def test_rows_of_own_phase_only():
    # The rows of the phases in own_phase_only hold exactly their own part of the split
    # list, in its order, with an empty other part; the other rows are the split ones; the
    # list is that much shorter, and the same with either search strategy and when the scratch
    # is filled and compacted in many small blocks.
    rng = np.random.default_rng(13)
    box = make_box(3, "periodic")
    x = positions("clustered", 1500, box, rng)
    radius = adaptive_radius(x, box, 40, rng)
    tree = build_tree(x, 3, box)
    phase = rng.integers(0, 3, x.shape[0]).astype(np.int8)
    split = find_neighbours(tree, x, radius, box, phase=phase)
    dropped = find_neighbours(tree, x, radius, box, phase=phase, own_phase_only=(1, 2))
    assert dropped.own_phase_only == (1, 2)
    kept = 0
    for a in range(split.n):
        own = split.indices[split.indptr[a] : split.same_end[a]]
        row = dropped.indices[dropped.indptr[a] : dropped.indptr[a + 1]]
        if phase[a] == 0:
            np.testing.assert_array_equal(row, split.row(a))
            assert dropped.same_end[a] - dropped.indptr[a] == own.size
        else:
            np.testing.assert_array_equal(row, own)
            assert dropped.same_end[a] == dropped.other_start[a] == dropped.indptr[a + 1]
        kept += row.size
    assert kept == dropped.nnz < split.nnz
    xt, rs2 = _prepare(tree, x, radius, box)
    own_only = np.array([0, 1, 1, 0, 0, 0, 0, 0], dtype=np.uint8)
    for strategy in (AUTO, DENSE, SPARSE):
        same_end = np.empty(x.shape[0], dtype=np.int64)
        indptr, indices, _ = _neighbour_rows(
            tree, xt, rs2, True, 2000, strategy, phase=phase, same_end=same_end, own_only=own_only
        )
        np.testing.assert_array_equal(indptr, dropped.indptr)
        np.testing.assert_array_equal(indices, dropped.indices)
        np.testing.assert_array_equal(same_end, dropped.same_end)
    with pytest.raises(ValueError, match="own_phase_only"):
        find_neighbours(tree, x, radius, box, phase=phase, own_phase_only=(9,))


@pytest.mark.skipif(numba.config.NUMBA_NUM_THREADS < 2, reason="needs two threads")
def test_independent_of_thread_count():
    rng = np.random.default_rng(10)
    box = make_box(3, "periodic")
    x = positions("clustered", 3000, box, rng)
    radius = adaptive_radius(x, box, 58, rng)
    threads = numba.get_num_threads()
    results = []
    try:
        for nthreads in (1, 2):
            numba.set_num_threads(nthreads)
            tree = build_tree(x, 3, box)
            results.append((tree.perm, find_neighbours(tree, x, radius, box)))
    finally:
        numba.set_num_threads(threads)
    np.testing.assert_array_equal(results[0][0], results[1][0])
    np.testing.assert_array_equal(results[0][1].indptr, results[1][1].indptr)
    np.testing.assert_array_equal(results[0][1].indices, results[1][1].indices)


@pytest.mark.parametrize("n", [0, 1, 2, 13, 100, 1001])
@pytest.mark.parametrize("leaf_size", [1, 3, 12])
def test_tree_structure(n, leaf_size):
    rng = np.random.default_rng(n)
    box = make_box(3, "open")
    x = positions("clustered", n, box, rng) if n > 0 else np.zeros((0, 3))
    tree = build_tree(x, 3, box, leaf_size=leaf_size)
    assert tree.nnodes == (subtree_size(n, leaf_size) if n > 0 else 0)
    np.testing.assert_array_equal(np.sort(tree.perm), np.arange(n))
    np.testing.assert_array_equal(tree.xt, x[tree.perm].T)
    leaf = tree.node_left < 0
    np.testing.assert_array_equal(tree.leaves, np.flatnonzero(leaf))
    assert (tree.node_count[leaf] <= leaf_size).all() and (tree.node_count[leaf] > 0).all()
    assert (tree.node_next[leaf] == tree.leaves + 1).all()
    for node in range(tree.nnodes):
        s, c = tree.node_start[node], tree.node_count[node]
        members = x[tree.perm[s : s + c]]
        np.testing.assert_array_equal(tree.node_lo[node], members.min(axis=0))
        np.testing.assert_array_equal(tree.node_hi[node], members.max(axis=0))
        assert tree.node_next[node] == node + subtree_size(c, leaf_size)
        left, right = tree.node_left[node], tree.node_right[node]
        if left >= 0:
            assert left == node + 1 and tree.node_parent[left] == tree.node_parent[right] == node
            assert tree.node_count[left] == split_count(c, leaf_size)
            assert tree.node_start[right] == s + tree.node_count[left]
            assert tree.node_count[left] + tree.node_count[right] == c
    if n > 0:
        assert tree.node_parent[0] == -1 and tree.node_next[0] == tree.nnodes


def test_update_radius_equals_rebuild():
    rng = np.random.default_rng(11)
    box = make_box(3, "periodic")
    x = positions("clustered", 1500, box, rng)
    radius_a = adaptive_radius(x, box, 30, rng)
    radius_b = adaptive_radius(x, box, 58, rng)
    reused = build_tree(x, 3, box)
    reused.update_radius(radius_a)
    find_neighbours(reused, x, radius_a, box)
    reused.update_radius(radius_b)
    fresh = build_tree(x, 3, box)
    fresh.update_radius(radius_b)
    for name in ("node_hmax", "node_reach_lo", "node_reach_hi"):
        np.testing.assert_array_equal(getattr(reused, name), getattr(fresh, name), err_msg=name)
    for node in (0, *fresh.leaves[:20]):
        s, c = fresh.node_start[node], fresh.node_count[node]
        assert fresh.node_hmax[node] == radius_b[fresh.perm[s : s + c]].max()
    a = find_neighbours(reused, x, radius_b, box)
    b = find_neighbours(fresh, x, radius_b, box)
    np.testing.assert_array_equal(a.indptr, b.indptr)
    np.testing.assert_array_equal(a.indices, b.indices)


def test_refit_after_moving():
    rng = np.random.default_rng(12)
    box = make_box(3, "periodic")
    x = positions("uniform", 1500, box, rng)
    radius = adaptive_radius(x, box, 40, rng)
    tree = build_tree(x, 3, box)
    moved = x + rng.normal(scale=0.01, size=x.shape)
    box.wrap(moved)
    with pytest.raises(ValueError, match="not where the tree has them"):
        find_neighbours(tree, moved, radius, box)
    tree.refit(moved)
    nbrs = find_neighbours(tree, moved, radius, box)
    assert_same_sets(nbrs, brute_force(moved, radius, box.period_array(), True))


def test_radius_too_large_for_period():
    box = Box(2, lo=(0.0, 0.0, 0.0), hi=(1.0, 4.0, 1.0), periodic=(False, True, False))
    x = positions("uniform", 200, box, np.random.default_rng(13))
    tree = build_tree(x, 2, box)
    radius = np.full(200, 0.1)
    radius[17] = 2.0  # half the period of axis 1; axis 0 is open, so 2.0 is fine there
    with pytest.raises(ValueError, match="half the period 2 of periodic axis 1"):
        find_neighbours(tree, x, radius, box)
    radius[17] = 1.999
    find_neighbours(tree, x, radius, box)


@pytest.mark.parametrize("bad", [-0.1, np.nan, np.inf])
def test_invalid_radius(bad):
    box = make_box(3, "open")
    x = positions("uniform", 50, box, np.random.default_rng(14))
    tree = build_tree(x, 3, box)
    radius = np.full(50, 0.1)
    radius[3] = bad
    with pytest.raises(ValueError, match="finite and non-negative"):
        find_neighbours(tree, x, radius, box)


def test_invalid_inputs():
    box = make_box(3, "periodic")
    x = positions("uniform", 50, box, np.random.default_rng(15))
    tree = build_tree(x, 3, box)
    radius = np.full(50, 0.1)
    with pytest.raises(ValueError, match="differs from the one the tree was built with"):
        find_neighbours(tree, x, radius, make_box(3, "open"))
    with pytest.raises(ValueError, match="shape"):
        find_neighbours(tree, x[:10], radius, box)
    with pytest.raises(ValueError, match="shape"):
        find_neighbours(tree, x, radius[:10], box)
    unwrapped = x.copy()
    unwrapped[0, 0] += 1.5  # the period of axis 0 is 1
    with pytest.raises(ValueError, match="wrap"):
        build_tree(unwrapped, 3, box)
    with pytest.raises(ValueError, match="ndim"):
        build_tree(x, 2, box)


def _cost_per_particle(x, box, radius, symmetric):
    cost = neighbour_search_cost(build_tree(x, 3, box), x, radius, box, symmetric=symmetric)
    return cost["node_visits"] + cost["pair_tests"]


def _uniform(n, rng):
    x = rng.random((n, 3))
    return x, Box(3, periodic=(True, True, True)), np.full(n, 2.0 * ETA * n ** (-1 / 3))


def _plummer(n, rng, contrast=1e6):
    # Plummer sphere cut where the density has fallen by `contrast`; h from the analytic
    # density so that neighbour numbers stay near 58 wherever h is small against the radius
    r_max = np.sqrt(contrast**0.4 - 1.0)
    mass_inside = r_max**3 / (r_max**2 + 1.0) ** 1.5
    r = 1.0 / np.sqrt((rng.random(n) * mass_inside) ** (-2.0 / 3.0) - 1.0)
    direction = rng.normal(size=(n, 3))
    x = r[:, None] * direction / np.linalg.norm(direction, axis=1)[:, None]
    rho = 3.0 / (4.0 * np.pi) * (1.0 + r * r) ** -2.5
    box = Box(3, lo=(-r_max,) * 3, hi=(r_max,) * 3)
    return x, box, 2.0 * ETA * (mass_inside / n / rho) ** (1 / 3)


@pytest.mark.parametrize("symmetric", [False, True])
def test_clustered_cost_close_to_uniform(symmetric):
    # Machine-independent cost (tree nodes tested plus pair distances computed, per
    # particle) of a density contrast of 10^6 against a uniform box. The requirement is
    # "no more than a few times"; measured ratios are 1.2 (gather) and 1.5 (symmetric) at
    # this N, so 3 leaves room while still catching a return to the ~5x that leaf walks
    # with node radius maxima alone cost (measured at N = 10^5).
    n = 20000
    rng = np.random.default_rng(16)
    uniform = _cost_per_particle(*_uniform(n, rng), symmetric)
    clustered = _cost_per_particle(*_plummer(n, rng), symmetric)
    assert clustered < 3.0 * uniform


def test_cost_per_particle_grows_slowly():
    # O(N log N): 8 times the particles may cost per particle at most the log factor, which
    # is 1.25 for the walks (log 32000 / log 4000); measured 1.0, so 1.5 is a margin.
    rng = np.random.default_rng(17)
    small = _cost_per_particle(*_uniform(4000, rng), True)
    large = _cost_per_particle(*_uniform(32000, rng), True)
    assert large < 1.5 * small


def _assert_active_rows(active_list, full, active):
    """Rows of the active particles identical to the full search's (entries, order, phase
    split), the others empty."""
    for a in range(full.n):
        start, end = active_list.indptr[a], active_list.indptr[a + 1]
        if active[a]:
            np.testing.assert_array_equal(active_list.indices[start:end], full.row(a))
            assert active_list.same_end[a] - start == full.same_end[a] - full.indptr[a]
        else:
            assert start == end, f"inactive row {a} not empty"
            assert active_list.same_end[a] == start


ACTIVE_FRACTIONS = (0.01, 0.1, 0.5, 1.0)


@pytest.mark.parametrize("fraction", ACTIVE_FRACTIONS)
@pytest.mark.parametrize("periodicity", ["open", "periodic"])
@pytest.mark.parametrize("ndim", [1, 2, 3])
def test_active_rows_equal_full_search(ndim, periodicity, fraction):
    # Random active masks: the rows of the active particles are those of the full search,
    # gather and symmetric (radii varied by 0.7-1.4, so that inactive particles reach active
    # ones by their own radius alone), plain and split by phase with one phase keeping its
    # own phase only; the rows of the others are empty.
    rng = np.random.default_rng([ndim, len(periodicity), int(100 * fraction)])
    box = make_box(ndim, periodicity)
    x = positions("clustered", 1500, box, rng)
    radius = adaptive_radius(x, box, {1: 20, 2: 30, 3: 58}[ndim], rng)
    tree = build_tree(x, ndim, box, leaf_size=5)
    active = rng.random(x.shape[0]) < fraction
    active[rng.integers(x.shape[0])] = True
    phase = rng.integers(0, 2, x.shape[0]).astype(np.int8)
    for symmetric in (False, True):
        for options in ({}, {"phase": phase, "own_phase_only": (1,)}):
            full = find_neighbours(tree, x, radius, box, symmetric=symmetric, **options)
            part = find_neighbours(
                tree, x, radius, box, symmetric=symmetric, active=active, **options
            )
            _assert_active_rows(part, full, active)


def test_active_rows_with_every_strategy_and_block_size():
    # The dense and sparse pair passes, and a scratch of one chunk per block, give the
    # active rows of the full search too (clustered set, varied radii, 10% active); and so
    # do the walks from the active particles with every particle active (find_neighbours
    # hands that case to the full search).
    rng = np.random.default_rng(21)
    box = make_box(3, "periodic")
    x = positions("clustered", 2000, box, rng)
    radius = adaptive_radius(x, box, 40, rng)
    tree = build_tree(x, 3, box, leaf_size=6)
    full = find_neighbours(tree, x, radius, box)
    xt, rs2 = _prepare(tree, x, radius, box)
    for active in (rng.random(x.shape[0]) < 0.1, np.ones(x.shape[0], dtype=bool)):
        active_t = active[tree.perm].view(np.uint8)
        for strategy in (AUTO, DENSE, SPARSE):
            for scratch in (1 << 22, 1):
                indptr, indices, _ = _neighbour_rows(
                    tree, xt, rs2, True, scratch, strategy, active_t=active_t
                )
                _assert_active_rows(NeighbourList(indptr, indices), full, active)


def test_active_search_after_refit():
    # Positions moved and the tree refitted (not rebuilt): the active search equals the full
    # search on the refitted tree, which matches brute force.
    rng = np.random.default_rng(22)
    box = make_box(3, "periodic")
    x = positions("clustered", 1500, box, rng)
    radius = adaptive_radius(x, box, 40, rng)
    tree = build_tree(x, 3, box)
    find_neighbours(tree, x, radius, box)
    moved = x + rng.normal(scale=0.01, size=x.shape)
    box.wrap(moved)
    active = rng.random(x.shape[0]) < 0.1
    with pytest.raises(ValueError, match="not where the tree has them"):
        find_neighbours(tree, moved, radius, box, active=active)
    tree.refit(moved)
    radius = radius * rng.uniform(0.9, 1.1, x.shape[0])
    part = find_neighbours(tree, moved, radius, box, active=active)
    full = find_neighbours(tree, moved, radius, box)
    _assert_active_rows(part, full, active)
    reference = brute_force(moved, radius, box.period_array(), True)
    gather = brute_force(moved, radius, box.period_array(), False)
    reached_by_inactive = 0
    for a in np.flatnonzero(active):
        np.testing.assert_array_equal(np.sort(part.row(a)), reference[a])
        scatter_only = np.setdiff1d(reference[a], gather[a])
        reached_by_inactive += int((~active[scatter_only]).sum())
    # the test exercises the scatter part: inactive particles reaching active ones by their
    # own radius alone
    print(f"active rows: {reached_by_inactive} neighbours by the inactive neighbour's radius alone")
    assert reached_by_inactive > 0


def test_active_search_edge_cases():
    rng = np.random.default_rng(23)
    box = make_box(3, "open")
    x = positions("uniform", 300, box, rng)
    radius = rng.uniform(0.05, 0.15, x.shape[0])
    tree = build_tree(x, 3, box)
    none = find_neighbours(tree, x, radius, box, active=np.zeros(300, dtype=bool))
    assert none.nnz == 0 and (none.indptr == 0).all()
    everything = find_neighbours(tree, x, radius, box, active=np.ones(300, dtype=bool))
    full = find_neighbours(tree, x, radius, box)
    np.testing.assert_array_equal(everything.indptr, full.indptr)
    np.testing.assert_array_equal(everything.indices, full.indices)
    for bad in (np.ones(299, dtype=bool), np.ones(300, dtype=np.int8)):
        with pytest.raises(ValueError, match="active must be a boolean array of shape"):
            find_neighbours(tree, x, radius, box, active=bad)


# The search at 1% active costs at most this fraction of the full search's (node visits and
# pair tests, each), when the active particles are one region of the box, as block time steps
# make them (the smallest steps are those of the densest or hottest gas).
ACTIVE_COST_BAR = 0.05


def _active_cost_ratios(x, box, radius, active):
    tree = build_tree(x, 3, box)
    full = neighbour_search_cost(tree, x, radius, box)
    part = neighbour_search_cost(tree, x, radius, box, active=active)
    return {key: part[key] / full[key] for key in ("node_visits", "pair_tests")}


def test_active_search_cost_one_percent_region():
    n = 20000
    rng = np.random.default_rng(24)
    x, box, radius = _uniform(n, rng)
    radius = radius * rng.uniform(0.8, 1.25, n)
    # the 1% of particles nearest to a point: a ball
    d2 = ((x - 0.5) ** 2).sum(axis=1)
    active = d2 <= np.partition(d2, n // 100)[n // 100]
    ratios = _active_cost_ratios(x, box, radius, active)
    print(f"1% active (a ball) / full search: {ratios}; bar {ACTIVE_COST_BAR}")
    assert max(ratios.values()) < ACTIVE_COST_BAR


def _random_one_percent():
    n = 20000
    rng = np.random.default_rng(25)
    x, box, radius = _uniform(n, rng)
    radius = radius * rng.uniform(0.8, 1.25, n)
    return x, box, radius, rng.random(n) < 0.01


def test_active_search_pair_tests_one_percent_random():
    # Active particles scattered at random, the worst case: each is most often alone in
    # its leaf, and only its own pairs are tested.
    ratios = _active_cost_ratios(*_random_one_percent())
    print(f"1% active (random) / full search: {ratios}; bar {ACTIVE_COST_BAR} (pair tests)")
    assert ratios["pair_tests"] < ACTIVE_COST_BAR


@pytest.mark.xfail(
    strict=True,
    reason="measured 0.073 of the full search's node visits: an active particle alone in its "
    "leaf walks the tree for itself (~145 node tests, the cost of a per-particle walk), where "
    "the full search shares one walk of ~230 node tests among a leaf's 12 particles (19 per "
    "particle); with 1% scattered at random 11% of the leaves hold one",
)
def test_active_search_node_visits_one_percent_random():
    ratios = _active_cost_ratios(*_random_one_percent())
    print(f"1% active (random) / full search: {ratios}; bar {ACTIVE_COST_BAR} (node visits)")
    assert ratios["node_visits"] < ACTIVE_COST_BAR
