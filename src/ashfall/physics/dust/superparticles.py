"""Dust super-particles: grains that feel the drag of the gas interpolated at their position.

Each dust particle (``ptype`` 1) stands for many grains of one size (docs/dust.md, section
"Super-particles"). The gas density, velocity, sound speed and adiabatic
index at the grain come from an SPH interpolation over the gas neighbours with *the gas
particles' own smoothing lengths*, rho_g(x_a) = sum_b m_b W(x_a - x_b, h_b) (eq. S1): the
gas field as the gas resolves it, whatever the dust resolution (a lone test grain has no
meaningful h of its own), and the same kernel the two-fluid drag uses for its pairs
(Laibe & Price 2012a, MNRAS 420, 2345, sec. 3: the gas smoothing length in the drag terms).
The stopping time of each grain follows from the drag laws of
:mod:`ashfall.physics.dust.drag` with that interpolated gas and the particle's own
``grain_size`` field (eq. S2; growth can evolve the field later). With ``back_reaction`` the
gas takes the opposite impulse, shared among the gas particles whose kernels reach the
grain in proportion to their weight in the interpolation, and the drag heat (eqs. S5-S6).

Two integrators (``integrator``):

* ``exponential`` (default) -- the drag is operator split in the Strang form: before the first
  kick and after the last kick of each step the simulation calls :meth:`implicit_update` with
  dt/2 (``operator_split = "strang"``), which updates v_d - v_g with the exact solution of
  d(v_d - v_g)/dt = Delta a - (1 + eps)(v_d - v_g)/t_d for frozen gas and forcing (eq. S7;
  the analytic drag update of Lorén-Aguilar & Bate 2014, MNRAS 443, 927, with the non-drag
  relative acceleration Delta a). Delta a = a_d - a_g(x_d) is removed from the grains' kicks
  (they are kicked with the gas's acceleration at their position), so that for t_d << dt the
  drift moves the grain with v_g + Delta a t_d/(1 + eps), its terminal velocity; no drag
  time-step limit. Per grain and per step length, ready for individual time steps.
* ``explicit`` -- drag accelerations and heating in ``derivs`` (eqs. S3, S5, S6), with
  dt <= ``drag_factor`` min t_d.

The module requires hydro (gas sound speed and pressure) and reads ``derivs.a`` as left by
the modules before it (hydro, ``external_gravity``): list it after them in a setup. A coupled
grain's ``derivs.a`` is then the gas's, so the engine's force criterion does not see a force on
the dust alone; such a force brings its own time-step limit (``external_gravity`` does).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ashfall.config.spec import param
from ashfall.physics.dust import _superparticle_kernels as _kernels
from ashfall.physics.dust.drag import DRAG_CONSTANT_K, DRAG_CONSTANT_TS, DragConstants
from ashfall.physics.dust.params import DragParams
from ashfall.physics.dust.scheme import DustScheme
from ashfall.registry import register_physics
from ashfall.state.particles import PARTICLE_TYPES, FieldSpec

INTEGRATORS = ("exponential", "explicit")

#: stopping time stored for gas and for grains without gas: the largest float (the engine's
#: NaN guard rejects inf).
NO_DRAG = float(np.finfo(np.float64).max)

GRAIN_SIZE = FieldSpec(
    "grain_size", 1, {"L": 1}, "dust_superparticles", "Grain radius s of each dust particle"
)
GRAIN_STOPPING_TIME = FieldSpec(
    "grain_stopping_time",
    1,
    {"t": 1},
    "dust_superparticles",
    "Stopping time t_d of each grain in the interpolated gas (max float: gas, or no gas)",
)
GAS_DENSITY_AT_GRAIN = FieldSpec(
    "gas_density_at_grain",
    1,
    {"M": 1, "L": -3},
    "dust_superparticles",
    "Gas density interpolated at each grain, sum_b m_b W(x_a - x_b, h_b) (0 for gas)",
)
RELATIVE_ACCELERATION = FieldSpec(
    "grain_relative_acceleration",
    3,
    {"L": 1, "t": -2},
    "dust_superparticles",
    "Non-drag acceleration of each grain relative to the gas at its position (Delta a)",
)


@dataclass(frozen=True)
class SuperparticleDustParams(DragParams):
    """Drag law (the fields of :class:`~ashfall.physics.dust.params.DragParams`), back-reaction
    and integrator of the super-particle scheme (config section ``[dust_superparticles]``).

    With ``constant_ts`` the stopping time is that of the grain, t_d of dv_d/dt =
    -(v_d - v_g)/t_d; with ``constant_k``, t_d = rho_d/K (the mixture then relaxes on
    rho_g rho_d/(K rho) when the back-reaction is on).
    """

    back_reaction: bool = param(
        False,
        "true: the gas takes the opposite impulse and the drag heat (momentum conserving); "
        "false: test grains",
    )
    integrator: str = param(
        "exponential",
        "exponential: exact drag update over dt/2 before and after each step (Strang), no "
        "time-step limit; explicit: drag in the leapfrog with dt <= drag_factor t_d",
        choices=INTEGRATORS,
    )
    drag_factor: float = param(
        0.5, "explicit integrator: dt <= drag_factor * min t_d", lo=0.0, hi=2.0, lo_open=True
    )
    active: bool = param(True, "false turns the module off")


@dataclass(frozen=True)
class DragUpdateReport:
    """What the last exponential drag update did (for logs and tests).

    Attributes
    ----------
    dt : float
        Length of the update.
    min_stopping_time : float
        Shortest grain stopping time.
    momentum_change : ndarray (3,)
        Sum of m dv of the drag impulses over all particles (round-off with back-reaction).
    kinetic_energy_change, heat : float
        Sum of m (v'^2 - v^2)/2 and of m du over the particles.
    """

    dt: float
    min_stopping_time: float
    momentum_change: np.ndarray
    kinetic_energy_change: float
    heat: float


@register_physics("dust_superparticles")
class SuperparticleDust(DustScheme):
    """Dust super-particles with drag from the interpolated gas (docs/dust.md eqs. S1-S7).

    Owns ``grain_size``, ``grain_stopping_time``, ``gas_density_at_grain`` and
    ``grain_relative_acceleration``. Requires hydro.

    Block steps (``run.timestepping = "individual"``; docs/timesteps.md): the gas is
    interpolated at the active grains from their neighbours' predicted state;
    ``compute_derivatives`` writes the active particles' rows only (with the explicit drag, a
    gas row's back-reaction reads the gas interpolated at its grains, summed over the grains'
    own rows); an inactive particle keeps the rates (and, exponential, the Delta a) of its
    step's start. Criterion: explicit, ``drag_factor`` t_d per grain and, with the
    back-reaction, ``drag_factor`` times the shortest t_d of the grains in each gas particle's
    kernel; exponential, none. The exponential update splits each grain's impulse of eq. S7
    into the shares m_b W_ab/rho_g(x_a) of its gas neighbours b (which sum to one, eq. S1)
    and treats the pairs with at least one stepping member, each over min(dt_a, dt_b): a
    stepping grain is solved against all its gas, a non-stepping grain (a partner of stepping
    gas) takes the shares of its stepping gas only, and with the back-reaction each gas
    particle takes the opposite of every share it is in and the pair's heat
    (m_a W_ab/rho_g(x_a)) dv_ab . (vbar_b - vbar_a), so momentum is conserved to round-off
    and kinetic plus thermal energy too (up to the work of the free part Delta a dt, as on
    global steps); the free part is the stepping grains' own term; pairs of two
    non-stepping particles are left alone. What it reads from the neighbours
    (``halo_fields``): position, velocity, mass, density, smoothing length, sound speed,
    pressure and acceleration of the gas; with the back-reaction, the grains' velocity and
    Delta a and the gas interpolated at them (summed over the grains' own rows).

    Parameters
    ----------
    params : SuperparticleDustParams
        Drag law and grain properties, back-reaction, integrator.
    ndim, kernel, units
        As every module; the interpolation uses ``kernel`` with the gas smoothing lengths.
    """

    Params = SuperparticleDustParams
    requires = ("hydro",)
    block_steps = True
    halo_fields = (
        "position",
        "velocity",
        "mass",
        "density",
        "smoothing_length",
        "sound_speed",
        "pressure",
        "acceleration",
        "grain_relative_acceleration",
    )
    #: the simulation calls implicit_update with dt/2 before the first kick and after the last
    operator_split = "strang"

    def __init__(self, params: SuperparticleDustParams, *, ndim, kernel, units):
        super().__init__(params, ndim=ndim, kernel=kernel, units=units)
        self.drag = DragConstants.from_params(params, units)
        if self.drag.law not in (DRAG_CONSTANT_K, DRAG_CONSTANT_TS) and not (
            self.drag.grain_size > 0.0
        ):
            raise ValueError("dust_superparticles needs grain_size > 0 with a physical drag law")
        self.exponential = params.integrator == "exponential"
        self.last_update: DragUpdateReport | None = None
        # block steps, explicit drag with back-reaction: the gas's criterion of the last
        # evaluation of each gas particle (:meth:`_gas_drag_time`)
        self._gas_time: np.ndarray | None = None

    # --- fields -----------------------------------------------------------------------------
    def fields(self):
        if not self.params.active:
            return ()
        return (GRAIN_SIZE, GRAIN_STOPPING_TIME, GAS_DENSITY_AT_GRAIN, RELATIVE_ACCELERATION)

    def initialise(self, state):
        if not self.params.active:
            return
        dust = state.ptype == PARTICLE_TYPES["dust"]
        if GRAIN_SIZE.name not in state.fields:
            state.add_field(GRAIN_SIZE, 0.0)[dust] = self.drag.grain_size
        for spec, value in (
            (GRAIN_STOPPING_TIME, NO_DRAG),
            (GAS_DENSITY_AT_GRAIN, 0.0),
            (RELATIVE_ACCELERATION, 0.0),
        ):
            if spec.name not in state.fields:
                state.add_field(spec, value)

    # --- the gas at the grains ----------------------------------------------------------------
    def gas_at_grains(self, state, nbrs, box, accel=None):
        """The gas interpolated at every grain (eq. S1).

        Returns
        -------
        rho_gas : ndarray (n,)
        v_gas : ndarray (n, 3)
        sound_speed, gamma : ndarray (n,)
        a_gas : ndarray (n, 3)
            Gas acceleration ``accel`` at the grain (zeros without ``accel``).
        Gas rows are zero (gamma 1).
        """
        n = state.n
        rho_gas, cs, gamma = np.empty(n), np.empty(n), np.empty(n)
        v_gas, a_gas = np.empty((n, 3)), np.empty((n, 3))
        _kernels.gas_at_grains_kernel(
            state.phase(),
            *self._geometry(state, nbrs, box),
            state.v,
            state.rho,
            state["sound_speed"],
            state["pressure"],
            np.zeros((n, 3)) if accel is None else accel,
            rho_gas,
            v_gas,
            cs,
            gamma,
            a_gas,
        )
        return rho_gas, v_gas, cs, gamma, a_gas

    def stopping_times(self, state, rho_gas, v_gas, cs, gamma):
        """t_d of every grain (eq. S2); inf for gas rows and grains without gas."""
        out = np.empty(state.n)
        _kernels.stopping_time_kernel(
            state.phase(),
            state.v,
            state.rho,
            state["grain_size"],
            rho_gas,
            v_gas,
            cs,
            gamma,
            self.drag.as_tuple(),
            out,
        )
        return out

    def _store(self, state, rho_gas, t_d, rows=None):
        """The outputs, of the particles of the mask ``rows`` (every one by default)."""
        if rows is None:
            state["gas_density_at_grain"][:] = rho_gas
            state["grain_stopping_time"][:] = np.minimum(t_d, NO_DRAG)
        else:
            state["gas_density_at_grain"][rows] = rho_gas[rows]
            state["grain_stopping_time"][rows] = np.minimum(t_d[rows], NO_DRAG)

    def _geometry(self, state, nbrs, box):
        return (
            state.x,
            state.m,
            state.h,
            nbrs.indptr,
            nbrs.indices,
            box.period_array(),
            self.kernel.kid,
            self.ndim,
        )

    # --- derivatives --------------------------------------------------------------------------
    def drag_rates(self, state, nbrs, box, rows=None):
        """The explicit drag terms at the current state (eqs. S3, S5, S6), of the particles of
        the mask ``rows`` (every one by default; block steps: the active ones, ``nbrs``
        holding their neighbours' rows too, :meth:`rows_with_neighbours`).

        Returns
        -------
        accel : ndarray (n, 3)
            Drag acceleration of every particle (gas: zero without back-reaction).
        dudt : ndarray (n,)
            Drag heating of the gas.
        """
        rho_gas, v_gas, cs, gamma, _ = self.gas_at_grains(state, nbrs, box)
        t_d = self.stopping_times(state, rho_gas, v_gas, cs, gamma)
        self._store(state, rho_gas, t_d, rows)
        accel = np.empty((state.n, 3))
        dudt = np.empty(state.n)
        if self.params.back_reaction:
            # the gas's criterion on block steps (also at an evaluation of every particle:
            # the first, and each at a block's end)
            self._gas_drag_time(
                state,
                nbrs,
                box,
                np.ones(state.n, dtype=np.bool_) if rows is None else rows,
                rho_gas,
                np.minimum(t_d, NO_DRAG),
            )
        _kernels.explicit_rates_kernel(
            state.phase(),
            state.active_mask() if rows is None else state.active_mask() & rows,
            *self._geometry(state, nbrs, box),
            state.v,
            state.rho,
            rho_gas,
            v_gas,
            t_d,
            bool(self.params.back_reaction),
            accel,
            dudt,
        )
        return accel, dudt

    def compute_derivatives(self, state, nbrs, box, derivs):
        if not self.params.active:
            return
        active = derivs.active
        rows = None
        if active is not None and active.shape[0] < state.n:
            # block steps: the active particles' rows only, the others keep their rates
            rows = np.zeros(state.n, dtype=np.bool_)
            rows[active] = True
        if not self.exponential:
            if rows is None:
                accel, dudt = self.drag_rates(state, nbrs, box)
                derivs.a += accel
                derivs.dudt += dudt
                return
            # a gas row's back-reaction reads the gas interpolated at its grains, which the
            # grains sum over their own rows
            whole = self.rows_with_neighbours(state, nbrs, box, rows)
            accel, dudt = self.drag_rates(state, whole, box, rows)
            derivs.a[active] += accel[active]
            derivs.dudt[active] += dudt[active]
            return
        rho_gas, v_gas, cs, gamma, a_gas = self.gas_at_grains(state, nbrs, box, derivs.a)
        t_d = self.stopping_times(state, rho_gas, v_gas, cs, gamma)
        self._store(state, rho_gas, t_d, rows)
        # the grains are kicked with the gas's acceleration at their position; the rest,
        # Delta a, enters the exact drag update (eq. S7)
        coupled = (state.ptype == PARTICLE_TYPES["dust"]) & (t_d < math.inf)
        relative = state["grain_relative_acceleration"]
        if rows is None:
            relative[:] = 0.0
        else:
            relative[rows] = 0.0
            coupled &= rows
        relative[coupled] = derivs.a[coupled] - a_gas[coupled]
        derivs.a[coupled] = a_gas[coupled]

    def _gas_drag_time(self, state, nbrs, box, rows, rho_gas, t_d):
        """Keep, for the gas of ``rows``, the shortest t_d of the grains in its kernel: its
        criterion with the explicit back-reaction on block steps (:meth:`timestep_particles`
        reads it right after the evaluation that wrote it)."""
        if self._gas_time is None or self._gas_time.shape[0] != state.n:
            self._gas_time = np.full(state.n, np.inf)
        _kernels.gas_drag_time_kernel(
            state.phase(), rows, *self._geometry(state, nbrs, box), rho_gas, t_d, self._gas_time
        )

    def timestep_particles(self, state, derivs, idx):
        """dt <= ``drag_factor`` t_d of each grain with the explicit drag, and of each gas
        particle the shortest t_d of the grains in its kernel with the back-reaction; no limit
        with the exponential update."""
        limit = np.full(idx.shape[0], np.inf)
        if not self.params.active or self.exponential:
            return limit
        dust = (state.ptype[idx] == PARTICLE_TYPES["dust"]) & state.active_mask()[idx]
        limit[dust] = self.params.drag_factor * state["grain_stopping_time"][idx[dust]]
        if self.params.back_reaction and self._gas_time is not None:
            gas = state.phase()[idx] == _kernels.GAS
            gas &= state.active_mask()[idx]
            limit[gas] = self.params.drag_factor * self._gas_time[idx[gas]]
        return limit

    def timestep(self, state, derivs):
        if not self.params.active or self.exponential:
            return math.inf
        dust = (state.ptype == PARTICLE_TYPES["dust"]) & state.active_mask()
        if not dust.any():
            return math.inf
        return float(self.params.drag_factor * np.min(state["grain_stopping_time"][dust]))

    # --- the exponential update ----------------------------------------------------------------
    def _neighbours(self, state, box):
        """A symmetric neighbour list of the current state (after a restart, when the
        simulation holds none yet)."""
        from ashfall.neighbours import SKIN, build_tree, find_neighbours

        tree = build_tree(state.x, self.ndim, box)
        return find_neighbours(
            tree, state.x, self.kernel.radius * state.h * (1.0 + SKIN), box, symmetric=True
        )

    def implicit_update(self, state, nbrs, box, dt, stepping=None):
        """Exact drag update of grains (and gas, with back-reaction) over dt (eqs. S5-S7).

        Called by the simulation with dt/2 before the first kick and after the last kick of a
        step; gas and forcing are frozen over dt, every row reads the velocities at the start
        of the update (Jacobi form, race-free). On block steps (``stepping``, ``dt`` per
        particle) the grain-gas pairs with a stepping member, each over min(dt_a, dt_b)
        (class docstring).
        """
        if not self.params.active or not self.exponential:
            return
        if stepping is not None:
            self._block_update(state, nbrs, box, np.ascontiguousarray(dt, dtype=float), stepping)
            return
        if dt <= 0.0:
            return
        if nbrs is None:
            nbrs = self._neighbours(state, box)
        rho_gas, v_gas, cs, gamma, _ = self.gas_at_grains(state, nbrs, box)
        t_d = self.stopping_times(state, rho_gas, v_gas, cs, gamma)
        self._store(state, rho_gas, t_d)
        phase = state.phase()
        active = state.active_mask()
        back = bool(self.params.back_reaction)
        n = state.n
        dv_total, dv_drag = np.empty((n, 3)), np.empty((n, 3))
        _kernels.grain_impulse_kernel(
            phase,
            active,
            state.v,
            state.rho,
            rho_gas,
            v_gas,
            state["grain_relative_acceleration"],
            t_d,
            back,
            float(dt),
            dv_total,
            dv_drag,
        )
        v_old = state.v.copy()
        momentum_before = np.sum(state.m[:, None] * v_old, axis=0)
        state.v += dv_total
        heat = 0.0
        if back:
            geometry = self._geometry(state, nbrs, box)
            dv_gas = np.empty((n, 3))
            _kernels.gas_impulse_kernel(phase, active, *geometry, rho_gas, dv_drag, dv_gas)
            state.v += dv_gas
            work = np.empty(n)
            _kernels.grain_work_kernel(
                phase, state.x, v_old, state.v, *geometry[1:], rho_gas, dv_drag, work
            )
            du = np.empty(n)
            _kernels.gas_heating_kernel(phase, active, *geometry, rho_gas, work, du)
            state.u += du
            heat = float(np.sum(state.m * du))
        free = np.sum(state.m[:, None] * (dv_total - dv_drag), axis=0)
        momentum = np.sum(state.m[:, None] * state.v, axis=0) - momentum_before - free
        kinetic = 0.5 * float(np.sum(state.m * (np.sum(state.v**2, axis=1) - np.sum(v_old**2, 1))))
        finite = t_d[t_d < math.inf]
        self.last_update = DragUpdateReport(
            float(dt), float(finite.min()) if finite.size else math.inf, momentum, kinetic, heat
        )

    def _block_update(self, state, nbrs, box, dt, stepping):
        """The exponential update on block steps: each grain's impulse of eq. S7 split into
        the shares of its gas neighbours (eq. S1), each pair with a stepping member over its
        own step, the gas taking the opposite of each share and its heat."""
        # the stepping particles and their partners, whose rows the engine made whole
        rows = stepping | (nbrs.indptr[1:] > nbrs.indptr[:-1])
        rho_gas, v_gas, cs, gamma, _ = self.gas_at_grains(state, nbrs, box)
        t_d = self.stopping_times(state, rho_gas, v_gas, cs, gamma)
        self._store(state, rho_gas, t_d, rows)
        phase = state.phase()
        active = state.active_mask() & rows
        back = bool(self.params.back_reaction)
        n = state.n
        geometry = self._geometry(state, nbrs, box)
        grains = (
            state.v,
            state.rho,
            rho_gas,
            v_gas,
            state["grain_relative_acceleration"],
            t_d,
            back,
        )
        dv_total, dv_drag = np.empty((n, 3)), np.empty((n, 3))
        _kernels.block_grain_impulse_kernel(
            phase, active, stepping, dt, *geometry, *grains, dv_total, dv_drag
        )
        v_old = state.v.copy()
        momentum_before = np.sum(state.m[:, None] * v_old, axis=0)
        v_new = v_old + dv_total
        heat = 0.0
        if back:
            du = np.empty(n)
            _kernels.block_gas_impulse_kernel(
                phase, active, stepping, dt, *geometry, v_old, *grains[1:], v_new, du
            )
            state.u += du
            heat = float(np.sum(state.m * du))
        state.v[:] = v_new
        free = np.sum(state.m[:, None] * (dv_total - dv_drag), axis=0)
        momentum = np.sum(state.m[:, None] * state.v, axis=0) - momentum_before - free
        kinetic = 0.5 * float(np.sum(state.m * (np.sum(state.v**2, axis=1) - np.sum(v_old**2, 1))))
        finite = t_d[rows & (t_d < math.inf)]
        self.last_update = DragUpdateReport(
            float(np.max(dt[stepping])) if stepping.any() else 0.0,
            float(finite.min()) if finite.size else math.inf,
            momentum,
            kinetic,
            heat,
        )

    # --- snapshots ---------------------------------------------------------------------------
    def scheme_name(self):
        return "Super-particles, gas interpolated with the gas smoothing lengths"

    def scheme_details(self):
        p = self.params
        return {
            "Dust drag integrator": p.integrator,
            "Dust back-reaction": "on" if p.back_reaction else "off",
        }
