"""Block time steps against global ones: wall-time speed-up next to the ideal.

Usage: python benchmarks/bench_timesteps.py [--nx 32,64] [--repeat 3] [--threads 2]
                                            [--tmax 0.05]

The Sedov blast into cold gas (``sedov`` with ``pressure = 1e-7``, energy and density 1;
Saitoh & Makino 2009's test), one block from t = 0 to tmax (no output in between), run with
global and with individual steps, alternately, ``repeat`` times each. The ideal speed-up is
the ratio of particle updates (global / individual): what block steps would gain if a
substep cost only its active particles' share of a full step. Reported: the median wall time
of each (compilation excluded by a warm-up run), the measured speed-up, the ideal, and their
ratio. The bar: the speed-up reaches at least 60% of the ideal.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import time

#: The measured speed-up must reach this fraction of the ideal one.
EFFICIENCY_BAR = 0.6


def _run(nx: int, tmax: float, mode: str):
    from ashfall.config import resolve_config
    from ashfall.simulation import Simulation

    config = resolve_config(
        "sedov",
        nx=nx,
        pressure=1e-7,
        tmax=tmax,
        dtout=tmax,
        timestepping=mode,
        progress=False,
    )
    sim = Simulation(config)
    t0 = time.perf_counter()
    sim.run()
    return time.perf_counter() - t0, sim.total_updates, sim.step_count


def bench(nx: int, tmax: float, repeat: int) -> dict:
    # warm-up: compile both paths (every branch the run takes) on a short run of the case
    _run(nx, tmax / 20, "global")
    _run(nx, tmax / 20, "individual")
    walls = {"global": [], "individual": []}
    updates, steps = {}, {}
    for _ in range(repeat):
        for mode in ("global", "individual"):
            wall, upd, nsteps = _run(nx, tmax, mode)
            walls[mode].append(wall)
            updates[mode], steps[mode] = upd, nsteps
    wall_global = statistics.median(walls["global"])
    wall_individual = statistics.median(walls["individual"])
    speedup = wall_global / wall_individual
    ideal = updates["global"] / updates["individual"]
    return {
        "nx": nx,
        "n": nx**3,
        "tmax": tmax,
        "repeat": repeat,
        "wall_s": walls,
        "wall_median_s": {"global": wall_global, "individual": wall_individual},
        "updates": updates,
        "steps": steps,
        "speedup": speedup,
        "ideal_speedup": ideal,
        "efficiency": speedup / ideal,
        "efficiency_bar": EFFICIENCY_BAR,
        "met": speedup / ideal >= EFFICIENCY_BAR,
    }


def main(argv=None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--nx", default="32,64")
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--threads", type=int, default=0, help="numba threads (0: its default)")
    ap.add_argument("--tmax", type=float, default=0.05)
    ap.add_argument("--out", default="")
    args = ap.parse_args(argv)
    import numba

    if args.threads > 0:
        numba.set_num_threads(args.threads)
    result = {
        "threads": numba.get_num_threads(),
        "load_before": os.getloadavg()[0],
        "cases": [bench(int(nx), args.tmax, args.repeat) for nx in args.nx.split(",")],
        "load_after": os.getloadavg()[0],
    }
    for case in result["cases"]:
        print(
            f"sedov cold {case['nx']}^3: speed-up {case['speedup']:.2f} of ideal "
            f"{case['ideal_speedup']:.2f} ({100 * case['efficiency']:.0f}%, bar "
            f"{100 * EFFICIENCY_BAR:.0f}%), global {case['wall_median_s']['global']:.1f} s, "
            f"individual {case['wall_median_s']['individual']:.1f} s"
        )
    if args.out:
        with open(args.out, "w") as f:
            json.dump(result, f, indent=2)
    return result


if __name__ == "__main__":
    main()
