"""Gas-dust drag laws: stopping times as pure compiled formulas.

Every formula here is a scalar function of numbers, ``@njit(inline="always")``, so that the
future pair and particle loops of the two-fluid, one-fluid and super-particle schemes inline
it, and so that it runs as plain Python under ``NUMBA_DISABLE_JIT=1``. Equation numbers
(D1-D12) are those of docs/dust.md.

Units
-----
All arguments are in code units (any consistent set; cgs when the code units are cm, g, s).
The one dimensional constant of the physical laws, the gas column through one mean free path
``mean_free_path_column`` = lambda_mfp rho_g (mass / length^2), is converted once, outside the
loops, by :func:`mean_free_path_column` from the cgs cross section and molecule mass;
:class:`DragConstants` does that and the other conversions of a :class:`DragParams`.

Which density
-------------
The drag decelerates the relative velocity of gas and dust on the time
t_s = rho_g rho_d / (K rho), rho = rho_g + rho_d (Laibe & Price 2012a, MNRAS 420,
2345). For the physical laws K = rho_d / t_grain, with t_grain the stopping time of a single
grain in gas of density rho_g; so the formulas take the gas density (which sets the regime and
the drag per grain) and the density ``rho`` that enters t_s: pass rho = rho_g + rho_d for the
stopping time of the mixture (what Phantom's ``get_ts`` returns and the schemes need) and
rho = rho_g for a test grain (super-particles, settling of a single grain).

Extending
---------
Grain size and intrinsic density are arguments of every physical formula, never module
constants: a per-particle ``grain_size`` field (dust growth) passes its value per call. The
drag of neutral grains does not depend on the magnetic field; an MHD module adds its forces
elsewhere, and a charged-grain drag would be a new law code here.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numba import njit

from ashfall.constants import M_H_CGS
from ashfall.physics.dust.params import DRAG_LAWS, DragParams

# Law codes handed to compiled code (the order of params.DRAG_LAWS).
DRAG_EPSTEIN_STOKES, DRAG_EPSTEIN, DRAG_STOKES, DRAG_CONSTANT_K, DRAG_CONSTANT_TS = range(5)

# Regime codes, numbered as Phantom's ``get_ts`` (src/main/dust.f90) so logs compare.
REGIME_CONSTANT = 0
REGIME_EPSTEIN = 1
REGIME_EPSTEIN_SUPERSONIC = 2
REGIME_STOKES = 3
REGIME_STOKES_INTERMEDIATE = 4
REGIME_NEWTON = 5

#: Kwok term (9 pi/128) dv^2/c_s^2 above which a particle counts as supersonic (Phantom's
#: ``tol_super``); it only labels the regime, the factor is always applied.
SUPERSONIC_KWOK_TERM = 0.1

#: Reynolds numbers bounding the intermediate Stokes regime (Whipple 1972; Weidenschilling
#: 1977, MNRAS 180, 57).
REYNOLDS_STOKES_MAX = 1.0
REYNOLDS_NEWTON_MIN = 800.0

# Prefactor (pi/sqrt 2)(5/64) of Phantom's mean free path (eq. D5).
_MEAN_FREE_PATH_PREFACTOR = math.pi / math.sqrt(2.0) * 5.0 / 64.0
# Below this psi the exact Epstein bracket is summed as a series: the closed form cancels
# terms of order psi^-3 and loses about eps/psi^3 of precision.
_EXACT_EPSTEIN_SERIES_PSI = 0.1


# --------------------------------------------------------------------------------------------
# Epstein regime
# --------------------------------------------------------------------------------------------


@njit(inline="always", cache=True)
def thermal_speed(sound_speed, gamma):
    """Mean thermal speed of the gas molecules, v_th = sqrt(8/(pi gamma)) c_s (eq. D2).

    For the adiabatic sound speed c_s = sqrt(gamma k T/(mu m_H)) this is sqrt(8 k T/(pi mu
    m_H)); pass gamma = 1 with an isothermal sound speed.
    """
    return math.sqrt(8.0 / (math.pi * gamma)) * sound_speed


@njit(inline="always", cache=True)
def kwok_factor(dv2, sound_speed):
    """Supersonic correction of the Epstein drag, f = sqrt(1 + 9 pi dv^2/(128 c_s^2)) (eq. D3).

    Kwok (1975, ApJ 198, 583), as written in Laibe & Price (2012b, MNRAS 420, 2365)
    and Price et al. (2018, PASA 35, e031). It interpolates the exact free-molecular drag
    (:func:`epstein_exact_stopping_time_ratio`) between the Epstein limit (f = 1) and the
    ram-pressure limit F = pi s^2 rho_g dv^2; the limit is exact when c_s is the isothermal
    sound speed (see docs/dust.md). Returns 1 where c_s <= 0 (no gas).
    """
    if sound_speed <= 0.0:
        return 1.0
    return math.sqrt(1.0 + (9.0 * math.pi / 128.0) * dv2 / (sound_speed * sound_speed))


@njit(inline="always", cache=True)
def epstein_stopping_time(grain_size, grain_density, rho, sound_speed, dv2, gamma):
    """Epstein stopping time t_s = rho_grain s / (rho v_th f) (eq. D4).

    Epstein (1924, Phys. Rev. 23, 710) with the Kwok (1975) factor f of eq. D3; the form of
    Laibe & Price (2012b, MNRAS 420, 2365) and Price et al. (2018, PASA 35, e031, eqs.
    249-250).

    Parameters
    ----------
    grain_size, grain_density : float
        Grain radius s and intrinsic grain density rho_grain.
    rho : float
        Density in t_s: rho_g + rho_d for the mixture, rho_g for a single grain.
    sound_speed : float
        Gas sound speed c_s.
    dv2 : float
        Squared relative velocity |v_d - v_g|^2.
    gamma : float
        Adiabatic index that relates c_s to the thermal speed (1 for isothermal c_s).

    Returns
    -------
    float
        t_s; infinite where there is no gas (rho or c_s zero).
    """
    rate = rho * thermal_speed(sound_speed, gamma) * kwok_factor(dv2, sound_speed)
    if rate <= 0.0:
        return math.inf
    return grain_density * grain_size / rate


@njit(inline="always", cache=True)
def epstein_exact_stopping_time_ratio(mach):
    """t_s(dv)/t_s(0) of the exact free-molecular drag on a sphere (eq. D12).

    With specular reflection of the molecules (Epstein 1924; Baines, Williams & Asebiomo 1965,
    MNRAS 130, 63), F = sqrt(pi) s^2 rho_g dv^2 B(psi) with psi = dv/sqrt(2 k T/m) and
    B = (1/psi + 1/(2 psi^3)) exp(-psi^2) + (1 + 1/psi^2 - 1/(4 psi^4)) sqrt(pi) erf(psi);
    hence t_s(dv)/t_s(0) = (8/3) / (psi B(psi)), which tends to 1 as psi -> 0 and to
    8/(3 sqrt(pi) psi) as psi -> infinity.

    Parameters
    ----------
    mach : float
        |dv| / c_iso, with c_iso = sqrt(k T/m) the isothermal sound speed (psi = mach/sqrt 2).

    Returns
    -------
    float
        The ratio, in (0, 1].
    """
    psi = abs(mach) / math.sqrt(2.0)
    if psi < _EXACT_EPSTEIN_SERIES_PSI:
        # psi B(psi) = 8/3 + 8 psi^2/15 - 4 psi^4/105 + 4 psi^6/945 - psi^8/2079 + ...
        p2 = psi * psi
        psi_b = 8.0 / 3.0 + p2 * (
            8.0 / 15.0 + p2 * (-4.0 / 105.0 + p2 * (4.0 / 945.0 + p2 * (-1.0 / 2079.0)))
        )
        return (8.0 / 3.0) / psi_b
    p2 = psi * psi
    bracket = (1.0 / psi + 0.5 / (psi * p2)) * math.exp(-p2) + (
        1.0 + 1.0 / p2 - 0.25 / (p2 * p2)
    ) * math.sqrt(math.pi) * math.erf(psi)
    return (8.0 / 3.0) / (psi * bracket)


# --------------------------------------------------------------------------------------------
# Stokes regime
# --------------------------------------------------------------------------------------------


@njit(inline="always", cache=True)
def mean_free_path(rho_gas, mean_free_path_column):
    """Mean free path of the gas molecules, lambda_mfp = mean_free_path_column / rho_g (eq. D5).

    ``mean_free_path_column`` = (pi/sqrt 2)(5/64) m_mol / sigma (see
    :func:`mean_free_path_column`). Infinite for rho_g <= 0.
    """
    if rho_gas <= 0.0:
        return math.inf
    return mean_free_path_column / rho_gas


@njit(inline="always", cache=True)
def effective_knudsen_number(mfp, grain_size):
    """Kn_eff = 9 lambda_mfp / (4 s) (eq. D6): Epstein drag where Kn_eff >= 1.

    At Kn_eff = 1 the Epstein and low-Reynolds Stokes stopping times are equal (docs/dust.md),
    so the switch is continuous (Laibe & Price 2012b). Infinite for s <= 0.
    """
    if grain_size <= 0.0:
        return math.inf
    return 9.0 * mfp / (4.0 * grain_size)


@njit(inline="always", cache=True)
def molecular_viscosity(sound_speed, mfp, gamma):
    """Kinematic molecular viscosity nu = sqrt(2/(pi gamma)) c_s lambda_mfp = v_th lambda/2 (D7).

    Phantom's ``get_viscmol_nu`` (src/main/dust.f90). With lambda_mfp of eq. D5 this is a
    quarter of the Chapman-Enskog hard-sphere value for the same cross section (docs/dust.md,
    "Notes on the sources"); kept as Phantom has it.
    """
    return math.sqrt(2.0 / (math.pi * gamma)) * sound_speed * mfp


@njit(inline="always", cache=True)
def grain_reynolds_number(grain_size, abs_dv, viscosity):
    """Re = 2 s |dv| / nu (eq. D8); infinite for nu <= 0."""
    if viscosity <= 0.0:
        return math.inf
    return 2.0 * grain_size * abs_dv / viscosity


@njit(inline="always", cache=True)
def stokes_drag_coefficient(reynolds):
    """Drag coefficient C_D(Re) of a sphere in the continuum regime (eq. D9).

    24/Re for Re <= 1 (Stokes), 24 Re^-0.6 for 1 < Re <= 800, and 24 * 800^-0.6 = 0.435 above
    (Newton; Whipple 1972; Weidenschilling 1977). The Newton value is the one that makes
    C_D continuous at Re = 800, as in Phantom; the usual round value is 0.44.
    """
    if reynolds <= 0.0:
        return math.inf
    elif reynolds <= REYNOLDS_STOKES_MAX:
        return 24.0 / reynolds
    elif reynolds <= REYNOLDS_NEWTON_MIN:
        return 24.0 * reynolds**-0.6
    return 24.0 * REYNOLDS_NEWTON_MIN**-0.6


@njit(inline="always", cache=True)
def stokes_stopping_time_and_regime(grain_size, grain_density, rho, abs_dv, viscosity):
    """Stokes/Newton stopping time, 1/t_s = (3/8) C_D(Re) rho |dv| / (rho_grain s) (eq. D9).

    Written, as in Phantom's ``get_ts``, so that no branch divides by |dv|:
    Re <= 1: 1/t_s = 4.5 nu rho / (rho_grain s^2);
    1 < Re <= 800: 1/t_s = 9 |dv| rho / (rho_grain s Re^0.6);
    Re > 800: 1/t_s = 0.163075 |dv| rho / (rho_grain s), 0.163075 = (3/8) 24 / 800^0.6.

    Parameters
    ----------
    grain_size, grain_density : float
        Grain radius s and intrinsic density rho_grain.
    rho : float
        Density in t_s (rho_g + rho_d for the mixture, rho_g for a single grain).
    abs_dv : float
        |v_d - v_g|.
    viscosity : float
        Kinematic molecular viscosity nu (eq. D7).

    Returns
    -------
    stopping_time : float
    regime : int
        REGIME_STOKES, REGIME_STOKES_INTERMEDIATE or REGIME_NEWTON.
    """
    reynolds = grain_reynolds_number(grain_size, abs_dv, viscosity)
    if grain_size <= 0.0 or grain_density <= 0.0:
        # no inertia: the grain follows the gas
        return 0.0, REGIME_STOKES
    if reynolds <= REYNOLDS_STOKES_MAX:
        rate = 4.5 * viscosity * rho / (grain_density * grain_size * grain_size)
        regime = REGIME_STOKES
    elif reynolds <= REYNOLDS_NEWTON_MIN:
        rate = 9.0 * abs_dv * rho / (grain_density * grain_size * reynolds**0.6)
        regime = REGIME_STOKES_INTERMEDIATE
    else:
        rate = (
            (0.375 * 24.0 * REYNOLDS_NEWTON_MIN**-0.6) * abs_dv * rho / (grain_density * grain_size)
        )
        regime = REGIME_NEWTON
    if rate <= 0.0:
        return math.inf, regime
    return 1.0 / rate, regime


# --------------------------------------------------------------------------------------------
# The switch, the test laws and the dispatch
# --------------------------------------------------------------------------------------------


@njit(inline="always", cache=True)
def physical_stopping_time_and_regime(
    grain_size,
    grain_density,
    rho_gas,
    rho,
    sound_speed,
    dv2,
    gamma,
    mean_free_path_column,
    force_regime,
):
    """Epstein or Stokes stopping time, switching at Kn_eff = 9 lambda_mfp/(4 s) = 1 (eq. D6).

    Phantom's ``get_ts`` with ``idrag = 1`` (src/main/dust.f90; Laibe & Price 2012b).

    Parameters
    ----------
    grain_size, grain_density : float
        Grain radius s and intrinsic density rho_grain.
    rho_gas : float
        Gas density rho_g (sets lambda_mfp).
    rho : float
        Density in t_s (rho_g + rho_d for the mixture, rho_g for a single grain).
    sound_speed : float
        Gas sound speed c_s.
    dv2 : float
        |v_d - v_g|^2.
    gamma : float
        Adiabatic index relating c_s to v_th (1 for isothermal c_s).
    mean_free_path_column : float
        lambda_mfp rho_g, code units (:func:`mean_free_path_column`).
    force_regime : int
        DRAG_EPSTEIN_STOKES for the automatic switch; DRAG_EPSTEIN or DRAG_STOKES force one.

    Returns
    -------
    stopping_time : float
    regime : int
        One of the REGIME_* codes.
    """
    mfp = mean_free_path(rho_gas, mean_free_path_column)
    use_epstein = effective_knudsen_number(mfp, grain_size) >= 1.0
    if force_regime == DRAG_EPSTEIN:
        use_epstein = True
    elif force_regime == DRAG_STOKES:
        use_epstein = False
    if use_epstein:
        t_s = epstein_stopping_time(grain_size, grain_density, rho, sound_speed, dv2, gamma)
        regime = REGIME_EPSTEIN
        if sound_speed > 0.0:
            if (9.0 * math.pi / 128.0) * dv2 / (sound_speed * sound_speed) > SUPERSONIC_KWOK_TERM:
                regime = REGIME_EPSTEIN_SUPERSONIC
        return t_s, regime
    nu = molecular_viscosity(sound_speed, mfp, gamma)
    return stokes_stopping_time_and_regime(grain_size, grain_density, rho, math.sqrt(dv2), nu)


@njit(inline="always", cache=True)
def constant_k_stopping_time(rho_gas, rho_dust, drag_coefficient):
    """t_s = rho_g rho_d / (K (rho_g + rho_d)) for a constant drag coefficient K (eq. D10).

    Laibe & Price (2012a, MNRAS 420, 2345; 2014, MNRAS 440, 2136); infinite for
    K <= 0 (no drag), zero where either phase is absent.
    """
    rho = rho_gas + rho_dust
    if drag_coefficient <= 0.0 or rho <= 0.0:
        return math.inf
    return rho_gas * rho_dust / (drag_coefficient * rho)


@njit(inline="always", cache=True)
def stopping_time_and_regime(
    law,
    grain_size,
    grain_density,
    rho_gas,
    rho_dust,
    sound_speed,
    dv2,
    gamma,
    mean_free_path_column,
    drag_coefficient,
    fixed_stopping_time,
):
    """Stopping time of gas and dust at one point (or one pair) for any drag law.

    The mixture's t_s, on which v_d - v_g relaxes: the physical laws use rho = rho_g + rho_d
    (eqs. D4, D9), ``constant_k`` eq. D10, ``constant_ts`` eq. D11. For a single grain in gas
    (no back-reaction) pass rho_dust = 0 with a physical law.

    Parameters
    ----------
    law : int
        DRAG_EPSTEIN_STOKES, DRAG_EPSTEIN, DRAG_STOKES, DRAG_CONSTANT_K or DRAG_CONSTANT_TS.
    grain_size, grain_density : float
        Grain radius and intrinsic density (physical laws).
    rho_gas, rho_dust : float
        Gas and dust densities.
    sound_speed : float
        Gas sound speed.
    dv2 : float
        |v_d - v_g|^2.
    gamma : float
        Adiabatic index relating c_s to v_th (1 for isothermal c_s).
    mean_free_path_column : float
        lambda_mfp rho_g (physical laws).
    drag_coefficient : float
        K (``constant_k``).
    fixed_stopping_time : float
        t_s (``constant_ts``).

    Returns
    -------
    stopping_time : float
    regime : int
    """
    if law == DRAG_CONSTANT_K:
        return constant_k_stopping_time(rho_gas, rho_dust, drag_coefficient), REGIME_CONSTANT
    elif law == DRAG_CONSTANT_TS:
        return fixed_stopping_time, REGIME_CONSTANT
    return physical_stopping_time_and_regime(
        grain_size,
        grain_density,
        rho_gas,
        rho_gas + rho_dust,
        sound_speed,
        dv2,
        gamma,
        mean_free_path_column,
        law,
    )


@njit(inline="always", cache=True)
def stopping_time(
    law,
    grain_size,
    grain_density,
    rho_gas,
    rho_dust,
    sound_speed,
    dv2,
    gamma,
    mean_free_path_column,
    drag_coefficient,
    fixed_stopping_time,
):
    """The stopping time of :func:`stopping_time_and_regime` without the regime."""
    return stopping_time_and_regime(
        law,
        grain_size,
        grain_density,
        rho_gas,
        rho_dust,
        sound_speed,
        dv2,
        gamma,
        mean_free_path_column,
        drag_coefficient,
        fixed_stopping_time,
    )[0]


@njit(inline="always", cache=True)
def drag_stopping_time(drag, grain_size, rho_gas, rho_dust, sound_speed, dv2, gamma):
    """:func:`stopping_time` with the constants of the law in one tuple ``drag`` (that of
    :meth:`DragConstants.as_tuple`) and the grain size given apart (a grown size field)."""
    law, _, grain_density, mean_free_path_column, drag_coefficient, fixed_stopping_time = drag
    return stopping_time(
        law,
        grain_size,
        grain_density,
        rho_gas,
        rho_dust,
        sound_speed,
        dv2,
        gamma,
        mean_free_path_column,
        drag_coefficient,
        fixed_stopping_time,
    )


# --------------------------------------------------------------------------------------------
# Vectorised wrappers and the conversion of parameters
# --------------------------------------------------------------------------------------------


@njit(cache=True)
def _stopping_time_loop(
    law,
    grain_size,
    grain_density,
    rho_gas,
    rho_dust,
    sound_speed,
    dv2,
    gamma,
    mean_free_path_column,
    drag_coefficient,
    fixed_stopping_time,
    out_stopping_time,
    out_regime,
):
    for a in range(out_stopping_time.shape[0]):
        out_stopping_time[a], out_regime[a] = stopping_time_and_regime(
            law,
            grain_size[a],
            grain_density[a],
            rho_gas[a],
            rho_dust[a],
            sound_speed[a],
            dv2[a],
            gamma,
            mean_free_path_column,
            drag_coefficient,
            fixed_stopping_time,
        )


def law_code(law: str) -> int:
    """The integer code of a drag law named in :data:`~ashfall.physics.dust.params.DRAG_LAWS`."""
    try:
        return DRAG_LAWS.index(law)
    except ValueError:
        raise ValueError(f"unknown drag law {law!r}; one of {', '.join(DRAG_LAWS)}") from None


def stopping_time_array(
    law,
    rho_gas,
    rho_dust,
    sound_speed,
    delta_v,
    *,
    gamma=1.0,
    grain_size=0.0,
    grain_density=1.0,
    mean_free_path_column=0.0,
    drag_coefficient=0.0,
    fixed_stopping_time=0.0,
    return_regime=False,
):
    """Stopping times of many points at once (numpy broadcasting over the array arguments).

    Parameters
    ----------
    law : int or str
        A DRAG_* code or a name of ``DRAG_LAWS``.
    rho_gas, rho_dust, sound_speed, delta_v : array_like
        Gas and dust densities, gas sound speed and |v_d - v_g|, code units. rho_dust = 0
        gives the stopping time of a single grain (no back-reaction).
    gamma : float
        Adiabatic index relating c_s to v_th (1 for isothermal c_s).
    grain_size, grain_density : array_like
        Grain radius and intrinsic density (physical laws), code units.
    mean_free_path_column : float
        lambda_mfp rho_g, code units (:func:`mean_free_path_column`).
    drag_coefficient, fixed_stopping_time : float
        K for ``constant_k``, t_s for ``constant_ts``.
    return_regime : bool
        Also return the REGIME_* code of each point.

    Returns
    -------
    stopping_time : ndarray
    regime : ndarray of int, only if ``return_regime``
    """
    code = law_code(law) if isinstance(law, str) else int(law)
    arrays = np.broadcast_arrays(
        *(
            np.asarray(a, dtype=np.float64)
            for a in (grain_size, grain_density, rho_gas, rho_dust, sound_speed, delta_v)
        )
    )
    shape = arrays[0].shape
    s, rho_grain, rho_g, rho_d, cs, dv = (np.ascontiguousarray(a).ravel() for a in arrays)
    out = np.empty(s.shape[0])
    regime = np.empty(s.shape[0], dtype=np.int64)
    _stopping_time_loop(
        code,
        s,
        rho_grain,
        rho_g,
        rho_d,
        cs,
        dv * dv,
        float(gamma),
        float(mean_free_path_column),
        float(drag_coefficient),
        float(fixed_stopping_time),
        out,
        regime,
    )
    if return_regime:
        return out.reshape(shape), regime.reshape(shape)
    return out.reshape(shape)


def epstein_exact_stopping_time_ratio_array(mach):
    """:func:`epstein_exact_stopping_time_ratio` of each element of ``mach`` (eq. D12)."""
    mach = np.asarray(mach, dtype=np.float64)
    flat = np.array([epstein_exact_stopping_time_ratio(m) for m in mach.ravel()])
    return flat.reshape(mach.shape)


def mean_free_path_column(units, h2_cross_section_cgs, molecule_mass_mh=2.0) -> float:
    """lambda_mfp rho_g = (pi/sqrt 2)(5/64) m_mol / sigma in code units (eq. D5).

    Phantom's ``init_drag`` (its ``seff``, "effective surface density").

    Parameters
    ----------
    units : ashfall.units.UnitSystem
        Code units.
    h2_cross_section_cgs : float
        Collision cross section sigma, cm^2.
    molecule_mass_mh : float
        Molecule mass in proton masses (2 for H2).

    Returns
    -------
    float
        Mass per area in code units (g cm^-2 when the code units are cgs).
    """
    column_cgs = _MEAN_FREE_PATH_PREFACTOR * molecule_mass_mh * M_H_CGS / h2_cross_section_cgs
    return column_cgs / units.cgs_factor(M=1, L=-2)


@dataclass(frozen=True)
class DragConstants:
    """The numbers of a drag law in code units, ready for the compiled formulas.

    Attributes
    ----------
    law : int
        DRAG_* code.
    grain_size, grain_density : float
        Grain radius and intrinsic density, code units (initial values where grains grow).
    mean_free_path_column : float
        lambda_mfp rho_g, code units (eq. D5).
    drag_coefficient : float
        K, code units (``constant_k``).
    fixed_stopping_time : float
        t_s, code units (``constant_ts``).
    """

    law: int
    grain_size: float
    grain_density: float
    mean_free_path_column: float
    drag_coefficient: float
    fixed_stopping_time: float

    @classmethod
    def from_params(cls, params: DragParams, units) -> DragConstants:
        """Convert a :class:`DragParams` (grain properties in cgs) to code units."""
        return cls(
            law=law_code(params.law),
            grain_size=params.grain_size / units.cgs_factor(L=1),
            grain_density=params.grain_density / units.cgs_factor(M=1, L=-3),
            mean_free_path_column=mean_free_path_column(
                units, params.h2_cross_section, params.molecule_mass
            ),
            drag_coefficient=params.drag_coefficient,
            fixed_stopping_time=params.stopping_time,
        )

    def as_tuple(self) -> tuple:
        """(law, grain_size, grain_density, mean_free_path_column, drag_coefficient,
        fixed_stopping_time): the ``drag`` argument of the compiled formulas
        (:func:`drag_stopping_time`)."""
        return (
            int(self.law),
            float(self.grain_size),
            float(self.grain_density),
            float(self.mean_free_path_column),
            float(self.drag_coefficient),
            float(self.fixed_stopping_time),
        )

    def stopping_time(
        self,
        rho_gas,
        rho_dust,
        sound_speed,
        delta_v,
        gamma=1.0,
        grain_size=None,
        return_regime=False,
    ):
        """Stopping times for arrays of local states (see :func:`stopping_time_array`).

        ``grain_size`` (code units) overrides the constant one, e.g. with a grown size field.
        """
        return stopping_time_array(
            self.law,
            rho_gas,
            rho_dust,
            sound_speed,
            delta_v,
            gamma=gamma,
            grain_size=self.grain_size if grain_size is None else grain_size,
            grain_density=self.grain_density,
            mean_free_path_column=self.mean_free_path_column,
            drag_coefficient=self.drag_coefficient,
            fixed_stopping_time=self.fixed_stopping_time,
            return_regime=return_regime,
        )
