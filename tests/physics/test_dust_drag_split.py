"""The Strang split of the two-fluid implicit drag with the non-drag accelerations (eq. T8b).

With t_s << dt and a force on one phase only (pressure on the gas, gravity on the dust), the
drift must move the phases apart at the terminal velocity t_s Delta a: a split that applies
the drag alone lets them separate at Delta a dt/2 during the drift, which over-damps the
K = 1000 dustywave by the factor dt/(2 t_s) and settles dust too fast. The tests check the
split's pair update on a forced uniform mixture (terminal velocity, momentum and energy to
round-off), the K = 1000 dustywave's damping rate against the exact mode and its independence
of dt, and two-fluid dust settling against the terminal-velocity trajectory and the one-fluid
scheme.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from ashfall.analytic.dust import dustywave_dispersion_roots
from ashfall.config import resolve_config
from ashfall.physics.dust.two_fluid import TwoFluidDust
from ashfall.simulation import Simulation
from ashfall.validation import dust as dv
from ashfall.validation.superparticles import run_settling

#: momentum and energy of one forced update, relative to the largest term: round-off
ROUND_OFF = 1e-12
#: the forced uniform mixture's v_g - v_d after the split halves and the kicks, against the
#: terminal t_s Delta a at dt = 20 t_s: the pairs' relaxation weights are exact for a uniform
#: mixture up to the lattice's kernel-sum error (the directional normalisation makes it ~1e-8)
TOL_TERMINAL = 1e-3
#: K = 1000 dustywave at 64 per wavelength: damping rate within 25% of the exact mode's, and
#: changing by less than 10% when dt is halved (a splitting error scales with dt)
TOL_DAMPING = 0.25
TOL_DAMPING_DT = 0.10
#: two-fluid settling: layer height within 5% of the terminal-velocity trajectory (eq. R16)
#: and of the one-fluid (TVA) run
TOL_LAYER = 0.05
TOL_SCHEMES = 0.05


def _module(sim):
    return next(m for m in sim.modules if isinstance(m, TwoFluidDust))


def _uniform_mixture(K=1000.0):
    """A 1D dustybox at rest (D = 1, rho = 1 each phase), implicit drag with constant K."""
    config = resolve_config(
        "dustybox",
        progress=False,
        ndim=1,
        nx=32,
        drag_coefficient=K,
        **{"dust_two_fluid.integrator": "implicit"},
    )
    sim = Simulation(config)
    sim.state.v[:] = 0.0
    return sim


def test_forced_split_reaches_terminal_velocity_and_conserves():
    """Gas pushed by a uniform a_g, dust free: one step of split halves (eq. T8b) and kicks at
    dt = 20 t_s moves the phases apart at v_g - v_d = t_s a_g during the drift and leaves them
    so (the terminal velocity, exact for a uniform mixture); each half conserves momentum, and
    kinetic plus thermal energy, to round-off."""
    sim = _uniform_mixture()
    s, module = sim.state, _module(sim)
    gas = s.ptype == 0
    t_s = 0.5 / 1000.0  # rho_g rho_d/(K rho)
    dt = 20.0 * t_s
    accel = np.zeros((s.n, 3))
    accel[gas, 0] = 1.0
    errors = []
    heat = 0.0
    for kicked in (False, True):
        if kicked:
            s.v += accel * dt  # the two half kicks around the drift
        p0 = np.sum(s.m[:, None] * s.v, axis=0)
        module.implicit_update(s, sim.nbrs, sim.box, 0.5 * dt, accel=accel, kicked=kicked)
        report = module.last_update
        errors.append(np.abs(np.sum(s.m[:, None] * s.v, axis=0) - p0).max())
        errors.append(abs(report.heat + report.kinetic_energy_change) / abs(report.heat))
        heat += report.heat
        if not kicked:
            drift_dv = (s.v[gas, 0] + 0.5 * dt).mean() - s.v[~gas, 0].mean()
    dv_end = s.v[gas, 0].mean() - s.v[~gas, 0].mean()
    terminal = t_s * 1.0
    print(
        f"forced split at dt = 20 t_s: v_g - v_d in the drift {drift_dv:.6e}, at the end "
        f"{dv_end:.6e}, terminal {terminal:.6e} (threshold {TOL_TERMINAL:g} relative; the "
        f"drag alone would give {0.5 * dt:.3e} in the drift); momentum and energy errors "
        f"{max(errors):.1e} (threshold {ROUND_OFF:g}); heat of the step {heat:.3e}"
    )
    assert abs(drift_dv / terminal - 1.0) <= TOL_TERMINAL
    assert abs(dv_end / terminal - 1.0) <= TOL_TERMINAL
    assert max(errors) <= ROUND_OFF
    assert heat > 0.0


def _damping(courant, nx=64, integrator="implicit"):
    sim, times, amplitudes = dv.run_dustywave_mode(
        {
            "drag_coefficient": 1000.0,
            "nx": nx,
            "tmax": 2.0,
            "run.courant": courant,
            "dust_two_fluid.integrator": integrator,
        }
    )
    p = sim.config.sections["setup"]
    roots = dustywave_dispersion_roots(
        p.rho_gas, p.rho_gas * p.dust_to_gas, p.cs, 1000.0, 2.0 * math.pi
    )
    sound = roots[np.argmax(np.abs(roots.imag))]
    fit = dv.fit_damped_mode(times, amplitudes, -sound.real, abs(sound.imag))
    return fit.damping, -sound.real, sim.step_count


@pytest.mark.xfail(
    strict=True,
    reason="measured: damping 1.28x exact at Courant 0.3, 1.49x at 0.15, 1.75x at 0.075 (4.83x "
    "before the forced split): it grows as dt shrinks towards the semi-discrete scheme's 2.29x "
    "(explicit drag at dt < t_s), the pair drag's own over-damping where h > c_s t_s (LP12a, "
    "h/(c_s t_s) = 31), not a splitting error; at 128 per wavelength 1.031x and 1.046x at "
    "half the step (test_dustywave_k1000_bars_met_where_resolved)",
)
def test_dustywave_k1000_damping_and_step_independence():
    """K = 1000, D = 1, 64 per wavelength: the fitted damping rate of the gas-velocity mode
    within 25% of the exact mode's, and within 10% of the rate at half the time step. The
    split's own error (4.8x) is gone, and what is left is spatial; the split itself is checked
    by :func:`test_forced_split_reaches_terminal_velocity_and_conserves`."""
    _assert_damping_bars(64)


def _assert_damping_bars(nx):
    """The damping rate at Courant 0.3 within TOL_DAMPING of the exact mode's, and within
    TOL_DAMPING_DT of the rate at half the time step, at ``nx`` per wavelength."""
    damping, exact, steps = _damping(0.3, nx)
    half, _, steps_half = _damping(0.15, nx)
    change = abs(half / damping - 1.0)
    print(
        f"dustywave two-fluid K=1000, {nx}/wavelength: damping {damping:.4e} ({steps} steps) "
        f"vs exact {exact:.4e}, ratio {damping / exact:.4f} (threshold {TOL_DAMPING}); at dt/2 "
        f"{half:.4e} ({steps_half} steps), change {change:.4f} (threshold {TOL_DAMPING_DT})"
    )
    assert abs(damping / exact - 1.0) <= TOL_DAMPING
    assert change <= TOL_DAMPING_DT


#: the semi-discrete drag's excess damping falls at least as h^2 per doubling of the resolution
SEMI_DISCRETE_FALL = 4.0
#: the implicit rate at 64 per wavelength approaches the semi-discrete one as dt shrinks: its
#: distance to it at Courant 0.0375 at most half of that at 0.3 (a time error of first order
#: would give 8x; at dt >> t_s it saturates)
TOL_APPROACH = 0.5


def test_dustywave_k1000_over_damping_is_spatial():
    """The two-fluid drag with dt < t_s (explicit, no time error left) damps the K = 1000 mode
    2.29x at 64 per wavelength and 1.08x at 128: an excess that falls at fourth order (at least
    second is asserted), the double-hump pair drag's own where h > c_s t_s (LP12a). The implicit
    scheme at 64 per wavelength approaches this semi-discrete rate as dt shrinks, so its
    distance from the exact mode at 64 is not a splitting error (an ashfall bar; problems.md
    4.4)."""
    coarse, exact, _ = _damping(0.3, 64, "explicit")
    fine, _, _ = _damping(0.3, 128, "explicit")
    fall = (coarse / exact - 1.0) / (fine / exact - 1.0)
    implicit = {c: _damping(c)[0] for c in (0.3, 0.0375)}
    approach = abs(implicit[0.0375] - coarse) / abs(implicit[0.3] - coarse)
    print(
        f"K=1000 semi-discrete damping / exact: 64/wavelength {coarse / exact:.4f}, 128 "
        f"{fine / exact:.4f}, excess falls {fall:.1f}x (threshold {SEMI_DISCRETE_FALL:g}); "
        f"implicit at 64: {implicit[0.3] / exact:.3f} (Courant 0.3), {implicit[0.0375] / exact:.3f}"
        f" (0.0375), distance to the semi-discrete rate shrinks to {approach:.2f} of itself "
        f"(threshold {TOL_APPROACH})"
    )
    assert coarse > implicit[0.0375] > implicit[0.3] > exact
    assert fall >= SEMI_DISCRETE_FALL
    assert approach <= TOL_APPROACH


def test_dustywave_k1000_bars_met_where_resolved():
    """At 128 per wavelength (h/(c_s t_s) = 16) the damping-rate bars hold: within 25% of the
    exact mode and within 10% of the rate at half the time step."""
    _assert_damping_bars(128)


#: CI size of the settling slice: 8 gas particles per 2 H at the midplane, half an orbit of
#: relaxation, 4 orbits (the production runs, nx = 16 to 10 orbits, are validation rows)
SETTLE = {"nx": 8, "relax_orbits": 0.5, "tmax": 8.0 * math.pi}


@pytest.fixture(scope="module")
def settling_runs():
    return {
        method: run_settling(n_outputs=4, method=method, **SETTLE) for method in ("twofluid", "tva")
    }


def test_two_fluid_settling_follows_the_terminal_trajectory(settling_runs):
    """Two-fluid dust settling in the PL15 slice (midplane dt ~ 5 t_s): the height enclosing
    68% of the dust within 5% of eq. R16 at every orbit to 4 orbits."""
    run = settling_runs["twofluid"]
    print(
        f"two-fluid settling nx = 8: H68/H68_exact at orbits 1-4 "
        f"{np.round(run.height[1:] / run.exact[1:], 4)}, max error {run.max_error:.4f} "
        f"(threshold {TOL_LAYER}); {run.steps} steps"
    )
    assert run.max_error <= TOL_LAYER


@pytest.mark.xfail(
    strict=True,
    reason="measured at nx = 8: two-fluid / TVA heights differ by up to 6.5% (orbit 2) because "
    "the TVA on 160 mixture particles is itself 4.8% off eq. R16 (two-fluid: 3.0%); at the "
    "production nx = 16 (validation row) they differ by 3.0% at most over 10 orbits",
)
def test_two_fluid_and_one_fluid_settling_agree(settling_runs):
    """The two-fluid and the one-fluid (TVA) layer heights within 5% of each other."""
    two, one = settling_runs["twofluid"], settling_runs["tva"]
    worst = float(np.max(np.abs(two.height / one.height - 1.0)))
    print(
        f"settling nx = 8, two-fluid / TVA layer height at orbits 0-4 "
        f"{np.round(two.height / one.height, 4)}: max difference {worst:.4f} (threshold "
        f"{TOL_SCHEMES}); TVA against eq. R16 {one.max_error:.4f}"
    )
    assert worst <= TOL_SCHEMES
