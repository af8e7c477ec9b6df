"""The engine's operator-split updates on block steps (docs/timesteps.md, "Split updates on
block steps"; the contract of ``PhysicsModule.implicit_update``).

A probe module records what the engine hands it: every pair with at least one stepping member
is credited with min(dt_a, dt_b). The steps of neighbours are nested (power-of-two bins on
their own grids), so over a block each pair's time must be covered exactly once: the credit of
every particle is then its number of neighbours times the block, whatever its bin. A second
field exchanges a quantity between the members of those pairs, antisymmetrically; it is an
evolved field with no rate, so a partner keeps its share only if the engine carries the change
into its half-step value (its closing kick would otherwise restore the value of its step's
start). The gas is a lattice at rest, so the pairs do not change during the block.
"""

from __future__ import annotations

import numpy as np
import pytest

from ashfall.config import resolve_config
from ashfall.physics.base import PhysicsModule
from ashfall.simulation import Simulation
from ashfall.state.particles import FieldSpec

#: The credit is a sum of a few hundred steps of powers of two of the block: exact up to the
#: rounding of the sums.
CREDIT_RTOL = 1e-12
#: An antisymmetric exchange conserves its total to rounding.
EXCHANGE_RTOL = 1e-12
#: The probe's criterion, in fractions of the block: long steps in one half of the box, short
#: ones in the other.
LONG, SHORT = 0.5, 0.125
#: Exchange rate of the probe (per unit time and pair), small enough to stay a perturbation.
RATE = 0.3


class SplitProbe(PhysicsModule):
    """Records the pair times of the split updates and exchanges a scalar over them."""

    name = "split_probe"
    block_steps = True

    def __init__(self, block: float, strang: bool, middle: float):
        self.block = block
        self.middle = middle
        self.operator_split = "strang" if strang else ""
        self.calls = 0
        self.stepping_counts = []

    def fields(self):
        return (
            FieldSpec("pair_time", 1, {"t": 1}, self.name, "time credited to the pairs"),
            FieldSpec("exchanged", 1, {}, self.name, "a conserved exchanged scalar", True),
        )

    def compute_derivatives(self, state, nbrs, box, derivs):
        # the exchanged field is evolved with a zero rate: only the split update changes it
        derivs.rate("exchanged", (state.n,))

    def timestep_particles(self, state, derivs, idx):
        return np.where(state.x[idx, 0] < self.middle, LONG, SHORT) * self.block

    def _pairs(self, state, nbrs, box):
        lengths = np.diff(nbrs.indptr)
        a = np.repeat(np.arange(state.n), lengths)
        b = nbrs.indices[: a.shape[0]].astype(np.int64)
        dx = state.x[a] - state.x[b]
        period = box.period_array()
        for k in range(3):
            if period[k] > 0:
                dx[:, k] -= period[k] * np.round(dx[:, k] / period[k])
        r = np.sqrt(np.sum(dx**2, axis=1))
        near = (a != b) & (r < 2.0 * state.h[a])
        return a[near], b[near]

    def implicit_update(self, state, nbrs, box, dt, stepping=None):
        assert stepping is not None, "the probe runs on block steps only"
        assert np.ndim(dt) == 1 and dt.shape == (state.n,)
        self.calls += 1
        self.stepping_counts.append(int(stepping.sum()))
        a, b = self._pairs(state, nbrs, box)
        counted = stepping[a] | stepping[b]
        a, b = a[counted], b[counted]
        dt_pair = np.minimum(dt[a], dt[b])
        np.add.at(state["pair_time"], a, dt_pair)
        q = state["exchanged"]
        flux = RATE * dt_pair * (q[b] - q[a])
        # the row of a holds b and the row of b holds a: each pair appears twice, once from
        # each side, so each side takes its own half of the antisymmetric flux
        np.add.at(q, a, flux)


def _probe_run(strang: bool, limiter_factor: float = 2.0):
    block = 0.01
    config = resolve_config(
        "uniformbox",
        nx=12,
        vrms=0.0,
        tmax=block,
        dtout=block,
        timestepping="individual",
        limiter_factor=limiter_factor,
        progress=False,
    )
    sim = Simulation(config)
    probe = SplitProbe(block, strang, middle=sim.box.lo_array[0] + 0.5 * sim.box.length[0])
    sim.state.add_field(probe.fields()[0], 0.0)
    rng = np.random.default_rng(7)
    sim.state.add_field(probe.fields()[1], 0.0)[:] = rng.uniform(0.0, 1.0, sim.state.n)
    sim.modules.append(probe)
    sim._implicit.append(probe)
    if strang:
        sim._strang.append(probe)
    sim._particle_criteria(np.arange(sim.state.n, dtype=np.int64))
    total0 = float(sim.state["exchanged"].sum())
    expected = np.bincount(probe._pairs(sim.state, sim.nbrs, sim.box)[0], minlength=sim.state.n)
    bins_seen = set()
    # one block, from t = 0 to the first output time (the run loop sets it when it writes t = 0)
    sim.next_output_time = block
    while sim.time < sim.tmax * (1 - 1e-12):
        sim.substep()
        bins_seen.update(np.unique(sim.clock.bins).tolist())
    return sim, probe, expected * block, total0, bins_seen


@pytest.mark.parametrize("strang", [False, True], ids=["after-kick", "strang"])
def test_every_pair_covered_once_per_block(strang):
    sim, probe, expected, _, bins_seen = _probe_run(strang)
    # the long and short steps and the limiter's band between them
    assert len(bins_seen) >= 3, bins_seen
    assert min(probe.stepping_counts) < sim.state.n  # some calls had partners
    np.testing.assert_allclose(sim.state["pair_time"], expected, rtol=CREDIT_RTOL)


def test_every_pair_covered_once_without_limiter():
    sim, _, expected, _, bins_seen = _probe_run(strang=True, limiter_factor=0)
    assert len(bins_seen) >= 2, bins_seen
    np.testing.assert_allclose(sim.state["pair_time"], expected, rtol=CREDIT_RTOL)


@pytest.mark.parametrize("strang", [False, True], ids=["after-kick", "strang"])
def test_partners_keep_their_share(strang):
    sim, _, _, total0, _ = _probe_run(strang)
    q = sim.state["exchanged"]
    assert np.ptp(q) > 0.0
    assert abs(q.sum() - total0) <= EXCHANGE_RTOL * abs(total0)
