"""Flux-limited diffusion on block (individual) time steps (docs/timesteps.md, docs/radiation.md):
the sine against the global-step run, a closed box whose particles sit in several bins (energy
of the split updates, the result against global steps) and a bitwise restart from inside a
block."""

from __future__ import annotations

import numpy as np
import pytest

import ashfall
from ashfall import registry
from ashfall.config import resolve_config
from ashfall.physics.radiation.formulas import heat_capacity, radiation_constant
from ashfall.setups import radiation_diffusion
from ashfall.simulation import Simulation
from ashfall.validation.radiation import THRESHOLDS, plateau_of, radiation_module, simulation

#: problems.md §2.3 (Phantom): |xi - xi_exact| / xi0, the bars of the global-step runs
#: (test_radiation.py's DECAY_TOL_EXPLICIT and DECAY_TOL_IMPLICIT; super time-stepping
#: takes the explicit one, its error being within STS_ERROR_RATIO of the explicit error).
DECAY_TOL = {
    "explicit": THRESHOLDS["decay_explicit"],
    "implicit": THRESHOLDS["decay_implicit"],
    "sts": THRESHOLDS["decay_explicit"],
}
#: Ours: the sine's gas is uniform, so every particle sits in one bin. The split integrators
#: then take the global run's steps and solve the same equations (the pair steps all equal):
#: the same result to round-off (measured 2.1e-14 implicit, 1.4e-15 sts, of xi0). The
#: leapfrog's steps are the block's powers of two instead of the Courant step itself (320
#: steps instead of 270): its result differs by its own time error (measured 2.2e-7 of xi0,
#: against an error of 7.1e-5).
SAME_AS_GLOBAL = {"explicit": 2e-6, "implicit": 1e-12, "sts": 1e-12}

#: The closed box of several bins: the sine set-up made optically thick (kappa rho c about
#: 3e-3 s^-1 of exchange, a diffusion time of ~5e6 s across the box) and hot enough for the
#: gas to move on the same time scale, with a mass (and density) contrast of 9 at uniform gas
#: pressure (u ~ 1/m) and radiation in equilibrium with the gas: the sound speed, and with it
#: the Courant step, varies by 3 across the box.
BOX = {
    "nx": 32,
    "rho": 1e-10,
    "temperature": 1e3,
    "opacity": 100.0,
    "integrator": "implicit",
    "exchange": "on",
    "tmax": 2.0,
    "dtout": 2.0,
    "progress": False,
}
BOX_CONTRAST = 0.8
#: Ours: each split update (diffusion and exchange of the stepping particles and their
#: partners, each pair over its own step, written in conservative form) changes
#: sum m (v^2/2 + u + xi) by round-off only, relative to it (measured 3.3e-16; a
#: converged solve, radiation pressure off so that no work term moves energy into the flow).
SPLIT_ENERGY_TOL = 1e-14
#: Ours: total energy at the synchronisation point (t = tmax), relative. Not round-off: the
#: hydro leapfrog and the operator split between it and the exchange carry a time error
#: (measured 4.5e-4 on block steps, 3.8e-5 on global steps at C_cour 0.3; on block steps
#: 4.8e-5 at C_cour 0.075, first order: hot gas on short steps exchanging with cold partners
#: on long ones). The flow alone (exchange off, kappa 1e5) loses 4.7e-6.
BOX_ENERGY_TOL = 1e-3
#: Ours: block against global steps at t = tmax: u within 2% of its maximum (measured 1.0%),
#: xi within 10% of its maximum (measured 6.5%; xi = a T^4 / rho spans 3e3 across the box, and
#: both runs are first order in the stiff exchange: global C_cour 0.3 is itself 1.75% from
#: C_cour 0.075, block steps 8.4%, and 2.3% at C_cour 0.075).
BOX_U_TOL = 0.02
BOX_XI_TOL = 0.1
#: At least this many bins in use in the box (asserted from sim.clock.bins).
BOX_MIN_BINS = 2

FIELDS = (
    "position",
    "velocity",
    "internal_energy",
    "smoothing_length",
    "density",
    "radiation_energy",
    "flux_limiter",
)


def _sine(integrator, timestepping):
    extra = {} if integrator == "explicit" else {"integrator": integrator}
    sim = simulation("radiation_diffusion", nx=32, timestepping=timestepping, **extra)
    sim.run(None)
    p = sim.config.sections["setup"]
    order = np.argsort(sim.state.x[:, 0])
    ref = radiation_diffusion.exact(p, sim.time, sim.state.x[order, 0])
    xi = sim.state["radiation_energy"][order]
    return sim, xi / ref["xi0"], ref["radiation_energy"] / ref["xi0"]


@pytest.mark.parametrize("integrator", ["explicit", "implicit", "sts"])
def test_sine_on_block_steps(integrator):
    block, xi_block, exact = _sine(integrator, "individual")
    glob, xi_global, _ = _sine(integrator, "global")
    err_block = float(np.max(np.abs(xi_block - exact)))
    err_global = float(np.max(np.abs(xi_global - exact)))
    apart = float(np.max(np.abs(xi_block - xi_global)))
    print(
        f"sine {integrator}: block {block.step_count} substeps, error {err_block:.2e}; global "
        f"{glob.step_count} steps, error {err_global:.2e} (<= {DECAY_TOL[integrator]}); apart "
        f"{apart:.1e} (<= {SAME_AS_GLOBAL[integrator]}); bins {np.unique(block.clock.bins)}"
    )
    assert err_block <= DECAY_TOL[integrator]
    assert apart <= SAME_AS_GLOBAL[integrator]


def _box_config(timestepping, **params):
    return resolve_config("radiation_diffusion", **{**BOX, "timestepping": timestepping, **params})


def _box(timestepping, **params):
    """The sine box with a mass contrast at uniform gas pressure, radiation in equilibrium."""
    config = _box_config(timestepping, **params)
    setup = registry.setup("radiation_diffusion")
    p = config.sections["setup"]
    ic = setup.build(p, setup.units)
    s = ic.state
    f = 1.0 + BOX_CONTRAST * np.sin(2.0 * np.pi * s.x[:, 0])
    s.m[:] *= f
    s.rho[:] *= f
    s.u[:] /= f
    cv = heat_capacity(p.gamma, p.mu, setup.units)
    s["radiation_energy"][:] = radiation_constant(setup.units) * (s.u / cv) ** 4 / s.rho
    return config, ic


def _energy(s):
    kinetic = 0.5 * np.einsum("ij,ij->i", s.v, s.v)
    return float(np.sum(s.m * (kinetic + s.u + s["radiation_energy"])))


def _run_box(timestepping):
    config, ic = _box(timestepping, **{"radiation.radiation_pressure": False})
    sim = Simulation(config, ic=ic)
    rad = radiation_module(sim)
    update = rad.implicit_update
    jumps = []

    def measured(state, nbrs, box, dt, **keywords):
        before = _energy(state)
        update(state, nbrs, box, dt, **keywords)
        jumps.append(abs(_energy(state) - before) / before)
        assert rad.last_solve.converged

    rad.implicit_update = measured
    e0 = _energy(sim.state)
    bins = set()
    # the output schedule, as Simulation.run keeps it (it sets where blocks end)
    sim._maybe_output(None, None)
    while sim.time < sim.tmax * (1.0 - 1e-12):
        if sim.clock is None:
            sim.step(min(sim.dt, sim.tmax - sim.time))
            sim.dt = sim.timestep()
        else:
            sim.substep()
            bins.update(np.unique(sim.clock.bins).tolist())
        sim._maybe_output(None, None)
    assert sim.clock is None or not sim.clock.in_block
    return sim, (_energy(sim.state) - e0) / e0, max(jumps), bins


def test_implicit_in_several_bins_conserves_energy():
    block, drift, jump, bins = _run_box("individual")
    glob, drift_global, jump_global, _ = _run_box("global")
    sb, sg = block.state, glob.state
    ib, ig = np.argsort(sb.x[:, 0]), np.argsort(sg.x[:, 0])
    du = float(np.max(np.abs(sb.u[ib] - sg.u[ig])) / np.max(sg.u))
    xi_g = sg["radiation_energy"][ig]
    dxi = float(np.max(np.abs(sb["radiation_energy"][ib] - xi_g)) / np.max(xi_g))
    ratio = glob.total_updates / block.total_updates
    print(
        f"box on block steps: bins {sorted(bins)}, {block.step_count} substeps, "
        f"{block.total_updates} updates ({ratio:.2f}x fewer than global); split updates "
        f"change the energy by at most {jump:.1e} (global {jump_global:.1e}; <= "
        f"{SPLIT_ENERGY_TOL}); energy at tmax {drift:.2e} (global {drift_global:.2e}; <= "
        f"{BOX_ENERGY_TOL}); against global steps: u {du:.2e} (<= {BOX_U_TOL}), xi {dxi:.2e} "
        f"(<= {BOX_XI_TOL})"
    )
    assert len(bins - {0}) >= BOX_MIN_BINS
    assert jump <= SPLIT_ENERGY_TOL
    assert abs(drift) <= BOX_ENERGY_TOL
    assert du <= BOX_U_TOL and dxi <= BOX_XI_TOL


#: problems.md §2.6: plateau density and temperature within 2% of the adiabatic state
#: (test_radiation.py's SHOCK_STATE_TOL), at its CI size (nx 60, half the time).
SHOCK_STATE_TOL = THRESHOLDS["shock_state"]
SHOCK = {"nx": 60, "tmax": 0.5, "opacity": 40.0, "progress": False}
#: Ours: the plateau on block steps against global steps (measured 2.1e-4 in compression,
#: 6.7e-5 in temperature; block steps in bins 2-4, 3.0x fewer updates).
SHOCK_AGREE_TOL = 5e-3


def _shock(timestepping):
    """The radiative shock to tmax, with its inflow boundary (the boundary particles that
    cross into the domain become gas: after every step, or every substep on block steps)."""
    sim = simulation("radiative_shock", timestepping=timestepping, **SHOCK)
    sim.run(None)
    return plateau_of(sim)


def test_radiative_shock_on_block_steps():
    block = _shock("individual")
    glob = _shock("global")
    ad = block["states"]["adiabatic"]
    err_rho = abs(block["compression"] / ad.compression - 1.0)
    err_t = abs(block["temperature"] / ad.temperature - 1.0)
    d_rho = abs(block["compression"] / glob["compression"] - 1.0)
    d_t = abs(block["temperature"] / glob["temperature"] - 1.0)
    sim_b, sim_g = block["sim"], glob["sim"]
    print(
        f"shock kappa=40 on block steps: bins {np.unique(sim_b.clock.bins)}, "
        f"{sim_b.total_updates} updates against {sim_g.total_updates} on global steps; "
        f"rho2/rho1 {block['compression']:.3f}, T2 {block['temperature']:.0f} K: errors "
        f"{err_rho:.3f}, {err_t:.3f} (<= {SHOCK_STATE_TOL}); against global steps "
        f"{d_rho:.1e}, {d_t:.1e} (<= {SHOCK_AGREE_TOL})"
    )
    assert err_rho <= SHOCK_STATE_TOL and err_t <= SHOCK_STATE_TOL
    assert d_rho <= SHOCK_AGREE_TOL and d_t <= SHOCK_AGREE_TOL


def _assert_same(path_a, path_b):
    a, b = ashfall.load(path_a), ashfall.load(path_b)
    assert a.time == b.time and a.step_count == b.step_count
    for name in FIELDS:
        np.testing.assert_array_equal(a[name], b[name], err_msg=name)


@pytest.mark.parametrize("integrator", ["implicit", "sts"])
def test_restart_bitwise_inside_a_block(tmp_path, integrator):
    """The box stopped by max_steps in the middle of a block, its particles in several bins,
    and restarted ends bitwise where the uninterrupted run does."""
    params = {
        "tmax": 0.5,
        "dtout": 0.25,
        "integrator": integrator,
        "radiation.radiation_pressure": False,
    }
    config, ic = _box("individual", **params)
    full = tmp_path / "full"
    Simulation(config, ic=ic).run(full)
    # the first substep that ends inside a block with particles in more than one bin
    _, ic = _box("individual", **params)
    probe = Simulation(config, ic=ic)
    probe._maybe_output(None, None)
    while probe.time < probe.tmax:
        probe.substep()
        probe._maybe_output(None, None)
        if probe.clock.in_block and len(np.unique(probe.clock.bins)) > 1:
            break
    stopped = tmp_path / "stopped"
    config, ic = _box("individual", max_steps=probe.step_count, **params)
    sim = Simulation(config, ic=ic).run(stopped)
    assert sim.clock.in_block and sim.step_count == probe.step_count
    again = tmp_path / "again"
    ashfall.run(
        "radiation_diffusion",
        out=again,
        restart=ashfall.snapshots(stopped)[-1],
        max_steps=10**9,
    )
    _assert_same(ashfall.snapshots(full)[-1], ashfall.snapshots(again)[-1])


def test_subcycled_explicit_refused_on_block_steps_before_work():
    with pytest.raises(ValueError, match="global steps only.*subcycle"):
        simulation(
            "radiation_diffusion", nx=16, timestepping="individual", **{"radiation.subcycle": True}
        )
