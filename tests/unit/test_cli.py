"""The command line (``ashfall.cli.main``), the conserved-quantities log and the progress bar."""

from __future__ import annotations

import dataclasses
import io
import sys
import types
from types import SimpleNamespace

import numpy as np
import pytest

from ashfall.cli import main
from ashfall.config import resolve_config
from ashfall.io.log import ConservationLog, conserved_quantities
from ashfall.io.phantom import read_phantom_dump
from ashfall.io.progress import ProgressBar
from ashfall.io.snapshot import write_snapshot
from ashfall.kernels import Kernel
from ashfall.state import Box, Derivatives, ParticleState
from ashfall.units import UnitSystem

PNG = b"\x89PNG\r\n\x1a\n"


def lattice_sim(setup="sod", ndim=1, n=32):
    """A uniform periodic lattice (density 1) as a Simulation-like object."""
    g = (np.arange(n) + 0.5) / n - 0.5
    if ndim == 1:
        x = np.zeros((n, 3))
        x[:, 0] = g
    else:
        x = np.zeros((n**ndim, 3))
        x[:, :ndim] = np.stack(np.meshgrid(*[g] * ndim, indexing="ij"), -1).reshape(-1, ndim)
    count = len(x)
    state = ParticleState(
        x,
        np.zeros_like(x),
        np.full(count, 1.0 / count),
        np.full(count, 1.2 / n),
        np.full(count, 2.5),
    )
    state.rho[:] = 1.0
    config = resolve_config(setup, ndim=ndim, nx=64)
    sections = dict(config.sections)
    sections["hydro"] = dataclasses.replace(sections["hydro"], gamma=1.4)
    config = dataclasses.replace(config, sections=sections)
    return SimpleNamespace(
        state=state,
        box=Box(ndim, lo=(-0.5,) * 3, hi=(0.5,) * 3, periodic=(True,) * 3),
        time=0.05,
        step_count=3,
        dt=1e-3,
        units=UnitSystem(),
        kernel=Kernel("cubic", ndim),
        hfact=1.2,
        config=config,
        modules=[SimpleNamespace(name="hydro", params=sections["hydro"])],
        derivs=Derivatives(count),
        snapshot_index=1,
        next_output_time=0.1,
        setup=None,
    )


@pytest.fixture(scope="module")
def snap1d(tmp_path_factory):
    path = tmp_path_factory.mktemp("run1d") / "snapshot_0000.hdf5"
    write_snapshot(path, lattice_sim("sod", 1, 64))
    return path


@pytest.fixture(scope="module")
def snap3d(tmp_path_factory):
    path = tmp_path_factory.mktemp("run3d") / "snapshot_0000.hdf5"
    write_snapshot(path, lattice_sim("sedov", 3, 12))
    return path


def bad(argv, capsys, *expected):
    """Run main(argv), expect exit status 2 and a one-line message containing ``expected``."""
    assert main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("ashfall: error:") or "usage:" in err
    if err.startswith("ashfall: error:"):
        assert "\n" not in err and "Traceback" not in err
    for text in expected:
        assert text in err
    return err


# --- setups and info ------------------------------------------------------------------------


def test_setups_lists_builtins(capsys):
    assert main(["setups"]) == 0
    out = capsys.readouterr().out
    for name in ("sod", "sedov", "soundwave"):
        assert any(line.split()[0] == name for line in out.splitlines())


def test_setups_name_lists_parameters(capsys):
    assert main(["setups", "sod"]) == 0
    out = capsys.readouterr().out
    assert "[setup]" in out and "[run]" in out and "[hydro]" in out
    nx = next(line for line in out.splitlines() if line.split()[:1] == ["nx"])
    assert "512" in nx and "[4, 100000]" in nx
    kernel = next(line for line in out.splitlines() if line.split()[:1] == ["kernel"])
    assert "one of cubic" in kernel
    assert any(line.split()[:1] == ["courant"] for line in out.splitlines())


def test_setups_unknown_name(capsys):
    bad(["setups", "sodd"], capsys, "unknown setup 'sodd'", "did you mean 'sod'")


def test_info(snap1d, capsys):
    assert main(["info", str(snap1d)]) == 0
    out = capsys.readouterr().out
    assert "time        0.05" in out and "ndim        1" in out
    assert "particles   64: gas 64" in out
    assert "kernel      cubic" in out and "hfact 1.2" in out
    assert "modules     hydro" in out
    assert "setup:nx = 64" in out and "hydro:gamma = 1.4" in out
    assert "length 1 cm" in out


# --- plot -----------------------------------------------------------------------------------


def test_plot_1d_with_exact_solution(snap1d, tmp_path, capsys):
    out = tmp_path / "plots"
    assert main(["plot", str(snap1d), "--out", str(out)]) == 0
    written = sorted(p.name for p in out.iterdir())
    assert written == sorted(
        f"snapshot_0000_{f}.png" for f in ("density", "velocity_x", "pressure", "internal_energy")
    )
    assert all((out / name).read_bytes()[:8] == PNG for name in written)
    assert capsys.readouterr().out.count(".png") == 4


def test_plot_3d_slice_projection_radial(snap3d, tmp_path):
    assert main(["plot", str(snap3d.parent), "--field", "density", "--out", str(tmp_path)]) == 0
    png = tmp_path / "snapshot_0000_density.png"
    assert png.read_bytes()[:8] == PNG


def test_plot_refusals_write_nothing(snap1d, tmp_path, capsys):
    out = tmp_path / "plots"
    bad(
        ["plot", str(snap1d), "--field", "densty", "--out", str(out)],
        capsys,
        "no field 'densty'",
        "did you mean 'density'",
    )
    bad(["plot", str(tmp_path / "nothing.hdf5"), "--out", str(out)], capsys, "nothing.hdf5")
    (tmp_path / "empty").mkdir()
    bad(["plot", str(tmp_path / "empty"), "--out", str(out)], capsys, "no snapshot_")
    assert not out.exists()


def test_plot_write_refused_gives_one_line_and_no_partial_file(
    snap1d, tmp_path, capsys, monkeypatch
):
    import errno
    import os

    from matplotlib.backends.backend_agg import FigureCanvasAgg

    def full_disk(self, path, *args, **kwargs):
        with open(path, "wb") as f:
            f.write(PNG)  # a partial file, then the disk is full
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC), path)

    monkeypatch.setattr(FigureCanvasAgg, "print_png", full_disk)
    out = tmp_path / "plots"
    assert main(["plot", str(snap1d), "--out", str(out)]) == 4
    err = capsys.readouterr().err.strip()
    assert "\n" not in err and "Traceback" not in err
    png = out / "snapshot_0000_density.png"
    assert err == f"ashfall: error: cannot write {png}: No space left on device"
    assert list(out.iterdir()) == []


def test_interpolated_maps_are_right():
    from ashfall.analysis.interpolate import render_projection, render_slice

    n = 12
    g = (np.arange(n) + 0.5) / n
    x = np.stack(np.meshgrid(g, g, g, indexing="ij"), -1).reshape(-1, 3)
    m, rho, h = np.full(len(x), 1.0 / len(x)), np.ones(len(x)), np.full(len(x), 1.2 / n)
    kernel = Kernel("cubic", 3)
    cut = render_slice(x, m, rho, h, rho, kernel, (0, 1, 0, 1), 24, z=0.5, periods=(1, 1))
    np.testing.assert_allclose(cut, 1.0, rtol=0.02)
    column = render_projection(x, m, rho, h, rho, kernel, (0, 1, 0, 1), 24, periods=(1, 1))
    np.testing.assert_allclose(column, 1.0, rtol=0.02)


# --- convert --------------------------------------------------------------------------------


def test_convert_to_phantom(snap1d, tmp_path, capsys):
    target = tmp_path / "sod_00000"
    assert main(["convert", str(snap1d), "--to", "phantom", "--out", str(target)]) == 0
    assert capsys.readouterr().out.strip() == str(target)
    header, blocks = read_phantom_dump(target)
    assert header["nparttot"] == 64 and header["nblocks"] == 1
    assert len(blocks[0]["x"]) == 64


def test_convert_refusals(snap1d, tmp_path, capsys):
    bad(["convert", str(snap1d), "--to", "gadget"], capsys, "invalid choice")
    bad(["convert", str(tmp_path / "none.hdf5"), "--to", "phantom"], capsys, "none.hdf5")
    bad(
        ["convert", str(snap1d), "--to", "phantom", "--out", str(tmp_path / "no" / "d")],
        capsys,
        "does not exist",
    )


# --- run ------------------------------------------------------------------------------------


@pytest.fixture
def fake_api(monkeypatch):
    """Stand in for ashfall.api, recording what the CLI passes to run_from_cli."""
    calls = []
    module = types.ModuleType("ashfall.api")

    def run_from_cli(setup, overrides, out, restart, overwrite=False):
        calls.append((setup, overrides, out, restart))
        return types.SimpleNamespace(stopped_by_signal=False)

    module.run_from_cli = run_from_cli
    monkeypatch.setitem(sys.modules, "ashfall.api", module)
    import ashfall

    monkeypatch.setattr(ashfall, "api", module, raising=False)
    return calls


def test_run_passes_checked_arguments(fake_api, tmp_path):
    out = str(tmp_path / "run")
    assert main(["run", "sod", "--set", "nx=64", "--set", "hydro.alpha=0.5", "--out", out]) == 0
    assert fake_api == [("sod", ["nx=64", "hydro.alpha=0.5"], out, None)]


def test_run_restart_checks_snapshot(fake_api, snap1d, snap3d, tmp_path, capsys):
    assert main(["run", "sod", "--restart", str(snap1d), "--out", str(tmp_path)]) == 0
    assert fake_api[-1][3] == str(snap1d)
    bad(["run", "sod", "--restart", str(snap3d)], capsys, "setup 'sedov'", "not 'sod'")
    bad(["run", "sod", "--restart", str(tmp_path / "gone.hdf5")], capsys, "gone.hdf5")
    assert len(fake_api) == 1


@pytest.mark.parametrize(
    "argv, expected",
    [
        (["run", "sod", "--set", "nxx=3"], ["'nxx'", "did you mean 'nx'", "[4, 100000]"]),
        (["run", "sod", "--set", "courant=2"], ["courant = 2", "out of range", "(0, 1]"]),
        (["run", "sod", "--set", "kernel=cubik"], ["one of cubic", "did you mean 'cubic'"]),
        (["run", "sod", "--set", "nx=many"], ["nx = many", "integer"]),
        (["run", "sod", "--set", "nx"], ["KEY=VALUE"]),
        (["run", "sodd"], ["unknown setup 'sodd'", "did you mean 'sod'"]),
        (["run", "missing.toml"], ["missing.toml", "not found"]),
        (["run"], ["usage"]),
    ],
)
def test_run_bad_input_exits_2_and_writes_nothing(fake_api, tmp_path, capsys, argv, expected):
    out = tmp_path / "out"
    bad([*argv, "--out", str(out)] if len(argv) > 1 else argv, capsys, *expected)
    assert not out.exists() and fake_api == []


def test_run_bad_toml_line(fake_api, tmp_path, capsys):
    params = tmp_path / "sod.toml"
    params.write_text('setup = "sod"\nnx = 64\n[hydro]\nalpha = 20\n')
    bad(["run", str(params), "--out", str(tmp_path / "o")], capsys, "line 4", "alpha", "[0, 10]")
    params.write_text('setup = "sod"\nnx = = 64\n')
    bad(["run", str(params), "--out", str(tmp_path / "o")], capsys, "invalid TOML", "line 2")
    assert not (tmp_path / "o").exists()


# --- log and progress -----------------------------------------------------------------------


def test_conservation_log(tmp_path):
    sim = lattice_sim("sod", 1, 16)
    sim.state.v[:, 0] = 2.0
    sim.state.x[:, 1] = 1.0  # a lever arm, for L_z
    path = tmp_path / "conserved.log"
    with ConservationLog(path, UnitSystem(length=2.0, mass=3.0, time=5.0)) as log:
        log.write(sim, {"E_rad": 0.5})
        sim.step_count, sim.time = 4, 0.06
        log.write(sim, {"E_rad": 0.25})
    lines = path.read_text().splitlines()
    header = lines[0].split()[1:]
    assert header[:4] == ["time[5*s]", "step", "dt[5*s]", "mass[3*g]"]
    assert header[-3:] == ["E_rad[0.48*erg]", "E_tot[0.48*erg]", "updates"]  # 3 g (2 cm / 5 s)^2
    rows = np.loadtxt(path)
    assert rows.shape == (2, len(header))
    col = {name.split("[")[0]: rows[:, i] for i, name in enumerate(header)}
    assert list(col["step"]) == [3, 4]
    assert list(col["updates"]) == [sim.state.n] * 2
    np.testing.assert_allclose(col["mass"], 1.0)
    np.testing.assert_allclose(col["p_x"], 2.0)
    np.testing.assert_allclose(col["L_z"], -2.0)
    np.testing.assert_allclose(col["E_kin"], 2.0)
    np.testing.assert_allclose(col["E_therm"], 2.5)
    np.testing.assert_allclose(col["E_tot"], [5.0, 4.75])
    with ConservationLog(path, append=True) as log:  # a restart appends, header kept
        log.write(sim, {"E_rad": 0.0})
    assert path.read_text().count("#") == 1 and len(path.read_text().splitlines()) == 4
    q = conserved_quantities(sim.state)
    assert q["mass"] == pytest.approx(1.0)


def test_progress_bar_only_on_terminals():
    stream = io.StringIO()
    bar = ProgressBar(1.0, stream=stream)
    bar.update(SimpleNamespace(time=0.5, step_count=10, state=SimpleNamespace(n=100)))
    bar.close()
    assert stream.getvalue() == ""
    bar = ProgressBar(2.0, stream=stream, force=True, min_interval=0.0)
    bar.update(time=0.5, step=10, n=100)
    bar.update(time=2.0, step=20, n=100)
    bar.close()
    text = stream.getvalue()
    assert "\r[" in text and "25.0%" in text and "100.0%" in text and "step 20" in text
    assert "particle-updates/s" in text and "ETA" in text and text.endswith("\n")
