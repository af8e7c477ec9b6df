"""Self-gravity (module ``gravity``): kernel-softened, tree with quadrupole nodes."""

from ashfall.physics.gravity.module import Gravity, GravityParams

__all__ = ["Gravity", "GravityParams"]
