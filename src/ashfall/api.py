"""The Python entry points behind ``ashfall.run`` and ``ashfall run``."""

from __future__ import annotations

from pathlib import Path

from ashfall.config import resolve_config
from ashfall.io.log import ConservationLog
from ashfall.io.progress import ProgressBar
from ashfall.io.rundir import LOG_NAME, OutputDir, WriteFailed
from ashfall.io.snapshot import read_restart
from ashfall.simulation import Simulation

__all__ = ["LOG_NAME", "run", "run_from_cli"]


def run(setup, out=None, *, overrides=(), restart=None, overwrite=False, **params) -> Simulation:
    """Run a setup to its end and return the Simulation.

    Parameters
    ----------
    setup : str or path
        A built-in setup name or a TOML parameter file.
    out : str or path, optional
        Output folder for snapshots and the conserved-quantities log; nothing is written when
        omitted.
    overrides : iterable of str
        ``"KEY=VALUE"`` strings, as ``--set`` on the command line.
    restart : str or path, optional
        A snapshot to continue from; the run then reproduces the uninterrupted one bitwise.
        Into the snapshot's own folder it continues that run, numbering on.
    overwrite : bool
        Replace a run found in ``out`` (its snapshots and log are removed once this run's
        first snapshot is written). Without it, a folder that holds another run's snapshots
        is refused.
    **params
        Parameter values (``nx=256``, ``rho="1e-7 g/cm^3"``, ``**{"hydro.alpha": 0.5}``).

    Raises
    ------
    ashfall.config.ConfigError
        On bad parameters, before any work is done.
    ashfall.io.rundir.OutputDirError
        Before any work, when ``out`` cannot be created, holds another run's snapshots
        (without ``overwrite``), or is in use by a run that is still going.
    ashfall.io.rundir.WriteFailed
        When the system refuses a write; the run stops there, what was written is intact
        and ``err.last_complete`` is the snapshot to restart from.
    """
    if restart is not None:
        data = read_restart(restart)
        stored = {key.replace(":", ".", 1): value for key, value in data["params"].items()}
        stored.update(params)
        config = resolve_config(data["setup_name"], overrides, **stored)
    else:
        data = None
        config = resolve_config(setup, overrides, **params)
    # the output folder is claimed before any work: refused folders cost nothing
    outdir = None
    if out is not None:
        outdir = OutputDir(out, overwrite=overwrite, restart=restart).claim()
    try:
        sim = Simulation(config, restart=data)
        if restart is not None:
            sim.last_snapshot = Path(restart)
        progress = ProgressBar(sim.tmax, t0=sim.time) if sim.run_params.progress else None
        if outdir is None:
            return sim.run(None, progress=progress)
        try:
            with ConservationLog(outdir.log_path, sim.units, append=outdir.log_append) as log:
                if not outdir.log_append:
                    log.write(sim)
                sim.run(
                    outdir.path,
                    progress=progress,
                    log=log,
                    on_snapshot=lambda path: outdir.snapshot_written(path, log),
                )
        except WriteFailed as err:
            if err.last_complete is None:  # the log, before the loop or at its close
                err.last_complete = sim.last_snapshot
                err.time, err.step = sim.time, sim.step_count
            raise
    finally:
        if outdir is not None:
            outdir.release()
    return sim


def run_from_cli(setup, overrides, out, restart, overwrite=False) -> Simulation:
    """``ashfall run``: the command line's run, with its output folder defaulting to the setup's
    name (or, for a restart, the snapshot's folder)."""
    if out is None:
        out = Path(str(setup)).stem if restart is None else Path(restart).parent
    return run(setup, out, overrides=overrides, restart=restart, overwrite=overwrite)
