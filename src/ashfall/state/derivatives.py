"""Derivatives: the time derivatives that physics modules add into during one step."""

from __future__ import annotations

import numpy as np

from ashfall.state._permute_kernels import check_order, permuted


class Derivatives:
    """Per-step rates of change, zeroed before the modules add into them.

    Attributes
    ----------
    a : ndarray, shape (n, 3)
        Acceleration dv/dt.
    dudt : ndarray, shape (n,)
        du/dt of the specific internal energy.
    rates : dict
        Derivatives of module-owned evolved fields, keyed by field name.
    signal_speed : ndarray, shape (n,)
        Maximum signal speed seen by each particle (for the Courant condition).
    """

    def __init__(self, n: int):
        self.a = np.zeros((n, 3))
        self.dudt = np.zeros(n)
        self.signal_speed = np.zeros(n)
        self.rates: dict[str, np.ndarray] = {}

    def rate(self, name: str, shape) -> np.ndarray:
        """The derivative array of an evolved module field, allocated on first use."""
        if name not in self.rates:
            self.rates[name] = np.zeros(shape)
        return self.rates[name]

    def permute(self, order) -> None:
        """Reorder the rows as :meth:`ParticleState.permute` does."""
        order = check_order(order, self.a.shape[0])
        self.a = permuted(self.a, order)
        self.dudt = permuted(self.dudt, order)
        self.signal_speed = permuted(self.signal_speed, order)
        for name, arr in self.rates.items():
            self.rates[name] = permuted(arr, order)

    def zero(self) -> None:
        self.a[:] = 0.0
        self.dudt[:] = 0.0
        self.signal_speed[:] = 0.0
        for arr in self.rates.values():
            arr[...] = 0.0
