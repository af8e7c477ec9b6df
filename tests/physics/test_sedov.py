"""3D Sedov-Taylor blast: shock radius against the similarity solution (problems.md §H.4)."""

from __future__ import annotations

import pytest

from ashfall.analysis.norms import shock_radius_peak
from ashfall.setups import sedov

#: Relative error of the shock radius at >= 30^3 particles (docs/validation/problems.md §H.4).
RADIUS_TOL = 0.02


@pytest.mark.parametrize("timestepping", ["global", "individual"])
def test_sedov_shock_radius(run_setup, timestepping):
    sim = run_setup("sedov", nx=32, timestepping=timestepping)
    p = sim.config.sections["setup"]
    r_exact = sedov.exact(p, sim.time)["shock_radius"]
    r_sph = shock_radius_peak(sim.state)
    print(f"Sedov shock radius {r_sph:.4f} vs {r_exact:.4f}")
    assert abs(r_sph / r_exact - 1) <= RADIUS_TOL
