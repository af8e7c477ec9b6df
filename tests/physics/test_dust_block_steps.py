"""The dust modules on block (individual) time steps (docs/timesteps.md): stiff implicit
drag against global steps, with the particles in several bins; the block contract of the
split updates (each pair with a stepping member over the shorter step, the partners taking
the other half of the exchange: momentum and energy to round-off); a restart from inside a
block."""

from __future__ import annotations

import numpy as np
import pytest

import ashfall
from ashfall.analytic.dust import dustywave_dispersion_roots
from ashfall.config import resolve_config
from ashfall.setups import dustgrains, dustybox
from ashfall.setups.base import InitialConditions
from ashfall.simulation import Simulation
from ashfall.state import Box, ParticleState
from ashfall.validation import dust as dv

# --- thresholds ------------------------------------------------------------------------------
#: L1 error of v_g in the K = 1000 dustybox, 1D nx 24 (tests/physics/test_dust_two_fluid.py,
#: TOL_STIFF_L1, problems.md 4.2), and the velocity tolerance of the dustybox (TOL_V_GAS
#: there, Phantom's test_dustybox) for the difference of the block-step and global runs
TOL_STIFF_L1 = 1e-3
TOL_V = 1e-4
#: the K = 1000 dustywave's frequency error (TOL_STRONG_PHASE of test_dust_two_fluid.py)
TOL_STRONG_PHASE = 0.01
#: momentum and kinetic plus thermal energy of one split update, relative to sum m |v| and
#: to the total energy: round-off (the pair exchanges are antisymmetric bit for bit; measured
#: up to a few 1e-16, see the tests' output)
ROUND_OFF = 1e-12
#: particles must sit in at least this many bins for a test of the block contract
MIN_BINS = 2

IMPLICIT = {"dust_two_fluid.integrator": "implicit"}


def _bins(sim) -> list:
    return np.unique(sim.clock.bins).tolist()


def _momentum(state) -> np.ndarray:
    return np.sum(state.m[:, None] * state.v, axis=0)


# --- stiff drag against global steps -----------------------------------------------------------


@pytest.fixture(scope="module")
def stiff_boxes():
    """The K = 1000 dustybox (10 t_s = 5e-3, a third of the gas's Courant step) on global
    and on block steps (one block of 0.1: the gas in one bin, the dust, whose step only the
    limiter bounds, in the next)."""
    runs = {}
    for timestepping in ("global", "individual"):
        sim = Simulation(
            resolve_config(
                "dustybox",
                progress=False,
                ndim=1,
                nx=24,
                drag_coefficient=1000.0,
                tmax=0.1,
                dtout=0.1,
                timestepping=timestepping,
                **IMPLICIT,
            )
        )
        p0 = _momentum(sim.state)
        scale = float(np.sum(sim.state.m * np.abs(sim.state.v[:, 0])))
        sim.run(None)
        runs[timestepping] = (sim, float(np.abs(_momentum(sim.state) - p0).max()) / scale)
    return runs


def test_dustybox_k1000_block_steps_match_global(stiff_boxes):
    sims = {k: v[0] for k, v in stiff_boxes.items()}
    block = sims["individual"]
    p = block.config.sections["setup"]
    ref = dustybox.exact(p, block.time)
    errors = {}
    for name, sim in sims.items():
        gas = sim.state.ptype == 0
        order = np.argsort(sim.state.ids)
        errors[name] = float(np.mean(np.abs(sim.state.v[gas, 0] - ref["v_gas"])))
        sims[name] = (sim.state.v[order, 0], sim.state.ids[order])
    difference = float(np.abs(sims["global"][0] - sims["individual"][0]).max())
    bins = _bins(block)
    n = block.state.n
    print(
        f"dustybox K=1000 t=0.1: L1(v_g) global {errors['global']:.2e}, block "
        f"{errors['individual']:.2e} (threshold {TOL_STIFF_L1:g}); max |v_block - v_global| "
        f"{difference:.2e} (threshold {TOL_V:g}); bins {bins}; updates: block "
        f"{block.total_updates} ({block.total_updates / (block.step_count * n):.2f} of "
        f"{block.step_count} substeps x {n}), global "
        f"{stiff_boxes['global'][0].total_updates}"
    )
    assert np.array_equal(sims["global"][1], sims["individual"][1])
    assert len(bins) >= MIN_BINS
    assert max(errors.values()) <= TOL_STIFF_L1
    assert difference <= TOL_V


def test_dustybox_k1000_block_steps_conserve_momentum(stiff_boxes):
    drift = stiff_boxes["individual"][1]
    print(
        f"dustybox K=1000 block steps: |sum m v change| / sum m |v| = {drift:.2e} "
        f"(threshold {ROUND_OFF:g}; global steps {stiff_boxes['global'][1]:.2e})"
    )
    assert drift <= ROUND_OFF


def _dustywave_mode(params):
    """The K = 1000 dustywave's gas-velocity mode at every synchronisation point."""
    from ashfall.setups.dustywave import WAVENUMBER, X0

    sim = Simulation(resolve_config("dustywave", progress=False, **params))
    p = sim.config.sections["setup"]
    times, amplitudes = [], []
    sim._maybe_output(None, None)
    while True:
        ticks = sim.time / sim.dtout
        if abs(ticks - round(ticks)) < 1e-9:
            x_gas, v_gas, _, _ = dv.phase_velocities(sim)
            times.append(sim.time)
            amplitudes.append(dv.mode_amplitude(x_gas, v_gas, WAVENUMBER, X0))
        if sim.time >= p.tmax * (1.0 - 1e-12):
            break
        if sim.clock is None:
            sim.step(min(sim.dt, sim.next_output_time - sim.time, p.tmax - sim.time))
            sim.dt = sim.timestep()
        else:
            sim.substep()
        sim._maybe_output(None, None)
    return sim, np.array(times), np.array(amplitudes)


def test_dustywave_k1000_block_steps_match_global():
    """K = 1000 at 64 per wavelength on block steps (gas and dust in two bins): the frequency
    within the threshold of the global steps; the two runs' mode amplitudes compared at the
    output times."""
    params = {"drag_coefficient": 1000.0, "nx": 64, "tmax": 2.0, "dtout": 0.02, **IMPLICIT}
    runs = {ts: _dustywave_mode({**params, "timestepping": ts}) for ts in ("global", "individual")}
    p = runs["global"][0].config.sections["setup"]
    roots = dustywave_dispersion_roots(
        p.rho_gas, p.rho_gas * p.dust_to_gas, p.cs, 1000.0, 2 * np.pi
    )
    sound = roots[np.argmax(np.abs(roots.imag))]
    damping, frequency = -sound.real, abs(sound.imag)
    errors = {}
    for name, (_, times, amplitudes) in runs.items():
        fit = dv.fit_damped_mode(times, amplitudes, damping, frequency)
        errors[name] = abs(fit.frequency / frequency - 1.0)
    block = runs["individual"][0]
    times_g, amp_g = runs["global"][1:]
    times_b, amp_b = runs["individual"][1:]
    assert np.allclose(times_g, times_b, rtol=0, atol=1e-12)
    gap = float(np.abs(amp_b - amp_g).max() / np.abs(amp_g).max())
    bins = _bins(block)
    n = block.state.n
    print(
        f"dustywave K=1000: frequency error global {errors['global']:.2e}, block "
        f"{errors['individual']:.2e} (threshold {TOL_STRONG_PHASE}); mode amplitudes differ "
        f"by {gap:.2e} of the largest; bins {bins}; updates block {block.total_updates} "
        f"({block.total_updates / (block.step_count * n):.2f} of {block.step_count} substeps"
        f" x {n}), global {runs['global'][0].total_updates}"
    )
    assert len(bins) >= MIN_BINS
    assert max(errors.values()) <= TOL_STRONG_PHASE


# --- the block contract of the split updates ---------------------------------------------------


def _random_two_fluid(rng, n_gas=600, n_dust=120, timestepping="individual", **params):
    """Gas and dust at random positions with random velocities and thermal energies in a
    periodic unit square (Phantom's test_drag in 2D, smaller): h, c_s and so the bins vary."""
    x = np.zeros((n_gas + n_dust, 3))
    x[:, :2] = rng.uniform(-0.5, 0.5, (n_gas + n_dust, 2))
    v = np.zeros_like(x)
    v[:, :2] = rng.normal(0.0, 0.3, (n_gas + n_dust, 2))
    mass = np.concatenate([np.full(n_gas, 1.0 / n_gas), np.full(n_dust, 1.0 / n_dust)])
    u = np.concatenate([rng.uniform(0.2, 4.0, n_gas), np.zeros(n_dust)])
    ptype = np.concatenate([np.zeros(n_gas), np.ones(n_dust)]).astype(np.int8)
    h = 1.2 * np.concatenate([np.full(n_gas, n_gas**-0.5), np.full(n_dust, n_dust**-0.5)])
    state = ParticleState(x, v, mass, h, u, ptype)
    box = Box(2, lo=(-0.5, -0.5, 0.0), hi=(0.5, 0.5, 0.0), periodic=(True, True, False))
    config = resolve_config(
        "dustybox",
        progress=False,
        **{
            "ndim": 2,
            "timestepping": timestepping,
            "tmax": 0.05,
            "dtout": 0.05,
            "hydro.eos": "adiabatic",
            "hydro.gamma": 5.0 / 3.0,
            "dust_two_fluid.law": "epstein",
            "dust_two_fluid.grain_size": 0.05,
            "dust_two_fluid.grain_density": 1.0,
            **IMPLICIT,
            **params,
        },
    )
    physics = {"dust_one_fluid": {"active": False}}
    return Simulation(config, InitialConditions(state, box, physics=physics))


def _random_superparticles():
    """Super-particles at random positions with random velocities in gas on a lattice with
    random velocities and thermal energies (the dust conservation test of
    test_dust_superparticles.py), exponential drag with back-reaction, on block steps."""
    config = resolve_config(
        "dustgrains",
        progress=False,
        placement="lattice",
        omega=0.0,
        law="epstein",
        stokes_number=0.05,
        back_reaction=True,
        dust_to_gas=0.5,
        nx=12,
        timestepping="individual",
        tmax=0.05,
        dtout=0.05,
        **{"dust_superparticles.integrator": "exponential", "hydro.eos": "adiabatic"},
    )
    ic = dustgrains.build(config.sections["setup"], None)
    rng = np.random.default_rng(4)
    s = ic.state
    dust = s.ptype == 1
    s.x[dust, :2] = rng.uniform(-0.5, 0.5, (int(dust.sum()), 2))
    s.v[:, :2] = rng.normal(0.0, 0.3, (s.n, 2))
    s.u[:] = rng.uniform(0.2, 4.0, s.n)
    physics = {k: dict(v) for k, v in ic.physics.items()}
    physics["hydro"].update(eos="adiabatic")
    return Simulation(config, ic=InitialConditions(s, ic.box, physics=physics))


def _record_split_updates(sim, name):
    """Wrap the module's split update to record, per call on block steps, the stepping and
    partner counts and the relative change of momentum and of kinetic plus thermal energy."""
    module = next(m for m in sim.modules if m.name == name)
    inner = module.implicit_update
    calls = []

    def recorded(state, nbrs, box, dt, **keywords):
        stepping = keywords.get("stepping")
        p0, e0 = _momentum(state), _energy(state)
        scale = float(np.sum(state.m * np.sqrt(np.sum(state.v**2, axis=1))))
        v0 = state.v.copy()
        # the super-particles' free change Delta a dt of the stepping grains (eq. S7): not
        # an exchange, so its momentum and work are taken out
        free = np.zeros_like(v0)
        if stepping is not None and "grain_relative_acceleration" in state.fields:
            grains = stepping & (state.ptype == 1)
            free[grains] = state["grain_relative_acceleration"][grains] * dt[grains, None]
        inner(state, nbrs, box, dt, **keywords)
        if stepping is not None:
            changed = np.any(state.v != v0, axis=1)
            work = float(np.sum(state.m[:, None] * free * 0.5 * (v0 + state.v)))
            exchange = _momentum(state) - p0 - np.sum(state.m[:, None] * free, axis=0)
            calls.append(
                (
                    int(stepping.sum()),
                    int(np.sum(changed & ~stepping)),
                    float(np.abs(exchange).max()) / scale,
                    abs(_energy(state) - e0 - work) / e0,
                )
            )

    module.implicit_update = recorded
    return calls


def _energy(state) -> float:
    return float(np.sum(state.m * (0.5 * np.sum(state.v**2, axis=1) + state.u)))


@pytest.mark.parametrize("module", ["dust_two_fluid", "dust_superparticles"])
def test_split_update_conserves_on_block_steps(module, rng):
    """Random mixtures in several bins, 30 substeps: every split update on block steps
    conserves momentum and kinetic plus thermal energy to round-off, partners included (the
    two-fluid drag with the forcing of eq. T8b; the super-particles' exponential update with
    back-reaction, less the momentum and work of the stepping grains' free change Delta a dt,
    which is no exchange)."""
    sim = _random_two_fluid(rng) if module == "dust_two_fluid" else _random_superparticles()
    calls = _record_split_updates(sim, module)
    sim._maybe_output(None, None)
    bins = set()
    for _ in range(30):
        sim.substep()
        sim._maybe_output(None, None)
        bins.update(np.unique(sim.clock.bins).tolist())
    calls = np.array(calls)
    partial = calls[calls[:, 0] < sim.state.n]
    momentum, energy = calls[:, 2].max(), calls[:, 3].max()
    print(
        f"{module} on block steps: {len(calls)} split updates, {len(partial)} with part of "
        f"the particles stepping (partners changed: up to {int(calls[:, 1].max())}); bins "
        f"{sorted(bins)}; max relative momentum change {momentum:.1e}, energy change "
        f"{energy:.1e} (threshold {ROUND_OFF:g})"
    )
    assert len(bins) >= MIN_BINS
    assert len(partial) > 0 and calls[:, 1].max() > 0
    assert momentum <= ROUND_OFF
    assert energy <= ROUND_OFF


# --- restart inside a block --------------------------------------------------------------------

RESTART_FIELDS = ("position", "velocity", "internal_energy", "smoothing_length", "density")


RESTARTS = {
    # two-fluid implicit drag, gas and dust in two bins
    "dust_two_fluid": (
        "dustybox",
        {"ndim": 1, "nx": 24, "drag_coefficient": 1000.0, "tmax": 0.1, "dtout": 0.05, **IMPLICIT},
        2,
    ),
    # one-fluid (its per-particle dv prediction step in the snapshot), bins 0-3
    "dust_one_fluid": (
        "dustyshock",
        {"method": "onefluid", "drag_coefficient": 1.0, "nx": 64, "tmax": 0.05, "dtout": 0.025},
        2,
    ),
    # super-particles, exponential update (a grain in uniform gas: one bin)
    "dust_superparticles": ("dustgrains", {"nx": 8, "stokes_number": 1.0, "tmax": 0.5}, 1),
}


MODULE_FIELDS = {
    "dust_two_fluid": ("stopping_time",),
    "dust_one_fluid": ("dust_fraction", "dust_fraction_s", "dust_velocity_difference"),
    "dust_superparticles": ("grain_stopping_time", "grain_relative_acceleration"),
}


@pytest.mark.parametrize("module", list(RESTARTS))
def test_restart_inside_a_block_is_bitwise(tmp_path, module):
    """A dust run on block steps, stopped by max_steps inside a block and resumed from that
    snapshot, ends bitwise where the uninterrupted run does."""
    setup, params, min_bins = RESTARTS[module]
    params = {**params, "timestepping": "individual", "progress": False}
    params.setdefault("dtout", params["tmax"] / 2)
    full = tmp_path / "full"
    ashfall.run(setup, out=full, **params)
    probe = Simulation(resolve_config(setup, **params))
    probe._maybe_output(None, None)
    while True:
        probe.substep()
        probe._maybe_output(None, None)
        if probe.clock.in_block and probe.step_count > 2:
            break
    assert len(_bins(probe)) >= min_bins
    stopped = tmp_path / "stopped"
    sim = ashfall.run(setup, out=stopped, max_steps=probe.step_count, **params)
    assert sim.clock.in_block
    again = tmp_path / "again"
    ashfall.run(setup, out=again, restart=ashfall.snapshots(stopped)[-1], max_steps=10**9)
    a = ashfall.load(ashfall.snapshots(full)[-1])
    b = ashfall.load(ashfall.snapshots(again)[-1])
    assert a.time == b.time and a.step_count == b.step_count
    for name in (*RESTART_FIELDS, *MODULE_FIELDS[module]):
        np.testing.assert_array_equal(a[name], b[name], err_msg=name)


def test_explicit_drag_momentum_over_a_block(rng):
    """The explicit drag on block steps: an inactive particle keeps the drag of its step's
    start, so the pair forces balance only between particles evaluated together, and
    momentum is conserved over a block to the time error (as hydro's forces are; global steps:
    round-off). Measured over one block of the random mixture, with and without the drag,
    beside the global steps; the assertions are on the global steps and on the bins."""
    drift = {}
    for label, timestepping, extra in (
        ("block", "individual", {}),
        ("block, no drag", "individual", {"dust_two_fluid.active": False}),
        ("global", "global", {}),
    ):
        sim = _random_two_fluid(
            np.random.default_rng(20261213),
            timestepping=timestepping,
            tmax=0.01,
            dtout=0.01,
            **{"dust_two_fluid.integrator": "explicit", **extra},
        )
        p0 = _momentum(sim.state)
        scale = float(np.sum(sim.state.m * np.sqrt(np.sum(sim.state.v**2, axis=1))))
        sim.run(None)
        drift[label] = float(np.abs(_momentum(sim.state) - p0).max()) / scale
        if label == "block":
            bins = _bins(sim)
    print(
        "explicit drag, one block of 0.01, |sum m v change| / sum m |v|: "
        + ", ".join(f"{k} {v:.2e}" for k, v in drift.items())
        + f" (threshold {ROUND_OFF:g} on global steps); bins {bins}"
    )
    assert len(bins) >= MIN_BINS
    assert drift["global"] <= ROUND_OFF
