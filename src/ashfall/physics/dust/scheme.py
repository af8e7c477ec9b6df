"""What the three dust modules (two-fluid, one-fluid, super-particles) share as modules."""

from __future__ import annotations

from ashfall.physics.base import PhysicsModule


class DustScheme(PhysicsModule):
    """A dust module: its ``active`` switch in the snapshot policy, and the scheme attributes
    of the snapshot (the scheme's name, the drag law, then :meth:`scheme_details`), none while
    it is switched off."""

    #: the neighbour rows the scheme reads beyond their own phase while it is on
    #: (``PhysicsModule.other_phase_rows``; None: every row whole)
    active_other_phase_rows: tuple | None = None

    @property
    def other_phase_rows(self):
        """None of the rows while switched off, else ``active_other_phase_rows``."""
        return self.active_other_phase_rows if self.params.active else ()

    def scheme_name(self) -> str:
        """The "Dust scheme" attribute."""
        raise NotImplementedError

    def scheme_details(self) -> dict:
        """The attributes that follow the scheme's name and drag law."""
        return {}

    def policy(self):
        return {self.name: int(self.params.active)}

    def scheme_attributes(self):
        if not self.params.active:
            return {}
        return {
            "Dust scheme": self.scheme_name(),
            "Dust drag law": self.params.law,
            **self.scheme_details(),
        }
