"""Radiation checks that can fail (problems.md §2): the exchange through its transient, the
flux limiter in a thin and a thick front, energy conservation with moving gas, grad E against
the exact gradient of the sine, the implicit fluxes and the radiative shock's position and
intermediate state.

Each threshold is a module constant with where it comes from; the measured value is printed
beside it.
"""

from __future__ import annotations

import functools

import numpy as np
import pytest

from ashfall.analytic.radiation import exchange_equilibrium, exchange_ode
from ashfall.constants import C_CGS
from ashfall.setups import radiation_diffusion
from ashfall.validation.radiation import (
    GAS,
    radiation_module,
    shock_plateau,
    simulation,
    thin_front,
)

# --- thresholds ----------------------------------------------------------------------------
#: §2.2 through the transient: steps dt = max(1e-18 s, EXCHANGE_STEP_FRACTION t) (Phantom's
#: rule with 0.01 for its 0.05) up to EXCHANGE_COUPLING_TIMES times the gas coupling time
#: t_c = e_eq / (4 c kappa rho E_eq) (the e-folding time of the linearised exchange).
EXCHANGE_STEP_FRACTION = 0.01
EXCHANGE_COUPLING_TIMES = 10.0
#: Ours: max over every output of |e_gas - e_ODE| / e_ODE. The first-order (backward-Euler)
#: error of the local update at dt = 0.01 t is 2.2e-3 (cooling) and 1.7e-3 (heating); a coupling
#: rate 2% off (kappa_P 1.02 kappa) gives 4.4e-3 and 2.0e-2, above this bar
#: (test_exchange_transient_detects_a_wrong_coupling).
EXCHANGE_TRANSIENT_TOL = 3e-3
#: Ours: max over every output of |E - E_ODE| / max |E_ODE - E(0)| (E changes by the gas's
#: change only: ~1e-5 of itself). Measured 1.1e-3 and 1.6e-3; 2.2e-3 and 1.1e-2 when 2% off.
EXCHANGE_TRANSIENT_E_TOL = 2e-3
#: The coupling error the transient test must detect.
EXCHANGE_WRONG_COUPLING = 1.02

#: §2.5 / §2.1: in the optically thin front |F|/(cE) reaches the free-streaming limit, within
#: lambda(R) R at R = 10 (0.88, as the LP limiter gives it for a gradient length a tenth of
#: the mean free path), and never exceeds 1.
FRONT_FREE_STREAMING = 0.88
#: Ours: the same front at 1e5 times the opacity (mean free path 1e-3 cm, ~h/24) is in the
#: diffusion limit: |F|/(cE) = lambda R <= 0.1 everywhere (measured 5.4e-2) and
#: lambda >= 0.3 (1/3 - 10%).
FRONT_THICK_OPACITY_FACTOR = 1e5
FRONT_THICK_FLUX_RATIO = 0.1
FRONT_THICK_LAMBDA = 0.3
#: Particles whose finite-difference dE/dx is below -this (jump / h) must carry F_x > 0.
FRONT_SIGNIFICANT_SLOPE = 1e-2

#: §2.3 grad E against the exact gradient 0.1 xi0 rho0 k cos(kx), max error relative to the
#: amplitude: the SPH gradient's truncation error, second order on the lattice (measured
#: 9.2e-3, 2.3e-3, 5.8e-4 at 32, 64, 128 per unit length). Phantom's 1e-10 (test_radiation.f90,
#: checkvalbuf, absolute in code units where grad E ~ 1e-13) is a bound of ~1e3 times the
#: value itself; this one is relative.
GRAD_E_TOL_128 = 1e-3
#: §0: convergence order from two resolutions; second order for smooth problems.
GRAD_E_ORDER = 1.9

#: §2.8 (Phantom's test_implicit_matches_explicit: checkval, relative error per element
#: where |v| > 1e-6 (absolute otherwise), 1e-15). Here the same per element, with the switch
#: to the absolute branch at 1e-6 of the largest flux (so that it does not depend on units).
FLUX_MATCH_TOL = 1e-15

#: §2.6: shock position within 2h of the Rankine-Hugoniot (adiabatic) position.
SHOCK_POSITION_H = 2.0
#: §2.6: plateau density and temperature within 2% of the limit states; an intermediate
#: opacity lies strictly between the limits, by more than this on each side.
SHOCK_STATE_TOL = 0.02
#: The CI shock of tests/physics/test_radiation.py.
SHOCK_NX = 60
SHOCK_TMAX = 0.5
SHOCK_THICK_OPACITY = 40.0
SHOCK_INTERMEDIATE_OPACITY = 4e-3


#: Energy conservation with moving gas (the radiating sound wave below): the largest
#: |E_tot(t) - E_tot(0)| / E_tot(0) over one sound crossing, explicit scheme.
MOVING_ENERGY_TOL = 1e-6
#: The wave: velocity amplitude in units of the sound speed, particles per wavelength.
MOVING_AMPLITUDE = 0.05
MOVING_NX = 32
#: §2.3 (Phantom's test_radiation_diffusion, "dE/dt = 0"): sum m (v.a + du/dt + dxi/dt),
#: here relative to the sum of the terms' magnitudes, with moving gas.
ENERGY_RATE_TOL = 4e-9
#: Ours: |sum m a| relative to sum m |a| (round-off of a pairwise antisymmetric force).
MOMENTUM_RATE_TOL = 1e-12


# --- 2.2 exchange through the transient ----------------------------------------------------
@functools.cache
def _exchange_reference(rho, kappa, e_gas0, e_rad0, times, gamma, mu):
    """The stiff ODE at the outputs (the same for every integrator: computed once). It needs
    1e-4 of the bars: rtol 1e-9 (the default 1e-12 takes 20 s)."""
    return exchange_ode(rho, kappa, e_gas0, e_rad0, np.array(times), gamma, mu, rtol=1e-9)


def _exchange_transient(integrator, e_gas0, planck_ratio=1.0):
    """Thermal relaxation (1D, 8 particles: the box is uniform, one particle is the problem)
    stepped by the radiation module's own update through the first ten coupling times; the
    gas and radiation energy densities at every step against the stiff ODE."""
    sim = simulation(
        "thermal_relaxation",
        integrator=integrator,
        gas_energy_density=e_gas0,
        ndim=1,
        nx=8,
        **{"radiation.planck_ratio": planck_ratio},
    )
    rad = radiation_module(sim)
    s = sim.state
    p = sim.config.sections["setup"]
    to_cgs = sim.units.cgs_factor(M=1, L=-1, t=-2)
    # uniform to round-off: the sums' order follows the neighbour rows, which differ between
    # particles (4e-16 relative, far below the bars)
    assert np.ptp(s.rho) <= 1e-14 * s.rho[0]
    assert s.rho[0] * sim.units.cgs_factor(M=1, L=-3) == pytest.approx(p.rho, rel=1e-10)
    e_eq = exchange_equilibrium(p.rho, e_gas0, p.radiation_energy_density, p.gamma, p.mu)
    rad_eq = e_gas0 + p.radiation_energy_density - e_eq
    t_c = e_eq / (4.0 * C_CGS * p.opacity * p.rho * rad_eq)
    t_end = EXCHANGE_COUPLING_TIMES * t_c
    t, times, e_gas, e_rad = 0.0, [], [], []
    while t < t_end * (1.0 - 1e-14):
        dt = min(max(1e-18, EXCHANGE_STEP_FRACTION * t), t_end - t)
        rad.implicit_update(s, sim.nbrs, sim.box, dt)
        t += dt
        times.append(t)
        e_gas.append(s.u[0] * s.rho[0] * to_cgs)
        e_rad.append(s["radiation_energy"][0] * s.rho[0] * to_cgs)
    times = np.array(times)
    ref_gas, ref_rad = _exchange_reference(
        p.rho, p.opacity, e_gas0, p.radiation_energy_density, tuple(times), p.gamma, p.mu
    )
    err_gas = np.abs(np.array(e_gas) - ref_gas) / ref_gas
    err_rad = np.abs(np.array(e_rad) - ref_rad) / np.max(
        np.abs(ref_rad - p.radiation_energy_density)
    )
    return times / t_c, err_gas, err_rad


@pytest.mark.parametrize("integrator", ["explicit", "implicit"])
@pytest.mark.parametrize("e_gas0", [1e10, 1e2], ids=["cooling", "heating"])
def test_exchange_transient(integrator, e_gas0):
    """§2.2 at every output through the transient, not only once relaxed (Phantom checks the
    end state only, to 2e-15 against its own regression value)."""
    t, err_gas, err_rad = _exchange_transient(integrator, e_gas0)
    print(
        f"exchange {integrator} e0={e_gas0:g}: {len(t)} outputs to {t[-1]:.0f} t_c, "
        f"max e_gas err {err_gas.max():.2e} at t = {t[np.argmax(err_gas)]:.1e} t_c "
        f"(<= {EXCHANGE_TRANSIENT_TOL}), max E err {err_rad.max():.2e} "
        f"(<= {EXCHANGE_TRANSIENT_E_TOL})"
    )
    assert err_gas.max() <= EXCHANGE_TRANSIENT_TOL
    assert err_rad.max() <= EXCHANGE_TRANSIENT_E_TOL


@pytest.mark.parametrize("e_gas0", [1e10, 1e2], ids=["cooling", "heating"])
def test_exchange_transient_detects_a_wrong_coupling(e_gas0):
    """The transient bars fail for an exchange rate 2% off (kappa_P = 1.02 kappa_R against the
    ODE with kappa)."""
    _, err_gas, err_rad = _exchange_transient("explicit", e_gas0, EXCHANGE_WRONG_COUPLING)
    print(
        f"coupling x{EXCHANGE_WRONG_COUPLING}: e_gas err {err_gas.max():.2e}, E {err_rad.max():.2e}"
    )
    assert err_gas.max() > EXCHANGE_TRANSIENT_TOL
    assert err_rad.max() > EXCHANGE_TRANSIENT_E_TOL


# --- 2.5 flux limiter in a thin and a thick front --------------------------------------------
def _front_profile(front):
    """Gas particles of a thin_front-type run sorted in x: x, E, F_x, |F|/(c E), lambda, and
    the finite-difference dE/dx of the sorted profile (independent of the SPH gradient)."""
    sim = front["sim"]
    s = sim.state
    rad = radiation_module(sim)
    gas = s.ptype == GAS
    order = np.argsort(s.x[gas, 0])
    x = s.x[gas, 0][order]
    energy = (s.rho * s["radiation_energy"])[gas][order]
    flux = s["radiation_flux"][gas][order]
    ratio = np.linalg.norm(flux, axis=1) / (rad.c * energy)
    lam = s["flux_limiter"][gas][order]
    return x, energy, flux[:, 0], ratio, lam, np.gradient(energy, x)


def _check_down_the_gradient(x, energy, flux_x, slope, h):
    jump = energy.max() - energy.min()
    falling = slope < -FRONT_SIGNIFICANT_SLOPE * jump / h
    rising = slope > FRONT_SIGNIFICANT_SLOPE * jump / h
    assert falling.sum() >= 3
    assert np.all(flux_x[falling] > 0.0)
    assert np.all(flux_x[rising] < 0.0)
    return int(falling.sum())


def test_front_flux_limited_only_where_thin():
    """The LP limiter in the radiation front (§2.5, Phantom's radiation-pulse tube): F points
    down the profile's own (finite-difference) gradient; in the thin medium (kappa rho = 0.01
    cm^-1) |F|/(cE) reaches the free-streaming limit at the front and never exceeds 1; with
    the opacity 1e5 times higher (the thick limit) it stays far below 1, with lambda ~ 1/3."""
    thin = thin_front(1.0, nx=50)
    x, energy, flux_x, ratio, lam, slope = _front_profile(thin)
    falling = _check_down_the_gradient(x, energy, flux_x, slope, thin["h"])
    at = x[np.argmax(ratio)]
    print(
        f"thin front: max |F|/(cE) {ratio.max():.4f} at x = {at:.3f} (c t = {thin['ct']:.3f}; "
        f">= {FRONT_FREE_STREAMING}, <= 1); {falling} particles on the falling slope, F_x > 0"
    )
    assert FRONT_FREE_STREAMING <= ratio.max() <= 1.0
    # the free-streaming part is the front: within 3h of its half-way point... or ahead of it
    assert abs(at - thin["x_front"]) <= 3.0 * thin["h"] or at > thin["x_front"]

    from ashfall.physics.radiation.formulas import speed_of_light
    from ashfall.setups.thermal_relaxation import CGS

    c = speed_of_light(CGS)
    thick_sim = simulation(
        "radiation_pulse",
        profile="step",
        rho=0.025,
        opacity=0.4 * FRONT_THICK_OPACITY_FACTOR,
        amplitude=9.0,
        temperature=1072.0,
        limiter="on",
        exchange="on",
        nx=50,
        tmax=0.3 / c,
        **{"radiation.subcycle": True},
    )
    thick_sim.dtout = thick_sim.tmax
    thick_sim.run(None)
    h = float(np.median(thick_sim.state.h))
    x, energy, flux_x, ratio, lam, slope = _front_profile({"sim": thick_sim})
    falling = _check_down_the_gradient(x, energy, flux_x, slope, h)
    print(
        f"thick front (kappa x {FRONT_THICK_OPACITY_FACTOR:g}): max |F|/(cE) {ratio.max():.2e} "
        f"(<= {FRONT_THICK_FLUX_RATIO}), min lambda {lam.min():.4f} (>= {FRONT_THICK_LAMBDA}); "
        f"{falling} particles on the falling slope"
    )
    assert ratio.max() <= FRONT_THICK_FLUX_RATIO
    assert lam.min() >= FRONT_THICK_LAMBDA


# --- 2.3 grad E against the exact gradient ---------------------------------------------------
def _grad_e_error(nx):
    sim = simulation("radiation_diffusion", nx=nx)
    rad = radiation_module(sim)
    s = sim.state
    p = sim.config.sections["setup"]
    x = s.x[:, 0]
    k = radiation_diffusion.wavenumber(p)
    xi0 = radiation_diffusion.exact(p, 0.0, x)["xi0"]
    rho0 = radiation_diffusion.rho_code(p, sim.units)
    # the setup's h iteration gives every particle rho0: the exact E is rho0 xi
    assert np.max(np.abs(s.rho / rho0 - 1.0)) <= 1e-10
    diff_coef = rad.c * s["flux_limiter"] / (s["opacity"] * s.rho)
    grad_e = -s["radiation_flux"][:, 0] / diff_coef
    amplitude = p.amplitude * xi0 * rho0 * k
    exact_grad = amplitude * np.cos(k * x)
    assert np.all(s["radiation_flux"][:, 1:] == 0.0)
    return float(np.max(np.abs(grad_e - exact_grad)) / amplitude)


def test_grad_e_against_the_exact_gradient():
    """§2.3's instantaneous check of grad E, against 0.1 xi0 rho0 k cos(kx) itself, with the
    convergence order from 64 to 128 particles per unit length."""
    errors = {nx: _grad_e_error(nx) for nx in (32, 64, 128)}
    order = np.log2(errors[64] / errors[128])
    print(
        "grad E vs exact: "
        + ", ".join(f"nx {nx} {e:.2e}" for nx, e in errors.items())
        + f"; order {order:.2f} (>= {GRAD_E_ORDER}), nx 128 <= {GRAD_E_TOL_128}"
    )
    assert errors[128] <= GRAD_E_TOL_128
    assert order >= GRAD_E_ORDER
    assert np.log2(errors[32] / errors[64]) >= GRAD_E_ORDER


# --- 2.8 implicit fluxes equal the explicit ones ---------------------------------------------
def test_implicit_fluxes_equal_explicit_to_phantoms_tolerance():
    """§2.8 with Phantom's tolerance (test_implicit_matches_explicit: 1e-15, per element, with
    velocities as there) and its abs-or-rel rule."""
    sim = simulation("radiation_diffusion", nx=32)
    s = sim.state
    s.v[:, 0] = 0.1 * np.sin(2.0 * np.pi * (s.x[:, 0] + 0.5))
    sim.compute_derivatives()
    explicit = s["radiation_flux"].copy()
    implicit = radiation_module(sim).implicit_operator(s, sim.nbrs, sim.box)["flux"]
    scale = np.abs(explicit).max()
    assert scale > 0.0
    err = np.abs(implicit - explicit) / np.maximum(np.abs(explicit), 1e-6 * scale)
    print(f"implicit vs explicit flux, per element: {err.max():.2e} (<= {FLUX_MATCH_TOL})")
    assert err.max() <= FLUX_MATCH_TOL


# --- 2.6 radiative shock: position and the intermediate state --------------------------------
def test_radiative_shock_adiabatic_position():
    """§2.6: at kappa = 40 (the thick limit) the shock stands within 2h of the Rankine-Hugoniot
    position v_s t of the adiabatic jump."""
    r = shock_plateau(SHOCK_THICK_OPACITY, nx=SHOCK_NX, tmax=SHOCK_TMAX)
    x_exact = r["exact"]["shock_position_adiabatic"]
    tol = SHOCK_POSITION_H * r["h_upstream"]
    print(f"adiabatic shock: x_s {r['x_shock']:.4f}, exact {x_exact:.4f} (|.| <= {tol:.4f})")
    assert abs(r["x_shock"] - x_exact) <= tol


def test_radiative_shock_intermediate_strictly_between():
    """§2.6 "intermediate kappa gives states between the two": at kappa = 4e-3 the plateau's
    compression and temperature each lie strictly between the adiabatic and isothermal
    states, by more than the 2% to which either limit is met."""
    r = shock_plateau(SHOCK_INTERMEDIATE_OPACITY, nx=SHOCK_NX, tmax=SHOCK_TMAX)
    ad, iso = r["states"]["adiabatic"], r["states"]["isothermal"]
    tol = SHOCK_STATE_TOL
    print(
        f"kappa {SHOCK_INTERMEDIATE_OPACITY:g}: rho2/rho1 {r['compression']:.3f} in "
        f"({ad.compression * (1 + tol):.3f}, {iso.compression * (1 - tol):.3f}); "
        f"T2 {r['temperature']:.0f} in ({iso.temperature * (1 + tol):.0f}, "
        f"{ad.temperature * (1 - tol):.0f})"
    )
    assert ad.compression * (1 + tol) < r["compression"] < iso.compression * (1 - tol)
    assert iso.temperature * (1 + tol) < r["temperature"] < ad.temperature * (1 - tol)


# --- energy conservation with moving gas -----------------------------------------------------
def _radiating_wave(nx):
    """A standing sound wave, v = A c_s sin(2 pi x), in the periodic box of the sine set-up at
    rho = 1e-10 g/cm^3, T = 1e4 K (radiation and gas energies comparable), kappa = 1e3 cm^2/g
    (optically thick: tau = 56 per smoothing length), exchange on, limiter off (lambda = f =
    1/3, for which the continuum radiation force -(lambda/rho) grad E and work term
    -(grad v):P/rho conserve energy together), explicit (leapfrog) radiation, for one sound
    crossing (one period). Returns the largest and the final relative change of the total
    energy sum m (v^2/2 + u + xi), and the initial kinetic share."""
    sim = simulation(
        "radiation_diffusion",
        nx=nx,
        rho=1e-10,
        temperature=1e4,
        opacity=1e3,
        amplitude=0.0,
        exchange="on",
        limiter="off",
    )
    s = sim.state
    xi = s["radiation_energy"]
    # the radiation-stiffened sound speed the module adds to the signal speed
    c_s = float(np.sqrt((5.0 / 3.0) * (2.0 / 3.0) * s.u.mean() + (4.0 / 9.0) * xi.mean()))
    s.v[:, 0] = MOVING_AMPLITUDE * c_s * np.sin(2.0 * np.pi * s.x[:, 0])
    sim.compute_derivatives()

    def total():
        # the fields are looked up each time: the integrator may replace the arrays
        return float(np.sum(s.m * (0.5 * np.sum(s.v**2, axis=1) + s.u + s["radiation_energy"])))

    e0 = total()
    kinetic = float(np.sum(s.m * 0.5 * np.sum(s.v**2, axis=1))) / e0
    t_end = 1.0 / c_s
    sim.dt = sim.timestep()
    worst = 0.0
    while sim.time < t_end * (1.0 - 1e-12):
        sim.step(min(sim.dt, t_end - sim.time))
        sim.dt = sim.timestep()
        worst = max(worst, abs(total() - e0) / e0)
    return worst, abs(total() - e0) / e0, kinetic, sim.step_count


def test_radiation_force_is_the_work_terms_conjugate(rng):
    """Phantom's instantaneous energy check (test_radiation_diffusion: sum m (v.a + du/dt +
    dxi/dt) = 0 to 4e-9) where it can fail: moving gas on a disordered lattice (density
    varying by 30%), random xi, limiter off. The isotropic radiation pressure in the symmetric
    SPH form is the conjugate of the work term's difference-form div v, so the rates balance
    to round-off (measured 4e-17), and the force conserves momentum (the difference-form
    force -(lambda/rho) grad E alone gave 4.4e-3 and 1.0e-2 here)."""
    sim = simulation(
        "radiation_diffusion",
        nx=MOVING_NX,
        rho=1e-10,
        temperature=1e4,
        opacity=1e3,
        amplitude=0.0,
        exchange="on",
        limiter="off",
    )
    s = sim.state
    s["radiation_energy"][:] *= 1.0 + 0.3 * rng.uniform(-1.0, 1.0, s.n)
    s.v[:, 0] = 0.05 * rng.normal(size=s.n)
    s.x[:, 0] += 0.2 / MOVING_NX * rng.uniform(-1.0, 1.0, s.n)
    sim.compute_derivatives()
    d = sim.derivs
    disorder = np.ptp(s.rho) / s.rho.mean()
    v_dot_a = np.einsum("ij,ij->i", s.v, d.a)
    xi_rate = d.rates["radiation_energy"]
    terms = s.m * (v_dot_a + d.dudt + xi_rate)
    scale = np.sum(s.m * (np.abs(v_dot_a) + np.abs(d.dudt) + np.abs(xi_rate)))
    energy = abs(terms.sum()) / scale
    momentum = float(np.abs(np.sum(s.m[:, None] * d.a, axis=0)).max()) / np.sum(
        s.m * np.linalg.norm(d.a, axis=1)
    )
    print(
        f"density varies by {disorder:.2f}: energy rate {energy:.1e} (<= {ENERGY_RATE_TOL}), "
        f"momentum {momentum:.1e} (<= {MOMENTUM_RATE_TOL})"
    )
    assert disorder > 0.1
    assert energy <= ENERGY_RATE_TOL
    assert momentum <= MOMENTUM_RATE_TOL


def test_moving_gas_conserves_energy_per_sound_crossing():
    """The radiating sound wave conserves the total energy to 1e-6 over a sound crossing
    (measured 6e-7; the difference-form force -(lambda/rho) grad E gave 8.0e-6, its O(h^2)
    mismatch with the work term; without the force and work term 4.3e-7)."""
    worst, _, kinetic, steps = _radiating_wave(MOVING_NX)
    print(
        f"radiating wave nx {MOVING_NX}, kinetic share {kinetic:.1e}, {steps} steps: "
        f"max |dE|/E over a crossing {worst:.2e} (<= {MOVING_ENERGY_TOL})"
    )
    assert worst <= MOVING_ENERGY_TOL
