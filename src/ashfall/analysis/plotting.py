"""Plots of snapshots: what ``ashfall plot`` draws.

One PNG per snapshot and field, ``<snapshot stem>_<field>.png``, with these panels:

- a profile against x (every particle a dot) for 1D runs, and for any run whose setup's exact
  solution is given against ``"x"``;
- for 2D runs, the SPH-interpolated field on the plane; for 3D runs, a slice at z = 0 (the
  mid-plane when z = 0 is not inside the box) and a projection along z: the column density for
  ``density``, the density-weighted line-of-sight mean for other fields;
- a radial profile about :attr:`Snapshot.centre` when the exact solution is given against
  ``"r"`` (Sedov).

Exact solutions come from ``setup.exact(params, t)``, which returns a dict with ``"x"`` (or
``"r"`` for radial problems) and profiles keyed by interface field names (``density``,
``velocity_x``, ``velocity_r``, ``pressure``, ``internal_energy``, ...); they are drawn over
the particles in the panels of the same coordinate.

Figures are made with matplotlib's object API on an Agg canvas, never pyplot, so plotting
leaves no global state behind.
"""

from __future__ import annotations

import dataclasses
import warnings
from pathlib import Path

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.colors import LogNorm
from matplotlib.figure import Figure

from ashfall.analysis.interpolate import render_projection, render_slice
from ashfall.io.rundir import write_failed
from ashfall.io.snapshot import Snapshot, load, snapshots

TYPE_STYLE = {0: ("gas", "C0"), 3: ("boundary", "0.6"), 1: ("dust", "C1"), 2: ("sink", "k")}


def exact_solution(snap: Snapshot, setup=None) -> dict | None:
    """The setup's exact solution at the snapshot's time, or None if it has none.

    Parameters
    ----------
    snap : Snapshot
    setup : Setup, optional
        Looked up by ``snap.setup_name`` when omitted.
    """
    if setup is None:
        from ashfall import registry

        try:
            setup = registry.setup(snap.setup_name)
        except KeyError:
            return None
    if getattr(setup, "exact", None) is None:
        return None
    values = snap.params.section("setup")
    names = {f.name for f in dataclasses.fields(setup.Params)}
    try:
        params = setup.Params(**{k: v for k, v in values.items() if k in names})
        return setup.exact(params, snap.time)
    except Exception as err:  # an exact solution must never stop the plot itself
        warnings.warn(f"no exact solution for {snap.path.name}: {err}", stacklevel=2)
        return None


def default_fields(snap: Snapshot) -> list[str]:
    """Fields plotted when none is asked for."""
    if snap.ndim == 1:
        wanted = ["density", "velocity_x", "pressure", "internal_energy"]
        return [f for f in wanted if f in snap]
    return ["density"]


def _values(snap: Snapshot, field: str, *, radial: bool = False) -> np.ndarray:
    """The field as one number per particle (vectors: x component in 1D, else magnitude)."""
    if radial and field == "velocity":
        field = "velocity_r"
    arr = snap[field]
    if arr.ndim == 2:
        arr = arr[:, 0] if snap.ndim == 1 else np.sqrt(np.sum(arr * arr, axis=1))
    return np.asarray(arr, dtype=np.float64)


def _scatter(ax, coord, values, ptype, exact, exact_coord, field, xlabel):
    for t, (label, colour) in TYPE_STYLE.items():
        sel = ptype == t
        if sel.any():
            ax.plot(coord[sel], values[sel], ".", ms=2, color=colour, label=label)
    if exact is not None and exact_coord in exact and field in exact:
        ax.plot(exact[exact_coord], exact[field], "-", color="C3", lw=1.2, label="exact")
    ax.set_xlabel(xlabel)
    ax.set_ylabel(f"{field} [code units]")
    ax.legend(loc="best", fontsize=7, markerscale=3)


def _image_grid(lo, hi, npix):
    span = np.array([hi[0] - lo[0], hi[1] - lo[1]])
    scale = npix / span.max()
    nx, ny = (max(8, int(round(s * scale))) for s in span)
    return (lo[0], hi[0], lo[1], hi[1]), (nx, ny)


def _map(fig, ax, image, extent, title, log):
    finite = image[np.isfinite(image)]
    norm = None
    if log and finite.size and finite.min() > 0 and finite.max() / finite.min() > 30:
        norm = LogNorm(vmin=finite.min(), vmax=finite.max())
    im = ax.imshow(
        image,
        origin="lower",
        extent=extent,
        norm=norm,
        cmap="viridis",
        interpolation="nearest",
        aspect="equal",
    )
    fig.colorbar(im, ax=ax, shrink=0.85)
    ax.set_xlabel("x")
    ax.set_ylabel("y")
    ax.set_title(title, fontsize=9)


def plot_snapshot(snap, fields=None, out_dir=None, *, setup=None, npix: int = 256) -> list[Path]:
    """Draw a snapshot, one PNG per field.

    Parameters
    ----------
    snap : Snapshot or str or os.PathLike
    fields : str or list of str, optional
        Interface field names; :func:`default_fields` when omitted.
    out_dir : str or os.PathLike, optional
        Where the PNGs go; the snapshot's directory when omitted.
    setup : Setup, optional
        For the exact solution; looked up by name when omitted.
    npix : int
        Pixels along the longer side of maps.

    Returns
    -------
    list of pathlib.Path
        The PNGs written.

    Raises
    ------
    ashfall.io.snapshot.UnknownFieldError
        For a field the snapshot does not have (checked before anything is drawn).
    """
    snap = snap if isinstance(snap, Snapshot) else load(snap)
    fields = (
        default_fields(snap)
        if fields is None
        else ([fields] if isinstance(fields, str) else list(fields))
    )
    for field in fields:
        snap[field]  # unknown fields fail before any file is written
    out_dir = Path(out_dir) if out_dir is not None else snap.path.parent
    try:
        out_dir.mkdir(parents=True, exist_ok=True)
    except OSError as err:
        raise write_failed(out_dir, err) from None
    exact = exact_solution(snap, setup)
    written = []
    for field in fields:
        path = out_dir / f"{snap.path.stem}_{field}.png"
        fig = _figure(snap, field, exact, npix)
        # whole or not at all, like a snapshot: a refused write leaves no partial PNG
        tmp = path.with_name(f".{path.name}.tmp")
        try:
            FigureCanvasAgg(fig).print_png(str(tmp))
            tmp.replace(path)
        except OSError as err:
            tmp.unlink(missing_ok=True)
            raise write_failed(path, err) from None
        written.append(path)
    return written


def _figure(snap: Snapshot, field: str, exact, npix: int) -> Figure:
    ndim = snap.ndim
    ptype = snap["particle_type"].astype(int)
    panels = []
    if ndim == 1 or (exact is not None and "x" in exact):
        panels.append("profile")
    if ndim >= 2:
        panels.append("slice")
    if ndim == 3:
        panels.append("projection")
    if exact is not None and "r" in exact:
        panels.append("radial")
    fig = Figure(figsize=(5.0 * len(panels), 4.2), layout="constrained")
    axes = fig.subplots(1, len(panels), squeeze=False)[0]
    fig.suptitle(f"{snap.setup_name}   t = {snap.time:.5g}   {field}", fontsize=10)
    pos = snap["position"]
    lo, hi = np.asarray(snap.box.lo), np.asarray(snap.box.hi)
    gas = (ptype == 0) | (ptype == 3)
    for ax, panel in zip(axes, panels, strict=True):
        if panel == "profile":
            _scatter(ax, pos[:, 0], _values(snap, field), ptype, exact, "x", field, "x")
        elif panel == "radial":
            exact_field = "velocity_r" if field == "velocity" else field
            _scatter(
                ax,
                snap["radius"],
                _values(snap, field, radial=True),
                ptype,
                exact,
                "r",
                exact_field,
                "r",
            )
        else:
            extent, shape = _image_grid(lo[:2], hi[:2], npix)
            periods = tuple(float(hi[d] - lo[d]) if snap.box.periodic[d] else 0.0 for d in range(2))
            args = (
                pos[gas],
                snap["mass"][gas],
                snap["density"][gas],
                snap["smoothing_length"][gas],
            )
            values = _values(snap, field)[gas]
            if panel == "slice":
                z0 = 0.0 if ndim == 2 or lo[2] < 0.0 < hi[2] else 0.5 * (lo[2] + hi[2])
                image = render_slice(
                    *args, values, snap.kernel, extent, shape, z=z0, periods=periods
                )
                title = f"{field}, slice z = {z0:.3g}" if ndim == 3 else field
                _map(fig, ax, image, extent, title, log=False)
            else:
                rho = snap["density"][gas]
                column = render_projection(*args, rho, snap.kernel, extent, shape, periods=periods)
                if field == "density":
                    image, title = column, "column density"
                else:
                    weighted = render_projection(
                        *args, rho * values, snap.kernel, extent, shape, periods=periods
                    )
                    with np.errstate(invalid="ignore", divide="ignore"):
                        image = np.where(column > 0, weighted / column, np.nan)
                    title = f"density-weighted {field} along z"
                _map(fig, ax, image, extent, title, log=field == "density")
    return fig


def plot_path(path, fields=None, out_dir=None, *, npix: int = 256) -> list[Path]:
    """Draw one snapshot, or every snapshot of a run directory in time order."""
    path = Path(path)
    if path.is_dir():
        written = []
        for p in snapshots(path):
            written += plot_snapshot(p, fields, out_dir, npix=npix)
        return written
    return plot_snapshot(path, fields, out_dir, npix=npix)
