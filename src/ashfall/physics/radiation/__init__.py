"""Radiation hydrodynamics by grey flux-limited diffusion (docs/radiation.md)."""

from ashfall.physics.radiation.module import (
    RADIATION_ENERGY,
    ImplicitRadiationWarning,
    Radiation,
    SolveReport,
)
from ashfall.physics.radiation.params import RadiationParams

__all__ = [
    "RADIATION_ENERGY",
    "ImplicitRadiationWarning",
    "Radiation",
    "RadiationParams",
    "SolveReport",
]
