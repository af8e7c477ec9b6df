"""Sod (1978) shock tube in 1, 2 or 3D (a thin periodic slab), with fixed boundary particles."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ashfall.analytic import solve_riemann
from ashfall.config.spec import param
from ashfall.kernels import Kernel
from ashfall.neighbours.density import initial_density
from ashfall.registry import register_setup
from ashfall.setups.base import InitialConditions, Setup
from ashfall.setups.common import CommonParams
from ashfall.setups.placing import CLOSE_PACKED_DY, CLOSE_PACKED_DZ, close_packed_lattice
from ashfall.state import Box, ParticleState
from ashfall.state.particles import PARTICLE_TYPES
from ashfall.units import DIMENSIONLESS


@dataclass(frozen=True)
class SodParams(CommonParams):
    nx: int = param(512, "particles per unit length in the left state", lo=4, hi=100000)
    rho_left: float = param(1.0, "left density", lo=0.0, lo_open=True)
    p_left: float = param(1.0, "left pressure", lo=0.0, lo_open=True)
    v_left: float = param(0.0, "left velocity")
    rho_right: float = param(0.125, "right density", lo=0.0, lo_open=True)
    p_right: float = param(0.1, "right pressure", lo=0.0, lo_open=True)
    v_right: float = param(0.0, "right velocity")
    gamma: float = param(1.4, "adiabatic index", lo=1.0, hi=10.0, lo_open=True)
    layers: int = param(
        0,
        "2D/3D: slab width in lattice rows of the sparser state (even; 0: "
        "the fewest the kernel allows)",
        lo=0,
        hi=10000,
    )
    smooth: float = param(
        2.0,
        "width of the initial pressure and velocity jump, in left-state spacings (0: a sharp jump)",
        lo=0.0,
        hi=20.0,
    )


def slab_layers(kernel_radius: float, hfact: float, open_ends_ndim: int = 0) -> int:
    """Lattice layers needed across twice the kernel support (+ the search skin).

    With open ends (``open_ends_ndim`` the dimension, 0 for none), the outermost particles
    see a half space, so their h grows by up to 2^(1/ndim) over the lattice value, and the
    periodic width must exceed twice their search radius too.
    """
    grow = 2.0 ** (1.0 / open_ends_ndim) if open_ends_ndim > 0 else 1.0
    return int(math.ceil(2.0 * kernel_radius * hfact * 1.1 * grow)) + 1


def tube(p, rho_left, rho_right, u_left, u_right, v_left, v_right):
    """Particles of a two-state tube on x in [-0.5, 0.5], interface at 0.

    Close-packed lattices of nearly equal particle mass (spacing ratio
    (rho_left/rho_right)^(1/ndim), as Phantom's set_shock); beyond each end, boundary particles
    (type ``boundary``) over twice the kernel support keep the far states fixed (as Phantom's
    ``iboundary`` particles). In 2D and 3D the tube is a periodic slab at least ``slab_layers``
    spacings of the sparser state wide, enough for the minimum image.
    """
    ndim = p.ndim
    radius = Kernel(p.kernel, ndim).radius
    dx_left = 1.0 / p.nx
    dx_right = dx_left * (rho_left / rho_right) ** (1.0 / ndim)
    dx_max = max(dx_left, dx_right)
    nlayer = slab_layers(radius, p.hfact)
    nwidth = slab_layers(radius, p.hfact, ndim)
    hi_t = [0.0, 0.0, 0.0]
    for axis, row in ((1, CLOSE_PACKED_DY), (2, CLOSE_PACKED_DZ)):
        if axis < ndim:
            rows = p.layers if p.layers > 0 else int(math.ceil(nwidth / row))
            hi_t[axis] = (rows + rows % 2) * row * dx_max
    lo_t = [0.0, 0.0, 0.0]
    width = hi_t[1] if ndim > 1 else 1.0
    depth = hi_t[2] if ndim > 2 else 1.0
    pieces = []
    regions = (
        (-0.5 - nlayer * dx_left, -0.5, dx_left, rho_left, u_left, v_left, "boundary"),
        (-0.5, 0.0, dx_left, rho_left, u_left, v_left, "gas"),
        (0.0, 0.5, dx_right, rho_right, u_right, v_right, "gas"),
        (0.5, 0.5 + nlayer * dx_right, dx_right, rho_right, u_right, v_right, "boundary"),
    )
    for x0, x1, dx, rho, u, v, kind in regions:
        pos = close_packed_lattice([x0, lo_t[1], lo_t[2]], [x1, hi_t[1], hi_t[2]], dx, ndim)
        volume = (x1 - x0) * width * depth
        mass = rho * volume / len(pos)
        h = p.hfact * (mass / rho) ** (1.0 / ndim)
        pieces.append((pos, mass, h, u, v, PARTICLE_TYPES[kind]))
    x = np.concatenate([pc[0] for pc in pieces])

    def per_particle(k):
        return np.concatenate([np.full(len(pc[0]), pc[k]) for pc in pieces])

    vel = np.zeros_like(x)
    vel[:, 0] = per_particle(4)
    state = ParticleState(
        x, vel, per_particle(1), per_particle(2), per_particle(3), per_particle(5).astype(np.int8)
    )
    box = Box(
        ndim,
        lo=(-0.5 - nlayer * dx_left, lo_t[1], lo_t[2]),
        hi=(0.5 + nlayer * dx_right, hi_t[1], hi_t[2]),
        periodic=(False, True, True),
    )
    return state, box


def fermi_step(x, left, right, width):
    """left + (right - left) / (1 + exp(-x / width)): a jump at 0 smoothed over ``width``
    (the profile of Phantom's shock set-up, fsmooth; sharp when width is 0)."""
    if width <= 0.0:
        return np.where(x < 0.0, left, right)
    arg = np.clip(-x / width, -700.0, 700.0)
    return left + (right - left) / (1.0 + np.exp(arg))


def build(p: SodParams, units) -> InitialConditions:
    """Equal-mass tube; u is set from the (smoothed) pressure step and the SPH density, so that
    the initial SPH pressure is the intended profile and the start-up wave that a sharp u jump
    launches across the smoothed density is absent."""
    state, box = tube(p, p.rho_left, p.rho_right, 0.0, 0.0, 0.0, 0.0)
    initial_density(state, box, Kernel(p.kernel, p.ndim), p.hfact)
    width = p.smooth / p.nx
    x = state.x[:, 0]
    state.v[:, 0] = fermi_step(x, p.v_left, p.v_right, width)
    state.u[:] = fermi_step(x, p.p_left, p.p_right, width) / ((p.gamma - 1.0) * state.rho)
    return InitialConditions(state, box, physics={"hydro": {"eos": "adiabatic", "gamma": p.gamma}})


def exact(p: SodParams, t: float, x=None) -> dict:
    """Exact Riemann solution (Toro 2009, ch. 4) on x in [-0.5, 0.5]."""
    x = np.linspace(-0.5, 0.5, 2001) if x is None else np.asarray(x)
    if t <= 0.0:
        rho = np.where(x < 0.0, p.rho_left, p.rho_right)
        v = np.where(x < 0.0, p.v_left, p.v_right)
        pressure = np.where(x < 0.0, p.p_left, p.p_right)
        return {
            "x": x,
            "density": rho,
            "velocity_x": v,
            "pressure": pressure,
            "internal_energy": pressure / ((p.gamma - 1.0) * rho),
        }
    sol = solve_riemann(p.rho_left, p.p_left, p.v_left, p.rho_right, p.p_right, p.v_right, p.gamma)
    rho, v, pressure = sol.sample(x, t)
    return {
        "x": x,
        "density": rho,
        "velocity_x": v,
        "pressure": pressure,
        "internal_energy": pressure / ((p.gamma - 1.0) * rho),
    }


SOD = register_setup(
    Setup(
        "sod",
        "Sod shock tube, 1D or a 3D slab, against the exact solution",
        SodParams,
        ("hydro",),
        build,
        DIMENSIONLESS,
        exact,
    )
)
