"""What happens to a run's output when things go wrong: a used output directory, two runs at
once, SIGKILL at ten moments (some inside a snapshot write), writes refused by the system
(ENOSPC from the writer, ``ulimit -f``), damaged snapshots, and every declared parameter of
every registered setup and module walked with bad values.

The bars are ashfall's own: refused input is refused before any work with a one-line error
naming the key; a failed write stops the run with a one-line error naming the file and the
system's reason and leaves what was written intact; a killed run leaves only whole snapshots,
and a restart from its last one reproduces the uninterrupted run bitwise.
"""

from __future__ import annotations

import errno
import hashlib
import os
import signal
import subprocess
import sys
import textwrap
import time
import types
from pathlib import Path

import numpy as np
import pytest

import ashfall
import ashfall.io.snapshot as snapmod
from ashfall import registry
from ashfall.cli import EXIT_BAD_INPUT, EXIT_WRITE_FAILED, main
from ashfall.config.loader import ConfigError, declarations, declared_sections, resolve_config
from ashfall.io.rundir import LOCK_NAME, OutputDirError, StaleLockWarning

#: One small run for everything: 1D Sod, 50 particles per unit length, 21 snapshots.
PARAMS = {"nx": 50, "tmax": 0.05, "dtout": 0.0025, "threads": 1, "progress": False}
SET = [arg for k, v in PARAMS.items() for arg in ("--set", f"{k}={str(v).lower()}")]
#: Kills of the campaign, and how many of them wait for a snapshot write in progress.
KILLS = 10
KILLS_INSIDE_WRITE = 5
#: Seconds each partial write of the slowed writer sleeps (a write of ~100 kB takes ~17).
SLOW_WRITE_S = 0.005

#: A child that runs ``ashfall run`` with a writer that writes at most half of what is left
#: per system call and then sleeps, so that a snapshot write is caught half done.
SLOW_CHILD = textwrap.dedent(
    f"""
    import os, sys, time, types
    import ashfall.io.snapshot as snapmod

    class SlowOS(types.ModuleType):
        def __getattr__(self, name):
            return getattr(os, name)

    def write(fd, data):
        n = os.write(fd, data[: max(1, len(data) // 2)])
        time.sleep({SLOW_WRITE_S})
        return n

    slow = SlowOS("os")
    slow.write = write
    snapmod.os = slow
    from ashfall.cli import main
    sys.exit(main(sys.argv[1:]))
    """
)


def _env():
    env = dict(os.environ)
    env["NUMBA_NUM_THREADS"] = "1"
    src = str(Path(ashfall.__file__).resolve().parents[1])
    env["PYTHONPATH"] = src + os.pathsep + env.get("PYTHONPATH", "")
    return env


def _slow_run(out, *extra):
    return subprocess.Popen(
        [sys.executable, "-c", SLOW_CHILD, "run", "sod", *SET, "--out", str(out), *extra],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        env=_env(),
    )


def _complete(out) -> int:
    return len(list(Path(out).glob("snapshot_*.hdf5")))


def _temporaries(out) -> list[str]:
    return sorted(p.name for p in Path(out).glob(".snapshot_*.tmp"))


def _wait(proc, condition, timeout=120.0):
    t0 = time.monotonic()
    while time.monotonic() - t0 < timeout:
        if condition():
            return
        if proc.poll() is not None:
            pytest.fail(f"the run ended before the moment to kill it: {proc.stderr.read()}")
        time.sleep(0.002)
    proc.kill()
    pytest.fail("the moment to kill never came")


def _read_all(path) -> int:
    """Load a snapshot and read every dataset (each checksum is verified); its field count."""
    snap = ashfall.load(path)
    for name in snap.keys():
        snap[name]
    return len(snap.keys())


def _assert_bitwise(a_path, b_path):
    a, b = ashfall.load(a_path), ashfall.load(b_path)
    assert a.time == b.time and a.step_count == b.step_count
    assert sorted(a.keys()) == sorted(b.keys())
    for name in a.keys():
        np.testing.assert_array_equal(a[name], b[name], err_msg=name)


def _digest(directory) -> dict:
    return {
        p.name: hashlib.sha256(p.read_bytes()).hexdigest()
        for p in sorted(Path(directory).iterdir())
        if p.is_file()
    }


@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    """The uninterrupted run: its snapshot paths."""
    out = tmp_path_factory.mktemp("reference")
    ashfall.run("sod", out=out, **PARAMS)
    paths = ashfall.snapshots(out)
    assert len(paths) == 21
    return paths


def one_line_error(capsys) -> str:
    err = capsys.readouterr().err.strip()
    lines = [line for line in err.splitlines() if not line.startswith("ashfall: warning:")]
    assert len(lines) == 1 and lines[0].startswith("ashfall: error:"), err
    assert "Traceback" not in err
    return lines[0]


# --- SIGKILL at ten moments --------------------------------------------------------------------


def test_sigkill_at_ten_moments_then_restart_is_bitwise(tmp_path, reference):
    final = reference[-1]
    counts = {"kills": 0, "inside_write": 0, "left_temporary": 0, "snapshots_checked": 0}
    counts["restarts_identical"] = 0
    for k in range(KILLS):
        out = tmp_path / f"kill{k}"
        inside = k % 2 == 1
        wanted = 1 + k // 2  # complete snapshots before the kill
        proc = _slow_run(out)

        def moment(out=out, wanted=wanted, inside=inside):
            return _complete(out) >= wanted and bool(_temporaries(out)) == inside

        _wait(proc, moment)
        proc.send_signal(signal.SIGKILL)
        proc.wait(timeout=60)
        proc.stdout.close()
        proc.stderr.close()
        counts["kills"] += 1
        counts["inside_write"] += bool(_temporaries(out))
        counts["left_temporary"] += len(_temporaries(out))
        paths = ashfall.snapshots(out)
        assert len(paths) >= wanted
        for path in paths:
            assert _read_all(path) > 0
            counts["snapshots_checked"] += 1
        assert (out / LOCK_NAME).exists()  # the killed run's lock, stale now
        with pytest.warns(StaleLockWarning, match="taking over the lock"):
            ashfall.run("sod", out=out, restart=paths[-1])
        assert _temporaries(out) == [] and not (out / LOCK_NAME).exists()
        resumed = ashfall.snapshots(out)
        assert [Path(p).name for p in resumed] == [Path(p).name for p in reference]
        for path in resumed:
            _read_all(path)
            counts["snapshots_checked"] += 1
        _assert_bitwise(final, resumed[-1])
        counts["restarts_identical"] += 1
    print(f"SIGKILL campaign: {counts}")
    assert counts["inside_write"] >= KILLS_INSIDE_WRITE
    assert counts["restarts_identical"] == KILLS


# --- an output directory in use ------------------------------------------------------------------


def test_second_run_into_a_used_directory(tmp_path, capsys):
    out = tmp_path / "D"
    first = ["run", "sod", "--set", "nx=50", "--set", "tmax=0.01", "--set", "dtout=0.0025"]
    first += ["--set", "progress=false", "--out", str(out)]
    assert main(first) == 0
    before = _digest(out)
    assert len([n for n in before if n.startswith("snapshot_")]) == 5
    second = ["run", "sod", "--set", "nx=40", "--set", "tmax=0.005", "--set", "dtout=0.0025"]
    second += ["--set", "progress=false", "--set", "log_every=1", "--out", str(out)]
    assert main(second) == EXIT_BAD_INPUT
    err = one_line_error(capsys)
    for text in (str(out), "setup 'sod'", "t = 0.01", "commit", "--out DIR", "--overwrite"):
        assert text in err, (text, err)
    assert _digest(out) == before  # nothing touched
    with pytest.raises(OutputDirError, match="holds the snapshots of another run"):
        ashfall.run("sod", out=out, nx=40, tmax=0.005, dtout=0.0025, progress=False)
    assert _digest(out) == before

    # --overwrite: nothing goes while the new run's first snapshot cannot be written
    real_os = snapmod.os

    class FullDisk(types.ModuleType):
        def __getattr__(self, name):
            return getattr(real_os, name)

        def write(self, fd, data):
            raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))

    snapmod.os = FullDisk("os")
    try:
        assert main([*second, "--overwrite"]) == EXIT_WRITE_FAILED
    finally:
        snapmod.os = real_os
    err = one_line_error(capsys)
    assert "snapshot_0000.hdf5" in err and "No space left on device" in err
    assert _digest(out) == before

    assert main([*second, "--overwrite"]) == 0
    names = sorted(p.name for p in out.iterdir())
    assert names == ["conserved.log", *(f"snapshot_{i:04d}.hdf5" for i in range(3))], names
    assert ashfall.load(out / "snapshot_0000.hdf5").params["nx"] == 40
    rows = np.loadtxt(out / "conserved.log", ndmin=2)
    assert rows[0, 0] == 0.0 and rows[-1, 0] == pytest.approx(0.005)

    # the Python API alike, and a restart continues in its own directory
    ashfall.run("sod", out=out, overwrite=True, nx=50, tmax=0.01, dtout=0.0025, progress=False)
    assert len(ashfall.snapshots(out)) == 5
    ashfall.run("sod", out=out, restart=out / "snapshot_0002.hdf5", tmax=0.015)
    assert [Path(p).name for p in ashfall.snapshots(out)][-1] == "snapshot_0006.hdf5"

    # an output directory that cannot be created
    assert main(["run", "sod", "--set", "nx=50", "--out", "/proc/ashfall/x"]) == EXIT_BAD_INPUT
    err = one_line_error(capsys)
    assert "cannot create output directory /proc/ashfall/x" in err


def test_two_runs_at_once(tmp_path, capsys):
    out = tmp_path / "D"
    proc = _slow_run(out)
    try:
        _wait(proc, lambda: _complete(out) >= 1)
        other = ["run", "sod", *SET, "--out", str(out)]
        for extra in ([], ["--overwrite"]):
            assert main([*other, *extra]) == EXIT_BAD_INPUT
            err = one_line_error(capsys)
            assert f"in use by the run of process {proc.pid}" in err and LOCK_NAME in err
    finally:
        proc.send_signal(signal.SIGKILL)
        proc.wait(timeout=60)
        proc.stdout.close()
        proc.stderr.close()
    last = ashfall.snapshots(out)[-1]
    assert main(["run", "sod", "--restart", last]) == 0
    err = capsys.readouterr().err
    assert "ashfall: warning:" in err and "taking over the lock" in err
    assert not (out / LOCK_NAME).exists()


# --- writes refused by the system --------------------------------------------------------------


def test_enospc_from_the_snapshot_writer_stops_cleanly(tmp_path, capsys, reference, monkeypatch):
    out = tmp_path / "D"
    real_os = snapmod.os
    state = {"snapshots": 0}

    class FillsUp(types.ModuleType):
        """The disk fills during the fourth snapshot."""

        def __getattr__(self, name):
            return getattr(real_os, name)

        def write(self, fd, data):
            if state["snapshots"] == 3:
                real_os.write(fd, data[: len(data) // 3])
                raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))
            return real_os.write(fd, data)

        def replace(self, src, dst):
            state["snapshots"] += 1
            return real_os.replace(src, dst)

    monkeypatch.setattr(snapmod, "os", FillsUp("os"))
    assert main(["run", "sod", *SET, "--out", str(out)]) == EXIT_WRITE_FAILED
    monkeypatch.setattr(snapmod, "os", real_os)
    err = one_line_error(capsys)
    for text in (
        str(out / "snapshot_0003.hdf5"),
        "No space left on device",
        "the run stopped at t = ",
        f"--restart {out / 'snapshot_0002.hdf5'}",
    ):
        assert text in err, (text, err)
    assert [Path(p).name for p in ashfall.snapshots(out)] == [
        f"snapshot_{i:04d}.hdf5" for i in range(3)
    ]
    for path in ashfall.snapshots(out):
        _read_all(path)
    assert _temporaries(out) == [] and not (out / LOCK_NAME).exists()
    # the way on that the message gives
    assert main(["run", "sod", "--restart", str(out / "snapshot_0002.hdf5")]) == 0
    _assert_bitwise(reference[-1], ashfall.snapshots(out)[-1])


def test_enospc_from_the_log_and_the_phantom_export(tmp_path, capsys, monkeypatch):
    import ashfall.io.log as logmod

    out = tmp_path / "D"
    real_open = open

    class FullFile:
        def __init__(self, f):
            self._f, self.rows = f, 0

        def write(self, text):
            self.rows += 1
            if self.rows > 4:
                raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))
            return self._f.write(text)

        def __getattr__(self, name):
            return getattr(self._f, name)

    monkeypatch.setattr(logmod, "open", lambda *a, **k: FullFile(real_open(*a, **k)), raising=False)
    argv = ["run", "sod", *SET, "--set", "log_every=1", "--out", str(out)]
    assert main(argv) == EXIT_WRITE_FAILED
    monkeypatch.undo()
    err = one_line_error(capsys)
    assert f"cannot write {out / 'conserved.log'}: No space left on device" in err
    assert "--restart" in err and not (out / LOCK_NAME).exists()
    for path in ashfall.snapshots(out):
        _read_all(path)

    def full_disk(self, data):
        real_open(self, "wb").write(data[:100])
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))

    # nx = 64: equal masses on both sides, as a Phantom dump needs
    ashfall.run("sod", out=tmp_path / "P", nx=64, tmax=0.001, progress=False)
    monkeypatch.setattr(Path, "write_bytes", full_disk)
    target = tmp_path / "x.phantom"
    argv = ["convert", ashfall.snapshots(tmp_path / "P")[0], "--to", "phantom"]
    argv += ["--out", str(target)]
    assert main(argv) == EXIT_WRITE_FAILED
    monkeypatch.undo()
    err = one_line_error(capsys)
    assert f"cannot write {target}: No space left on device" in err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["D", "P"]


#: Bytes of file size allowed by ``ulimit -f`` (1024-byte blocks): less than one snapshot.
ULIMIT_BLOCKS = 50


def test_ulimit_file_size_gives_one_line_and_no_partial_file(tmp_path):
    out = tmp_path / "D"
    cmd = f"ulimit -f {ULIMIT_BLOCKS}; exec {sys.executable} -m ashfall run sod {' '.join(SET)}"
    proc = subprocess.run(
        ["bash", "-c", f"{cmd} --out {out}"],
        capture_output=True,
        text=True,
        env=_env(),
        timeout=300,
    )
    print(proc.stderr)
    assert proc.returncode == EXIT_WRITE_FAILED
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in proc.stderr
    assert f"cannot write {out / 'snapshot_0000.hdf5'}: File too large" in lines[0]
    assert "no snapshot was completed" in lines[0]
    assert sorted(p.name for p in out.iterdir()) == ["conserved.log"]


# --- damaged snapshots ---------------------------------------------------------------------------


def test_checksums_find_a_flipped_bit_and_a_truncated_copy(tmp_path, reference):
    import h5py

    src = Path(reference[-1])
    with h5py.File(src, "r") as f:
        dset = f["PartType0/Densities"]
        assert dset.fletcher32 and dset.chunks is not None
        plain = [
            name
            for name, obj in _datasets(f)
            if obj.size > 0 and not obj.fletcher32  # every non-empty dataset has a checksum
        ]
        offset = dset.id.get_chunk_info(0).byte_offset
    assert plain == []
    flipped = tmp_path / "snapshot_0000.hdf5"
    data = bytearray(src.read_bytes())
    data[offset + 8] ^= 0x10
    flipped.write_bytes(bytes(data))
    snap = ashfall.load(flipped)
    with pytest.raises(ashfall.io.snapshot.SnapshotError, match="Fletcher-32 checksum"):
        snap["density"]
    truncated = tmp_path / "snapshot_0001.hdf5"
    truncated.write_bytes(src.read_bytes()[: len(data) * 2 // 3])
    with pytest.raises(ashfall.io.snapshot.SnapshotError, match="snapshot_0001"):
        _read_all(truncated)


def test_checksums_on_every_dtype_and_shape_and_plain_where_empty(tmp_path):
    import h5py

    from ashfall.io.snapshot import _create

    cases = {
        "f8_vector": np.random.default_rng(0).random((1000, 3)),
        "f8": np.linspace(0.0, 1.0, 7),
        "u8": np.arange(5, dtype=np.uint64),
        "i1": np.array([0, 1, 3], dtype=np.int8),
        "f4": np.ones(3, dtype=np.float32),
        "empty": np.zeros(0),
        "empty_vector": np.zeros((0, 3)),
        "scalar": np.float64(2.5),
    }
    path = tmp_path / "x.hdf5"
    with h5py.File(path, "w") as f:
        for name, data in cases.items():
            _create(f, name, data)
    with h5py.File(path, "r") as f:
        for name, data in cases.items():
            dset = f[name]
            assert dset.fletcher32 == (np.ndim(data) > 0 and np.size(data) > 0), name
            np.testing.assert_array_equal(dset[()], data, err_msg=name)
            assert dset.dtype == np.asarray(data).dtype


def _datasets(f):
    found = []
    f.visititems(lambda name, obj: found.append((name, obj)) if hasattr(obj, "dtype") else None)
    return found


# --- every declared parameter with bad values ----------------------------------------------------


def _bad_values(meta) -> list[str]:
    """Values that a declaration must refuse, from its type, range and choices."""
    typ = meta["type"]
    if meta.get("choices"):
        return ["no_such_choice", ""]
    if typ is bool:
        return ["maybe"]
    if typ not in (int, float):
        return []
    out = ["nan", "not_a_number"]
    lo, hi = meta.get("lo"), meta.get("hi")
    if lo is not None:
        out.append(repr(lo) if meta.get("lo_open") else repr(lo - max(1.0, abs(lo))))
    if hi is not None:
        out.append(repr(hi) if meta.get("hi_open") else repr(hi + max(1.0, abs(hi))))
    if typ is int:
        out.append("1.5")
    else:
        out.append("inf" if hi is not None else "-inf" if lo is not None else "nan")
    return out


def test_every_declared_parameter_refuses_bad_values(tmp_path, capsys):
    setups = registry.setups()
    run_by_a_setup = {name for s in setups.values() for name in s.physics}
    missing = sorted(set(registry.physics_modules()) - run_by_a_setup)
    assert missing == [], f"modules no setup runs, so their parameters are not walked: {missing}"
    tried = refused = crashes = 0
    problems = []
    for sname, setup in setups.items():
        for section, cls in declared_sections(setup).items():
            for key, meta in declarations(cls).items():
                for value in _bad_values(meta):
                    tried += 1
                    try:
                        resolve_config(sname, [f"{section}.{key}={value}"])
                    except ConfigError as err:
                        text = str(err)
                        if key in text and "\n" not in text:
                            refused += 1
                        else:
                            problems.append((sname, section, key, value, text))
                    except Exception as err:  # a crash instead of a refusal
                        crashes += 1
                        problems.append((sname, section, key, value, repr(err)))
                    else:
                        problems.append((sname, section, key, value, "accepted"))
        # the command line refuses one of them before any work, in one line, exit 2
        key, value = next(
            (k, _bad_values(m)[0]) for k, m in declarations(setup.Params).items() if _bad_values(m)
        )
        out = tmp_path / sname
        assert main(["run", sname, "--set", f"{key}={value}", "--out", str(out)]) == 2
        assert key in one_line_error(capsys) and not out.exists()
    print(f"bad-value walk: {tried} values tried, {refused} refused, {crashes} crashes")
    assert problems == [] and tried == refused
