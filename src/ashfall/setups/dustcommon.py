"""Pieces shared by the dust setups (dustybox, dustywave, dustyshock, dustydiffuse, dustgrains).

Not a setup itself: the isothermal inviscid gas of the linear dust tests, the gas and dust
particles of a two-phase state, and the physics sections that switch on the dust scheme a
setup's ``method`` names and switch off the other.
"""

from __future__ import annotations

import numpy as np

from ashfall.setups.placing import smoothing_length_guess
from ashfall.state import ParticleState
from ashfall.state.particles import PARTICLE_TYPES


def isothermal_inviscid_hydro(cs: float) -> dict:
    """The ``hydro`` section of an isothermal gas at sound speed ``cs`` without viscosity."""
    return {
        "eos": "isothermal",
        "cs": cs,
        "alpha": 0.0,
        "alpha_min": 0.0,
        "alpha_u": 0.0,
        "switch": "none",
    }


def two_phase_state(
    x_gas, x_dust, v_gas, v_dust, m_gas, m_dust, rho_gas, rho_dust, hfact, ndim, gas_type="gas"
) -> ParticleState:
    """Gas particles (type ``gas_type``) followed by dust particles, at rest but for the
    velocities ``v_gas``, ``v_dust`` along x, with smoothing lengths guessed from the masses
    and the densities ``rho_gas``, ``rho_dust`` (each a number or one value per particle)."""
    n_gas, n_dust = len(x_gas), len(x_dust)
    x = np.concatenate([x_gas, x_dust])
    v = np.zeros_like(x)
    v[:n_gas, 0] = v_gas
    v[n_gas:, 0] = v_dust
    mass = np.concatenate([np.broadcast_to(m_gas, n_gas), np.broadcast_to(m_dust, n_dust)])
    rho = np.concatenate([np.broadcast_to(rho_gas, n_gas), np.broadcast_to(rho_dust, n_dust)])
    ptype = np.concatenate(
        [np.full(n_gas, PARTICLE_TYPES[gas_type]), np.full(n_dust, PARTICLE_TYPES["dust"])]
    ).astype(np.int8)
    h = smoothing_length_guess(mass, rho, hfact, ndim)
    return ParticleState(x, v, mass, h, np.zeros(n_gas + n_dust), ptype)


def dust_scheme_physics(method: str, hydro: dict, drag: dict, run: dict | None = None) -> dict:
    """The physics sections of a run with the dust scheme of ``method``.

    ``twofluid``: ``dust_two_fluid`` with the drag parameters ``drag`` and the one-fluid module
    off; ``onefluid`` or ``tva``: ``dust_one_fluid`` with scheme ``full`` or ``tva`` and
    ``drag``, the two-fluid module off. ``run`` (if given) goes in beside ``hydro``.
    """
    physics = {"hydro": hydro}
    if run is not None:
        physics["run"] = run
    if method == "twofluid":
        physics["dust_two_fluid"] = dict(drag)
        physics["dust_one_fluid"] = {"active": False}
    else:
        physics["dust_one_fluid"] = {"scheme": "tva" if method == "tva" else "full", **drag}
        physics["dust_two_fluid"] = {"active": False}
    return physics
