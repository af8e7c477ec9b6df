"""Sod shock tube against the exact Riemann solution (docs/validation/problems.md §H.1, §H.2)."""

from __future__ import annotations

import numpy as np
import pytest

from ashfall.analysis.norms import l1
from ashfall.setups import sod

#: L1 bound on rho, v and p over x in [-0.4, 0.4] at t = 0.2, nx = 512 per unit length in
#: the left state (problems.md §H.1; Phantom's default resolution). In 3D the bar is 2e-2 at
#: nx = 512 (make validate, which also runs 256); CI runs 64 and 128, where the bar is that
#: one at first order in the spacing (the order the convergence check measures): 8e-2 at 128
#: would be the scaling of the 512 bar, and 4e-2, that of 2e-2 at 256, is used (problems.md §H.2).
L1_MAX_1D = 1e-2
L1_MAX_3D = 4e-2
#: Each error must fall by at least this factor when nx doubles (problems.md §H.1).
MIN_RATIO = 1.6
WINDOW = 0.4


def sod_errors(sim) -> dict:
    state = sim.state
    gas = state.ptype == 0
    x = state.x[gas, 0]
    inside = np.abs(x) <= WINDOW
    ref = sod.exact(sim.config.sections["setup"], sim.time, x[inside])
    return {
        "density": l1(state.rho[gas][inside], ref["density"]),
        "velocity": l1(state.v[gas, 0][inside], ref["velocity_x"]),
        "pressure": l1(state["pressure"][gas][inside], ref["pressure"]),
    }


@pytest.fixture(scope="module", params=("global", "individual"))
def sod_1d(run_setup, request):
    # both kinds of time step are held to the same bars
    mode = request.param
    return {
        nx: sod_errors(run_setup("sod", ndim=1, nx=nx, timestepping=mode)) for nx in (512, 1024)
    }


def test_sod_1d_accuracy(sod_1d):
    errors = sod_1d[512]
    print("Sod 1D nx=512 L1:", errors, "threshold", L1_MAX_1D)
    for name, err in errors.items():
        assert err <= L1_MAX_1D, f"L1({name}) = {err:.3e} > {L1_MAX_1D}"


def test_sod_1d_convergence(sod_1d):
    for name in sod_1d[512]:
        ratio = sod_1d[512][name] / sod_1d[1024][name]
        print(f"Sod 1D L1({name}) ratio 512->1024: {ratio:.2f}")
        assert ratio >= MIN_RATIO, f"L1({name}) fell only by {ratio:.2f}"


#: The 3D tube runs in the configuration of Phantom's own shock test: with the cubic kernel at
#: h_fact 1.2 the close-packed lattice of the unshocked states is unstable and its noise
#: limits convergence beyond nx = 256 (docs/hydro.md, "Lattice stability").
KERNEL_3D = {"kernel": "quintic", "hfact": 1.0}


@pytest.fixture(scope="module", params=("global", "individual"))
def sod_3d(run_setup, request):
    # nx = 64 and 128 at CI size (31k and 55k particles); 256 and 512 run in make validate
    mode = request.param
    return {
        nx: sod_errors(run_setup("sod", ndim=3, nx=nx, timestepping=mode, **KERNEL_3D))
        for nx in (64, 128)
    }


def test_sod_3d_slab(sod_3d):
    errors = sod_3d[128]
    print("Sod 3D nx=128 L1:", errors, "threshold", L1_MAX_3D)
    for name, err in errors.items():
        assert err <= L1_MAX_3D, f"L1({name}) = {err:.3e} > {L1_MAX_3D}"
    for name in errors:
        ratio = sod_3d[64][name] / sod_3d[128][name]
        print(f"Sod 3D L1({name}) ratio 64->128: {ratio:.2f}")
        assert ratio >= MIN_RATIO
