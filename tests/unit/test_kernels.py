"""Tests of the SPH kernels in ashfall.kernels against independent constructions.

The references are built here from the literature definitions, not from the kernel code:

* M4/M6 B-splines as sums of truncated powers (Monaghan & Lattanzio 1985; Price 2012,
  J. Comput. Phys. 231, 759, eqs. 6-8), f(q) = c sum_k (-1)^k C(n, k) (n/2 - k - q)_+^(n-1);
* Wendland functions from Wendland's integral operator (Wendland 1995, Adv. Comput. Math. 4,
  389): phi_{l,0}(r) = (1 - r)^l, phi_{l,k+1}(r) = int_r^1 t phi_{l,k}(t) dt with
  l = floor(d/2) + k + 1, normalised to phi(0) = 1 and stretched to support 2h
  (Dehnen & Aly 2012, MNRAS 425, 1068, Table 1).

Each piece is built with exact rational arithmetic, so the reference integrals are exact and
the reference values and derivatives carry only the rounding of evaluating a polynomial.
"""

from __future__ import annotations

import math
from fractions import Fraction

import numpy as np
import pytest
from numba import njit
from numpy.polynomial import Chebyshev, Polynomial

from ashfall.kernels import KERNEL_IDS, Kernel, kernel_shape
from ashfall.kernels._shapes import shape_derivative, shape_value

NAMES = ["cubic", "quintic", "wendland2", "wendland4", "wendland6"]
DIMS = [1, 2, 3]
CASES = [(name, ndim) for name in NAMES for ndim in DIMS]
#: Surface of the unit sphere: dV = SURFACE[d] r^(d-1) dr.
SURFACE = {1: 2.0, 2: 2.0 * math.pi, 3: 4.0 * math.pi}
WENDLAND_ORDER = {"wendland2": 1, "wendland4": 2, "wendland6": 3}
GL_NODES, GL_WEIGHTS = np.polynomial.legendre.leggauss(24)


def _knots(name):
    """Break points of the piecewise polynomial f(q), support radius included."""
    if name == "cubic":
        return [0.0, 1.0, 2.0]
    if name == "quintic":
        return [0.0, 1.0, 2.0, 3.0]
    return [0.0, 2.0]


# Exact polynomial arithmetic on lists of Fractions (coefficients in increasing degree), so
# that the references carry no rounding until they are converted to floats.


def _padd(a, b):
    n = max(len(a), len(b))
    return [(a[i] if i < len(a) else 0) + (b[i] if i < len(b) else 0) for i in range(n)]


def _pmul(a, b):
    out = [Fraction(0)] * (len(a) + len(b) - 1)
    for i, ai in enumerate(a):
        for j, bj in enumerate(b):
            out[i + j] += ai * bj
    return out


def _ppow(a, n):
    out = [Fraction(1)]
    for _ in range(n):
        out = _pmul(out, a)
    return out


def _pscale(a, c):
    return [c * x for x in a]


def _pinteg(a):
    """Antiderivative vanishing at 0."""
    return [Fraction(0)] + [x / (i + 1) for i, x in enumerate(a)]


def _peval(a, x):
    return sum(c * x**i for i, c in enumerate(a))


def _pdefinite(a, lo, hi):
    anti = _pinteg(a)
    return _peval(anti, Fraction(hi)) - _peval(anti, Fraction(lo))


def _reference_exact(name, ndim):
    """f(q) as exact Fraction coefficient lists, one per interval between consecutive knots."""
    if name in ("cubic", "quintic"):
        n = 4 if name == "cubic" else 6
        scale = Fraction(1, 4) if name == "cubic" else Fraction(1)
        pieces = []
        for m in range(n // 2):
            # on [m, m+1] only the terms whose knot n/2 - k lies to the right are non-zero
            piece = [Fraction(0)]
            for k in range(n // 2):
                if n // 2 - k > m:
                    term = _ppow([Fraction(n // 2 - k), Fraction(-1)], n - 1)
                    piece = _padd(piece, _pscale(term, (-1) ** k * math.comb(n, k)))
            pieces.append(_pscale(piece, scale))
        return pieces
    k = WENDLAND_ORDER[name]
    ell = ndim // 2 + k + 1
    phi = _ppow([Fraction(1), Fraction(-1)], ell)
    for _ in range(k):
        anti = _pinteg(_pmul([Fraction(0), Fraction(1)], phi))
        phi = _padd([_peval(anti, Fraction(1))], _pscale(anti, -1))
    phi = _pscale(phi, 1 / phi[0])
    # f(q) = phi(q/2): support radius 2h
    return [[c / 2**i for i, c in enumerate(phi)]]


def _reference_pieces(name, ndim):
    """The exact pieces as float numpy Polynomials in q, for evaluation."""
    return [Polynomial([float(c) for c in piece]) for piece in _reference_exact(name, ndim)]


def _exact_moment(name, ndim, power):
    """int_0^R f(q) q^power dq, exactly."""
    knots = _knots(name)
    total = Fraction(0)
    for (a, b), piece in zip(_pairs(knots), _reference_exact(name, ndim), strict=True):
        total += _pdefinite(_pmul(piece, [Fraction(0)] * power + [Fraction(1)]), a, b)
    return total


def _pairs(knots):
    return list(zip(knots[:-1], knots[1:], strict=True))


def _gauss_legendre(func, a, b):
    x = 0.5 * (b - a) * GL_NODES + 0.5 * (a + b)
    return 0.5 * (b - a) * np.dot(GL_WEIGHTS, func(x))


def _interior_points(name, n=41):
    """q values strictly inside each polynomial piece, away from the knots."""
    knots = _knots(name)
    pts = [np.linspace(a, b, n)[1:-1] for a, b in _pairs(knots)]
    return np.concatenate(pts)


@pytest.mark.parametrize(("name", "ndim"), CASES)
def test_shape_matches_literature_definition(name, ndim):
    kern = Kernel(name, ndim)
    knots = _knots(name)
    # evaluating the monomial form costs up to ~1e-13 of f(0) in rounding
    f0 = kern.shape(0.0)[0][0]
    for (a, b), piece in zip(_pairs(knots), _reference_pieces(name, ndim), strict=True):
        q = np.linspace(a, b, 37)[1:-1]
        f, df = kern.shape(q)
        np.testing.assert_allclose(f, piece(q), rtol=0, atol=1e-12 * f0)
        np.testing.assert_allclose(df, piece.deriv()(q), rtol=0, atol=1e-11 * f0)


@pytest.mark.parametrize(("name", "ndim"), CASES)
def test_normalisation_by_quadrature(name, ndim):
    """int W dV = 1 by Gauss-Legendre per polynomial piece (exact for these degrees)."""
    knots = _knots(name)
    for h in (1.0, 0.37):
        kern = Kernel(name, ndim)

        def integrand(r, kern=kern, h=h):
            return SURFACE[ndim] * kern.w(r, h) * r ** (ndim - 1)

        total = sum(_gauss_legendre(integrand, a * h, b * h) for a, b in _pairs(knots))
        assert abs(total - 1.0) < 1e-10, (name, ndim, h, total)


@pytest.mark.parametrize(("name", "ndim"), CASES)
def test_normalisation_constant_exact(name, ndim):
    """C_d = 1 / (S_d int_0^R f(q) q^(d-1) dq) with the integral done in exact arithmetic."""
    expected = 1.0 / (SURFACE[ndim] * float(_exact_moment(name, ndim, ndim - 1)))
    assert Kernel(name, ndim).norm == pytest.approx(expected, rel=1e-14)


@pytest.mark.parametrize(("name", "ndim"), CASES)
def test_dfdq_against_chebyshev_interpolant(name, ndim):
    """df/dq equals the derivative of a degree-16 interpolant of f on each piece.

    The pieces have degree <= 11, so the interpolant reproduces them to rounding and its
    derivative is a reference independent of the kernel's own derivative code.
    """
    kern = Kernel(name, ndim)
    knots = _knots(name)
    for a, b in _pairs(knots):
        cheb = Chebyshev.interpolate(lambda x: kern.shape(x)[0], 16, domain=[a, b])
        q = np.linspace(a, b, 53)
        _, df = kern.shape(q[1:-1])
        ref = cheb.deriv()(q[1:-1])
        scale = np.max(np.abs(cheb.deriv()(q)))
        np.testing.assert_allclose(df, ref, rtol=0, atol=1e-10 * max(scale, 1e-300))


def _richardson(func, x, step):
    """Central difference with two Richardson extrapolations, error O(step^6)."""

    def central(d):
        return (func(x + d) - func(x - d)) / (2.0 * d)

    d1, d2, d3 = central(step), central(step / 2), central(step / 4)
    r1 = (4.0 * d2 - d1) / 3.0
    r2 = (4.0 * d3 - d2) / 3.0
    return (16.0 * r2 - r1) / 15.0


@pytest.mark.parametrize(("name", "ndim"), CASES)
def test_dwdr_against_richardson(name, ndim):
    kern = Kernel(name, ndim)
    h = 0.8
    q = _interior_points(name, n=9)
    r = q * h
    step = 2e-3 * h
    # keep every stencil within one polynomial piece
    knots = np.array(_knots(name)) * h
    keep = np.min(np.abs(r[:, None] - knots[None, :]), axis=1) > 2.0 * step
    r = r[keep]
    ref = _richardson(lambda rr: kern.w(rr, h), r, step)
    got = kern.dwdr(r, h)
    scale = np.max(np.abs(kern.dwdr(np.linspace(0, knots[-1], 201), h)))
    np.testing.assert_allclose(got, ref, rtol=0, atol=1e-10 * scale)


@pytest.mark.parametrize(("name", "ndim"), CASES)
def test_dwdh_against_definition(name, ndim):
    """dW/dh = d/dh [C f(r/h) / h^d], by Richardson-extrapolated differences in h."""
    kern = Kernel(name, ndim)
    h = 1.3
    q = _interior_points(name, n=9)
    r = q * h
    step = 2e-3 * h
    knots = np.array(_knots(name))
    # q = r/(h +- 2 step) must stay inside the piece of q
    q_lo, q_hi = r / (h + 2 * step), r / (h - 2 * step)
    keep = np.all((q_lo[:, None] - knots) * (q_hi[:, None] - knots) > 0.0, axis=1)
    r = r[keep]
    ref = _richardson(lambda hh: kern.w(r, hh), h, step)
    got = kern.dwdh(r, h)
    scale = np.max(np.abs(kern.dwdh(np.linspace(0, knots[-1] * h, 201), h)))
    np.testing.assert_allclose(got, ref, rtol=0, atol=1e-10 * scale)
    # at r = 0 only the -d W/h term survives
    w0 = kern.w(0.0, h)
    np.testing.assert_allclose(kern.dwdh(0.0, h), -ndim * w0 / h, rtol=1e-14)


@pytest.mark.parametrize(("name", "ndim"), CASES)
def test_compact_support_and_continuity(name, ndim):
    kern = Kernel(name, ndim)
    h = 0.9
    radius = kern.radius
    assert radius == _knots(name)[-1]
    outside = np.array([radius, radius + 1e-12, radius + 0.1, 5.0, 1e6]) * h
    assert np.all(kern.w(outside, h) == 0.0)
    assert np.all(kern.dwdr(outside, h) == 0.0)
    assert np.all(kern.dwdh(outside, h) == 0.0)
    # f and df/dq continuous at the interior knots and vanish at the support radius
    for knot in _knots(name)[1:]:
        f_pair, df_pair = kern.shape([knot * (1 - 1e-13), knot * (1 + 1e-13)])
        f_scale, df_scale = kern.shape(0.5)
        assert abs(f_pair[0] - f_pair[1]) < 1e-10 * max(1.0, abs(f_scale[0]))
        assert abs(df_pair[0] - df_pair[1]) < 1e-10 * max(1.0, abs(df_scale[0]))
    f, df = kern.shape(radius * (1 - 1e-9))
    assert abs(f[0]) < 1e-12 and abs(df[0]) < 1e-9
    # f' (0) = 0 (smooth at the origin), f > 0 and non-increasing inside the support
    q = np.linspace(0.0, radius, 301)[:-1]
    f, df = kern.shape(q)
    assert df[0] == 0.0
    assert np.all(f > 0.0) and np.all(df <= 0.0)


@pytest.mark.parametrize(("name", "ndim"), CASES)
def test_second_moment(name, ndim):
    """int W r^2 dV is finite, positive, scales as h^2 and equals the exact polynomial value."""
    kern = Kernel(name, ndim)
    knots = _knots(name)
    exact = SURFACE[ndim] * kern.norm * float(_exact_moment(name, ndim, ndim + 1))
    for h in (1.0, 0.5):

        def integrand(r, h=h):
            return SURFACE[ndim] * kern.w(r, h) * r ** (ndim + 1)

        moment = sum(_gauss_legendre(integrand, a * h, b * h) for a, b in _pairs(knots))
        assert np.isfinite(moment) and moment > 0.0
        assert moment == pytest.approx(exact * h * h, rel=1e-12)
    # the variance is below the squared support radius
    assert 0.0 < exact < kern.radius**2


def test_known_second_moment_cubic_3d():
    # M4 in 3D, C = 1/pi: <r^2> = 4 [int_0^1 (1 - 3/2 q^2 + 3/4 q^3) q^4 dq
    # + int_1^2 (2 - q)^3 q^4 / 4 dq] = 9/10 h^2, worked out by hand
    first = 1 / 5 - 1.5 / 7 + 0.75 / 8
    second = 0.25 * (8 * (32 - 1) / 5 - 12 * (64 - 1) / 6 + 6 * (128 - 1) / 7 - (256 - 1) / 8)
    expected = 4.0 * (first + second)
    kern = Kernel("cubic", 3)

    def integrand(r):
        return 4.0 * math.pi * kern.w(r, 1.0) * r**4

    moment = _gauss_legendre(integrand, 0.0, 1.0) + _gauss_legendre(integrand, 1.0, 2.0)
    assert moment == pytest.approx(expected, rel=1e-13)
    assert expected == pytest.approx(0.9, rel=1e-13)


def test_compiled_shape_matches_python_call():
    @njit
    def loop(q, kid, ndim):
        f = np.empty_like(q)
        df = np.empty_like(q)
        for i in range(q.size):
            f[i], df[i] = kernel_shape(q[i], kid, ndim)
        return f, df

    q = np.linspace(0.0, 3.2, 97)
    for name, ndim in CASES:
        kern = Kernel(name, ndim)
        f, df = loop(q, kern.kid, ndim)
        f_ref, df_ref = kern.shape(q)
        np.testing.assert_array_equal(f, f_ref)
        np.testing.assert_array_equal(df, df_ref)


def test_branch_free_shapes_match_kernel_shape():
    """shape_value and shape_derivative (the truncated-power forms for pair loops) are
    kernel_shape's f and df/dq to round-off on both sides of every piece's edge, and zero
    outside the support."""

    @njit
    def loop(q, kid, ndim):
        out = np.empty((q.size, 4))
        for i in range(q.size):
            out[i, 0] = shape_value(q[i], kid, ndim)
            out[i, 1] = shape_derivative(q[i], kid, ndim)
            out[i, 2], out[i, 3] = kernel_shape(q[i], kid, ndim)
        return out

    edges = np.array([1.0, 2.0, 3.0])
    q = np.sort(np.concatenate([np.linspace(0.0, 3.5, 701), edges - 1e-12, edges + 1e-12]))
    for name, ndim in CASES:
        kern = Kernel(name, ndim)
        out = loop(q, kern.kid, ndim)
        for got, ref in ((out[:, 0], out[:, 2]), (out[:, 1], out[:, 3])):
            np.testing.assert_allclose(got, ref, rtol=0.0, atol=1e-14 * np.abs(ref).max())
            assert np.all(got[q >= kern.radius] == 0.0)


def test_kernel_metadata_and_validation():
    assert set(KERNEL_IDS) == set(NAMES)
    assert Kernel("quintic", 1).radius == 3.0
    for name in ("cubic", "wendland2", "wendland4", "wendland6"):
        assert Kernel(name, 2).radius == 2.0
    with pytest.raises(ValueError):
        Kernel("gaussian", 3)
    with pytest.raises(ValueError):
        Kernel("cubic", 4)
    # neighbour number = unit-ball volume x (radius h_fact)^d
    assert Kernel("cubic", 3).neighbour_number(1.2) == pytest.approx(4 / 3 * math.pi * 2.4**3)
    assert Kernel("quintic", 1).neighbour_number(1.0) == pytest.approx(6.0)
    assert Kernel("wendland2", 2).neighbour_number(1.0) == pytest.approx(4 * math.pi)
