"""Hydrodynamics validation (problems.md §H): Sod 1D/3D, the sound wave, Sedov-Taylor.

Each ``problem_*`` runs one problem at production resolution and returns one row per check,
``(problem, measured, threshold, passed, notes, png)``, writing its PNG into ``out``.
"""

from __future__ import annotations

import time

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from ashfall.analysis.norms import l1, l2, shock_radius_peak  # noqa: E402
from ashfall.config import resolve_config  # noqa: E402
from ashfall.setups import sedov, sod, soundwave  # noqa: E402
from ashfall.simulation import Simulation  # noqa: E402


def _run(setup, **params):
    sim = Simulation(resolve_config(setup, progress=False, **params))
    t0 = time.perf_counter()
    sim.run(None)
    return sim, time.perf_counter() - t0


def sod_errors(sim, window=0.4):
    s = sim.state
    gas = s.ptype == 0
    x = s.x[gas, 0]
    inside = np.abs(x) <= window
    ref = sod.exact(sim.config.sections["setup"], sim.time, x[inside])
    return {
        "density": l1(s.rho[gas][inside], ref["density"]),
        "velocity": l1(s.v[gas, 0][inside], ref["velocity_x"]),
        "pressure": l1(s["pressure"][gas][inside], ref["pressure"]),
    }


def sod_plot(sim, path, title):
    p = sim.config.sections["setup"]
    ref = sod.exact(p, sim.time)
    s = sim.state
    gas = s.ptype == 0
    fig, axes = plt.subplots(1, 3, figsize=(12, 3.5))
    for ax, (name, values, key) in zip(
        axes,
        (
            ("density", s.rho, "density"),
            ("velocity", s.v[:, 0], "velocity_x"),
            ("pressure", s["pressure"], "pressure"),
        ),
        strict=True,
    ):
        ax.plot(s.x[gas, 0], values[gas], ".", ms=2, label="ashfall")
        ax.plot(ref["x"], ref[key], "k-", lw=1, label="exact")
        ax.set_xlim(-0.5, 0.5)
        ax.set_xlabel("x")
        ax.set_title(name)
    axes[0].legend()
    fig.suptitle(title)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def problem_sod(ndim, out):
    rows = []
    resolutions = (512, 1024) if ndim == 1 else (256, 512)
    threshold = 1e-2 if ndim == 1 else 2e-2
    # 3D: Phantom's shock-test kernel (the cubic one's lattice instability, docs/hydro.md)
    kernel = {} if ndim == 1 else {"kernel": "quintic", "hfact": 1.0}
    errors = {}
    for nx in resolutions:
        sim, wall = _run("sod", ndim=ndim, nx=nx, **kernel)
        errors[nx] = sod_errors(sim)
        if nx == 512:
            sod_plot(sim, out / f"sod{ndim}d.png", f"Sod {ndim}D, nx = {nx}, t = {sim.time:g}")
            n = sim.state.n
    for name in ("density", "velocity", "pressure"):
        ratio = errors[resolutions[0]][name] / errors[resolutions[1]][name]
        rows.append(
            (
                f"Sod {ndim}D (N = {n}{', quintic, h_fact 1.0' if kernel else ''}), "
                f"L1({name}) at nx = 512",
                errors[512][name],
                f"≤ {threshold:g}, and falling ≥ 1.6× per doubling",
                errors[512][name] <= threshold and ratio >= 1.6,
                f"ratio {resolutions[0]}→{resolutions[1]}: {ratio:.2f}",
                f"sod{ndim}d.png",
            )
        )
    return rows


def problem_soundwave(out):
    resolutions = (32, 64, 128, 256)
    errors = []
    for nx in resolutions:
        # amplitude 1e-6: at 256 per wavelength the error of a 1e-4 wave already meets its own
        # nonlinear terms (~A relative), which are not part of the linear solution
        sim, _ = _run("soundwave", ndim=1, nx=nx, amplitude=1e-6)
        p = sim.config.sections["setup"]
        ref = soundwave.exact(p, sim.time, sim.state.x[:, 0])
        errors.append(l2(sim.state.v[:, 0], ref["velocity_x"]) / p.amplitude)
    orders = [np.log2(errors[i] / errors[i + 1]) for i in range(len(errors) - 1)]
    fig, ax = plt.subplots(figsize=(4.5, 3.5))
    ax.loglog(resolutions, errors, "o-", label="ashfall")
    ax.loglog(
        resolutions,
        errors[0] * (resolutions[0] / np.array(resolutions)) ** 2,
        "k--",
        label="second order",
    )
    ax.set_xlabel("particles per wavelength")
    ax.set_ylabel("L2(v) / A at t = 1")
    ax.legend()
    fig.tight_layout()
    fig.savefig(out / "soundwave.png", dpi=110)
    plt.close(fig)
    return [
        (
            "Sound wave 1D (A = 1e-6), order of L2(v) over " + ", ".join(map(str, resolutions)),
            min(orders),
            "≥ 1.9 each doubling (second order)",
            min(orders) >= 1.9,
            "orders " + ", ".join(f"{o:.2f}" for o in orders),
            "soundwave.png",
        )
    ]


def problem_sedov(out):
    rows = []
    for nx in (32, 64):
        sim, _ = _run("sedov", nx=nx)
        p = sim.config.sections["setup"]
        ref = sedov.exact(p, sim.time)
        r_sph = shock_radius_peak(sim.state)
        err = abs(r_sph / ref["shock_radius"] - 1)
        rows.append(
            (
                f"Sedov 3D, {nx}³, shock radius",
                err,
                "≤ 0.02",
                err <= 0.02,
                f"R = {r_sph:.4f} vs {ref['shock_radius']:.4f}",
                f"sedov{nx}.png",
            )
        )
        r = np.sqrt(np.sum(sim.state.x**2, axis=1))
        fig, ax = plt.subplots(figsize=(4.5, 3.5))
        ax.plot(r, sim.state.rho, ".", ms=1, alpha=0.3, label="ashfall")
        ax.plot(ref["r"], ref["density"], "k-", lw=1, label="Sedov–Taylor")
        ax.set_xlabel("r")
        ax.set_ylabel("density")
        ax.set_title(f"Sedov 3D, {nx}³, t = {sim.time:g}")
        ax.legend()
        fig.tight_layout()
        fig.savefig(out / f"sedov{nx}.png", dpi=110)
        plt.close(fig)
    return rows


#: The cold-gas blast of block time steps (docs/timesteps.md): Saitoh & Makino's test at
#: production size, one block to tmax.
COLD_BLAST = {"pressure": 1e-7, "tmax": 0.05, "dtout": 0.05}


def problem_sedov_cold(out, nx=64):
    """Sedov blast into gas at 1e-7 pressure, global and individual steps (with and without
    the limiter): shock radius, energy and particle updates."""
    from ashfall.io.log import total_energy

    runs = {}
    for name, extra in (
        ("global", {"timestepping": "global"}),
        ("individual", {"timestepping": "individual"}),
        ("no limiter", {"timestepping": "individual", "limiter_factor": 0}),
    ):
        sim = Simulation(resolve_config("sedov", nx=nx, progress=False, **COLD_BLAST, **extra))
        e0 = total_energy(sim)
        sim.run(None)
        p = sim.config.sections["setup"]
        exact = sedov.exact(p, sim.time)
        err = shock_radius_peak(sim.state) / exact["shock_radius"] - 1
        runs[name] = (sim, err, (total_energy(sim) - e0) / abs(e0))
    png = f"sedov_cold{nx}.png"
    fig, ax = plt.subplots(figsize=(4.5, 3.5))
    for name, (sim, _, _) in runs.items():
        r = np.sqrt(np.sum(sim.state.x**2, axis=1))
        ax.plot(r, sim.state.rho, ".", ms=1, alpha=0.3, label=name)
    ax.plot(exact["r"], exact["density"], "k-", lw=1, label="Sedov–Taylor")
    ax.set_xlabel("r")
    ax.set_ylabel("density")
    ax.set_title(f"Sedov into cold gas, {nx}³, t = {COLD_BLAST['tmax']:g}")
    ax.legend(markerscale=8)
    fig.tight_layout()
    fig.savefig(out / png, dpi=110)
    plt.close(fig)
    ratio = runs["global"][0].total_updates / runs["individual"][0].total_updates
    rows = []
    for name in ("global", "individual"):
        err = runs[name][1]
        rows.append(
            (
                f"Sedov into cold gas 3D, {nx}³, {name} steps, shock radius",
                abs(err),
                "≤ 0.02",
                abs(err) <= 0.02,
                f"error {err:+.4f}",
                png,
            )
        )
    err = runs["no limiter"][1]
    rows.append(
        (
            f"Sedov into cold gas 3D, {nx}³, individual steps without the limiter, shock radius",
            abs(err),
            "> 0.1 (visibly wrong)",
            abs(err) > 0.1,
            f"error {err:+.4f}",
            png,
        )
    )
    energy = runs["individual"][2]
    rows.append(
        (
            f"Sedov into cold gas 3D, {nx}³, individual steps, |ΔE/E| at t = 0.05",
            abs(energy),
            "≤ 1e-3",
            abs(energy) <= 1e-3,
            f"global steps {runs['global'][2]:+.2e}",
            png,
            # measured at 64^3: individual -1.49e-3, global -1.19e-3
            "at C_cour 0.3 the global leapfrog itself loses 1.2e-3 here, most of it in the "
            "blast's first steps (second order in dt); block steps add 3e-4",
        )
    )
    rows.append(
        (
            f"Sedov into cold gas 3D, {nx}³, particle updates global / individual",
            ratio,
            "≥ 5",
            ratio >= 5.0,
            f"{runs['global'][0].total_updates} / {runs['individual'][0].total_updates}",
            png,
        )
    )
    return rows
