"""Sedov-Taylor point blast in a uniform periodic box (2D or 3D)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ashfall.analytic import SedovSolution
from ashfall.config.spec import param
from ashfall.kernels import Kernel
from ashfall.registry import register_setup
from ashfall.setups.base import InitialConditions, Setup
from ashfall.setups.common import CommonParams
from ashfall.setups.placing import cubic_lattice
from ashfall.state import Box, ParticleState
from ashfall.units import DIMENSIONLESS


@dataclass(frozen=True)
class SedovParams(CommonParams):
    ndim: int = param(3, "number of dimensions", choices=(2, 3))
    nx: int = param(32, "particles across the unit box", lo=4, hi=100000)
    tmax: float = param(
        0.05,
        "end time (the exact shock radius is 0.347 then for the defaults)",
        lo=0.0,
        lo_open=True,
    )
    energy: float = param(1.0, "blast energy", lo=0.0, lo_open=True)
    rho: float = param(1.0, "ambient density", lo=0.0, lo_open=True)
    pressure: float = param(1e-5, "ambient pressure", lo=0.0, lo_open=True)
    gamma: float = param(5.0 / 3.0, "adiabatic index", lo=1.0, hi=10.0, lo_open=True)
    blast_hfact: float = param(
        2.0,
        "smoothing length of the energy deposit in units of hfact/nx (Phantom's setup_sedov: 2)",
        lo=0.5,
        hi=10.0,
    )


def build(p: SedovParams, units) -> InitialConditions:
    """Lattice in [-0.5, 0.5]^ndim; the energy goes into the particles near the centre with the
    weights of a kernel of smoothing length h_blast = blast_hfact hfact/nx, twice the particles'
    h by default (as Phantom's setup_sedov), so that the blast spans two particle kernel radii.

    With h_blast = h the deposit spans one kernel radius (2.4 lattice spacings): u falls by
    three orders of magnitude between neighbouring shells and then to the ambient value, the
    conductivity moves heat across that edge within one Courant step, and the accelerations
    change by 40% (rms) in the first step, which the leapfrog turns into a 1e-3 energy error
    (docs/hydro.md, "Energy conservation of the leapfrog")."""
    ndim = p.ndim
    lo, hi = [-0.5] * 3, [0.5] * 3
    x = cubic_lattice(lo, hi, 1.0 / p.nx, ndim)
    n = len(x)
    mass = p.rho / n
    h = np.full(n, p.hfact / p.nx)
    kernel = Kernel(p.kernel, ndim)
    r = np.sqrt(np.sum(x**2, axis=1))
    h_blast = p.blast_hfact * p.hfact / p.nx
    weight = kernel.w(r, h_blast)
    u = np.full(n, p.pressure / ((p.gamma - 1.0) * p.rho))
    u += p.energy * weight / np.sum(mass * weight)
    state = ParticleState(x, np.zeros_like(x), mass, h, u)
    box = Box(
        ndim,
        lo=(-0.5, -0.5, -0.5 if ndim == 3 else 0.0),
        hi=(0.5, 0.5, 0.5 if ndim == 3 else 0.0),
        periodic=(True, True, True),
    )
    return InitialConditions(state, box, physics={"hydro": {"eos": "adiabatic", "gamma": p.gamma}})


def exact(p: SedovParams, t: float, r=None) -> dict:
    """Sedov-Taylor similarity solution (Sedov 1959; Kamm & Timmes 2007)."""
    r = np.linspace(0.0, 0.5, 1001) if r is None else np.asarray(r)
    if t <= 0.0:
        zero = np.zeros_like(r)
        return {
            "r": r,
            "density": zero + p.rho,
            "velocity_r": zero,
            "pressure": zero,
            "shock_radius": 0.0,
        }
    sol = SedovSolution(p.energy, p.rho, p.gamma, p.ndim)
    r_shock = sol.shock_radius(t)
    rho, v, pressure = sol.profiles(r, t)
    return {"r": r, "density": rho, "velocity_r": v, "pressure": pressure, "shock_radius": r_shock}


SEDOV = register_setup(
    Setup(
        "sedov",
        "Sedov-Taylor blast wave in a periodic box, 2D or 3D",
        SedovParams,
        ("hydro",),
        build,
        DIMENSIONLESS,
        exact,
    )
)
