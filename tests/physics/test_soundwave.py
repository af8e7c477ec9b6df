"""Linear sound wave: second-order convergence of the L2 error (problems.md §H.3)."""

from __future__ import annotations

import numpy as np
import pytest

from ashfall.setups import soundwave

#: Observed order over each doubling must be at least second (problems.md §H.3); 1.9 leaves room
#: only for the higher-order terms at the coarsest resolution.
MIN_ORDER = 1.9
RESOLUTIONS = (32, 64, 128)


def l2_velocity(run_setup, nx: int, timestepping: str = "global") -> float:
    sim = run_setup("soundwave", ndim=1, nx=nx, tmax=1.0, timestepping=timestepping)
    p = sim.config.sections["setup"]
    x = sim.state.x[:, 0]
    ref = soundwave.exact(p, sim.time, x)
    return float(np.sqrt(np.mean((sim.state.v[:, 0] - ref["velocity_x"]) ** 2)) / p.amplitude)


@pytest.mark.parametrize("timestepping", ["global", "individual"])
def test_soundwave_second_order(run_setup, timestepping):
    errors = [l2_velocity(run_setup, nx, timestepping) for nx in RESOLUTIONS]
    orders = [np.log2(errors[i] / errors[i + 1]) for i in range(len(errors) - 1)]
    print("sound wave L2/A:", errors, "orders:", orders)
    assert all(order >= MIN_ORDER for order in orders), orders
