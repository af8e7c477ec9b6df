"""A Plummer (1911) sphere at rest: the force-accuracy problem of self-gravity (tmax 0)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ashfall.analytic.gravity import (
    plummer_acceleration,
    plummer_density,
    plummer_mass_fraction,
    plummer_potential,
)
from ashfall.config.spec import param
from ashfall.registry import register_setup
from ashfall.setups.base import InitialConditions, Setup
from ashfall.setups.common import CommonParams
from ashfall.state import Box, ParticleState
from ashfall.units import UnitSystem

#: G = 1 with code units of 1 cm and 1 g (time follows): a dimensionless gravity problem
G_ONE = UnitSystem.with_g_one(1.0, 1.0)


@dataclass(frozen=True)
class PlummerParams(CommonParams):
    ndim: int = param(3, "number of dimensions (gravity is 3D)", choices=(3,))
    nx: int = param(64, "unused (n sets the resolution)", lo=4, hi=100000)
    tmax: float = param(0.0, "end time; 0 computes the forces of the initial state only", lo=0.0)
    n: int = param(10000, "number of particles", lo=2, hi=100_000_000)
    scale_radius: float = param(1.0, "Plummer scale radius a", lo=0.0, lo_open=True)
    mass: float = param(
        1.0, "mass of the particles (the sphere inside r_max)", lo=0.0, lo_open=True
    )
    truncation: float = param(
        10.0, "truncation radius r_max in units of the scale radius", lo=1.0, hi=1000.0
    )
    seed: int = param(1, "seed of the random sampling", lo=0)


def _profile_mass(p: PlummerParams) -> float:
    """Total mass of the untruncated profile whose part inside r_max is ``p.mass``."""
    return p.mass / float(plummer_mass_fraction(p.truncation * p.scale_radius, p.scale_radius))


def build(p: PlummerParams, units) -> InitialConditions:
    """Positions drawn from M(<r) (inverse transform, Aarseth, Henon & Wielen 1974) up to
    r_max, isotropic directions; velocities zero (a cold sphere: the force tests need none,
    and a run from it is a collapse). h from the exact density, h = hfact (m / rho)^(1/3)."""
    rng = np.random.default_rng(p.seed)
    a = p.scale_radius
    r_max = p.truncation * a
    fmax = float(plummer_mass_fraction(r_max, a))
    f = rng.uniform(0.0, fmax, p.n)
    r = a / np.sqrt(f ** (-2.0 / 3.0) - 1.0)
    cos_t = rng.uniform(-1.0, 1.0, p.n)
    sin_t = np.sqrt(1.0 - cos_t * cos_t)
    ph = rng.uniform(0.0, 2.0 * np.pi, p.n)
    x = np.stack([r * sin_t * np.cos(ph), r * sin_t * np.sin(ph), r * cos_t], axis=1)
    m = p.mass / p.n
    rho = plummer_density(r, _profile_mass(p), a)
    h = p.hfact * (m / rho) ** (1.0 / 3.0)
    state = ParticleState(x, np.zeros_like(x), m, h, 0.0)
    # open boundaries; the box only frames the snapshots
    box = Box(3, lo=(-r_max,) * 3, hi=(r_max,) * 3, periodic=(False, False, False))
    return InitialConditions(state, box)


def exact_forces(p: PlummerParams, x):
    """Exact potential and acceleration at positions x (n, 3) inside r_max, for G = 1."""
    mass = _profile_mass(p)
    a = p.scale_radius
    r = np.sqrt(np.sum(np.asarray(x) ** 2, axis=1))
    return {
        "potential": plummer_potential(r, mass, a, 1.0, p.truncation * a),
        "gravitational_acceleration": plummer_acceleration(x, mass, a, 1.0),
    }


PLUMMER = register_setup(
    Setup(
        "plummer",
        "Plummer sphere at rest (self-gravity forces; tmax 0 allowed)",
        PlummerParams,
        ("gravity",),
        build,
        G_ONE,
    )
)
