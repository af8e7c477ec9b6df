"""What a setup is: its parameters, physics, a builder and an optional exact solution."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

from ashfall.state import Box, ParticleState
from ashfall.units import UnitSystem


@dataclass
class InitialConditions:
    """What a setup's builder returns.

    Parameters
    ----------
    state : ParticleState
        Particles with positions, velocities, masses, smoothing-length guesses, u.
    box : Box
        Domain.
    physics : dict
        The setup's own choices for parameters of its physics modules (and of ``run``), by
        section then key, e.g. ``{"hydro": {"gamma": 1.4, "eos": "adiabatic"}}``. They replace
        the defaults; a value the user set explicitly wins over them.
    """

    state: ParticleState
    box: Box
    physics: dict = field(default_factory=dict)


@dataclass(frozen=True)
class Setup:
    """A built-in problem.

    Parameters
    ----------
    name : str
        Name used on the command line.
    summary : str
        One line for ``ashfall setups``.
    Params : type
        Frozen dataclass of the setup's parameters (made with ``ashfall.config.spec.param``),
        including the common ones ``ndim``, ``nx``, ``tmax``, ``kernel``, ``hfact``.
    physics : tuple of str
        Names of the physics modules the setup runs with.
    build : callable
        ``build(params, units) -> InitialConditions``.
    units : UnitSystem
        The code units of the setup.
    exact : callable, optional
        ``exact(params, t) -> dict`` of reference profiles (keys depend on the setup), built on
        ``ashfall.analytic``.
    after_step : callable, optional
        ``after_step(params, state) -> int``: a boundary condition applied at the end of every
        step (e.g. inflow: boundary particles that entered the domain become gas). It may
        change particle types but must depend on the state alone (restarts stay exact); it
        returns how many particles it changed, and the derivatives are recomputed if any.
    """

    name: str
    summary: str
    Params: type
    physics: tuple
    build: Callable
    units: UnitSystem
    exact: Callable | None = None
    after_step: Callable | None = None
