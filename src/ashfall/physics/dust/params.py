"""Parameters of the gas-dust drag (config section of each dust module, e.g. ``[dust.two_fluid]``).

Physical grain properties carry cgs units (a bare number is taken in the declared unit, a value
with a unit is converted to it); the constant-drag parameters are in code units, as the
hydrodynamics' sound speed is. :meth:`ashfall.physics.dust.drag.DragConstants.from_params`
turns a :class:`DragParams` into the code-unit numbers that the compiled formulas take.
"""

from __future__ import annotations

from dataclasses import dataclass

from ashfall.config.spec import param

#: Drag laws, in the order of the integer codes ``drag.DRAG_*`` handed to compiled code.
DRAG_LAWS = ("epstein_stokes", "epstein", "stokes", "constant_k", "constant_ts")

#: Cross section of H2 used for the gas mean free path, cm^2: the value of Phantom's
#: ``physcon.f90`` (``cross_section_H2_cgs``), which its drag (``dust.f90``) uses.
H2_CROSS_SECTION_CGS = 2.367e-15


def scheme_switch():
    """The ``active`` parameter of a dust module that setups offering two schemes switch off."""
    return param(
        True,
        "false turns the module off (a setup that offers both dust schemes lists both "
        "modules and switches off the one its method does not use)",
    )


@dataclass(frozen=True)
class DragParams:
    """Drag law and grain properties (docs/dust.md, sec. "Drag laws").

    ``epstein_stokes`` is Phantom's physical drag (``idrag = 1``): Epstein with the Kwok (1975)
    supersonic factor while the effective Knudsen number 9 lambda_mfp/(4 s) >= 1, Stokes with
    the piecewise drag coefficient of the grain Reynolds number below (docs/dust.md eqs.
    D1-D9; Laibe & Price 2012b, MNRAS 420, 2365; Price et al. 2018, PASA 35, e031, eqs.
    249-250). ``epstein`` and ``stokes`` force one regime. ``constant_k`` has
    t_s = rho_g rho_d / (K rho) (eq. D10) and ``constant_ts`` a fixed t_s (eq. D11), both for
    test problems.
    """

    law: str = param("epstein_stokes", "drag law", choices=DRAG_LAWS)
    grain_size: float = param(
        0.1, "grain radius s (physical laws; the initial size with growth)", unit="cm", lo=0.0
    )
    grain_density: float = param(
        3.0, "intrinsic (material) density of a grain", unit="g/cm^3", lo=0.0, lo_open=True
    )
    drag_coefficient: float = param(
        1.0, "constant_k: drag coefficient K, code units (density / time)", lo=0.0
    )
    stopping_time: float = param(
        0.1, "constant_ts: the stopping time, code units", lo=0.0, lo_open=True
    )
    h2_cross_section: float = param(
        H2_CROSS_SECTION_CGS,
        "collision cross section of a gas molecule for the mean free path (Phantom's H2 value)",
        unit="cm^2",
        lo=0.0,
        lo_open=True,
    )
    molecule_mass: float = param(
        2.0,
        "mass of a gas molecule for the mean free path, in proton masses (H2: 2)",
        lo=0.0,
        lo_open=True,
    )
