"""Cryer's problem: a poroelastic sphere under a sudden confining load with a drained surface.

Setting (Cryer 1963; Gibson, Knight & Taylor 1963; Cheng 2016, *Poroelasticity*, Sec. 7, as BENCHMARKS.md
cites it; Detournay & Cheng 1993).  None of these could be read here: the solution below is derived from the
governing equations of EQUATIONS.md and checked by its limits, by an independent numerical Laplace inversion and
by the FE solver (tests/verification/test_continuum_cryer.py).  A sphere of radius ``R`` is loaded at ``t = 0+``
by a uniform compressive surface traction ``q`` (sigma_rr(R) = -q, tension positive) while its surface is
drained (p(R) = 0).  Unknowns are the radial displacement u(r, t) and the pore pressure p(r, t).

Derivation used here (written out so it can be checked line by line).  K is the 3D drained bulk modulus
(``BiotMaterial.K3D``).  With ``Kv = K + 4G/3`` (the P-wave /
oedometric modulus) and the displacement irrotational, equilibrium ``div(sigma' - alpha p I) = 0`` integrates to

    Kv * eps(r, t) - alpha * p(r, t) = f(t)                          (eps = div u, uniform in space)

and the fluid balance ``(1/M) p_t + alpha eps_t = kappa lap p`` (kappa = k/mu) becomes

    S p_t - kappa lap p = -(alpha/Kv) f'(t),       S = 1/M + alpha^2/Kv,   c = kappa / S.

The surface condition ``(lambda + 2G) eps(R) - 4G u(R)/R = -q`` with ``u(R)/R = (f + alpha pbar)/(3 Kv)``
(pbar = volume-averaged pressure) gives ``f = -(Kv/K) q + (4 G alpha/(3K)) pbar``.  In Laplace space
(step load q/s, x = R sqrt(s/c)):

    p~(r, s)   = P(s) * (1 - R sinh(x r/R) / (r sinh x)),
    P(s)       = A / (s (S + beta g(x))),   A = alpha q / K,   beta = 4 G alpha^2 / (3 K Kv),
    g(x)       = 1 - 3 (x coth x - 1) / x^2          (so pbar~ = P g).

Checks built into the formulas: ``p(r, 0+) = A / (S + beta) = B q`` (Skempton, B = alpha M / Ku) and
``p -> 0`` as t -> oo.  The poles are ``x_n = i xi_n`` with ``xi_n`` the positive roots of the characteristic
equation (derived here; compare constants before matching it to a published form of Cryer's equation)

    F(xi) = (S + beta) xi^2 sin(xi) + 3 beta (xi cos(xi) - sin(xi)) = 0,

and the residue theorem gives, with s_n = -c xi_n^2 / R^2,

    p(r, t) = sum_n  A (1 - phi_n(r)) / (beta g'(x_n) x_n / 2) * exp(s_n t),
    phi_n(r) = sin(xi_n r/R) / ((r/R) sin xi_n)      (phi_n(0) = xi_n / sin xi_n),

evaluated in complex arithmetic (the sum is real).  The surface displacement follows from the same relations:
``u(R, t)/R = (-q + alpha pbar(t)) / (3 K)`` (undrained start ``-q/(3 Ku)``, drained end ``-q/(3K)``).

:func:`talbot_inverse` inverts the Laplace-space expressions numerically (fixed Talbot contour of Abate &
Valko 2004) as an independent check of the series in the tests.

The centre pressure rises above its initial value B q before it decays (the Mandel-Cryer effect): about 1.5
times for incompressible constituents and a drained Poisson ratio near zero (BENCHMARKS.md: "about 1.5 times for
common sets"; this module gives 1.575 at nu = 0 and 1.473 at nu = 0.1 with alpha = 1, B -> 1).
"""
from __future__ import annotations

import logging
from dataclasses import dataclass, field

import numpy as np
from scipy.optimize import brentq

log = logging.getLogger(__name__)

__all__ = ["CryerSolution", "talbot_inverse", "sphere_octant"]


def _coth_stable(x):
    """coth x for complex x with Re x >= 0 (no overflow for large |x|)."""
    e = np.exp(-2.0 * x)
    return (1.0 + e) / (1.0 - e)


def _x_over_sinh_stable(x):
    """x / sinh x for complex x with Re x >= 0 (no overflow for large |x|)."""
    return 2.0 * x * np.exp(-x) / (1.0 - np.exp(-2.0 * x))


def _g(x):
    """g(x) = 1 - 3 (x coth x - 1)/x^2 for complex x (volume average of the Laplace pressure shape)."""
    return 1.0 - 3.0 * (x * _coth_stable(x) - 1.0) / x**2


def _dg(x):
    """Derivative of :func:`_g` with respect to x."""
    coth = 1.0 / np.tanh(x)
    csch2 = 1.0 / np.sinh(x) ** 2
    return -3.0 * ((coth - x * csch2) / x**2 - 2.0 * (x * coth - 1.0) / x**3)


@dataclass
class CryerSolution:
    """Exact centre/field pressure and surface displacement for Cryer's sphere.

    Parameters (SI): ``K`` drained bulk modulus, ``G`` shear modulus, ``alpha`` Biot coefficient, ``M`` Biot
    modulus (Pa), ``mobility`` = k/mu (m^2/(Pa s)), ``radius`` R (m), ``load`` q (Pa, compressive positive),
    ``n_roots`` the number of series terms.
    """

    K: float
    G: float
    alpha: float
    M: float
    mobility: float
    radius: float = 1.0
    load: float = 1.0
    n_roots: int = 200
    roots: np.ndarray = field(init=False, repr=False)

    def __post_init__(self):
        for name in ("K", "G", "alpha", "M", "mobility", "radius"):
            v = getattr(self, name)
            if not (np.isfinite(v) and v > 0):
                raise ValueError(f"CryerSolution: {name} = {v!r}; expected a finite value > 0 (SI units)")
        self.Kv = self.K + 4.0 * self.G / 3.0
        self.S = 1.0 / self.M + self.alpha**2 / self.Kv
        self.beta = 4.0 * self.G * self.alpha**2 / (3.0 * self.K * self.Kv)
        self.A = self.alpha * self.load / self.K
        self.c = self.mobility / self.S
        self.Ku = self.K + self.alpha**2 * self.M
        self.B = self.alpha * self.M / self.Ku
        self.roots = self._find_roots(self.n_roots)
        x = 1j * self.roots
        self._den = self.beta * _dg(x) * x / 2.0  # D'(s_n) of D(s) = s (S + beta g(x(s)))
        self._rate = self.c * self.roots**2 / self.radius**2

    @classmethod
    def from_material(cls, mat, radius=1.0, load=1.0, n_roots=200):
        """Build from a :class:`continuum.BiotMaterial` (uses its 3D drained bulk modulus K3D = lam + 2G/3)."""
        return cls(K=mat.K3D, G=mat.G, alpha=mat.alpha, M=mat.M, mobility=mat.permeability / mat.viscosity,
                   radius=radius, load=load, n_roots=n_roots)

    def _F(self, xi):
        return (self.S + self.beta) * xi**2 * np.sin(xi) + 3.0 * self.beta * (xi * np.cos(xi) - np.sin(xi))

    def _find_roots(self, n):
        # F changes sign once in each interval (k pi, (k+1) pi) for k >= 1 (at xi = k pi, F = 3 beta k pi (-1)^k),
        # and F ~ (S + beta/5 ... ) xi^3 > 0 near 0 with a first root in (0, pi) only if F(pi) < 0 (always true).
        roots = []
        a = 1e-6
        fa = self._F(a)
        k = 1
        while len(roots) < n:
            b = k * np.pi
            fb = self._F(b)
            if fa * fb < 0:
                roots.append(brentq(self._F, a, b, xtol=1e-14, rtol=1e-15, maxiter=200))
            a, fa = b, fb
            k += 1
            if k > 4 * n + 10:  # pragma: no cover - would mean a wrong characteristic function
                raise RuntimeError("CryerSolution: characteristic equation roots not bracketed")
        return np.asarray(roots)

    @property
    def p0(self) -> float:
        """Initial (undrained, Skempton) pressure B q."""
        return self.B * self.load

    def pressure(self, r, t):
        """Pressure p(r, t) (Pa); r (m) and t (s) broadcast; t must be > 0."""
        r = np.asarray(r, dtype=float) / self.radius
        t = np.asarray(t, dtype=float)
        rr, tt = np.broadcast_arrays(r, t)
        out = np.zeros(rr.shape)
        xi = self.roots
        for idx in np.ndindex(rr.shape):
            ri = rr[idx]
            if ri < 1e-12:
                phi = xi / np.sin(xi)
            else:
                phi = np.sin(xi * ri) / (ri * np.sin(xi))
            terms = self.A * (1.0 - phi) / self._den * np.exp(-self._rate * tt[idx])
            out[idx] = terms.real.sum()
        return out

    def centre_pressure(self, t):
        """Centre pressure p(0, t) (Pa) for t > 0 (array).

        The series is used where its last retained term has decayed by exp(-36); earlier times (where the
        truncated series would not converge) are inverted numerically from the Laplace transform.
        """
        t = np.atleast_1d(np.asarray(t, dtype=float))
        xi = self.roots
        w = (self.A * (1.0 - xi / np.sin(xi)) / self._den).real
        out = np.exp(-np.outer(t, self._rate)) @ w
        early = self._rate[-1] * t < 36.0
        if np.any(early):
            out[early] = talbot_inverse(self.laplace_centre_pressure, t[early])
        return out

    def mean_pressure(self, t):
        """Volume-averaged pressure pbar(t) (Pa)."""
        t = np.atleast_1d(np.asarray(t, dtype=float))
        gx = -self.S / self.beta  # g(x_n) at the poles, from S + beta g = 0
        w = (self.A * gx / self._den).real
        out = np.exp(-np.outer(t, self._rate)) @ w
        early = self._rate[-1] * t < 36.0
        if np.any(early):
            out[early] = talbot_inverse(self.laplace_mean_pressure, t[early])
        return out

    def laplace_mean_pressure(self, s):
        """Laplace transform of the volume-averaged pressure pbar(t) = P(s) g(x)."""
        x = self.radius * np.sqrt(s / self.c)
        g = _g(x)
        return self.A * g / (s * (self.S + self.beta * g))

    def surface_displacement(self, t):
        """Radial surface displacement u(R, t) (m, negative = inwards)."""
        return self.radius * (-self.load + self.alpha * self.mean_pressure(t)) / (3.0 * self.K)

    def laplace_centre_pressure(self, s):
        """Laplace transform of p(0, t) (for the independent numerical inversion)."""
        x = self.radius * np.sqrt(s / self.c)
        P = self.A / (s * (self.S + self.beta * _g(x)))
        return P * (1.0 - _x_over_sinh_stable(x))

    def peak(self, t_min=None, t_max=None, n=4000):
        """(t_peak, p_peak) of the centre pressure, by a log-spaced scan refined with a golden search."""
        tc = self.radius**2 / self.c
        t_min = 1e-5 * tc if t_min is None else t_min
        t_max = 2.0 * tc if t_max is None else t_max
        ts = np.geomspace(t_min, t_max, n)
        p = self.centre_pressure(ts)
        i = int(np.argmax(p))
        lo, hi = ts[max(i - 1, 0)], ts[min(i + 1, n - 1)]
        from scipy.optimize import minimize_scalar
        res = minimize_scalar(lambda tt: -self.centre_pressure(tt)[0], bounds=(lo, hi), method="bounded",
                              options={"xatol": 1e-10 * tc})
        return float(res.x), float(-res.fun)


def talbot_inverse(F, t, n=48):
    """Fixed-Talbot numerical inverse Laplace transform of F at times t > 0 (Abate & Valko 2004)."""
    t = np.atleast_1d(np.asarray(t, dtype=float))
    out = np.empty_like(t)
    k = np.arange(1, n)
    theta = k * np.pi / n
    cot = 1.0 / np.tan(theta)
    sigma = theta + (theta * cot - 1.0) * cot
    for j, tj in enumerate(t):
        r = 2.0 * n / (5.0 * tj)
        s = r * theta * (cot + 1j)
        val = 0.5 * F(r + 0j) * np.exp(r * tj) + np.sum((np.exp(tj * s) * F(s) * (1.0 + 1j * sigma)).real)
        out[j] = (r / n * val).real
    return out


def sphere_octant(radius: float = 1.0, nrefs: int = 3):
    """Tetrahedral mesh of the octant x, y, z >= 0 of a sphere of radius ``radius`` (a :class:`TaggedMesh`).

    The corner tet (0, e1, e2, e3) is refined ``nrefs`` times (8^nrefs tets) and mapped by
    ``x -> R x |x|_1 / |x|_2``, which sends each plane x + y + z = s onto the sphere of radius R s and keeps the
    three coordinate planes in place (so the symmetry planes stay exact and the curved face is interpolated by
    flat facets whose vertices lie on the sphere).  Boundary tags: ``x0``, ``y0``, ``z0`` (symmetry planes) and
    ``outer`` (the sphere); one region ``all``.
    """
    import skfem

    from continuum.meshes import TaggedMesh

    if not float(radius) > 0:
        raise ValueError(f"sphere_octant: radius = {radius!r}; expected > 0 m")
    if not (isinstance(nrefs, (int, np.integer)) and 0 <= nrefs <= 6):
        raise ValueError(f"sphere_octant: nrefs = {nrefs!r}; expected an integer 0..6")
    m = skfem.MeshTet(np.array([[0.0, 1.0, 0.0, 0.0], [0.0, 0.0, 1.0, 0.0], [0.0, 0.0, 0.0, 1.0]]),
                      np.array([[0], [1], [2], [3]]))
    for _ in range(int(nrefs)):
        m = m.refined()
    p = m.p.copy()
    n1 = p.sum(axis=0)
    n2 = np.linalg.norm(p, axis=0)
    scale = np.divide(n1, n2, out=np.ones_like(n1), where=n2 > 0)
    p = float(radius) * p * scale
    m = skfem.MeshTet(p, m.t)
    bf = m.boundary_facets()
    fp = m.p[:, m.facets[:, bf]]  # (3, 3 nodes, nbf)
    tol = 1e-10 * float(radius)
    tags = {}
    onplane = np.zeros(bf.size, bool)
    for axis, name in enumerate(("x0", "y0", "z0")):
        sel = np.all(np.abs(fp[axis]) < tol, axis=0)
        tags[name] = bf[sel]
        onplane |= sel
    tags["outer"] = bf[~onplane]
    return TaggedMesh(m, {"all": np.arange(m.nelements)}, tags)
