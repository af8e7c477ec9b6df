"""Shared helpers for the test suite."""

from __future__ import annotations

import os

import numpy as np
import pytest


def pytest_configure(config):
    # `make test` runs two pytest workers (pytest-xdist) on a two-core machine: one numba
    # thread each keeps the cores from being oversubscribed, whose idle waits at the parallel
    # loops' barriers cost far more than the threads gain. NUMBA_NUM_THREADS stays as it was,
    # so a test that sets the thread count itself (up to that number) still can.
    if os.environ.get("PYTEST_XDIST_WORKER"):
        import numba

        numba.set_num_threads(1)


def _run_setup(name: str, **params):
    from ashfall.config import resolve_config
    from ashfall.simulation import Simulation

    params.setdefault("progress", False)
    sim = Simulation(resolve_config(name, **params))
    return sim.run(None)


@pytest.fixture(scope="session")
def run_setup():
    """Run a built-in setup to its tmax in memory (no output) and return the Simulation."""
    return _run_setup


@pytest.fixture
def rng():
    return np.random.default_rng(20261213)
