"""Time-step criteria (Price et al. 2018, PASA 35, e031, eqs. 71-73): the global minimum and
per particle, for block time steps."""

from __future__ import annotations

import numpy as np
from numba import njit, prange


def hydro_timestep(h, signal_speed, accel, active, courant, force_factor) -> float:
    """min over active particles of C_cour h / v_sig and C_force sqrt(h / |a|): the minimum
    of :func:`hydro_timestep_particles`."""
    idx = np.flatnonzero(active).astype(np.int64)
    if idx.size == 0:
        return np.inf
    dt = np.empty(h.shape[0])
    which = np.empty(h.shape[0], dtype=np.int8)
    hydro_timestep_particles(h, signal_speed, accel, idx, courant, force_factor, dt, which)
    return float(dt[idx].min())


#: Names of the criteria a particle's time step can come from, by the index that
#: :func:`hydro_timestep_particles` writes; module criteria follow, in module order.
CRITERIA = ("courant", "force")


@njit(parallel=True, cache=True)
def hydro_timestep_particles(h, signal_speed, accel, idx, courant, force_factor, dt, which):
    """dt[a] = min(C_cour h_a / v_sig,a, C_force sqrt(h_a / |a_a|)) for the particles in
    ``idx`` (Price et al. 2018, eqs. 71-72), and which of the two it is (0 Courant, 1 force)."""
    for i in prange(idx.shape[0]):
        a = idx[i]
        best = np.inf
        kind = 0
        if signal_speed[a] > 0.0:
            best = courant * h[a] / signal_speed[a]
        amag = np.sqrt(accel[a, 0] ** 2 + accel[a, 1] ** 2 + accel[a, 2] ** 2)
        if amag > 0.0:
            dt_force = force_factor * np.sqrt(h[a] / amag)
            if dt_force < best:
                best = dt_force
                kind = 1
        dt[a] = best
        which[a] = kind


class TimestepCollapse(RuntimeError):
    """A particle's time step fell below the smallest the run allows; the message names the
    particle, the criterion and the values that set it."""
