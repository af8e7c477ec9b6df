"""Exact potentials and accelerations of self-gravitating spheres (pure numpy).

* Plummer (1911) sphere: rho = 3 M / (4 pi a^3) (1 + r^2/a^2)^(-5/2),
  phi = -G M / sqrt(r^2 + a^2), M(<r) = M r^3 / (r^2 + a^2)^(3/2) (Binney & Tremaine 2008,
  eq. 2.44a); optionally truncated at r_max (the matter outside removed).
* Uniform sphere: potential energy -3 G M^2 / (5 R) (Binney & Tremaine 2008, eq. 2.41).
"""

from __future__ import annotations

import numpy as np


def plummer_mass_fraction(r, a):
    """M(<r) / M of a Plummer sphere of scale radius a."""
    r = np.asarray(r, dtype=float)
    return r**3 / (r * r + a * a) ** 1.5


def plummer_density(r, mass, a):
    """Density of a Plummer sphere of total mass ``mass`` (untruncated) and scale radius a."""
    r = np.asarray(r, dtype=float)
    return 3.0 * mass / (4.0 * np.pi * a**3) * (1.0 + r * r / (a * a)) ** -2.5


def plummer_potential(r, mass, a, G=1.0, r_max=np.inf):
    """phi(r) of a Plummer sphere (``mass`` the untruncated total), inside r <= r_max of the
    sphere truncated at r_max: -G M / sqrt(r^2 + a^2) + G M a^2 / (r_max^2 + a^2)^(3/2), the
    constant removing the potential of the shells beyond r_max."""
    r = np.asarray(r, dtype=float)
    shift = 0.0 if np.isinf(r_max) else G * mass * a * a / (r_max * r_max + a * a) ** 1.5
    return -G * mass / np.sqrt(r * r + a * a) + shift


def plummer_acceleration(x, mass, a, G=1.0):
    """g(x) = -G M x / (|x|^2 + a^2)^(3/2), shape (n, 3), for x inside any truncation radius
    (the shells outside exert no force)."""
    x = np.asarray(x, dtype=float)
    r2 = np.sum(x * x, axis=-1, keepdims=True)
    return -G * mass * x / (r2 + a * a) ** 1.5


def plummer_potential_energy(mass, a, G=1.0):
    """W = -3 pi G M^2 / (32 a) of the untruncated Plummer sphere."""
    return -3.0 * np.pi * G * mass * mass / (32.0 * a)


def uniform_sphere_potential_energy(mass, radius, G=1.0):
    """W = -3 G M^2 / (5 R) of a uniform sphere."""
    return -3.0 * G * mass * mass / (5.0 * radius)
