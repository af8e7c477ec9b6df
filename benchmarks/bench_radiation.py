"""Cost of flux-limited diffusion radiation against hydrodynamics alone; prints JSON.

One 3D periodic box of 46^3 = 97,336 particles (the ``uniform_1e5`` case of benchmarks/run.py:
cubic kernel, h_fact 1.2, ~58 neighbours, small random velocities), 1 au on a side, filled with
gas at rho = 1e-9 g/cm^3, T = 100 K, mu = 2.38, kappa = 1 cm^2/g (optically thick: kappa rho h
~ 400) and a 10% sinusoidal perturbation of the radiation energy so that diffusion has work to
do. Timed, per step (median over steps, after a warm-up step that also compiles):

- ``hydro``: the box with hydrodynamics only;
- ``explicit``: radiation with the explicit integrator (xi evolved by the leapfrog; the step
  itself, not the many more steps dt_rad would ask for: that ratio is reported apart);
- ``implicit``: the implicit integrator at the hydro time step, with its iteration counts;
  once more with the exchange off (diffusion alone converges far more slowly).

Memory per particle: the radiation fields' arrays, the implicit solver's per-pair cache (36
bytes per neighbour-list slot, the pairs that enter the sums packed at the front of each row,
plus the row ends), and tracemalloc's peak of one
step (numpy allocations, the cache included; compiled code allocates nothing in its loops).
The three boxes are stepped in turn, one step of each per round, so that the ratios hold on
a loaded machine.

Usage::

    python benchmarks/bench_radiation.py [--nx 46] [--steps 3] [--threads 2]

``make bench`` runs it through benchmarks/run.py (its ``main(argv)`` returns the dict that the
script prints), at the first thread count given there, and writes it under ``"radiation"``.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import time
import tracemalloc
from dataclasses import dataclass

import numba
import numpy as np

from ashfall.config import resolve_config
from ashfall.config.spec import param
from ashfall.constants import AU_CGS, MSUN_CGS
from ashfall.physics.radiation import RADIATION_ENERGY
from ashfall.physics.radiation.formulas import heat_capacity, radiation_constant
from ashfall.registry import register_setup
from ashfall.setups.base import InitialConditions, Setup
from ashfall.setups.uniformbox import UniformBoxParams
from ashfall.setups.uniformbox import build as build_uniform
from ashfall.simulation import Simulation
from ashfall.units import UnitSystem

UNITS = UnitSystem.with_g_one(AU_CGS, MSUN_CGS)
RHO_CGS, TEMPERATURE, MU, KAPPA = 1e-9, 100.0, 2.38, 1.0


@dataclass(frozen=True)
class BoxParams(UniformBoxParams):
    integrator: str = param("explicit", "radiation integrator", choices=("explicit", "implicit"))


def _build(p: BoxParams, units, radiation: bool) -> InitialConditions:
    ic = build_uniform(p, units)
    s = ic.state
    rho = RHO_CGS / units.cgs_factor(M=1, L=-3)
    s.m[:] = rho / s.n  # unit box
    s.u[:] = heat_capacity(p.gamma, MU, units) * TEMPERATURE
    # velocities of vrms * c_s with the gas sound speed
    cs = np.sqrt(p.gamma * (p.gamma - 1.0) * s.u[0])
    s.v *= cs / p.cs
    ic.physics["hydro"]["gamma"] = p.gamma
    if radiation:
        xi0 = radiation_constant(units) * TEMPERATURE**4 / rho
        s.add_field(RADIATION_ENERGY, xi0 * (1.0 + 0.1 * np.sin(2.0 * np.pi * s.x[:, 0])))
        ic.physics["radiation"] = {
            "integrator": p.integrator,
            "kappa": KAPPA,
            "mu": MU,
            "gamma": p.gamma,
        }
    return ic


def _setup(radiation: bool) -> Setup:
    # registered in this process only: the simulation looks its setup up by name
    return register_setup(
        Setup(
            "radiation_box" if radiation else "hydro_box",
            "uniform box for the radiation benchmark",
            BoxParams,
            ("hydro", "radiation") if radiation else ("hydro",),
            lambda p, units: _build(p, units, radiation),
            UNITS,
        )
    )


def _timed_step(sim, dt=None):
    t0 = time.perf_counter()
    sim.step(sim.dt if dt is None else dt)
    elapsed = time.perf_counter() - t0
    sim.dt = sim.timestep()
    return elapsed


def _simulation(radiation, nx, **params):
    sim = Simulation(resolve_config(_setup(radiation), nx=nx, progress=False, **params))
    rad = next((m for m in sim.modules if m.name == "radiation"), None)
    return sim, rad


def bench(nx: int, nsteps: int) -> dict:
    """Time the hydro, explicit and implicit boxes step by step in turn (one step of each per
    round, so that a change in the machine's load hits all three alike); medians."""
    out = {"n": nx**3}
    hydro, _ = _simulation(False, nx)
    dt_hydro = hydro.dt
    explicit, rad_explicit = _simulation(True, nx)
    implicit, rad_implicit = _simulation(True, nx, integrator="implicit")
    out["dt_hydro_over_dt_rad"] = dt_hydro / rad_explicit._explicit_timestep(explicit.state)
    for sim, dt in ((hydro, None), (explicit, None), (implicit, dt_hydro)):
        _timed_step(sim, dt)  # warm-up and compilation
    times = {"hydro": [], "explicit": [], "implicit": []}
    iterations = []
    for _ in range(nsteps):
        times["hydro"].append(_timed_step(hydro))
        times["explicit"].append(_timed_step(explicit))
        times["implicit"].append(_timed_step(implicit, dt_hydro))
        iterations.append(rad_implicit.last_solve.iterations)
    for name, values in times.items():
        out[f"{name}_step_s"] = statistics.median(values)
    # the ratio of each round (the three steps taken back to back), to show the spread
    for name in ("explicit", "implicit"):
        out[f"{name}_over_hydro_per_round"] = [
            round(t / th, 3) for t, th in zip(times[name], times["hydro"], strict=True)
        ]
    out["explicit_over_hydro"] = out["explicit_step_s"] / out["hydro_step_s"]
    out["implicit_over_hydro"] = out["implicit_step_s"] / out["hydro_step_s"]
    out["implicit_iterations"] = iterations
    out["implicit_converged"] = bool(rad_implicit.last_solve.converged)
    field_bytes = sum(
        arr.nbytes
        for name, arr in explicit.state.fields.items()
        if explicit.state.specs[name].owner == "radiation"
    )
    out["radiation_field_bytes_per_particle"] = field_bytes / explicit.state.n
    # the implicit solver's per-pair cache (CSR offsets, neighbour, gradient coefficient and
    # pair geometry of the pairs that enter the sums)
    s, n = implicit.state, implicit.state.n
    cache = rad_implicit._pair_cache(
        s,
        implicit.nbrs,
        implicit.box,
        rad_implicit._geometry(s),
        s["radiation_energy"],
        False,
        np.zeros((n, 3)),
        np.zeros((n, 9)),
    )
    # (the neighbour list's offsets are shared, not counted; the slots of a row beyond its
    # pairs are allocated but never touched)
    out["implicit_pair_cache_bytes_per_particle"] = sum(arr.nbytes for arr in cache[1:]) / n
    out["neighbour_list_entries_per_particle"] = implicit.nbrs.indices.size / n
    out["implicit_cached_pairs_per_particle"] = rad_implicit._cache_pairs(cache) / n
    for name, sim, dt in (("explicit", explicit, None), ("implicit", implicit, dt_hydro)):
        tracemalloc.start()
        sim.step(sim.dt if dt is None else dt)
        out[f"{name}_step_peak_bytes_per_particle"] = tracemalloc.get_traced_memory()[1] / out["n"]
        tracemalloc.stop()
    # the same step with the exchange off: diffusion alone, which the Jacobi sweeps converge
    # far more slowly (no strong local coupling to the gas's heat capacity)
    diffusion, rad = _simulation(True, nx, integrator="implicit", **{"radiation.exchange": False})
    _timed_step(diffusion, dt_hydro)
    out["implicit_diffusion_only_step_s"] = _timed_step(diffusion, dt_hydro)
    out["implicit_diffusion_only_iterations"] = rad.last_solve.iterations
    out["implicit_diffusion_only_converged"] = bool(rad.last_solve.converged)
    return out


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--nx", type=int, default=46)
    ap.add_argument("--steps", type=int, default=3)
    ap.add_argument("--threads", type=int, default=numba.config.NUMBA_NUM_THREADS)
    args = ap.parse_args(argv)
    numba.set_num_threads(args.threads)
    result = {
        "benchmark": "radiation",
        "threads": args.threads,
        "machine": platform.machine(),
        "cpus": os.cpu_count(),
        "load_average": os.getloadavg(),
        **bench(args.nx, args.steps),
    }
    return result


if __name__ == "__main__":
    print(json.dumps(main(), indent=2))
