"""Timings of the kd-tree build and the neighbour search; prints JSON.

Distributions (3D, ~58 neighbours per particle):

- ``lattice``: periodic cubic lattice, search radius 2 * 1.2 * dx;
- ``random``: uniform random positions in a periodic box, h = 1.2 (m / rho)^(1/3);
- ``plummer``: a Plummer sphere truncated where the density has fallen by 10^6, open box,
  h = 1.2 (m / rho)^(1/3) from the analytic density, search radius 2h.

Times are wall-clock minima over repeats, after a warm-up call (compilation or cache
loading is reported separately, measured in fresh processes). Usage::

    python benchmarks/bench_neighbours.py [--sizes 1e5 1e6] [--threads 1 2] [--repeats 5]

``--active`` times instead the search of the rows of a fraction of the particles (the active
particles of block time steps) on the lattice after the tree is refitted to moved positions:
the refit, the full search and the active search at 0% (the floor of its O(n) passes), 1%,
10% and 100%, the active particles chosen at random (the worst case: most are alone in their
leaf) and as one ball (a region, as block steps make them); medians over repeats::

    python benchmarks/bench_neighbours.py --active --sizes 1e6 --threads 1 --repeats 3
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import subprocess
import sys
import tempfile
import time

import numba
import numpy as np

from ashfall.neighbours import build_tree, find_neighbours, neighbour_search_cost
from ashfall.neighbours.search import NeighbourWorkspace
from ashfall.state.box import Box

# h = ETA (m / rho)^(1/3) puts (4 pi / 3) (2 ETA)^3 = 57.9 neighbours within 2h in 3D
ETA = 1.2


def lattice(n: int, rng: np.random.Generator):
    """Periodic cubic lattice of about n points in the unit cube."""
    nside = round(n ** (1 / 3))
    dx = 1.0 / nside
    g = (np.arange(nside) + 0.5) * dx
    x = np.stack(np.meshgrid(g, g, g, indexing="ij"), axis=-1).reshape(-1, 3)
    # Shuffled, as particles generally are not stored in spatial order
    x = x[rng.permutation(x.shape[0])]
    return x, Box(3, periodic=(True, True, True)), np.full(x.shape[0], 2.0 * ETA * dx)


def random_uniform(n: int, rng: np.random.Generator):
    """n uniform random points in the periodic unit cube."""
    x = rng.random((n, 3))
    return x, Box(3, periodic=(True, True, True)), np.full(n, 2.0 * ETA * n ** (-1 / 3))


def plummer(n: int, rng: np.random.Generator, contrast: float = 1e6):
    """Plummer sphere (scale radius 1, mass 1) cut where rho(r) = rho(0) / contrast."""
    r_max = np.sqrt(contrast**0.4 - 1.0)
    mass_inside = r_max**3 / (r_max**2 + 1.0) ** 1.5
    u = rng.random(n) * mass_inside
    r = 1.0 / np.sqrt(u ** (-2.0 / 3.0) - 1.0)
    direction = rng.normal(size=(n, 3))
    direction /= np.linalg.norm(direction, axis=1)[:, None]
    x = r[:, None] * direction
    rho = 3.0 / (4.0 * np.pi) * (1.0 + r * r) ** -2.5
    h = ETA * (mass_inside / n / rho) ** (1 / 3)
    box = Box(3, lo=(-r_max,) * 3, hi=(r_max,) * 3)
    return x, box, 2.0 * h


DISTRIBUTIONS = {"lattice": lattice, "random": random_uniform, "plummer": plummer}


def time_case(name: str, n: int, threads: int, repeats: int, symmetric: bool) -> dict:
    """Best build and search times for one distribution, size and thread count."""
    numba.set_num_threads(threads)
    x, box, radius = DISTRIBUTIONS[name](n, np.random.default_rng(42))
    tree = build_tree(x, 3, box)
    nbrs = find_neighbours(tree, x, radius, box, symmetric=symmetric)
    build_s = search_s = np.inf
    for _ in range(repeats):
        t0 = time.perf_counter()
        tree = build_tree(x, 3, box)
        t1 = time.perf_counter()
        nbrs = find_neighbours(tree, x, radius, box, symmetric=symmetric)
        t2 = time.perf_counter()
        build_s = min(build_s, t1 - t0)
        search_s = min(search_s, t2 - t1)
    cost = neighbour_search_cost(tree, x, radius, box, symmetric=symmetric)
    return {
        "distribution": name,
        "n": int(x.shape[0]),
        "threads": threads,
        "symmetric": symmetric,
        "build_s": round(build_s, 5),
        "search_s": round(search_s, 5),
        "total_us_per_particle": round(1e6 * (build_s + search_s) / x.shape[0], 3),
        "neighbours_mean": round(nbrs.nnz / x.shape[0], 2),
        "node_visits_per_particle": round(float(cost["node_visits"]), 2),
        "pair_tests_per_particle": round(float(cost["pair_tests"]), 2),
    }


# 0: no active particle, the floor of O(n) passes (radii, masks, the copy to particle order)
ACTIVE_FRACTIONS = (0.0, 0.01, 0.1, 1.0)


def active_case(n: int, threads: int = 1, repeats: int = 3) -> dict:
    """Refit and searches of the active particles only (``find_neighbours(active=...)``)
    on the periodic lattice, positions moved by 1% of the spacing and the tree refitted.

    Each repeat times the refit, the full search and every active search in turn (in
    reverse order every other repeat), with one workspace as a simulation holds, so that a
    changing load on the machine falls on all of them alike; wall and CPU (process) times
    are medians over the repeats.
    """
    numba.set_num_threads(threads)
    rng = np.random.default_rng(42)
    x, box, radius = lattice(n, rng)
    n = x.shape[0]
    tree = build_tree(x, 3, box)
    spacing = 1.0 / round(n ** (1 / 3))
    moved = x + 0.01 * spacing * rng.uniform(-1.0, 1.0, x.shape)
    box.wrap(moved)
    d2 = ((moved - 0.5) ** 2).sum(axis=1)
    variants = {"refit": None, "full": None}
    for fraction in ACTIVE_FRACTIONS:
        k = int(fraction * n)
        variants[f"{fraction:g} random"] = rng.permutation(n) < k
        if 0.0 < fraction < 1.0:
            variants[f"{fraction:g} ball"] = d2 <= np.partition(d2, k - 1)[k - 1]
    workspace = NeighbourWorkspace()

    def run(name):
        if name == "refit":
            tree.refit(moved)
            return None
        return find_neighbours(tree, moved, radius, box, workspace=workspace, active=variants[name])

    for name in variants:  # warm-up (compilation or cache loading)
        run(name)
    wall = {name: [] for name in variants}
    cpu = {name: [] for name in variants}
    order = list(variants)
    for repeat in range(repeats):
        # forwards and backwards in turn: what one run leaves in the caches and the
        # allocator falls on the others alike
        for name in order if repeat % 2 == 0 else order[::-1]:
            t0, c0 = time.perf_counter(), time.process_time()
            run(name)
            wall[name].append(time.perf_counter() - t0)
            cpu[name].append(time.process_time() - c0)
    median = {name: statistics.median(v) for name, v in wall.items()}
    median_cpu = {name: statistics.median(v) for name, v in cpu.items()}
    rows = []
    for name, active in variants.items():
        if active is None:
            continue
        nbrs = run(name)
        cost = neighbour_search_cost(tree, moved, radius, box, active=active)
        rows.append(
            {
                "fraction": float(name.split()[0]),
                "mask": name.split()[1],
                "active": int(active.sum()),
                "walked_leaves": cost["walked_leaves"],
                "search_s": round(median[name], 5),
                "search_cpu_s": round(median_cpu[name], 5),
                "time_over_full": round(median[name] / median["full"], 4),
                "cpu_over_full": round(median_cpu[name] / median_cpu["full"], 4),
                "neighbours_of_active": round(nbrs.nnz / max(1, active.sum()), 2),
            }
        )
        print(json.dumps(rows[-1]), file=sys.stderr)
    full = run("full")
    return {
        "distribution": "lattice",
        "n": n,
        "threads": threads,
        "repeats": repeats,
        "refit_s": round(median["refit"], 5),
        "refit_cpu_s": round(median_cpu["refit"], 5),
        "full_search_s": round(median["full"], 5),
        "full_search_cpu_s": round(median_cpu["full"], 5),
        "neighbours_mean": round(full.nnz / n, 2),
        "active": rows,
        "load_average": os.getloadavg(),
    }


_FIRST_CALL = """
import time
t0 = time.perf_counter()
import numpy as np
from ashfall.neighbours import build_tree, find_neighbours
from ashfall.state.box import Box
t1 = time.perf_counter()
x = np.random.default_rng(0).random((2000, 3))
box = Box(3, periodic=(True, True, True))
tree = build_tree(x, 3, box)
find_neighbours(tree, x, np.full(2000, 0.1), box, symmetric=True)
find_neighbours(tree, x, np.full(2000, 0.1), box, symmetric=False)
print(t1 - t0, time.perf_counter() - t1)
"""


def first_call_times() -> dict:
    """Import and first-call times in fresh processes: compiling (empty cache) and loading
    numba's disk cache."""
    result = {}
    with tempfile.TemporaryDirectory() as cache_dir:
        env = dict(os.environ, NUMBA_CACHE_DIR=cache_dir)
        for label in ("cold_compile", "cached"):
            out = subprocess.run(
                [sys.executable, "-c", _FIRST_CALL], env=env, capture_output=True, text=True
            )
            if out.returncode != 0:
                raise RuntimeError(out.stderr)
            import_s, first_s = (float(v) for v in out.stdout.split())
            result[label] = {"import_s": round(import_s, 3), "first_calls_s": round(first_s, 3)}
    return result


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sizes", type=float, nargs="+", default=[1e5, 1e6])
    parser.add_argument("--threads", type=int, nargs="+", default=[1, 2])
    parser.add_argument("--distributions", nargs="+", default=list(DISTRIBUTIONS))
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--gather", action="store_true", help="also time symmetric=False")
    parser.add_argument("--no-compile", action="store_true", help="skip the compile timing")
    parser.add_argument(
        "--active", action="store_true", help="time the active-particle searches instead"
    )
    args = parser.parse_args()
    if args.active:
        cases = [
            active_case(int(size), threads, max(3, args.repeats))
            for size in args.sizes
            for threads in args.threads
        ]
        print(json.dumps({"cases": cases}, indent=1))
        return

    report = {
        "machine": {
            "cpu": platform.processor() or platform.machine(),
            "cores": os.cpu_count(),
            "numba": numba.__version__,
            "threading_layer_max_threads": numba.config.NUMBA_NUM_THREADS,
            "load_average_start": os.getloadavg(),
        },
    }
    if not args.no_compile:
        report["first_call"] = first_call_times()
    modes = (True, False) if args.gather else (True,)
    cases = []
    for size in args.sizes:
        # Fewer repeats at large sizes, whose timings vary less
        repeats = max(2, args.repeats if size <= 2e5 else args.repeats // 2)
        for name in args.distributions:
            for threads in args.threads:
                for symmetric in modes:
                    cases.append(time_case(name, int(size), threads, repeats, symmetric))
                    print(json.dumps(cases[-1]), file=sys.stderr)
    report["cases"] = cases
    report["machine"]["load_average_end"] = os.getloadavg()
    print(json.dumps(report, indent=1))


if __name__ == "__main__":
    main()
