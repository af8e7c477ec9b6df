"""Mean opacities: constant, power law kappa(rho, T), and the Bell & Lin (1994) fit.

Each model gives the Rosseland (flux) mean kappa_R, used by the diffusion coefficient and the
limiter; the Planck mean kappa_P, used by emission and absorption, is kept apart as
kappa_P = planck_ratio * kappa_R (docs/radiation.md, sec. "Opacities"). Compiled code sees a
model id and a float array of constants; :func:`opacity_constants` builds that array in code
units from a :class:`~ashfall.physics.radiation.params.RadiationParams`.
"""

from __future__ import annotations

import numpy as np
from numba import njit

OPACITY_CONSTANT, OPACITY_POWER_LAW, OPACITY_BELL_LIN = 0, 1, 2
OPACITY_IDS = {
    "constant": OPACITY_CONSTANT,
    "power_law": OPACITY_POWER_LAW,
    "bell_lin": OPACITY_BELL_LIN,
}

#: Bell & Lin (1994, ApJ 427, 987; the coefficients as listed by Keith & Wardle 2014,
#: MNRAS, Table 1) regimes, kappa = kappa_i rho^a_i T^b_i in cgs:
#: ice grains, ice evaporation, metal grains, metal-grain evaporation, molecules,
#: H- scattering, bound-free and free-free, electron scattering.
BELL_LIN_KAPPA = np.array([2e-4, 2e16, 0.1, 2e81, 1e-8, 1e-36, 1.5e20, 0.348])
BELL_LIN_RHO_EXP = np.array([0.0, 0.0, 0.0, 1.0, 2.0 / 3.0, 1.0 / 3.0, 1.0, 0.0])
BELL_LIN_T_EXP = np.array([2.0, -7.0, 0.5, -24.0, 3.0, 10.0, -2.5, 0.0])

# indices into the constants array
_KAPPA0, _RHO_REF, _T_REF, _RHO_EXP, _T_EXP, _RHO_CGS, _KAPPA_CGS = range(7)


@njit(inline="always", cache=True)
def _bell_lin_boundary(rho_cgs, i, j):
    """Temperature at which regimes i and j of Bell & Lin (1994) give the same opacity."""
    kappa_i = (2e-4, 2e16, 0.1, 2e81, 1e-8, 1e-36, 1.5e20, 0.348)
    rho_exp = (0.0, 0.0, 0.0, 1.0, 2.0 / 3.0, 1.0 / 3.0, 1.0, 0.0)
    t_exp = (2.0, -7.0, 0.5, -24.0, 3.0, 10.0, -2.5, 0.0)
    ratio = kappa_i[j] * rho_cgs ** (rho_exp[j] - rho_exp[i]) / kappa_i[i]
    return ratio ** (1.0 / (t_exp[i] - t_exp[j]))


@njit(inline="always", cache=True)
def bell_lin_cgs(rho_cgs, temperature):
    """Bell & Lin (1994, ApJ 427, 987) Rosseland mean opacity in cm^2/g.

    The regimes follow each other in temperature; regime i holds from its boundary with the
    regime before it up to its boundary with the next, T_ij = (kappa_j rho^(a_j - a_i) /
    kappa_i)^(1/(b_i - b_j)) (docs/radiation.md eq. 22). Where a regime would have no width
    at this density (its upper boundary below its lower one: bound-free absorption below
    ~1e-10 g/cm^3, metal-grain evaporation above ~1e-2 g/cm^3) it is skipped and its
    neighbours meet at their own boundary, so kappa(T) is continuous at every density.
    """
    kappa_i = (2e-4, 2e16, 0.1, 2e81, 1e-8, 1e-36, 1.5e20, 0.348)
    rho_exp = (0.0, 0.0, 0.0, 1.0, 2.0 / 3.0, 1.0 / 3.0, 1.0, 0.0)
    t_exp = (2.0, -7.0, 0.5, -24.0, 3.0, 10.0, -2.5, 0.0)
    c = 0
    while c < 7:
        j = c + 1
        t_up = _bell_lin_boundary(rho_cgs, c, j)
        while j < 7 and _bell_lin_boundary(rho_cgs, j, j + 1) <= t_up:
            j += 1
            t_up = _bell_lin_boundary(rho_cgs, c, j)
        if temperature < t_up:
            break
        c = j
    return kappa_i[c] * rho_cgs ** rho_exp[c] * temperature ** t_exp[c]


@njit(inline="always", cache=True)
def rosseland_opacity(model, rho, temperature, constants):
    """Rosseland mean opacity kappa_R(rho, T) in code units (docs/radiation.md eqs. 20-22).

    Parameters
    ----------
    model : int
        OPACITY_CONSTANT, OPACITY_POWER_LAW or OPACITY_BELL_LIN.
    rho : float
        Density, code units.
    temperature : float
        Gas temperature [K].
    constants : ndarray (7,)
        From :func:`opacity_constants`: kappa_0 (code units), rho_ref (code units), T_ref [K],
        the two exponents, the cgs value of the code density unit and of the code opacity unit.
    """
    if model == OPACITY_CONSTANT:
        return constants[_KAPPA0]
    if model == OPACITY_POWER_LAW:
        return (
            constants[_KAPPA0]
            * (rho / constants[_RHO_REF]) ** constants[_RHO_EXP]
            * (temperature / constants[_T_REF]) ** constants[_T_EXP]
        )
    t = temperature if temperature > 1e-300 else 1e-300
    return bell_lin_cgs(rho * constants[_RHO_CGS], t) / constants[_KAPPA_CGS]


def opacity_constants(params, units) -> np.ndarray:
    """The constants array of :func:`rosseland_opacity` in the code units of ``units``.

    Parameters
    ----------
    params : RadiationParams
        ``kappa`` [cm^2/g], ``kappa_rho_ref`` [g/cm^3], ``kappa_temperature_ref`` [K] and the
        exponents.
    units : ashfall.units.UnitSystem
        Code units.
    """
    kappa_unit = units.cgs_factor(L=2, M=-1)
    rho_unit = units.cgs_factor(M=1, L=-3)
    return np.array(
        [
            params.kappa / kappa_unit,
            params.kappa_rho_ref / rho_unit,
            params.kappa_temperature_ref / units.temperature,
            params.kappa_rho_exponent,
            params.kappa_temperature_exponent,
            rho_unit,
            kappa_unit,
        ]
    )


def bell_lin(rho_cgs, temperature) -> np.ndarray:
    """Vectorised :func:`bell_lin_cgs` for numpy arrays (analysis, plots and tests), cm^2/g."""
    rho_cgs, temperature = np.broadcast_arrays(
        np.asarray(rho_cgs, dtype=float), np.asarray(temperature, dtype=float)
    )
    out = np.empty(rho_cgs.shape)
    for i in np.ndindex(rho_cgs.shape):
        out[i] = bell_lin_cgs(float(rho_cgs[i]), float(temperature[i]))
    return out
