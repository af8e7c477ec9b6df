"""What Fletcher-32 checksums cost on snapshot writes and reads.

Usage: python benchmarks/bench_checksums.py [--n 1000000] [--repeat 5]

A 3D snapshot of N particles with the core fields, one module field per kind (scalar and
3-vector) and the restart arrays is written with and without checksums, alternately (ABBA),
and read back whole (every dataset); the median of the repetitions is reported. Reads come
from the page cache, so the read figure is the decoding cost, not the disk's.

The checksums are computed by ashfall (:mod:`ashfall.io._checksum_kernels`) on write and on
read. ``checksum_cpu_s`` is the CPU time of that computation alone over every checksummed
array of the snapshot, a figure the other processes of a shared machine hardly disturb;
``build_*`` time the building of the file image in memory alone, where the checksums act (the
rest of a write, copying the image out, writing and fsyncing it, is the same with and without
checksums and holds most of the machine's noise). The bar (ashfall's own): checksums cost at
most 5% of the write time. ``write_cost_met`` compares the wall times of whole writes,
``build_cost_met`` the extra CPU time of the build with the plain write's CPU time.
"""

from __future__ import annotations

import argparse
import json
import statistics
import tempfile
import time
from pathlib import Path
from types import SimpleNamespace

import numpy as np

#: The most that checksums may add to a snapshot write, as a fraction of the plain write.
WRITE_COST_BAR = 0.05


def _sim(n: int):
    from ashfall.kernels import Kernel
    from ashfall.state import Box, Derivatives, ParticleState
    from ashfall.state.particles import FieldSpec
    from ashfall.units import UnitSystem

    rng = np.random.default_rng(1)
    x = rng.random((n, 3)) - 0.5
    state = ParticleState(
        x, rng.normal(size=(n, 3)), np.full(n, 1.0 / n), np.full(n, 0.02), rng.random(n) + 1.0
    )
    state.rho[:] = rng.random(n) + 0.5
    state.add_field(FieldSpec("alpha", 1, {}, "hydro", "Viscosity parameter"), rng.random(n))
    state.add_field(
        FieldSpec("radiation_flux", 3, {"M": 1, "t": -3}, "radiation", "Radiation flux"),
        rng.random((n, 3)),
    )
    derivs = Derivatives(n)
    derivs.a[:] = rng.normal(size=(n, 3))
    return SimpleNamespace(
        state=state,
        box=Box(3, lo=(-0.5,) * 3, hi=(0.5,) * 3, periodic=(True,) * 3),
        time=0.1,
        step_count=10,
        dt=1e-3,
        units=UnitSystem(),
        kernel=Kernel("cubic", 3),
        hfact=1.2,
        config=None,
        modules=[],
        derivs=derivs,
        snapshot_index=1,
        next_output_time=0.2,
        setup=None,
    )


def _read_all(path) -> None:
    from ashfall.io.snapshot import load

    snap = load(path)
    for name in snap.keys():
        snap[name]


def _build_cpu(sim, checksums: bool) -> float:
    """CPU time of building a snapshot's file image in memory (write_snapshot's first part)."""
    import h5py

    from ashfall.io.snapshot import _write

    c0 = time.process_time()
    with h5py.File("build.image", "w", driver="core", backing_store=False) as f:
        _write(f, sim, checksums)
        f.flush()
    return time.process_time() - c0


def _checksum_cpu(sim, repeat: int) -> float:
    """Median CPU time of the checksums of every array a snapshot of ``sim`` checksums."""
    from ashfall.io._checksum_kernels import fletcher32_chunks
    from ashfall.io.snapshot import CHUNK_BYTES

    state, derivs = sim.state, sim.derivs
    arrays = [state.x, state.v, state.m, state.h, state.u, state.rho, state.omega, state.ids]
    arrays += [state.ptype.astype(np.int8), derivs.a, derivs.dudt]
    arrays += [np.asarray(state.fields[name]) for name in state.fields]
    flats = [np.ascontiguousarray(a).reshape(-1).view(np.uint8) for a in arrays]
    fletcher32_chunks(flats[0][:64], 32)  # compiled (or loaded) outside the timing
    times = []
    for _ in range(repeat):
        c0 = time.process_time()
        for flat in flats:
            fletcher32_chunks(flat, CHUNK_BYTES)
        times.append(time.process_time() - c0)
    return statistics.median(times)


def main(argv=None) -> dict:
    from ashfall.io.snapshot import write_snapshot

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=1_000_000)
    ap.add_argument("--repeat", type=int, default=5)
    args = ap.parse_args(argv)
    sim = _sim(args.n)
    times = {"write": {True: [], False: []}, "read": {True: [], False: []}}
    build = {True: [], False: []}
    # CPU time of this process as well: on a shared machine the wall time also counts the
    # waits for other processes' work
    cpu = {"write": {True: [], False: []}, "read": {True: [], False: []}}
    sizes = {}
    with tempfile.TemporaryDirectory() as tmp:
        for rep in range(args.repeat):
            # ABBA order: what one variant leaves behind (page cache, freed memory) falls on
            # each variant equally often
            for checksums in (False, True) if rep % 2 == 0 else (True, False):
                path = Path(tmp) / f"snapshot_{int(checksums)}.hdf5"
                t0, c0 = time.perf_counter(), time.process_time()
                write_snapshot(path, sim, checksums=checksums)
                times["write"][checksums].append(time.perf_counter() - t0)
                cpu["write"][checksums].append(time.process_time() - c0)
                t0, c0 = time.perf_counter(), time.process_time()
                _read_all(path)
                times["read"][checksums].append(time.perf_counter() - t0)
                cpu["read"][checksums].append(time.process_time() - c0)
                sizes[checksums] = path.stat().st_size
                build[checksums].append(_build_cpu(sim, checksums))
    checksum_cpu = _checksum_cpu(sim, args.repeat)
    mbuild = {c: statistics.median(v) for c, v in build.items()}
    med = {k: {c: statistics.median(v) for c, v in d.items()} for k, d in times.items()}
    mcpu = {k: {c: statistics.median(v) for c, v in d.items()} for k, d in cpu.items()}
    result = {
        "particles": args.n,
        "repeat": args.repeat,
        "file_bytes_plain": sizes[False],
        "file_bytes_checksummed": sizes[True],
        "write_s_plain": med["write"][False],
        "write_s_checksummed": med["write"][True],
        "read_s_plain": med["read"][False],
        "read_s_checksummed": med["read"][True],
        "write_cost_fraction": med["write"][True] / med["write"][False] - 1.0,
        "read_cost_fraction": med["read"][True] / med["read"][False] - 1.0,
        "write_cpu_s_plain": mcpu["write"][False],
        "write_cpu_s_checksummed": mcpu["write"][True],
        "read_cpu_s_plain": mcpu["read"][False],
        "read_cpu_s_checksummed": mcpu["read"][True],
        "write_cpu_cost_fraction": mcpu["write"][True] / mcpu["write"][False] - 1.0,
        "read_cpu_cost_fraction": mcpu["read"][True] / mcpu["read"][False] - 1.0,
        "checksum_cpu_s": checksum_cpu,
        "checksum_cpu_fraction_of_plain_write": checksum_cpu / mcpu["write"][False],
        "build_cpu_s_plain": mbuild[False],
        "build_cpu_s_checksummed": mbuild[True],
        "build_cpu_cost_fraction_of_write": (mbuild[True] - mbuild[False]) / mcpu["write"][False],
        "write_cost_bar": WRITE_COST_BAR,
    }
    result["write_cost_met"] = result["write_cost_fraction"] <= WRITE_COST_BAR
    result["build_cost_met"] = result["build_cpu_cost_fraction_of_write"] <= WRITE_COST_BAR
    return result


if __name__ == "__main__":
    print(json.dumps(main(), indent=2))
