"""The ``ashfall`` command line.

::

    ashfall run SETUP [--set KEY=VALUE]... [--out DIR] [--restart SNAPSHOT] [--overwrite]
    ashfall setups [NAME]
    ashfall plot SNAPSHOT_OR_DIR [--field NAME]... [--out DIR]
    ashfall info SNAPSHOT
    ashfall convert SNAPSHOT --to phantom [--out PATH]

Bad input (an unknown setup or parameter, a value out of range, a missing or unreadable file)
gives a one-line ``ashfall: error: ...`` on stderr and exit status 2, before anything is
computed or written. So does an output directory that holds another run's snapshots (unless
``--overwrite`` or a ``--restart`` from one of them), that is in use by a running run, or that
cannot be created.

A write the system refuses (a snapshot, the log, a Phantom export, a plot: no space, file size
limit, permissions) gives a one-line error naming the file and the reason, exit status 4; a run
stops there, keeps what it had written and prints the ``--restart`` that goes on from its last
complete snapshot.
"""

from __future__ import annotations

import argparse
import sys
import warnings
from pathlib import Path

from ashfall.config.loader import (
    ConfigError,
    declarations,
    declared_sections,
    format_value,
    resolve_config,
)
from ashfall.config.spec import allowed_range
from ashfall.io.phantom import PhantomExportError, write_phantom_dump
from ashfall.io.rundir import OutputDirError, WriteFailed
from ashfall.io.snapshot import SnapshotError, UnknownFieldError, load, snapshots
from ashfall.registry import LookupFailed

EXIT_BAD_INPUT = 2
#: A run stopped by the NaN/inf guard.
EXIT_NON_FINITE = 3
#: A write refused by the system (no space, file size limit, permissions).
EXIT_WRITE_FAILED = 4


class _BadInputError(Exception):
    """Raised inside the commands for input errors found by the CLI itself."""


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="ashfall", description="SPH for star and planet formation: gas, dust and radiation."
    )
    sub = p.add_subparsers(dest="command", metavar="COMMAND", required=True)

    r = sub.add_parser("run", help="run a setup to its end time")
    r.add_argument("setup", metavar="SETUP", help="built-in setup name or TOML parameter file")
    r.add_argument(
        "--set",
        dest="overrides",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="override a parameter (repeatable); KEY is nx, tmax, hydro.alpha, ...",
    )
    r.add_argument("--out", metavar="DIR", help="output directory (default: named after the setup)")
    r.add_argument(
        "--restart",
        metavar="SNAPSHOT",
        help="continue from a snapshot (in its own directory: continue that run, numbering on)",
    )
    r.add_argument(
        "--overwrite",
        action="store_true",
        help="replace the run found in the output directory (its files are removed once this "
        "run's first snapshot is written)",
    )

    s = sub.add_parser("setups", help="list setups, or one setup's parameters")
    s.add_argument("name", nargs="?", metavar="NAME")

    pl = sub.add_parser("plot", help="plot a snapshot or every snapshot of a run")
    pl.add_argument("path", metavar="SNAPSHOT_OR_DIR")
    pl.add_argument(
        "--field",
        dest="fields",
        action="append",
        metavar="NAME",
        help="field to plot (repeatable; default: density, and for 1D runs also "
        "velocity_x, pressure, internal_energy)",
    )
    pl.add_argument(
        "--out", metavar="DIR", help="where the PNGs go (default: beside the snapshots)"
    )

    i = sub.add_parser("info", help="describe a snapshot")
    i.add_argument("path", metavar="SNAPSHOT")

    c = sub.add_parser("convert", help="export a snapshot to another format")
    c.add_argument("path", metavar="SNAPSHOT")
    c.add_argument("--to", required=True, choices=("phantom",), help="output format")
    c.add_argument(
        "--out",
        metavar="PATH",
        help="output file or directory (default: the snapshot's path with the suffix .phantom)",
    )
    return p


def main(argv=None) -> int:
    """Run the command line; returns the exit status.

    Parameters
    ----------
    argv : list of str, optional
        Arguments after the program name (``sys.argv[1:]`` when omitted).
    """
    parser = _parser()
    try:
        args = parser.parse_args(argv)
    except SystemExit as stop:  # argparse has printed its usage message
        return int(stop.code or 0)
    commands = {"run": _run, "setups": _setups, "plot": _plot, "info": _info, "convert": _convert}
    try:
        with warnings.catch_warnings():
            warnings.showwarning = _show_warning
            return commands[args.command](args)
    except WriteFailed as err:
        print(f"ashfall: error: {_one_line(err)}", file=sys.stderr)
        return EXIT_WRITE_FAILED
    except (
        OutputDirError,
        ConfigError,
        LookupFailed,
        SnapshotError,
        UnknownFieldError,
        PhantomExportError,
        _BadInputError,
    ) as err:
        print(f"ashfall: error: {_one_line(err)}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except BrokenPipeError:  # `ashfall info ... | head`
        return 0


def _show_warning(message, category, filename, lineno, file=None, line=None):
    print(f"ashfall: warning: {_one_line(message)}", file=sys.stderr)


def _one_line(err: BaseException) -> str:
    text = str(err) if not isinstance(err, KeyError) or not err.args else str(err.args[0])
    return " ".join(text.split())


# --- run ----------------------------------------------------------------------------------------


def _run(args) -> int:
    # all checks before anything is created: parameters, then the restart file
    config = resolve_config(args.setup, args.overrides)
    restart = None
    if args.restart is not None:
        snap = load(args.restart)
        if not snap.has_restart:
            raise _BadInputError(f"{args.restart}: has no Restart group, cannot restart from it")
        if snap.setup_name != config.setup_name:
            raise _BadInputError(
                f"{args.restart} is a snapshot of setup {snap.setup_name!r}, not "
                f"{config.setup_name!r}"
            )
        restart = args.restart
    if args.out is not None and Path(args.out).exists() and not Path(args.out).is_dir():
        raise _BadInputError(f"--out {args.out}: exists and is not a directory")
    from ashfall import api  # the simulation itself: imported only to run one
    from ashfall.simulation import NonFiniteError

    try:
        sim = api.run_from_cli(
            args.setup, list(args.overrides), args.out, restart, overwrite=args.overwrite
        )
    except NonFiniteError as err:
        print(f"ashfall: stopped: {_one_line(err)}", file=sys.stderr)
        return EXIT_NON_FINITE
    except WriteFailed as err:
        where = f" at t = {err.time:.6g} (step {err.step})" if err.time is not None else ""
        if err.last_complete is not None:
            way = (
                f"{err.last_complete} is the last complete snapshot: once there is room, go on "
                f"with ashfall run {args.setup} --restart {err.last_complete}"
            )
        else:
            way = "no snapshot was completed: once there is room, run it again"
        print(
            f"ashfall: error: {_one_line(err)}; the run stopped{where}, the files written "
            f"before are intact; {way}",
            file=sys.stderr,
        )
        return EXIT_WRITE_FAILED
    if sim.stopped_by_signal:
        print(
            f"ashfall: stopped by a signal at t = {sim.time:.6g} (step {sim.step_count}); "
            "the last snapshot holds the final state",
            file=sys.stderr,
        )
    return 0


# --- setups -------------------------------------------------------------------------------------


def _setups(args) -> int:
    from ashfall import registry

    if args.name is None:
        found = registry.setups()
        width = max((len(n) for n in found), default=0)
        for name, setup in found.items():
            print(f"{name:<{width}}  {setup.summary}")
        return 0
    setup = registry.setup(args.name)
    print(f"{setup.name}: {setup.summary}")
    print(f"physics: {', '.join(setup.physics) or 'none'}")
    for section, cls in declared_sections(setup).items():
        decl = declarations(cls)
        if not decl:
            continue
        print(f"\n[{section}]")
        rows = []
        for name, meta in decl.items():
            rows.append(
                (
                    name,
                    format_value(meta["default"]),
                    meta["unit"] or "-",
                    allowed_range(meta),
                    meta["help"],
                )
            )
        widths = [max(len(r[k]) for r in rows) for k in range(4)]
        for row in rows:
            print("  " + "  ".join(f"{row[k]:<{widths[k]}}" for k in range(4)) + f"  {row[4]}")
    print(
        f"\nSet any of them with --set KEY=VALUE (KEY or SECTION.KEY), e.g. "
        f"ashfall run {setup.name} --set tmax=0.1"
    )
    return 0


# --- info ---------------------------------------------------------------------------------------


def _info(args) -> int:
    snap = load(args.path)
    u = snap.units
    lines = [
        f"file        {snap.path}",
        f"setup       {snap.setup_name}",
        f"code        ashfall {snap.code_version} (git {snap.git_revision})",
        f"time        {snap.time:.10g} (code units; {snap.time * u.time:.6g} s)",
        f"step        {snap.step_count}",
        f"ndim        {snap.ndim}",
        f"particles   {snap.n}: " + ", ".join(f"{k} {v}" for k, v in snap.counts.items()),
        f"units       length {u.length:.6g} cm, mass {u.mass:.6g} g, time {u.time:.6g} s, "
        f"temperature {u.temperature:.6g} K",
        f"kernel      {snap.kernel.name} (radius {snap.kernel.radius:g} h), hfact {snap.hfact:g}",
        f"modules     {', '.join(snap.modules) or 'none'}",
        f"fields      {', '.join(snap.keys())}",
        f"restartable {'yes' if snap.has_restart else 'no'}",
        "parameters",
    ]
    lines += [f"  {key} = {format_value(value)}" for key, value in snap.params.items()]
    if snap.unused:
        lines.append("unused parameters")
        lines += [f"  {key} = {value}" for key, value in snap.unused.items()]
    print("\n".join(lines))
    return 0


# --- plot ---------------------------------------------------------------------------------------


def _plot(args) -> int:
    from ashfall.analysis.plotting import plot_snapshot  # matplotlib and numba: only here

    path = Path(args.path)
    if path.is_dir():
        paths = snapshots(path)
        if not paths:
            raise _BadInputError(f"{path}: no snapshot_*.hdf5 files")
    elif path.exists():
        paths = [str(path)]
    else:
        raise _BadInputError(f"no snapshot or run directory {str(path)!r}")
    snaps = [load(p) for p in paths]  # every file is checked before anything is drawn
    for snap in snaps:
        for field in args.fields or ():
            snap[field]
    for snap in snaps:
        for png in plot_snapshot(snap, args.fields, args.out):
            print(png)
    return 0


# --- convert ------------------------------------------------------------------------------------


def _convert(args) -> int:
    snap = load(args.path)
    default_name = snap.path.with_suffix(".phantom").name
    if args.out is None:
        out = snap.path.with_suffix(".phantom")
    elif Path(args.out).is_dir():
        out = Path(args.out) / default_name
    else:
        out = Path(args.out)
        if not out.parent.is_dir():
            raise _BadInputError(f"--out {args.out}: directory {str(out.parent)!r} does not exist")
    print(write_phantom_dump(snap, out))
    return 0


if __name__ == "__main__":
    sys.exit(main())
