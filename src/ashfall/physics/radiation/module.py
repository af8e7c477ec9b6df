"""The radiation module: grey flux-limited diffusion coupled to the gas (docs/radiation.md)."""

from __future__ import annotations

import logging
import math
import warnings
from dataclasses import dataclass

import numpy as np

from ashfall.physics.base import PhysicsModule
from ashfall.physics.radiation import _kernels
from ashfall.physics.radiation.formulas import (
    heat_capacity,
    radiation_constant,
    rkl2_step,
    rkl2_superstep,
    speed_of_light,
    sts_substeps,
    sts_superstep,
)
from ashfall.physics.radiation.opacity import OPACITY_IDS, opacity_constants
from ashfall.physics.radiation.params import RadiationParams
from ashfall.registry import register_physics
from ashfall.state.particles import PARTICLE_TYPES, FieldSpec

logger = logging.getLogger(__name__)

_ENERGY_PER_MASS = {"L": 2, "t": -2}
RADIATION_ENERGY = FieldSpec(
    "radiation_energy",
    1,
    _ENERGY_PER_MASS,
    "radiation",
    "Radiation energy per unit mass xi = E / rho",
    evolved=True,
)
RADIATION_FLUX = FieldSpec(
    "radiation_flux",
    3,
    {"M": 1, "t": -3},
    "radiation",
    "Radiative flux F = -(c lambda/(kappa rho)) grad E",
)
OPACITY = FieldSpec("opacity", 1, {"L": 2, "M": -1}, "radiation", "Rosseland (flux) mean opacity")
PLANCK_OPACITY = FieldSpec(
    "planck_opacity", 1, {"L": 2, "M": -1}, "radiation", "Planck mean opacity"
)
FLUX_LIMITER = FieldSpec(
    "flux_limiter", 1, {}, "radiation", "Levermore & Pomraning flux limiter lambda"
)
EDDINGTON_FACTOR = FieldSpec("eddington_factor", 1, {}, "radiation", "Eddington factor f")


class ImplicitRadiationWarning(RuntimeWarning):
    """The implicit radiation solver stopped at its iteration limit; the run goes on with the
    last iterate (as Phantom does)."""


@dataclass(frozen=True)
class SolveReport:
    """What the last operator-split radiation update did (for logs, tests and benchmarks).

    Attributes
    ----------
    method : str
        ``implicit``, ``sts``, ``explicit`` (exchange only) or ``subcycle``.
    iterations : int
        Implicit: sweeps of the iteration; sts: evaluations of the diffusion rate (stages and
        accuracy estimates); subcycle: substeps; explicit: 0.
    converged : bool
        Implicit: every particle met the tolerance.
    max_change : float
        Implicit: largest relative residual of the backward-Euler equations at the end.
    updated : tuple of int
        Implicit: particles updated in each sweep (shrinks as particles converge).
    kept_iterate : int
        Implicit: particles whose conservative final value would have been negative.
    supersteps, stages : int
        sts: super-steps taken over the step, and the most stages (substeps) in one.
    limited_by : str
        sts: what set the number of super-steps: ``accuracy`` (the ``sts_accuracy`` limit),
        ``stability`` (one cycle of a fixed ``sts_substeps``) or ``step`` (one super-step
        spanning the whole step).
    accuracy_limit, explicit_limit : float
        sts: the shortest accuracy limit of the step (code time; inf when off) and the
        explicit stability limit Delta t_exp of the frozen operator.
    """

    method: str
    iterations: int = 0
    converged: bool = True
    max_change: float = 0.0
    updated: tuple = ()
    kept_iterate: int = 0
    supersteps: int = 0
    stages: int = 0
    limited_by: str = ""
    accuracy_limit: float = math.inf
    explicit_limit: float = math.inf


@dataclass
class _HeldCache:
    """The implicit solver's pair cache as built by compute_derivatives, with what it was
    built from: reused by the solve when the neighbour list, the positions and h are the
    same (rho and Omega follow from them)."""

    nbrs: object
    x: np.ndarray
    h: np.ndarray
    xi: np.ndarray
    cache: tuple
    grad_e: np.ndarray

    def matches(self, state, nbrs) -> bool:
        return (
            nbrs is self.nbrs
            and np.array_equal(state.x, self.x)
            and np.array_equal(state.h, self.h)
        )


class _ChebyshevControl:
    """Adaptive Chebyshev acceleration of the Jacobi sweeps (docs/radiation.md eq. 17).

    Plain Jacobi runs first; once the largest residual has been shrinking slowly (by a factor
    rho_obs > 0.7 per sweep, measured over three sweeps) the Chebyshev semi-iteration of
    Golub & Varga (1961) takes over with rho = min(rho_obs, rho_Gershgorin). Chebyshev is
    derived for a linear iteration of all unknowns at once; the exchange and the limiter make
    this one nonlinear, and converged particles leave it. So the acceleration stops for the
    rest of the step when fewer than half the particles are still iterating, or when the
    residual grows to twice its smallest value, in which case the best iterate seen is
    restored (:meth:`restore`) and plain Jacobi goes on from there.
    """

    WARMUP = 6
    SLOW = 0.7
    MIN_FRACTION = 0.5

    def __init__(self, rho_bound, n, gas_equation=()):
        # (u_old, rho, kappa_P, c_v, a, c, dt, exchange): what the kernel needs to put u back
        # on the particle's own gas equation after extrapolating xi
        self.gas_equation = gas_equation
        self.enabled = rho_bound > 0.0
        self.rho_bound = rho_bound
        self.history = []
        self.active = False
        self.sweep = 0
        self.omega = 1.0
        self.best = np.inf
        self.n_start = 0
        if self.enabled:
            self.xi_prev = np.empty(n)
            self.xi_best = np.empty(n)
            self.u_best = np.empty(n)
            self.was_updated = np.zeros(n, dtype=np.uint8)

    def apply(self, residual, updating, xi, u, xi_jacobi, u_jacobi):
        """Turn the Jacobi values (xi_jacobi, u_jacobi) of the particles being updated into
        accelerated ones, in place (xi extrapolated, u from the gas equation with that xi);
        (xi, u) is the iterate they came from, whose largest
        residual is ``residual``. Returns True when the caller should restore the best
        iterate instead (see :meth:`restore`)."""
        if not self.enabled:
            return False
        self.history.append(residual)
        count = int(np.count_nonzero(updating))
        if self.active:
            if residual < self.best:
                self.best = residual
                self.xi_best[:] = xi
                self.u_best[:] = u
            elif residual > 2.0 * self.best:
                self.enabled = self.active = False
                return True
            if count < self.MIN_FRACTION * self.n_start:
                self.enabled = self.active = False
                return False
        elif len(self.history) >= self.WARMUP:
            r0, r1 = self.history[-4], self.history[-1]
            rho_obs = (r1 / r0) ** (1.0 / 3.0) if r0 > 0.0 else 0.0
            if self.SLOW < rho_obs < 1.0:
                self.active = True
                self.rho = min(rho_obs, self.rho_bound)
                self.best = residual
                self.xi_best[:] = xi
                self.u_best[:] = u
                self.n_start = count
                self.was_updated[:] = 0
        if not self.active:
            return False
        self.sweep += 1
        rho2 = self.rho * self.rho
        if self.sweep == 1:
            self.omega = 1.0
        elif self.sweep == 2:
            self.omega = 1.0 / (1.0 - 0.5 * rho2)
        else:
            self.omega = 1.0 / (1.0 - 0.25 * rho2 * self.omega)
        _kernels.chebyshev_kernel(
            updating,
            self.was_updated,
            self.omega,
            self.xi_prev,
            xi_jacobi,
            *self.gas_equation,
            u_jacobi,
        )
        self.xi_prev[:] = xi
        self.was_updated[:] = updating
        return False

    def restore(self, xi, u):
        """Copy the best iterate into (xi, u)."""
        xi[:] = self.xi_best
        u[:] = self.u_best


@register_physics("radiation")
class Radiation(PhysicsModule):
    """Grey flux-limited diffusion radiation hydrodynamics.

    The SPH equations of Whitehouse & Bate (2004, MNRAS 353, 1078) with the Levermore &
    Pomraning (1981, ApJ 248, 321) limiter, integrated explicitly, implicitly (Whitehouse,
    Bate & Monaghan 2005, MNRAS 364, 1367) or by super time-stepping (RKL2, Meyer, Balsara &
    Aslam 2014, J. Comput. Phys. 257, 594, with an accuracy limit on the super-step; or the
    first-order cycle of Alexiades, Amiez & Gremaud 1996 and Commercon et al. 2011, A&A 529,
    A35); docs/radiation.md.

    Owns radiation_energy (xi = E/rho; evolved by the leapfrog for the explicit integrator
    without sub-cycling), radiation_flux, opacity, planck_opacity, flux_limiter and
    eddington_factor. Reads hydro's pressure and sound_speed, so it requires hydro; its
    ``gamma`` must equal hydro's (checked on every step).

    On block steps (docs/timesteps.md):

    * halo: the neighbour loops (grad E, grad v, D_b, the pair weights, the force) read
      position, velocity, mass, density, smoothing_length, omega, radiation_energy, opacity
      and flux_limiter of the neighbours (``halo_fields``);
    * ``prepare`` computes the opacities of every particle (at its predicted u);
      ``compute_derivatives`` evaluates grad E, the limiter, the flux and D, the leapfrog's
      d xi/dt, the radiation force and signal speed of the active particles only. An
      inactive neighbour enters with its predicted xi and rho, the opacity of its predicted
      u and the lambda of its last evaluation (D_b = c lambda_b / (kappa_b rho_b)); nothing
      of an inactive particle is written;
    * criterion (``timestep_particles``): explicit, dt_rad = zeta h^2 / D per particle; sts
      with a fixed ``sts_substeps``, one cycle on the particle's own Gershgorin row bound;
      implicit, and sts with stages chosen per super-step, none;
    * split updates (``implicit_update`` with ``stepping``, after the closing kicks): the
      unknowns are the xi (and u) of the stepping gas particles and of their partners,
      coupled by the pairs with a stepping member, each over its own step
      dt_ab = min(dt_a, dt_b) (pairs of two partners are not coupled: a partner's equation
      holds only its pairs with stepping particles). Implicit: backward Euler,
      xi_a - xi_a^old = sum_b dt_ab w_ab (E_b - E_a) - dt_a W_a xi_a + exchange, by the same
      Jacobi (or direct) solver with dt_ab in the pair geometry, and written in conservative
      form, so gas + radiation energy is conserved to round-off. Sts: super-steps of the
      same scaled operator over a unit of pseudo-time (:meth:`_sts`). The work term and the
      gas-radiation exchange act on the stepping particles only, over their own steps; a
      partner's xi takes the other half of each of its pairs' exchanges (its u is
      unchanged). The sub-cycled explicit integrator (``subcycle``) runs on global steps
      only: a run with it refuses individual steps before any work.
    """

    Params = RadiationParams
    # its sums run over the particle's own phase
    other_phase_rows = ()
    requires = ("hydro",)
    block_steps = True
    halo_fields = (
        "position",
        "velocity",
        "mass",
        "density",
        "smoothing_length",
        "omega",
        "radiation_energy",
        "opacity",
        "flux_limiter",
    )

    def __init__(self, params: RadiationParams, *, ndim, kernel, units):
        super().__init__(params, ndim=ndim, kernel=kernel, units=units)
        p = params
        self.c = p.reduced_c * speed_of_light(units)
        self.a_rad = radiation_constant(units)
        self.cv = heat_capacity(p.gamma, p.mu, units)
        self.opacity_model = OPACITY_IDS[p.opacity_model]
        self.opacity_constants = opacity_constants(p, units)
        self.leapfrog = p.integrator == "explicit" and not p.subcycle
        if p.subcycle:
            # the sub-cycles advance every particle over one global step
            self.block_steps = False
            self.global_steps_reason = (
                "radiation.subcycle = true; use radiation.integrator = explicit with "
                "subcycle = false (the leapfrog), sts or implicit"
            )
        if p.integrator == "sts" and p.sts_scheme == "rkl2" and p.sts_substeps == 1:
            raise ValueError(
                "radiation.sts_substeps = 1 is not allowed with radiation.sts_scheme = rkl2: "
                "RKL2 needs s >= 2 stages (or 0, chosen every step)"
            )
        self.last_solve = SolveReport("none")
        self._held_cache = None  # implicit: the pair cache built by compute_derivatives
        # per-slot arrays kept from step to step: fresh ones of this size (hundreds of MB at
        # 1e5 particles) cost more in page faults than the pass that fills them
        self._buffers = {}
        self._sts_dt_exp = math.inf  # sts: explicit limit of the operator, set with the derivatives
        # sts: each particle's Gershgorin row bound of that operator (its criterion on block
        # steps), kept for the rows of the last evaluation
        self._sts_bound = np.zeros(0)
        self._sts_bound_rows = np.zeros(0)

    # --- fields -----------------------------------------------------------------------------
    def _xi_spec(self):
        if self.leapfrog:
            return RADIATION_ENERGY
        return FieldSpec(
            RADIATION_ENERGY.name,
            1,
            RADIATION_ENERGY.units,
            "radiation",
            RADIATION_ENERGY.description,
            evolved=False,
        )

    def fields(self):
        return (
            self._xi_spec(),
            RADIATION_FLUX,
            OPACITY,
            PLANCK_OPACITY,
            FLUX_LIMITER,
            EDDINGTON_FACTOR,
        )

    def initialise(self, state):
        # a setup sets xi (it knows the density); keep its values, claim the field
        spec = self._xi_spec()
        if spec.name in state.fields:
            state.specs[spec.name] = spec
        else:
            state.add_field(spec, 0.0)
        for other, value in (
            (RADIATION_FLUX, 0.0),
            (OPACITY, self.opacity_constants[0]),
            (PLANCK_OPACITY, self.opacity_constants[0] * self.params.planck_ratio),
            (FLUX_LIMITER, 1.0 / 3.0),
            (EDDINGTON_FACTOR, 1.0 / 3.0),
        ):
            if other.name not in state.fields:
                state.add_field(other, value)

    # --- helpers ----------------------------------------------------------------------------
    def temperature(self, state) -> np.ndarray:
        """Gas temperature T = u / c_v [K] (docs/radiation.md eq. 23)."""
        return state.u / self.cv

    def equilibrium_xi(self, rho, u):
        """xi of radiation in equilibrium with gas of specific energy u: a (u/c_v)^4 / rho."""
        return self.a_rad * (np.asarray(u) / self.cv) ** 4 / np.asarray(rho)

    def _active(self, state) -> np.ndarray:
        """Particles whose xi and u the module updates: gas. Boundary particles keep theirs
        but take part in the sums; dust and sinks carry no radiation."""
        return (state.ptype == PARTICLE_TYPES["gas"]).astype(np.uint8)

    def _geometry(self, state, nbrs=None):
        h_inv = np.empty(state.n)
        grad_norm = np.empty(state.n)
        _kernels.particle_factors(state.h, self.kernel.kid, self.ndim, h_inv, grad_norm)
        return h_inv, grad_norm

    def _opacities(self, state, u=None):
        _kernels.opacity_kernel(
            state.rho,
            state.u if u is None else u,
            self.cv,
            self.opacity_model,
            self.opacity_constants,
            self.params.planck_ratio,
            state["opacity"],
            state["planck_opacity"],
        )

    def _gradients(self, state, nbrs, box, geo, xi, mask, want_dvdx, grad_e, dvdx):
        h_inv, grad_norm = geo
        _kernels.gradient_kernel(
            state.x,
            state.v,
            state.m,
            state.rho,
            state.omega,
            xi,
            h_inv,
            grad_norm,
            state.phase(),
            nbrs.indptr,
            nbrs.indices,
            box.period_array(),
            self.kernel.kid,
            self.ndim,
            want_dvdx,
            mask,
            grad_e,
            dvdx,
        )

    def _limiter(self, state, xi, grad_e, dvdx, mask, diff_coef, work):
        _kernels.limiter_kernel(
            state.rho,
            xi,
            state["opacity"],
            grad_e,
            dvdx,
            self.params.flux_limiter,
            self.params.radiation_pressure,
            self.c,
            mask,
            state["flux_limiter"],
            state["eddington_factor"],
            diff_coef,
            work,
            state["radiation_flux"],
        )

    def _rate(self, state, nbrs, box, geo, xi, diff_coef, work, mask, out):
        h_inv, grad_norm = geo
        _kernels.rate_kernel(
            state.x,
            state.m,
            state.rho,
            state.omega,
            xi,
            diff_coef,
            work,
            h_inv,
            grad_norm,
            state.phase(),
            nbrs.indptr,
            nbrs.indices,
            box.period_array(),
            self.kernel.kid,
            self.ndim,
            mask,
            out,
        )

    def _sums(self, state, nbrs, box, geo, xi, diff_coef, mask, sum_e, sum_w):
        h_inv, grad_norm = geo
        _kernels.diffusion_sums_kernel(
            state.x,
            state.m,
            state.rho,
            state.omega,
            xi,
            diff_coef,
            h_inv,
            grad_norm,
            state.phase(),
            nbrs.indptr,
            nbrs.indices,
            box.period_array(),
            self.kernel.kid,
            self.ndim,
            mask,
            sum_e,
            sum_w,
        )

    def _buffer(self, name, shape, dtype=np.float64):
        """A work array kept on the module: the leading ``shape[0]`` rows of one allocated
        with 5% spare rows, reused while it is large enough (the neighbour list's length
        changes from step to step)."""
        buf = self._buffers.get(name)
        if (
            buf is None
            or buf.dtype != dtype
            or buf.shape[1:] != shape[1:]
            or buf.shape[0] < shape[0]
        ):
            self._buffers.pop(name, None)
            buf = np.empty((shape[0] + shape[0] // 20 + 1, *shape[1:]), dtype=dtype)
            self._buffers[name] = buf
        return buf[: shape[0]]

    def _pair_inputs(self, state, geo, xi):
        """The per-particle rows that the one-pass kernels gather from
        (:func:`._kernels.pair_inputs_kernel`), in a kept array."""
        h_inv, grad_norm = geo
        inputs = self._buffer("pair_inputs", (state.n, _kernels.PAIR_INPUT_COLUMNS))
        _kernels.pair_inputs_kernel(
            state.x, state.v, state.m, state.rho, state.omega, xi, h_inv, grad_norm, inputs
        )
        return inputs

    def _pair_cache(self, state, nbrs, box, geo, xi, want_dvdx, grad_e, dvdx, reuse=False):
        """The implicit solver's per-pair cache (:func:`._kernels.pair_cache_kernel`): the
        pairs that enter the sums, packed at the front of each particle's row of the
        neighbour list (slots ``indptr[a]`` to ``end[a]``), with the neighbour, the gradient
        vector and the pair geometry each (36 bytes per slot), built in one pass; fills grad_e
        (and dvdx if ``want_dvdx``) for energies ``xi`` in the same pass. With ``reuse`` the
        arrays are the module's own, overwritten by the next such build. Returns (indptr,
        end, neighbour, grad_vec, geometry)."""
        n = state.n
        slots = nbrs.indices.shape[0]
        if reuse:
            cache_end = self._buffer("cache_end", (n,), np.int64)
            cache_b = self._buffer("cache_b", (slots,), np.int32)
            grad_vec = self._buffer("grad_vec", (slots, 3))
            geometry = self._buffer("geometry", (slots,))
        else:
            cache_end = np.empty(n, dtype=np.int64)
            cache_b = np.empty(slots, dtype=np.int32)
            grad_vec = np.empty((slots, 3))
            geometry = np.empty(slots)
        _kernels.pair_cache_kernel(
            self._pair_inputs(state, geo, xi),
            state.phase(),
            nbrs.indptr,
            nbrs.same_end,
            nbrs.indices,
            box.period_array(),
            self.kernel.kid,
            self.ndim,
            want_dvdx,
            cache_end,
            cache_b,
            grad_vec,
            geometry,
            grad_e,
            dvdx,
        )
        return nbrs.indptr, cache_end, cache_b, grad_vec, geometry

    @staticmethod
    def _cache_pairs(cache) -> int:
        """Number of pairs in a pair cache."""
        return int(np.sum(cache[1] - cache[0][:-1]))

    @staticmethod
    def _cache_csr(cache):
        """The pair cache as a compact CSR pattern: (indptr, neighbour, keep), ``keep`` the
        mask of the used slots (to compact per-slot values the same way)."""
        indptr, cache_end, cache_b, _, _ = cache
        row_len = np.diff(indptr)
        keep = np.arange(cache_b.shape[0]) < np.repeat(cache_end, row_len)
        compact = np.zeros(indptr.shape[0], dtype=np.int64)
        np.cumsum(cache_end - indptr[:-1], out=compact[1:])
        return compact, cache_b[keep], keep

    def _cached_gradients(self, state, cache, xi, mask, grad_e):
        cache_start, cache_end, cache_b, grad_vec, _ = cache
        energy = np.empty(state.n)
        _kernels.energy_density_kernel(state.rho, xi, energy)
        _kernels.cached_gradient_kernel(
            energy, cache_start, cache_end, cache_b, grad_vec, mask, grad_e
        )

    def _cached_sums(self, state, cache, xi, diff_coef, mask, sum_e, sum_w, row_sum=None):
        """sum_e and sum_w of docs eq. 14 from the cache; with ``row_sum`` also
        sum_b w_ab rho_b (the sum_e of xi = 1) in the same pass."""
        cache_start, cache_end, cache_b, _, geometry = cache
        _kernels.cached_sums_kernel(
            state.rho,
            xi,
            diff_coef,
            cache_start,
            cache_end,
            cache_b,
            geometry,
            row_sum is not None,
            mask,
            sum_e,
            sum_w,
            sum_e if row_sum is None else row_sum,
        )

    def _evaluate(self, state, nbrs, box, geo, xi, want_dvdx=None, dvdx=None):
        """Gradient, limiter, diffusion coefficients and work coefficients of every particle
        for radiation energies ``xi`` (opacities as stored). Returns (grad_e, dvdx,
        diff_coef, work)."""
        n = state.n
        if want_dvdx is None:
            want_dvdx = self.params.radiation_pressure
        grad_e = np.zeros((n, 3))
        if dvdx is None:
            dvdx = np.zeros((n, 9))
            compute_dvdx = want_dvdx
        else:
            compute_dvdx = False
        ones = np.ones(n, dtype=np.uint8)
        self._gradients(state, nbrs, box, geo, xi, ones, compute_dvdx, grad_e, dvdx)
        diff_coef = np.empty(n)
        work = np.zeros(n)
        self._limiter(state, xi, grad_e, dvdx, ones, diff_coef, work)
        return grad_e, dvdx, diff_coef, work

    def _explicit_pass(self, state, nbrs, box, geo, xi, want_dvdx):
        """:meth:`_evaluate` in one pass with the pair geometry of the rate
        (:func:`._kernels.explicit_pass_kernel`, the same gradients to round-off). Returns
        (grad_e, dvdx, diff_coef, work, (indptr, end, neighbour, geometry))."""
        n = state.n
        grad_e = np.zeros((n, 3))
        dvdx = np.zeros((n, 9))
        cache = self._explicit_gradients(state, nbrs, box, geo, xi, want_dvdx, grad_e, dvdx)
        diff_coef = np.empty(n)
        work = np.zeros(n)
        self._limiter(state, xi, grad_e, dvdx, np.ones(n, dtype=np.uint8), diff_coef, work)
        return grad_e, dvdx, diff_coef, work, cache

    def _explicit_gradients(self, state, nbrs, box, geo, xi, want_dvdx, grad_e, dvdx):
        """grad E (and grad v) of every row of ``nbrs`` into ``grad_e`` (``dvdx``) in the
        explicit pass, which keeps each pair's geometry for the rate; returns that cache
        (indptr, end, neighbour, geometry)."""
        n = state.n
        slots = nbrs.indices.shape[0]
        cache_end = self._buffer("cache_end", (n,), np.int64)
        cache_b = self._buffer("cache_b", (slots,), np.int32)
        geometry = self._buffer("geometry", (slots,))
        _kernels.explicit_pass_kernel(
            self._pair_inputs(state, geo, xi),
            state.phase(),
            nbrs.indptr,
            nbrs.same_end,
            nbrs.indices,
            box.period_array(),
            self.kernel.kid,
            self.ndim,
            want_dvdx,
            grad_e,
            dvdx,
            cache_end,
            cache_b,
            geometry,
        )
        return nbrs.indptr, cache_end, cache_b, geometry

    def _exchange(self, state, dt, active):
        """Gas-radiation exchange alone over dt, per particle by backward Euler
        (docs/radiation.md eq. 15 without diffusion; Phantom's update_radenergy). ``dt`` is
        one step, or (block steps) an array of each particle's own."""
        if not self.params.exchange:
            return
        n = state.n
        if np.ndim(dt) == 0:
            if dt <= 0.0:
                return
            dt_x = np.full(n, dt)
        else:
            dt_x = np.asarray(dt, dtype=np.float64)
            dt = 1.0  # multiplies the (zero) diffusion sums only
        xi = state["radiation_energy"]
        zeros = np.zeros(n)
        xi_new = np.empty(n)
        u_new = np.empty(n)
        _kernels.local_update_kernel(
            xi,
            state.u,
            xi,
            state.u,
            zeros,
            zeros,
            zeros,
            state.rho,
            state["planck_opacity"],
            self.cv,
            self.a_rad,
            self.c,
            dt,
            dt_x,
            True,
            active,
            xi_new,
            u_new,
        )
        xi[:] = xi_new
        state.u[:] = u_new

    def _block_operator(self, state, nbrs, stepping, dt):
        """What a split update on block steps acts on (docs/timesteps.md; the contract of
        :meth:`ashfall.physics.base.PhysicsModule.implicit_update`): (touched, unknown,
        dt_exchange, stepping, dt) with ``touched`` (uint8) the stepping particles and their
        partners (the particles with a row in ``nbrs``), ``unknown`` the gas among them (the
        unknowns of the solve), ``dt_exchange`` each stepping gas particle's own step (0 for
        every other: the exchange and the work term are per particle), ``stepping`` as uint8
        and ``dt`` each particle's step as float64 (the pair steps min(dt_a, dt_b) come from
        it, :meth:`_block_cache`)."""
        stepping = np.asarray(stepping, dtype=np.bool_)
        dt = np.ascontiguousarray(dt, dtype=np.float64)
        gas = self._active(state) == 1
        rows = np.diff(nbrs.indptr) > 0
        touched = (stepping | rows).astype(np.uint8)
        unknown = (touched == 1) & gas
        dt_exchange = np.where(stepping & gas, dt, 0.0)
        return touched, unknown.astype(np.uint8), dt_exchange, stepping.astype(np.uint8), dt

    @staticmethod
    def _block_cache(cache, block):
        """The pair cache with each pair's geometry times its own step min(dt_a, dt_b), and
        zero for a pair of two non-stepping particles (:func:`._kernels.pair_step_kernel`):
        the sweeps then run with dt = 1."""
        cache_start, cache_end, cache_b, grad_vec, geometry = cache
        scaled = np.zeros(geometry.shape[0])
        _kernels.pair_step_kernel(
            cache_start, cache_end, cache_b, block[3], block[4], geometry, scaled
        )
        return cache_start, cache_end, cache_b, grad_vec, scaled

    def _check_gamma(self, state):
        """hydro's pressure must be (gamma - 1) rho u with this module's gamma, or T = u/c_v
        is not the temperature of the gas that hydro evolves."""
        gas = state.u > 0.0
        if not np.any(gas):
            return
        ratio = state["pressure"][gas] / (state.rho[gas] * state.u[gas])
        expected = self.params.gamma - 1.0
        if not np.allclose(ratio, expected, rtol=1e-10, atol=0.0):
            raise ValueError(
                "radiation.gamma = "
                f"{self.params.gamma:g} does not match the gas: hydro's pressure gives "
                f"P/(rho u) = {float(np.median(ratio)):g}; radiation needs hydro.eos = "
                "adiabatic with hydro.gamma = radiation.gamma"
            )

    # --- hooks ------------------------------------------------------------------------------
    def prepare(self, state):
        self._check_gamma(state)
        self._opacities(state)

    def compute_derivatives(self, state, nbrs, box, derivs):
        geo = self._geometry(state, nbrs)
        xi = state["radiation_energy"]
        self._held_cache = None
        n = state.n
        if derivs.active is not None and derivs.active.shape[0] < n:
            self._block_derivatives(state, nbrs, box, derivs, geo, xi)
            return
        if self.params.integrator == "implicit":
            # positions, h, rho and Omega stay as they are until the implicit solve at the end
            # of the step: build its pair cache here, with grad E for the force in the same
            # pass, and hand both to the solve (which recomputes grad v, the kick having
            # changed v, from the cache)
            n = state.n
            grad_e = np.zeros((n, 3))
            dvdx = np.zeros((n, 9))
            cache = self._pair_cache(state, nbrs, box, geo, xi, False, grad_e, dvdx, reuse=True)
            diff_coef = np.empty(n)
            work = np.zeros(n)
            self._limiter(state, xi, grad_e, dvdx, np.ones(n, dtype=np.uint8), diff_coef, work)
            self._held_cache = _HeldCache(
                nbrs, state.x.copy(), state.h.copy(), xi.copy(), cache, grad_e.copy()
            )
        else:
            # the work term enters here only when the leapfrog evolves xi; the operator-split
            # integrators evaluate it themselves, so the force alone needs no velocity gradient
            want_dvdx = self.leapfrog and self.params.radiation_pressure
            if self.leapfrog:
                grad_e, dvdx, diff_coef, work, rate_cache = self._explicit_pass(
                    state, nbrs, box, geo, xi, want_dvdx
                )
            else:
                grad_e, dvdx, diff_coef, work = self._evaluate(state, nbrs, box, geo, xi, want_dvdx)
        active = self._active(state)
        if self.params.radiation_pressure:
            self._force(state, nbrs, box, geo, xi, grad_e, active, derivs, slice(None))
        if self.params.integrator == "sts":
            self._sts_dt_exp = self._sts_explicit_limit(state, nbrs, box, geo, diff_coef, work)
            if self._sts_bound.shape[0] != n:
                self._sts_bound = np.zeros(n)
            self._sts_bound[:] = self._sts_bound_rows
        if self.leapfrog:
            rate = np.zeros(state.n)
            cache_start, cache_end, cache_b, geometry = rate_cache
            _kernels.cached_rate_kernel(
                state.rho,
                xi,
                diff_coef,
                work,
                cache_start,
                cache_end,
                cache_b,
                geometry,
                active,
                rate,
            )
            derivs.rate(RADIATION_ENERGY.name, (state.n,))[:] += rate

    def _force(self, state, nbrs, box, geo, xi, grad_e, active, derivs, rows):
        """The radiation force of the particles ``active`` into ``derivs.a`` (docs eq. 9), and the
        signal speed of ``rows`` raised to the radiation-stiffened wave speed."""
        h_inv, grad_norm = geo
        _kernels.force_kernel(
            state.x,
            state.m,
            state.rho,
            state.omega,
            xi,
            state["flux_limiter"],
            grad_e,
            h_inv,
            grad_norm,
            state.phase(),
            nbrs.indptr,
            nbrs.indices,
            box.period_array(),
            self.kernel.kid,
            self.ndim,
            active,
            derivs.a,
        )
        # radiation stiffens the gas: c^2 -> c_s^2 + 4 P_rad/(3 rho), P_rad = E/3
        # (as Phantom's force.F90, after Commercon et al. 2011)
        vwave = np.sqrt(state["sound_speed"][rows] ** 2 + (4.0 / 9.0) * np.maximum(xi[rows], 0.0))
        derivs.signal_speed[rows] = np.maximum(derivs.signal_speed[rows], vwave)

    def _block_derivatives(self, state, nbrs, box, derivs, geo, xi):
        """compute_derivatives on block steps, for the rows of ``derivs.active`` only.

        grad E, the limiter (lambda, f, the flux) and D of the active particles from their
        whole rows; an inactive neighbour enters with its predicted xi (evolved by the
        leapfrog) and rho, its opacity from ``prepare`` (its predicted u) and its lambda of
        its last evaluation, D_b = c lambda_b / (kappa_b rho_b). The leapfrog's rate, the
        radiation force and signal speed, and (sts) the rows of the Gershgorin bound go to
        the active rows; the operator-split integrators solve in ``implicit_update``."""
        p = self.params
        n = state.n
        rows = np.zeros(n, dtype=np.uint8)
        rows[derivs.active] = 1
        gas = self._active(state)
        active = rows & gas
        want_dvdx = self.leapfrog and p.radiation_pressure
        grad_e = np.zeros((n, 3))
        dvdx = np.zeros((n, 9))
        diff_coef = self.c * state["flux_limiter"] / (state["opacity"] * state.rho)
        work = np.zeros(n)
        if self.leapfrog:
            cache = self._explicit_gradients(state, nbrs, box, geo, xi, want_dvdx, grad_e, dvdx)
        else:
            self._gradients(state, nbrs, box, geo, xi, rows, False, grad_e, dvdx)
        self._limiter(state, xi, grad_e, dvdx, rows, diff_coef, work)
        if p.radiation_pressure:
            self._force(state, nbrs, box, geo, xi, grad_e, active, derivs, derivs.active)
        if p.integrator == "sts":
            self._sts_explicit_limit(state, nbrs, box, geo, diff_coef, work, active)
            if self._sts_bound.shape[0] != n:
                self._sts_bound = np.zeros(n)
            self._sts_bound[derivs.active] = self._sts_bound_rows[derivs.active]
        if self.leapfrog:
            rate = np.zeros(n)
            _kernels.cached_rate_kernel(state.rho, xi, diff_coef, work, *cache, active, rate)
            derivs.rate(RADIATION_ENERGY.name, (n,))[derivs.active] += rate[derivs.active]

    def timestep_particles(self, state, derivs, idx):
        """The radiation criterion of the particles ``idx`` on block steps: the leapfrog's
        dt_rad = zeta h^2 / D (docs/radiation.md eq. 13) per particle; sts with a fixed
        ``sts_substeps``, one cycle of them on each particle's own Gershgorin bound,
        2 / (abs(B_a + W_a) + sum_b w_ab rho_b), from its last evaluation; none (inf) for
        the implicit solver and for sts with the stages chosen per super-step. The minimum
        over every particle is :meth:`timestep`."""
        p = self.params
        idx = np.asarray(idx, dtype=np.int64)
        if self.leapfrog:
            diff_coef = (
                self.c * state["flux_limiter"][idx] / (state["opacity"][idx] * state.rho[idx])
            )
            out = np.empty(idx.shape[0])
            _kernels.timestep_kernel(state.h[idx], diff_coef, p.zeta, self._active(state)[idx], out)
            return out
        if p.integrator == "sts" and p.sts_substeps > 0:
            if self._sts_bound.shape[0] != state.n:
                return None
            bound = self._sts_bound[idx]
            cycle = self._sts_cycle(p.sts_substeps)
            with np.errstate(divide="ignore"):
                return np.where(bound > 0.0, cycle * 2.0 / bound, np.inf)
        return np.full(idx.shape[0], np.inf)

    def timestep(self, state, derivs):
        p = self.params
        if self.leapfrog:
            return self._explicit_timestep(state)
        if p.integrator == "sts" and p.sts_substeps > 0:
            # one super-step cycle of N substeps on the explicit stability limit of the
            # operator (Gershgorin, computed with the derivatives): the cycle sets the
            # accuracy (first order in its length, second order with RKL2), so it also bounds
            # the step
            return self._sts_cycle(p.sts_substeps) * self._sts_dt_exp
        return math.inf

    def _sts_cycle(self, substeps) -> float:
        """Length of one super-step cycle of ``substeps`` in units of Delta t_exp."""
        p = self.params
        if p.sts_scheme == "rkl2":
            return rkl2_superstep(substeps)
        return sts_superstep(substeps, p.sts_nu)

    def _explicit_timestep(self, state, diff_coef=None) -> float:
        if diff_coef is None:
            diff_coef = self.c * state["flux_limiter"] / (state["opacity"] * state.rho)
        out = np.empty(state.n)
        _kernels.timestep_kernel(state.h, diff_coef, self.params.zeta, self._active(state), out)
        return float(out.min()) if out.size else math.inf

    def implicit_update(self, state, nbrs, box, dt, stepping=None):
        p = self.params
        active = self._active(state)
        if stepping is not None:
            self._held_cache = None
            block = self._block_operator(state, nbrs, stepping, dt)
            if p.integrator == "implicit":
                self.last_solve = self._implicit(state, nbrs, box, None, active, block)
            elif p.integrator == "sts":
                self.last_solve = self._sts(state, nbrs, box, None, active, block)
            else:
                self._exchange(state, block[2], block[3] & active)
                self.last_solve = SolveReport("explicit")
            return
        if p.integrator == "implicit":
            self.last_solve = self._implicit(state, nbrs, box, dt, active)
        elif p.integrator == "sts":
            self.last_solve = self._sts(state, nbrs, box, dt, active)
        elif p.subcycle:
            self.last_solve = self._subcycle(state, nbrs, box, dt, active)
        else:
            self._exchange(state, dt, active)
            self.last_solve = SolveReport("explicit")

    def implicit_operator(self, state, nbrs, box) -> dict:
        """The flux and the diffusion + work part of d xi/dt of the current state, evaluated
        the way one sweep of the implicit solver evaluates them (the sums of docs eq. 14, with
        the iterate equal to the state). For comparison with the explicit derivatives
        (problems.md §2.8).

        Returns
        -------
        dict
            ``flux`` (n, 3); ``rate`` (n,), sum_e - (sum_w + W) xi for gas particles and 0
            for the others; ``sum_e`` and ``sum_w`` (n,), the two sums (their size sets the
            round-off of ``rate``, a difference of the two).
        """
        n = state.n
        geo = self._geometry(state)
        active = self._active(state)
        ones = np.ones(n, dtype=np.uint8)
        xi = state["radiation_energy"]
        grad_e = np.zeros((n, 3))
        dvdx = np.zeros((n, 9))
        diff_coef = np.empty(n)
        work = np.zeros(n)
        self._opacities(state)
        cache = self._pair_cache(
            state, nbrs, box, geo, xi, self.params.radiation_pressure, grad_e, dvdx
        )
        self._limiter(state, xi, grad_e, dvdx, ones, diff_coef, work)
        sum_e = np.zeros(n)
        sum_w = np.zeros(n)
        self._cached_sums(state, cache, xi, diff_coef, active, sum_e, sum_w)
        rate = np.where(active == 1, sum_e - (sum_w + work) * xi, 0.0)
        return {
            "flux": state["radiation_flux"].copy(),
            "rate": rate,
            "sum_e": sum_e,
            "sum_w": sum_w,
        }

    def energies(self, state):
        return {"radiation": float(np.sum(state.m * state["radiation_energy"]))}

    def scheme_attributes(self):
        p = self.params
        return {
            "Radiation scheme": "Flux-limited diffusion (Whitehouse & Bate 2004)",
            "Radiation integrator": p.integrator + (" (sub-cycled)" if p.subcycle else ""),
            "Radiation flux limiter": "Levermore & Pomraning 1981" if p.flux_limiter else "none",
            "Radiation opacity model": p.opacity_model,
            "Radiation reduced speed of light factor": p.reduced_c,
            **(
                {"Radiation STS scheme": p.sts_scheme, "Radiation STS accuracy": p.sts_accuracy}
                if p.integrator == "sts"
                else {}
            ),
        }

    # --- operator-split integrators -----------------------------------------------------------
    def _subcycle(self, state, nbrs, box, dt, active):
        """Explicit radiation sub-cycled inside the hydro step: Heun (RK2) steps of the
        diffusion and work terms of at most dt_rad, each followed by the exchange
        (:func:`._kernels.subcycle_driver`)."""
        p = self.params
        h_inv, grad_norm = self._geometry(state)
        substeps = _kernels.subcycle_driver(
            state.x,
            state.v,
            state.m,
            state.rho,
            state.omega,
            state.h,
            h_inv,
            grad_norm,
            state.phase(),
            nbrs.indptr,
            nbrs.indices,
            box.period_array(),
            self.kernel.kid,
            self.ndim,
            p.radiation_pressure,
            p.flux_limiter,
            self.c,
            self.a_rad,
            self.cv,
            self.opacity_model,
            self.opacity_constants,
            p.planck_ratio,
            p.zeta,
            p.exchange,
            active,
            dt,
            state["radiation_energy"],
            state.u,
            state["opacity"],
            state["planck_opacity"],
            state["flux_limiter"],
            state["eddington_factor"],
            state["radiation_flux"],
        )
        return SolveReport("subcycle", iterations=int(substeps))

    def _sts(self, state, nbrs, box, dt, active, block=None):
        """Super time-stepping over dt: super-steps of RKL2 (Meyer, Balsara & Aslam 2014;
        docs/radiation.md eqs. 20-21, the default) or of the first-order Alexiades cycle of N
        forward-Euler substeps tau_j (Alexiades et al. 1996; Commercon et al. 2011; eqs.
        18-19), on the diffusion and work terms with coefficients frozen at the start of the
        step, then the exchange.

        The explicit limit is the Gershgorin bound 2 / max_a (|B_a + W_a| + sum_b w_ab rho_b)
        of the frozen operator L, which makes every cycle stable. The super-step length is the
        shortest of what is left of dt, one cycle of ``sts_substeps`` (when fixed) and the
        accuracy limit (eq. 25) ``sts_accuracy`` ||L xi|| / ||L^2 xi||, evaluated at the start
        of the step and never below one explicit limit; the super-steps left are made equal, so
        that they end exactly at dt.

        On block steps (``block``, :meth:`_block_operator`) the super-steps integrate the
        operator of the stepping particles and their partners with each pair's weight times
        its own step min(dt_a, dt_b) and the work term times the stepping particle's step
        (none for partners), over a unit of pseudo-time: d xi_a/ds = sum_b dt_ab w_ab
        (E_b - E_a) - dt_a W_a xi_a, s from 0 to 1. With one step for every particle this is
        the global operator over dt; the explicit limit, the accuracy limit and the stages are
        those of the scaled operator (in units of s). The exchange then acts on the stepping
        particles over their own steps; every other particle is left alone.
        """
        p = self.params
        geo = self._geometry(state, nbrs)
        xi = state["radiation_energy"]
        n = state.n
        if block is None:
            _, _, diff_coef, work = self._evaluate(state, nbrs, box, geo, xi)
            dt_exp = self._sts_explicit_limit(state, nbrs, box, geo, diff_coef, work)
            span = dt

            def rate_of(y, out):
                self._rate(state, nbrs, box, geo, y, diff_coef, work, active, out)

        else:
            touched, active, dt_x = block[:3]
            xi_before = xi.copy()
            grad_e = np.zeros((n, 3))
            dvdx = np.zeros((n, 9))
            cache = self._block_cache(
                self._pair_cache(state, nbrs, box, geo, xi, p.radiation_pressure, grad_e, dvdx),
                block,
            )
            diff_coef = np.zeros(n)
            work = np.zeros(n)
            self._limiter(state, xi, grad_e, dvdx, touched, diff_coef, work)
            work *= dt_x
            sum_e = np.zeros(n)
            sum_w = np.zeros(n)
            self._cached_sums(state, cache, np.ones(n), diff_coef, active, sum_e, sum_w)
            bound = np.abs(sum_w + work) + sum_e
            lam_max = float(np.max(bound[active == 1])) if np.any(active) else 0.0
            dt_exp = 2.0 / lam_max if lam_max > 0.0 else math.inf
            span = 1.0
            cache_start, cache_end, cache_b, _, geometry = cache

            def rate_of(y, out):
                _kernels.cached_rate_kernel(
                    state.rho,
                    y,
                    diff_coef,
                    work,
                    cache_start,
                    cache_end,
                    cache_b,
                    geometry,
                    active,
                    out,
                )

        rkl2 = p.sts_scheme == "rkl2"
        substeps = supersteps = stages_max = 0
        limited_by = "step"
        t_acc_min = math.inf
        if dt_exp < math.inf and span > 0.0:
            rate0 = np.zeros(n)
            scratch = np.zeros(n)

            fixed_cycle = self._sts_cycle(p.sts_substeps) * dt_exp if p.sts_substeps else math.inf
            remaining = span
            while remaining > span * 1e-12:
                rate_of(xi, rate0)
                substeps += 1
                if p.sts_accuracy > 0.0 and supersteps == 0:
                    # once per step: with L frozen, ||L^2 xi|| / ||L xi|| only falls as the
                    # fast modes decay, so the first value is the strictest
                    t_acc_min = max(
                        p.sts_accuracy * self._sts_accuracy_limit(rate0, rate_of, scratch, active),
                        dt_exp,
                    )
                    substeps += 1
                t_acc = t_acc_min
                cap = min(fixed_cycle, t_acc)
                left = max(1, math.ceil(remaining / cap * (1.0 - 1e-12)))
                if supersteps == 0 and left > 1:
                    limited_by = "accuracy" if t_acc <= fixed_cycle else "stability"
                step = remaining / left
                if p.sts_substeps > 0:
                    n_sub = p.sts_substeps
                else:
                    # Commercon et al. (2011): the fewest substeps whose cycle spans the step
                    n_sub = 2 if rkl2 else 1
                    while n_sub < 1000 and self._sts_cycle(n_sub) * dt_exp < step:
                        n_sub += 1
                if rkl2:
                    first = [True]

                    def stage_rate(y, out, first=first):
                        # the first stage's rate is rate0, already evaluated at xi
                        if first[0]:
                            first[0] = False
                            out[:] = rate0
                        else:
                            rate_of(y, out)

                    # particles outside ``active`` have zero rate: every stage returns their xi
                    xi[:] = rkl2_step(xi.copy(), stage_rate, step, n_sub)
                    substeps += n_sub - 1
                else:
                    tau_unit = sts_substeps(n_sub, p.sts_nu)  # in units of dt_exp
                    for j, tau in enumerate(tau_unit * (step / float(np.sum(tau_unit)))):
                        if j > 0:
                            rate_of(xi, rate0)
                        xi += tau * rate0
                    substeps += n_sub - 1
                remaining -= step
                supersteps += 1
                stages_max = max(stages_max, n_sub)
        if block is None:
            self._exchange(state, dt, active)
        else:
            # the stages leave every particle with zero rate as it was to round-off only
            xi[:] = np.where(active == 1, xi, xi_before)
            self._exchange(state, dt_x, block[3] & active)
        if supersteps:
            logger.info(
                "radiation sts (%s): %d super-steps over dt = %.3e (%.1f explicit limits), up "
                "to %d stages, %d rate evaluations; limited by %s (accuracy limit %.1f explicit "
                "limits)",
                p.sts_scheme,
                supersteps,
                span,
                span / dt_exp,
                stages_max,
                substeps,
                limited_by,
                t_acc_min / dt_exp,
            )
        report = SolveReport(
            "sts",
            iterations=substeps,
            supersteps=supersteps,
            stages=stages_max,
            limited_by=limited_by,
            accuracy_limit=t_acc_min,
            explicit_limit=dt_exp,
        )
        return report

    @staticmethod
    def _sts_accuracy_limit(rate, rate_of, scratch, active) -> float:
        """The accuracy time scale ||L xi|| / ||L^2 xi|| of the frozen operator L (RMS over the
        active particles; docs/radiation.md eq. 25), times ``sts_accuracy`` by the caller:
        over a super-step this long the rate of every eigenmode present changes by at most
        that fraction (on a single mode of decay rate k^2 D it is 1/(k^2 D) exactly). The
        operator is linear in xi with (D, W) frozen, so L^2 xi is L applied to the rate."""
        rate_of(rate, scratch)
        on = active == 1
        num = float(np.sqrt(np.mean(rate[on] ** 2))) if np.any(on) else 0.0
        den = float(np.sqrt(np.mean(scratch[on] ** 2))) if np.any(on) else 0.0
        if den == 0.0:
            return math.inf
        return num / den

    def _sts_explicit_limit(self, state, nbrs, box, geo, diff_coef, work, active=None) -> float:
        """The explicit stability limit of the frozen diffusion + work operator, 2 / lambda_max
        with lambda_max bounded by Gershgorin, max_a (abs(B_a + W_a) + sum_b w_ab rho_b)
        (within 4% of the largest eigenvalue on a 1D cubic-kernel lattice): the Delta t_exp of
        Alexiades et al. (1996) on which the substeps (docs/radiation.md eq. 18) are built."""
        n = state.n
        if active is None:
            active = self._active(state)
        sum_e = np.zeros(n)
        sum_w = np.zeros(n)
        self._sums(state, nbrs, box, geo, np.ones(n), diff_coef, active, sum_e, sum_w)
        bound = np.abs(sum_w + work) + sum_e
        # per particle, for its criterion on block steps (:meth:`timestep_particles`)
        self._sts_bound_rows = np.where(active == 1, bound, 0.0)
        lam_max = float(np.max(bound[active == 1])) if np.any(active) else 0.0
        return 2.0 / lam_max if lam_max > 0.0 else math.inf

    def _implicit(self, state, nbrs, box, dt, active, block=None):
        """Backward Euler on (xi, u) together (Whitehouse, Bate & Monaghan 2005), iterated
        in gather form until every particle's residual is below ``tol``.

        Each sweep evaluates, for the current iterate, the opacities, the gradients, limiter
        and work coefficients, the diffusion sums and the residual of every particle whose
        inputs changed; particles whose residual exceeds ``tol`` then get a new (xi, u) from
        the backward-Euler equations with their neighbours held fixed (the Jacobi step of
        WBM05), and only they: converged particles are not iterated. A changed particle makes
        its neighbours' gradients and, one hop further, their diffusion sums stale, so those
        are re-evaluated in the next sweep. The converged state is written in conservative
        form (docs/radiation.md eq. 16): total energy is conserved to round-off, and the
        correction to the iterate is at most ``tol`` by the convergence test.

        ``block`` (block steps, :meth:`_block_operator`): the stepping particles and their
        partners are the unknowns, each pair with a stepping member coupled over its own
        step min(dt_a, dt_b) (folded into the pair geometry, so the sweeps run with dt = 1),
        the work term and the exchange over each stepping particle's own step (none for
        partners); every other particle is left alone.
        """
        p = self.params
        n = state.n
        geo = self._geometry(state)
        if block is None:
            dt_x = np.full(n, dt)
            touched = np.ones(n, dtype=np.uint8)
            work_scale = None
        else:
            touched, unknown, dt_x = block[:3]
            active = unknown
            work_scale = dt_x
            dt = 1.0
        xi_old = state["radiation_energy"].copy()
        u_old = state.u.copy()
        xi_it = xi_old.copy()
        u_it = u_old.copy()
        xi_next = np.empty(n)
        u_next = np.empty(n)
        ones = touched
        grad_e = np.zeros((n, 3))
        dvdx = np.zeros((n, 9))
        # block steps: the rows outside the unknowns see D_b only with a zero pair factor
        diff_coef = np.empty(n) if block is None else np.zeros(n)
        work = np.zeros(n)
        sum_e = np.zeros(n)
        sum_w = np.zeros(n)
        xi_cons = xi_old.copy()
        residual = np.zeros(n)
        mask_grad = ones.copy()
        mask_sum = active.copy()
        # positions, h, rho and Omega are fixed during the solve: the sweeps read the kernel
        # factors from a per-pair cache, filled with the first gradients in one pass (or
        # taken from compute_derivatives when nothing it depends on has changed since)
        held, self._held_cache = self._held_cache, None
        if block is None and held is not None and held.matches(state, nbrs):
            cache = held.cache
            if np.array_equal(held.xi, xi_it):
                grad_e[:] = held.grad_e
            else:
                self._cached_gradients(state, cache, xi_it, ones, grad_e)
            if p.radiation_pressure:
                _kernels.cached_velocity_gradient_kernel(
                    state.v, cache[0], cache[1], cache[2], cache[3], dvdx
                )
        else:
            cache = self._pair_cache(
                state, nbrs, box, geo, xi_it, p.radiation_pressure, grad_e, dvdx, reuse=True
            )
        if block is not None:
            cache = self._block_cache(cache, block)
        updated = []
        converged = False
        iterations = 0
        max_residual = 0.0
        unconverged = np.zeros(n, dtype=np.uint8)
        want_radius = p.chebyshev and p.solver == "jacobi"
        row_sum = np.zeros(n) if want_radius else None
        accel = None
        for iterations in range(1, p.max_iterations + 1):
            self._opacities(state, u_it)
            if iterations > 1:
                self._cached_gradients(state, cache, xi_it, mask_grad, grad_e)
            self._limiter(state, xi_it, grad_e, dvdx, mask_grad, diff_coef, work)
            if work_scale is not None:
                # the work term over each stepping particle's own step, none for partners
                work *= work_scale
            self._cached_sums(
                state,
                cache,
                xi_it,
                diff_coef,
                mask_sum,
                sum_e,
                sum_w,
                row_sum if iterations == 1 else None,
            )
            if accel is None:
                # the first sweep's D are those of the start of the step (every particle,
                # the iterate being the old state): the Gershgorin bound of eq. 17 comes
                # from its sums
                accel = _ChebyshevControl(
                    self._jacobi_radius(row_sum, sum_w, dt, active) if want_radius else 0.0,
                    n,
                    (
                        u_old,
                        state.rho,
                        state["planck_opacity"],
                        self.cv,
                        self.a_rad,
                        self.c,
                        dt_x,
                        p.exchange,
                    ),
                )
            self._residual(
                state,
                xi_old,
                u_old,
                xi_it,
                u_it,
                sum_e,
                sum_w,
                work,
                dt,
                dt_x,
                mask_sum,
                xi_cons,
                residual,
            )
            np.greater(residual, p.tol, out=unconverged, where=active == 1)
            unconverged &= active
            max_residual = float(residual[active == 1].max()) if np.any(active) else 0.0
            if iterations == 1:
                # always one backward-Euler sweep: the old state passing the test only means
                # that an explicit step would change it by less than tol
                unconverged[:] = active
            elif not unconverged.any():
                converged = True
                break
            updated.append(int(np.count_nonzero(unconverged)))
            if p.solver == "direct":
                self._direct_update(
                    state,
                    cache,
                    xi_old,
                    u_old,
                    xi_it,
                    u_it,
                    sum_w,
                    work,
                    diff_coef,
                    dt,
                    dt_x,
                    active,
                    xi_next,
                    u_next,
                )
                unconverged[:] = active
                xi_it, xi_next = xi_next, xi_it
                u_it, u_next = u_next, u_it
                mask_grad[:] = touched
                mask_sum[:] = active
                continue
            _kernels.local_update_kernel(
                xi_old,
                u_old,
                xi_it,
                u_it,
                sum_e,
                sum_w,
                work,
                state.rho,
                state["planck_opacity"],
                self.cv,
                self.a_rad,
                self.c,
                dt,
                dt_x,
                p.exchange,
                unconverged,
                xi_next,
                u_next,
            )
            if accel.apply(max_residual, unconverged, xi_it, u_it, xi_next, u_next):
                # the acceleration diverged: back to the best iterate, every particle stale
                accel.restore(xi_next, u_next)
                unconverged[:] = active
            xi_it, xi_next = xi_next, xi_it
            u_it, u_next = u_next, u_it
            _kernels.spread_kernel(unconverged, nbrs.indptr, nbrs.indices, touched, mask_grad)
            _kernels.spread_kernel(mask_grad, nbrs.indptr, nbrs.indices, active, mask_sum)
        # converged particles take the conservative form; an unconverged one keeps its iterate
        # (its conservative value carries the whole residual)
        good = (active == 1) & (unconverged == 0) & (xi_cons >= 0.0)
        kept = int(np.count_nonzero((active == 1) & ~good))
        xi_final = np.where(good, xi_cons, xi_it)
        if block is not None:
            # what is not an unknown keeps its value exactly (the direct solve returns it to
            # round-off)
            xi_final = np.where(active == 1, xi_final, xi_old)
        state["radiation_energy"][:] = xi_final
        state.u[:] = u_it
        report = SolveReport(
            "implicit",
            iterations=iterations,
            converged=converged,
            max_change=max_residual,
            updated=tuple(updated),
            kept_iterate=kept,
        )
        if converged:
            logger.info(
                "radiation implicit: converged in %d iterations (largest residual %.2e, tol %.1e)",
                iterations,
                max_residual,
                p.tol,
            )
        else:
            msg = (
                f"radiation implicit solve did not converge in {iterations} iterations "
                f"(largest residual {max_residual:.3e} > tol {p.tol:.1e}, "
                f"{int(np.count_nonzero(unconverged))} particles unconverged); continuing with "
                "the last iterate"
            )
            logger.warning(msg)
            warnings.warn(msg, ImplicitRadiationWarning, stacklevel=3)
        return report

    def _direct_update(
        self,
        state,
        cache,
        xi_old,
        u_old,
        xi_it,
        u_it,
        sum_w,
        work,
        diff_coef,
        dt,
        dt_x,
        active,
        xi_next,
        u_next,
    ):
        """One Newton step of the backward-Euler equations of all particles together: the
        system of :func:`._kernels.linear_system_kernel` (docs/radiation.md eq. 24), solved by
        sparse LU (SuperLU through scipy), then u of each particle from its own gas equation.
        D, lambda, f and W are those of the current iterate (Picard in the limiter)."""
        from scipy.sparse import csr_matrix, diags
        from scipy.sparse.linalg import spsolve

        p = self.params
        n = state.n
        cache_start, cache_end, cache_b, _, geometry = cache
        data = np.empty(cache_b.shape[0])
        diag = np.empty(n)
        rhs = np.empty(n)
        _kernels.linear_system_kernel(
            xi_old,
            u_old,
            xi_it,
            u_it,
            sum_w,
            work,
            state.rho,
            state["planck_opacity"],
            diff_coef,
            cache_start,
            cache_end,
            cache_b,
            geometry,
            self.cv,
            self.a_rad,
            self.c,
            dt,
            dt_x,
            p.exchange,
            active,
            data,
            diag,
            rhs,
        )
        # duplicate (a, b) entries (periodic images) are summed, as the sums of eq. 14 do
        csr_indptr, csr_b, keep = self._cache_csr(cache)
        matrix = csr_matrix((data[keep], csr_b, csr_indptr), shape=(n, n)) + diags(diag)
        xi_next[:] = np.maximum(spsolve(matrix.tocsc(), rhs), 0.0)
        u_next[:] = u_it
        if p.exchange:
            _kernels.gas_update_kernel(
                xi_next,
                u_old,
                state.rho,
                state["planck_opacity"],
                self.cv,
                self.a_rad,
                self.c,
                dt_x,
                active,
                u_next,
            )

    @staticmethod
    def _jacobi_radius(row_sum, sum_w, dt, active) -> float:
        """Upper bound of the spectral radius of the Jacobi iteration for the diffusion
        operator at the start of the step (Gershgorin; docs/radiation.md eq. 17), from the
        first sweep's sums: ``row_sum`` = sum_b w_ab rho_b, ``sum_w`` = rho_a sum_b w_ab."""
        n = row_sum.shape[0]
        out = np.zeros(n)
        _kernels.jacobi_radius_kernel(row_sum, sum_w, dt, active, out)
        return float(min(out.max(), 1.0)) if n else 0.0

    def _residual(
        self, state, xi_old, u_old, xi, u, sum_e, sum_w, work, dt, dt_x, mask, xi_cons, residual
    ):
        _kernels.residual_kernel(
            xi_old,
            u_old,
            xi,
            u,
            sum_e,
            sum_w,
            work,
            state.rho,
            state["planck_opacity"],
            self.cv,
            self.a_rad,
            self.c,
            dt,
            dt_x,
            self.params.exchange,
            mask,
            xi_cons,
            residual,
        )
