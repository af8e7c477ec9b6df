"""Snapshots: round trip, bitwise restart data, the SWIFT layout as yt and swiftsimio read it,
and the Phantom export."""

from __future__ import annotations

import dataclasses
import os
import re
import shutil
import subprocess
from types import SimpleNamespace

import h5py
import numpy as np
import pytest
import sarracen  # a test dependency: the Phantom export is checked with the reader users have

from ashfall.config import resolve_config
from ashfall.io.phantom import PhantomExportError, read_phantom_dump, write_phantom_dump
from ashfall.io.snapshot import (
    SnapshotError,
    UnknownFieldError,
    load,
    read_restart,
    snapshots,
    write_snapshot,
)
from ashfall.kernels import Kernel
from ashfall.physics.dust.two_fluid import TwoFluidDustParams
from ashfall.simulation import Simulation
from ashfall.state import Box, Derivatives, ParticleState
from ashfall.state.particles import FieldSpec
from ashfall.units import UnitSystem

UNITS = UnitSystem(length=1.5e13, mass=2.0e33, time=3.0e7)
# yt 4.4.3 calls int() on the length-1 Header/Dimension array (numpy >= 2.4 makes it an error)
YT_INT_WARNING = "ignore:Conversion of an array with ndim > 0:DeprecationWarning"

ALPHA = FieldSpec("alpha", 1, {}, "hydro", "Artificial viscosity parameter", evolved=True)
PRESSURE = FieldSpec("pressure", 1, {"M": 1, "L": -1, "t": -2}, "hydro", "Gas pressure")
FLUX = FieldSpec("radiation_flux", 3, {"M": 1, "t": -3}, "radiation", "Radiation flux")


def fake_sim(ndim=3, n=400, *, lo=-0.5, periodic=True, seed=7):
    """A Simulation-like object with a real ParticleState of every particle type."""
    rng = np.random.default_rng(seed)
    x = np.zeros((n, 3))
    x[:, :ndim] = rng.uniform(lo, lo + 1.0, (n, ndim))
    v = np.zeros((n, 3))
    v[:, :ndim] = rng.normal(size=(n, ndim))
    ptype = np.zeros(n, dtype=np.int8)
    ptype[::9] = 3  # boundary
    ptype[4::11] = 1  # dust
    m = np.where(ptype == 1, 0.5, 1.0) / n
    h = rng.uniform(0.8, 1.2, n) * 1.2 * n ** (-1.0 / ndim)
    state = ParticleState(
        x, v, m, h, rng.uniform(1.0, 2.0, n), ptype, ids=rng.permutation(n).astype(np.uint64) + 10
    )
    state.rho[:] = rng.uniform(0.5, 1.5, n)
    state.omega[:] = rng.uniform(0.9, 1.1, n)
    state.add_field(ALPHA, rng.uniform(size=n))
    state.add_field(PRESSURE, rng.uniform(size=n))
    state.add_field(FLUX, rng.normal(size=(n, 3)))
    derivs = Derivatives(n)
    derivs.a[:] = rng.normal(size=(n, 3))
    derivs.dudt[:] = rng.normal(size=n)
    derivs.rate("alpha", (n,))[:] = rng.normal(size=n)
    config = (
        resolve_config("sod", ndim=1, nx=64) if ndim == 1 else resolve_config("sedov", ndim=ndim)
    )
    sections = dict(config.sections)
    sections["hydro"] = dataclasses.replace(sections["hydro"], gamma=1.4, alpha=0.75)
    config = dataclasses.replace(config, sections=sections)
    modules = [SimpleNamespace(name="hydro", params=sections["hydro"])]
    box = Box(ndim, lo=(lo,) * 3, hi=(lo + 1.0,) * 3, periodic=(periodic,) * 3)
    return SimpleNamespace(
        state=state,
        box=box,
        time=0.1 + 1e-17 * 3,
        step_count=17,
        dt=1.0 / 3.0 * 1e-3,
        units=UNITS,
        kernel=Kernel("quintic", ndim),
        hfact=1.0,
        config=config,
        modules=modules,
        derivs=derivs,
        snapshot_index=4,
        next_output_time=0.2,
        setup=None,
    )


@pytest.fixture(scope="module")
def written(tmp_path_factory):
    """Snapshots of 1D (shifted, open), 2D and 3D (periodic from 0: unshifted) fake runs."""
    root = tmp_path_factory.mktemp("snaps")
    out = {}
    for ndim, lo, periodic in ((1, -0.5, False), (2, -0.5, True), (3, 0.0, True)):
        sim = fake_sim(ndim, lo=lo, periodic=periodic)
        path = root / f"snapshot_000{ndim}.hdf5"
        write_snapshot(path, sim)
        out[ndim] = (sim, path)
    return out


# --- round trip -----------------------------------------------------------------------------


@pytest.mark.parametrize("ndim", [1, 2, 3])
def test_round_trip_every_field_identical(written, ndim):
    sim, path = written[ndim]
    snap = load(path)
    st = sim.state
    for name in (
        "position",
        "velocity",
        "mass",
        "smoothing_length",
        "density",
        "internal_energy",
        "alpha",
        "pressure",
        "radiation_flux",
    ):
        assert np.array_equal(snap[name], st[name]), name
        assert snap[name].dtype == np.float64
    assert np.array_equal(snap["ids"], st.ids) and snap["ids"].dtype == np.uint64
    assert np.array_equal(snap["particle_type"], st.ptype)
    assert snap.time == sim.time and snap.ndim == ndim and snap.n == st.n
    assert snap.units == UNITS
    assert snap.kernel == sim.kernel and snap.hfact == sim.hfact
    assert snap.modules == ["hydro"] and snap.step_count == 17
    assert snap.box == sim.box
    assert snap.counts == {
        "gas": int(np.sum(st.ptype == 0)),
        "dust": int(np.sum(st.ptype == 1)),
        "boundary": int(np.sum(st.ptype == 3)),
    }
    assert snap.spec("radiation_flux") == FLUX and snap.spec("alpha") == ALPHA


@pytest.mark.parametrize("ndim", [1, 3])
def test_every_parameter_round_trips(written, ndim):
    sim, path = written[ndim]
    snap = load(path)
    expected = sim.config.flat(typed=True)
    assert dict(snap.params) == expected
    for key, value in expected.items():
        assert type(snap.params[key]) is type(value), key
    # lookups as on the command line
    assert snap.params["hydro.gamma"] == 1.4 and snap.params["courant"] == 0.3
    assert snap.params["nx"] == sim.config.setup.nx
    with h5py.File(path) as f:
        strings = {k: v.decode() for k, v in f["Parameters"].attrs.items()}
    assert strings["hydro:alpha"] == "0.75" and strings["run:progress"] == "true"
    assert set(sim.config.flat()) <= set(strings)


def test_restart_data_bitwise(written):
    sim, path = written[1]
    data = read_restart(path)
    st, new = sim.state, data["state"]
    for name in ("x", "v", "m", "h", "u", "rho", "omega", "ptype", "ids"):
        assert np.array_equal(getattr(new, name), getattr(st, name)), name
        assert getattr(new, name).dtype == getattr(st, name).dtype
    assert set(new.fields) == set(st.fields)
    for name, arr in st.fields.items():
        assert np.array_equal(new.fields[name], arr) and new.specs[name] == st.specs[name]
    assert np.array_equal(data["accel"], sim.derivs.a)
    assert np.array_equal(data["dudt"], sim.derivs.dudt)
    assert data["rates"].keys() == sim.derivs.rates.keys()
    assert np.array_equal(data["rates"]["alpha"], sim.derivs.rates["alpha"])
    for key in ("time", "step_count", "dt", "snapshot_index", "next_output_time"):
        assert data[key] == getattr(sim, key), key
    assert data["ic"].state is new and data["ic"].box == sim.box
    assert data["ic"].physics["hydro"]["gamma"] == 1.4
    assert data["setup_name"] == "sod" and data["modules"] == ["hydro"]


def test_restart_needs_restart_group(tmp_path, written):
    _, path = written[3]
    copy = tmp_path / "norestart.hdf5"
    with h5py.File(path) as src, h5py.File(copy, "w") as dst:
        for name in src:
            if name != "Restart":
                src.copy(name, dst)
        for key, value in src.attrs.items():
            dst.attrs[key] = value
    snap = load(copy)  # still readable, in group order
    assert snap.n == written[3][0].state.n
    with pytest.raises(SnapshotError, match="Restart"):
        read_restart(copy)


def test_derived_fields(written):
    sim, path = written[3]
    snap = load(path)
    assert np.array_equal(snap["velocity_y"], sim.state.v[:, 1])
    centre = 0.5 * (np.asarray(sim.box.lo) + np.asarray(sim.box.hi))
    np.testing.assert_allclose(snap["radius"], np.linalg.norm(sim.state.x - centre, axis=1))
    with pytest.raises(UnknownFieldError, match="did you mean 'density'"):
        snap["densty"]


# --- file layout --------------------------------------------------------------------------------


def test_swift_layout(written):
    sim, path = written[1]
    st = sim.state
    with h5py.File(path) as f:
        h = f["Header"].attrs
        assert h["Code"] == b"SWIFT" and isinstance(h["Code"], np.bytes_)
        assert h["Code_actual"] == b"ashfall"
        assert h["Dimension"].shape == (1,) and h["Dimension_actual"][0] == 1
        assert h["Time"].shape == (1,) and h["Time"][0] == sim.time
        assert h["NumPart_ThisFile"].shape == (7,)
        assert h["NumPart_ThisFile"][0] == np.sum(st.ptype != 1)
        assert h["NumPart_ThisFile"][1] == np.sum(st.ptype == 1)
        assert list(h["NumPart_Total"]) == list(h["NumPart_ThisFile"])
        assert h["OutputType"] == b"FullVolume" and h["IsRestartable"][0] == 1
        assert len(h["PartTypeNames"]) == 7
        coords = f["PartType0/Coordinates"][...]
        assert np.all(coords >= 0) and np.all(coords <= h["BoxSize"])
        for group in ("Units", "InternalCodeUnits"):
            assert f[group].attrs["Unit length in cgs (U_L)"][0] == UNITS.length
            assert f[group].attrs["Unit time in cgs (U_t)"].shape == (1,)
        assert f["Policy"].attrs["hydro"][0] == 1
        assert f["Policy"].attrs["cosmological integration"][0] == 0
        assert f["Cosmology"].attrs["Cosmological run"][0] == 0
        hs = f["HydroScheme"].attrs
        assert hs["Kernel function"] == b"Quintic spline (M6)"
        assert hs["Resolution parameter eta"][0] == 1.0 and hs["Adiabatic index"][0] == 1.4
        assert hs["Alpha viscosity"][0] == 0.75 and hs["Dimension"][0] == 1
        code = f["Code"].attrs
        rev = code["Git Revision"].decode()
        assert rev == "unknown" or len(rev) == 40
        assert code["Physics modules"] == b"hydro"
        gas = f["PartType0"]
        # boundary particles live with the gas, told apart by ParticleTypes
        assert set(np.unique(gas["ParticleTypes"][...])) == {0, 3}
        assert gas["ParticleIDs"].dtype == np.uint64
        rho = gas["Densities"].attrs
        assert rho["U_M exponent"][0] == 1 and rho["U_L exponent"][0] == -3
        factor = rho["Conversion factor to CGS (not including cosmological corrections)"][0]
        assert factor == pytest.approx(UNITS.mass / UNITS.length**3)
        assert rho["Description"] == b"SPH densities"
        assert gas["RadiationFluxes"].attrs["U_t exponent"][0] == -3
        assert "ParticleDensities" in f["PartType1"]  # not "Densities": see test_yt
        assert "Restart/Coordinates" in f  # the 1D run is shifted into [0, BoxSize]
    assert not [p for p in os.listdir(path.parent) if p.endswith(".tmp")]


def test_unshifted_run_stores_positions_once(written):
    _, path = written[3]
    with h5py.File(path) as f:
        assert not np.any(f["Header"].attrs["Shift"])
        assert "Coordinates" not in f["Restart"]


def test_atomic_write_keeps_old_file_on_failure(tmp_path, monkeypatch):
    import ashfall.io.snapshot as snapmod

    path = tmp_path / "snapshot_0000.hdf5"
    sim = fake_sim(3, n=50)
    write_snapshot(path, sim)
    before = path.read_bytes()

    def broken(f, sim, checksums=True):
        f.create_group("Header")
        raise RuntimeError("disk full")

    monkeypatch.setattr(snapmod, "_write", broken)
    with pytest.raises(RuntimeError):
        write_snapshot(path, sim)
    assert path.read_bytes() == before
    assert os.listdir(tmp_path) == ["snapshot_0000.hdf5"]


def test_snapshots_in_time_order(tmp_path):
    sim = fake_sim(1, n=30)
    for index, time in ((0, 0.3), (1, 0.1), (2, 0.2)):
        sim.time = time
        write_snapshot(tmp_path / f"snapshot_{index:04d}.hdf5", sim)
    (tmp_path / "notes.txt").write_text("not a snapshot")
    names = [os.path.basename(p) for p in snapshots(tmp_path)]
    assert names == ["snapshot_0001.hdf5", "snapshot_0002.hdf5", "snapshot_0000.hdf5"]
    with pytest.raises(SnapshotError):
        snapshots(tmp_path / "missing")


def test_load_refuses_bad_files(tmp_path):
    with pytest.raises(SnapshotError, match="no snapshot file"):
        load(tmp_path / "missing.hdf5")
    bad = tmp_path / "bad.hdf5"
    bad.write_text("hello")
    with pytest.raises(SnapshotError, match="not a readable snapshot"):
        load(bad)
    with h5py.File(tmp_path / "empty.hdf5", "w"):
        pass
    with pytest.raises(SnapshotError, match="SWIFT"):
        load(tmp_path / "empty.hdf5")


# --- yt and swiftsimio --------------------------------------------------------------------------


@pytest.mark.filterwarnings(YT_INT_WARNING)
@pytest.mark.parametrize("ndim", [1, 2, 3])
def test_yt_reads_densities_and_projects(written, ndim):
    yt = pytest.importorskip("yt")  # a test dependency ([test] extra): present in CI
    sim, path = written[ndim]
    st = sim.state
    yt.set_log_level(40)
    ds = yt.load(str(path))
    assert type(ds).__name__ == "SwiftDataset"
    ad = ds.all_data()
    gas = st.ptype != 1
    rho = ad["PartType0", "density"].to("g/cm**3").value
    np.testing.assert_allclose(rho, st.rho[gas] * UNITS.mass / UNITS.length**3, rtol=1e-12)
    # ("gas", ...) must be the gas, not the dust that also has densities
    assert ds.field_info["gas", "density"].is_sph_field
    assert float(ds.current_time.to("s")) == pytest.approx(sim.time * UNITS.time)
    mass = ad["PartType0", "particle_mass"].to("g").value
    np.testing.assert_allclose(mass, st.m[gas] * UNITS.mass, rtol=1e-12)
    if ndim == 1:
        return  # a line of particles thinner than a pixel: nothing to project
    proj = yt.ProjectionPlot(ds, "z", ("gas", "density"), buff_size=(32, 32))
    image = np.asarray(proj.frb["gas", "density"])
    assert np.all(np.isfinite(image)) and image.max() > 0
    cut = yt.SlicePlot(ds, "z", ("gas", "density"), buff_size=(32, 32))
    assert np.asarray(cut.frb["gas", "density"]).max() > 0
    if ndim == 3:
        # the box holds unit mass: the mean column density over the face is 1 code unit
        column = proj.frb["gas", "density"].to("g/cm**2").value
        assert column.mean() == pytest.approx(
            UNITS.mass / UNITS.length**2 * st.m[gas].sum(), rel=0.25
        )


def test_swiftsimio_reads_units_and_fields(written):
    sw = pytest.importorskip("swiftsimio")  # a test dependency ([test] extra): present in CI
    import unyt

    sim, path = written[3]
    st = sim.state
    data = sw.load(str(path))
    meta = data.metadata
    # swiftsimio rounds each code unit to 5 significant figures of its nearest named unit
    # (find_nearest_base_unit): values through swiftsimio are good to about 1e-4 only
    rel = 1e-4
    assert float(meta.units.length.to("cm")) == pytest.approx(UNITS.length, rel=rel)
    assert float(meta.units.mass.to("g")) == pytest.approx(UNITS.mass, rel=rel)
    assert float(meta.units.time.to("s")) == pytest.approx(UNITS.time, rel=rel)
    assert float(meta.time.to("s")) == pytest.approx(sim.time * UNITS.time, rel=rel)
    assert meta.hydro_scheme["Kernel function"] == b"Quintic spline (M6)"
    assert meta.hydro_scheme["Resolution parameter eta"][0] == 1.0
    assert meta.gas_gamma[0] == 1.4
    gas = st.ptype != 1
    rho = data.gas.densities.to(unyt.g / unyt.cm**3).value
    np.testing.assert_allclose(rho, st.rho[gas] * UNITS.mass / UNITS.length**3, rtol=4 * rel)
    flux = data.gas.radiation_fluxes.to(unyt.g / unyt.s**3).value
    np.testing.assert_allclose(
        flux, st["radiation_flux"][gas] * UNITS.mass / UNITS.time**3, rtol=4 * rel
    )
    assert len(data.dark_matter.masses) == int(np.sum(st.ptype == 1))
    assert "Artificial viscosity" in data.gas.viscosity_parameters.name


# --- Phantom --------------------------------------------------------------------------------


def _phantom_sim(ndim):
    sim = fake_sim(ndim, n=120, lo=-0.5, periodic=False)
    st = sim.state
    st.m[st.ptype != 1] = 1.0 / 120
    return sim


def test_phantom_dump_records(tmp_path):
    sim = _phantom_sim(3)
    st = sim.state
    write_snapshot(tmp_path / "snapshot_0000.hdf5", sim)
    dump = write_phantom_dump(tmp_path / "snapshot_0000.hdf5", tmp_path / "dump_00000")
    header, blocks = read_phantom_dump(dump)
    assert header["fileid"].startswith("FT") and "Phantom" in header["fileid"]
    assert header["nblocks"] == 1 and header["nparttot"] == st.n and header["ntypes"] == 8
    npart = header["npartoftype"]
    assert npart[0] == np.sum(st.ptype == 0) and npart[2] == np.sum(st.ptype == 3)
    assert npart[6] == np.sum(st.ptype == 1)
    assert header["massoftype"][0] == 1.0 / 120 and header["massoftype"][6] == 0.5 / 120
    assert header["time"] == sim.time and header["hfact"] == 1.0 and header["gamma"] == 1.4
    assert header["udist"] == UNITS.length and header["umass"] == UNITS.mass
    assert header["utime"] == UNITS.time and header["ieos"] == 2
    gas = blocks[0]
    assert np.array_equal(gas["x"], st.x[:, 0]) and np.array_equal(gas["vz"], st.v[:, 2])
    # h is real4, as Phantom writes it (splash derives the density only from a real4 h)
    assert gas["h"].dtype == np.float32 and np.array_equal(gas["h"], st.h.astype(np.float32))
    assert np.array_equal(gas["u"], st.u)
    assert np.array_equal(gas["itype"], np.select([st.ptype == 1, st.ptype == 3], [7, 3], 1))
    assert np.array_equal(gas["iorig"], st.ids.astype(np.int64))
    assert blocks[1] == {}  # no sinks


def test_phantom_1d_writes_only_x(tmp_path):
    sim = _phantom_sim(1)
    write_snapshot(tmp_path / "s.hdf5", sim)
    _, blocks = read_phantom_dump(write_phantom_dump(tmp_path / "s.hdf5", tmp_path / "d"))
    assert "x" in blocks[0] and "y" not in blocks[0] and "vy" not in blocks[0]


def test_phantom_refuses_unequal_masses(tmp_path):
    sim = fake_sim(3, n=40)
    sim.state.m[0] *= 2.0
    write_snapshot(tmp_path / "s.hdf5", sim)
    with pytest.raises(PhantomExportError, match="one mass per particle type"):
        write_phantom_dump(tmp_path / "s.hdf5", tmp_path / "d")
    assert not (tmp_path / "d").exists()


#: sarracen evaluates (h_fact / h)^ndim in float32 when h is real4 (as in Phantom's own dumps):
#: a division and two products, each rounded to 2^-24 relative, the division's error tripled
#: by the cube: 5 * 2^-24 at most in 3D.
SARRACEN_RHO_RTOL = 5.0 * 2.0**-24


@pytest.mark.parametrize("ndim", [3, 2])
def test_sarracen_reads_phantom_dump(tmp_path, ndim):
    """sarracen (a test dependency) reads every column, the header and the units of a dump,
    and its density from h (Phantom's rho = m (h_fact / h)^ndim) is the one that the dump's
    hfact, masses and real4 h imply, to the float32 arithmetic that sarracen does with it."""
    sim = _phantom_sim(ndim)
    st = sim.state
    write_snapshot(tmp_path / "s.hdf5", sim)
    dump = write_phantom_dump(tmp_path / "s.hdf5", tmp_path / "dump_00000")
    sdf = sarracen.read_phantom(str(dump))
    assert len(sdf) == st.n
    # rows in the order the export writes them: by particle id
    order = np.argsort(sdf["iorig"].to_numpy())
    mine = np.argsort(st.ids)
    itype = np.select([st.ptype == 1, st.ptype == 3], [7, 3], 1)
    np.testing.assert_array_equal(sdf["itype"].to_numpy()[order], itype[mine])
    axes = "xyz"[:ndim]
    for k, axis in enumerate(axes):
        np.testing.assert_array_equal(sdf[axis].to_numpy()[order], st.x[mine, k])
        np.testing.assert_array_equal(sdf["v" + axis].to_numpy()[order], st.v[mine, k])
    h32 = st.h.astype(np.float32).astype(np.float64)  # the dump's real4 h, as Phantom's
    for name, values in (("h", h32), ("u", st.u), ("mass", st.m)):
        np.testing.assert_array_equal(sdf[name].to_numpy()[order], values[mine])
    assert sdf.params["hfact"] == 1.0 and sdf.params["nblocks"] == 1
    assert sdf.params["time"] == sim.time and sdf.params["gamma"] == 1.4
    assert sdf.params["udist"] == UNITS.length and sdf.params["umass"] == UNITS.mass
    assert sdf.params["utime"] == UNITS.time
    sdf.calc_density()
    np.testing.assert_allclose(
        sdf["rho"].to_numpy()[order],
        st.m[mine] * (1.0 / h32[mine]) ** ndim,
        rtol=SARRACEN_RHO_RTOL,
        atol=0.0,
    )


#: A grain radius (cm) that splash labels in mm ("2.50mm dust").
GRAIN_SIZE_CM = 0.25
#: splash writes the grain size of a dust label with 3 significant digits (1pg10.3).
SPLASH_LABEL_RTOL = 5e-3
GRAIN_DENSITY_CGS = 3.0


def _dusty_phantom_sim(ndim):
    """The Phantom test run with a two-fluid dust module of a physical drag law."""
    sim = _phantom_sim(ndim)
    params = TwoFluidDustParams(
        law="epstein", grain_size=GRAIN_SIZE_CM, grain_density=GRAIN_DENSITY_CGS
    )
    sim.modules = [*sim.modules, SimpleNamespace(name="dust_two_fluid", params=params)]
    return sim


def test_phantom_grain_size_in_header(tmp_path):
    """One ``grainsize`` and ``graindens`` per dust species in code units (Phantom's
    ``fill_header``), from the dust module; 0 where the run has no grain size."""
    write_snapshot(tmp_path / "s.hdf5", _dusty_phantom_sim(3))
    header, _ = read_phantom_dump(write_phantom_dump(tmp_path / "s.hdf5", tmp_path / "d"))
    assert header["ndustlarge"] == 1 and header["ndustsmall"] == 0
    assert header["grainsize"] == GRAIN_SIZE_CM / UNITS.length
    assert header["graindens"] == GRAIN_DENSITY_CGS * UNITS.length**3 / UNITS.mass
    write_snapshot(tmp_path / "n.hdf5", _phantom_sim(3))  # dust particles, no dust module
    header, _ = read_phantom_dump(write_phantom_dump(tmp_path / "n.hdf5", tmp_path / "e"))
    assert header["grainsize"] == 0.0 and header["graindens"] == 0.0


#: splash's ascii columns carry 16 significant digits (es23.15): rounding is <= 5e-16 relative.
SPLASH_ASCII_RTOL = 1e-15
#: The dump's h is real4 (rounded to 2^-24 relative), so splash's m (h_fact/h)^3 is within
#: 3 * 2^-24 (first order, plus the ascii rounding) of the one from the snapshot's float64 h.
SPLASH_RHO_RTOL = 3.0 * 2.0**-24 + 2e-15


@pytest.mark.skipif(shutil.which("splash") is None, reason="splash is not installed")
def test_splash_reads_phantom_dump(tmp_path):
    """``splash to ascii`` (splash 3.6, the Debian package; not installed in CI, where this
    test is skipped) reads an exported 3D dump: its positions are the snapshot's, its density
    (splash computes rho = m (h_fact/h)^3 from the real4 h, massoftype and hfact, as for
    Phantom's dumps; splash reads every Phantom dump as 3D) is m (h_fact/h)^ndim, and it labels
    the dust particles by the grain size of the run's dust module."""
    ndim = 3
    write_snapshot(tmp_path / "s.hdf5", _dusty_phantom_sim(ndim))
    snap = load(tmp_path / "s.hdf5")
    dump = write_phantom_dump(snap, tmp_path / "dump_00000")
    run = subprocess.run(
        ["splash", "to", "ascii", "-f", "phantom", "--codeunits", dump.name],
        cwd=tmp_path,
        capture_output=True,
        text=True,
        timeout=60,
        check=True,
    )
    assert "min = max" not in run.stdout, run.stdout
    lines = (tmp_path / "dump_00000.ascii").read_text().splitlines()
    header = next(ln for ln in lines if ln.startswith("# x "))  # column labels, 24 wide
    columns = re.split(r"\s{2,}", header[1:].strip())
    data = np.loadtxt(tmp_path / "dump_00000.ascii", comments="#")
    assert data.shape == (snap.n, len(columns))
    col = {name: data[:, k] for k, name in enumerate(columns)}
    x = snap["position"]
    for k, axis in enumerate("xyz"):
        np.testing.assert_allclose(col[axis], x[:, k], rtol=SPLASH_ASCII_RTOL, atol=0.0)
    m, h = snap["mass"], snap["smoothing_length"]
    np.testing.assert_allclose(col["particle mass"], m, rtol=SPLASH_ASCII_RTOL)
    np.testing.assert_allclose(
        col["density"], m * (snap.hfact / h) ** ndim, rtol=SPLASH_RHO_RTOL, atol=0.0
    )
    # the type labels of the "# npart:" line: the dust type is labelled by its grain size
    labels = next(ln for ln in lines if ln.startswith("# npart:"))
    label = re.search(r"([0-9.]+)mm dust", labels)
    assert label is not None, labels
    assert abs(float(label.group(1)) / (10.0 * GRAIN_SIZE_CM) - 1.0) < SPLASH_LABEL_RTOL, labels


def test_modules_describe_their_scheme_in_the_snapshot(tmp_path):
    """Each module's scheme attributes and policy flags reach HydroScheme and Policy."""
    sim = Simulation(
        resolve_config(
            "radiation_diffusion",
            progress=False,
            nx=8,
            tmax=1e-30,
            **{"radiation.integrator": "sts"},
        )
    )
    write_snapshot(tmp_path / "s.hdf5", sim)
    with h5py.File(tmp_path / "s.hdf5") as f:
        hs, policy = f["HydroScheme"].attrs, f["Policy"].attrs
        assert hs["Radiation integrator"] == b"sts"
        assert hs["Radiation STS scheme"] == sim.modules[-1].params.sts_scheme.encode()
        assert hs["Scheme"].startswith(b"ashfall SPH")  # hydro's, under SWIFT's name
        assert policy["radiation"][0] == 1
