"""The output directory of a run: who may write into it, and what a failed write says.

A run writes into a directory only when it holds the directory's lock (``.ashfall.lock``, a
JSON line naming the process, its host and its start time) and when the snapshots already
there belong to the run it continues (a restart from one of them) or may be replaced
(``overwrite``). The old run's files are removed only once the new run's first snapshot is
on disk, so a run that fails to start leaves the old one whole.

A lock whose process is gone (a killed run) is stale: it is taken over, with a warning, and
the temporary files such a run may leave (``.snapshot_*.tmp``, a snapshot being written when it
was killed; never under a snapshot's name) are removed by the run that takes the directory.
"""

from __future__ import annotations

import json
import os
import re
import socket
import time
import warnings
from pathlib import Path

LOCK_NAME = ".ashfall.lock"
LOG_NAME = "conserved.log"
#: The new log of an overwriting run, renamed over the old one with its first snapshot.
NEW_LOG_NAME = ".conserved.log.new"
SNAPSHOT_GLOB = "snapshot_*.hdf5"


class OutputDirError(ValueError):
    """An output directory that this run may not write into; raised before any work."""


class StaleLockWarning(UserWarning):
    """A lock left by a run whose process is gone was taken over."""


class WriteFailed(OSError):
    """A file of a run (snapshot, log, export, plot) could not be written.

    Attributes
    ----------
    path : pathlib.Path
        The file that could not be written.
    reason : str
        The operating system's reason (``No space left on device``, ``File too large``, ...).
    last_complete : pathlib.Path or None
        The run's last complete snapshot, the point to restart from; set by the run loop.
    """

    def __init__(self, path, reason: str, errno_: int | None = None):
        super().__init__(errno_, reason)
        self.path = Path(path)
        self.reason = reason
        self.last_complete: Path | None = None
        self.time: float | None = None
        self.step: int | None = None

    def __str__(self):
        return f"cannot write {self.path}: {self.reason}"


def os_reason(err: BaseException) -> tuple[str, int | None]:
    """(reason, errno) of an OSError, also of h5py's, which put the errno in the message."""
    code = getattr(err, "errno", None)
    if not code:
        found = re.search(r"errno = (\d+)", str(err))
        code = int(found.group(1)) if found else None
    if code:
        return os.strerror(code), code
    return " ".join(str(err).split()) or type(err).__name__, None


def write_failed(path, err: BaseException) -> WriteFailed:
    """The WriteFailed of an OSError raised while writing ``path``."""
    reason, code = os_reason(err)
    return WriteFailed(path, reason, code)


# --- the lock ------------------------------------------------------------------------------


def _process_alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # exists, owned by someone else
        return True
    return True


def _read_lock(path: Path) -> dict | None:
    try:
        return json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return None


class RunLock:
    """The lock of an output directory, held while a run writes into it."""

    def __init__(self, directory):
        self.path = Path(directory) / LOCK_NAME
        self.held = False

    def _record(self) -> bytes:
        info = {"pid": os.getpid(), "host": socket.gethostname(), "started": time.time()}
        return (json.dumps(info) + "\n").encode()

    def acquire(self) -> RunLock:
        """Take the lock, or raise OutputDirError naming the process that holds it."""
        for _ in range(3):
            try:
                fd = os.open(self.path, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o644)
            except FileExistsError:
                pass
            except OSError as err:
                reason, _ = os_reason(err)
                raise OutputDirError(f"cannot create the lock file {self.path}: {reason}") from None
            else:
                try:
                    os.write(fd, self._record())
                finally:
                    os.close(fd)
                self.held = True
                return self
            owner = _read_lock(self.path)
            if owner is None:
                # written this instant by another run, or empty after a crash: look again
                time.sleep(0.05)
                owner = _read_lock(self.path)
            host = socket.gethostname()
            if owner is not None and (
                owner.get("host") != host or _process_alive(int(owner.get("pid", -1)))
            ):
                where = "" if owner.get("host") == host else f" on {owner.get('host')}"
                raise OutputDirError(
                    f"output directory {self.path.parent} is in use by the run of process "
                    f"{owner.get('pid')}{where} (lock file {self.path}); wait for it to end, "
                    "or write elsewhere with --out DIR"
                )
            pid = owner.get("pid") if owner else "unknown"
            warnings.warn(
                f"{self.path}: taking over the lock of process {pid}, which is gone "
                "(a run that was killed)",
                StaleLockWarning,
                stacklevel=3,
            )
            try:
                os.unlink(self.path)
            except FileNotFoundError:
                pass
        raise OutputDirError(f"could not take the lock file {self.path}")

    def release(self) -> None:
        if not self.held:
            return
        self.held = False
        owner = _read_lock(self.path)
        if owner is not None and owner.get("pid") == os.getpid():
            try:
                os.unlink(self.path)
            except OSError:
                pass


# --- what the directory holds ---------------------------------------------------------------


def _describe_run(paths: list[Path]) -> str:
    """Setup, time reached and commit of the run whose snapshots are ``paths``."""
    from ashfall.io.snapshot import SnapshotError, load

    for path in sorted(paths, reverse=True):
        try:
            snap = load(path)
        except SnapshotError:
            continue
        commit = snap.git_revision[:12] if snap.git_revision != "unknown" else "unknown"
        return (
            f"setup {snap.setup_name!r}, t = {snap.time:.6g} reached in {path.name}, "
            f"commit {commit}, {len(paths)} snapshot{'s' if len(paths) != 1 else ''}"
        )
    return f"{len(paths)} snapshot files, none readable"


class OutputDir:
    """Claims an output directory for a run: creates it, locks it, checks what it holds.

    Parameters
    ----------
    directory : str or os.PathLike
    overwrite : bool
        Replace the run found there; its files go once the new first snapshot is written.
    restart : str or os.PathLike, optional
        The snapshot the run continues; a restart into its own directory continues that run.
    """

    def __init__(self, directory, *, overwrite: bool = False, restart=None):
        self.path = Path(directory)
        self.overwrite = overwrite
        self.restart = Path(restart) if restart is not None else None
        self.lock = RunLock(self.path)
        self._old: list[Path] = []
        self._written: set[str] = set()

    def claim(self) -> OutputDir:
        """Create and lock the directory; raise OutputDirError before any work if refused."""
        if self.path.exists() and not self.path.is_dir():
            raise OutputDirError(f"output directory {self.path} exists and is not a directory")
        try:
            self.path.mkdir(parents=True, exist_ok=True)
        except OSError as err:
            reason, _ = os_reason(err)
            raise OutputDirError(f"cannot create output directory {self.path}: {reason}") from None
        self.lock.acquire()
        # what a killed run was writing: never a snapshot's name, and its writer is gone
        for tmp in self.path.glob(".snapshot_*.tmp"):
            tmp.unlink(missing_ok=True)
        try:
            self._check()
        except BaseException:
            self.lock.release()
            raise
        return self

    def _continues(self) -> bool:
        if self.restart is None:
            return False
        try:
            return self.restart.resolve().parent == self.path.resolve()
        except OSError:
            return False

    def _check(self) -> None:
        found = sorted(self.path.glob(SNAPSHOT_GLOB))
        if not found or self._continues():
            return
        if self.overwrite:
            self._old = found + [p for p in (self.path / LOG_NAME,) if p.exists()]
            return
        last = found[-1]
        raise OutputDirError(
            f"output directory {self.path} holds the snapshots of another run "
            f"({_describe_run(found)}); write elsewhere with --out DIR, replace that run "
            f"with --overwrite, or continue it with --restart {last}"
        )

    @property
    def log_path(self) -> Path:
        """Where the run's log goes: beside the old run's until the first snapshot is written."""
        if self._old:
            return self.path / NEW_LOG_NAME
        return self.path / LOG_NAME

    @property
    def log_append(self) -> bool:
        return self.restart is not None and not self._old

    def snapshot_written(self, path, log=None) -> None:
        """Called after every complete snapshot; the first one retires the old run's files."""
        self._written.add(Path(path).name)
        if not self._old:
            return
        for old in self._old:
            if old.name in self._written or old.name == LOG_NAME:
                continue
            try:
                old.unlink()
            except FileNotFoundError:
                pass
        new_log = self.path / NEW_LOG_NAME
        if new_log.exists():
            os.replace(new_log, self.path / LOG_NAME)
            if log is not None:
                log.path = self.path / LOG_NAME
        self._old = []

    def release(self) -> None:
        if self._old:  # never reached a first snapshot: the old run stays as it was
            try:
                (self.path / NEW_LOG_NAME).unlink()
            except FileNotFoundError:
                pass
        self.lock.release()
