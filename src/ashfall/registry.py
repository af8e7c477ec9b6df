"""Registries of physics modules and setups, with did-you-mean lookup errors."""

from __future__ import annotations

import difflib

_PHYSICS: dict[str, type] = {}
_SETUPS: dict[str, object] = {}


class LookupFailed(KeyError):
    """A name that is not registered; the message names the nearest valid ones."""

    def __str__(self):
        return self.args[0]


def did_you_mean(name: str, valid) -> str:
    close = difflib.get_close_matches(name, list(valid), n=1, cutoff=0.6)
    return f" (did you mean {close[0]!r}?)" if close else ""


def register_physics(name: str):
    """Class decorator: make a physics module available under ``name``."""

    def deco(cls):
        cls.name = name
        _PHYSICS[name] = cls
        return cls

    return deco


def register_setup(setup):
    """Register a setup object (see :mod:`ashfall.setups`) under its ``name``."""
    _SETUPS[setup.name] = setup
    return setup


def physics(name: str):
    _load_builtin()
    if name not in _PHYSICS:
        raise LookupFailed(
            f"unknown physics module {name!r}{did_you_mean(name, _PHYSICS)}; "
            f"available: {', '.join(sorted(_PHYSICS))}"
        )
    return _PHYSICS[name]


def setup(name: str):
    _load_builtin()
    if name not in _SETUPS:
        raise LookupFailed(
            f"unknown setup {name!r}{did_you_mean(name, _SETUPS)}; "
            f"available: {', '.join(sorted(_SETUPS))}"
        )
    return _SETUPS[name]


def physics_modules() -> dict:
    """Every registered physics module, name -> class, sorted by name."""
    _load_builtin()
    return dict(sorted(_PHYSICS.items()))


def setups() -> dict:
    _load_builtin()
    return dict(sorted(_SETUPS.items()))


def _load_builtin():
    # Importing the packages runs their register_* decorators.
    import ashfall.physics  # noqa: F401
    import ashfall.setups  # noqa: F401
