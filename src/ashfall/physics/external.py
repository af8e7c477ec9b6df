"""External (fixed) gravitational fields: module ``external_gravity``.

One field for now, the vertical gravity of a thin disc in a local (shearing-box) slice,
g = -Omega^2 (z - z_mid) along one axis (``vertical_harmonic``): the linearised vertical
component of the star's gravity at distance R, Omega the Keplerian frequency there
(Price & Laibe 2015, MNRAS 451, 813, sec. 4.4, the dust-settling test; Phantom's
``setup_dustsettle.f90`` runs it with an external vertical disc force). docs/dust.md, section
"Dust settling", eq. S8.

The module adds its acceleration into ``derivs.a`` of the particle types it acts on, so any
module that reads the accelerations (the super-particle drag reads them to remove the
relative non-drag acceleration from the kicks) must come after it in the setup's physics list.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ashfall.config.spec import param
from ashfall.physics.base import PhysicsModule
from ashfall.registry import register_physics
from ashfall.state.particles import PARTICLE_TYPES

FIELDS = ("vertical_harmonic",)
TARGETS = ("all", "gas", "dust")


@dataclass(frozen=True)
class ExternalGravityParams:
    """The external field (config section ``[external_gravity]``)."""

    field: str = param(
        "vertical_harmonic",
        "the field: vertical_harmonic, g = -Omega^2 (z - z_mid)",
        choices=FIELDS,
    )
    omega: float = param(1.0, "Omega of the vertical oscillation, code units", lo=0.0)
    axis: int = param(2, "coordinate axis of 'vertical' (0 x, 1 y, 2 z)", choices=(0, 1, 2))
    midplane: float = param(0.0, "z_mid, the height where g = 0, code units")
    acts_on: str = param(
        "all",
        "particle types that feel the field (dust: test grains in uniform gas)",
        choices=TARGETS,
    )
    dt_factor: float = param(
        0.05, "time step dt <= dt_factor / Omega", lo=0.0, hi=1.0, lo_open=True
    )


@register_physics("external_gravity")
class ExternalGravity(PhysicsModule):
    """A fixed external gravitational field (docs/dust.md eq. S8).

    Parameters
    ----------
    params : ExternalGravityParams
        The field, its Omega and axis, and the particle types it acts on.
    """

    Params = ExternalGravityParams
    # a force per particle: no neighbours, so no halo; on block steps the active rows only
    other_phase_rows = ()
    block_steps = True
    halo_fields = ()

    def __init__(self, params: ExternalGravityParams, *, ndim, kernel, units):
        super().__init__(params, ndim=ndim, kernel=kernel, units=units)
        if params.axis >= ndim:
            raise ValueError(
                f"external_gravity.axis = {params.axis} is not a coordinate of a {ndim}D run"
            )

    def _mask(self, state) -> np.ndarray:
        """Particles that feel the field and move (boundary particles are held)."""
        target = self.params.acts_on
        if target == "all":
            return state.active_mask() & (state.ptype != PARTICLE_TYPES["sink"])
        return state.ptype == PARTICLE_TYPES[target]

    def acceleration(self, state) -> np.ndarray:
        """g of every particle, shape (n, 3) (zero for those it does not act on)."""
        p = self.params
        g = np.zeros((state.n, 3))
        mask = self._mask(state)
        g[mask, p.axis] = -(p.omega**2) * (state.x[mask, p.axis] - p.midplane)
        return g

    def compute_derivatives(self, state, nbrs, box, derivs):
        active = derivs.active
        if active.shape[0] == state.n:
            derivs.a += self.acceleration(state)
        else:
            derivs.a[active] += self.acceleration(state)[active]

    def timestep(self, state, derivs):
        if self.params.omega <= 0.0:
            return math.inf
        return self.params.dt_factor / self.params.omega

    def energies(self, state):
        """Potential energy sum m Omega^2 (z - z_mid)^2 / 2 of the particles it acts on."""
        p = self.params
        mask = self._mask(state)
        dz = state.x[mask, p.axis] - p.midplane
        return {"external_potential": 0.5 * p.omega**2 * float(np.sum(state.m[mask] * dz * dz))}

    def scheme_attributes(self):
        p = self.params
        return {"External gravity": f"{p.field}, Omega = {p.omega}, axis {p.axis}, on {p.acts_on}"}
