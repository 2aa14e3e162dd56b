"""Analytic solutions for verification: Terzaghi's column and Mandel's slab (Cryer: continuum.analytic_cryer).

Terzaghi (Verruijt 2013 ch. 15; Wang 2000 sec. 6.2): layer 0 <= z <= h, drained top (z = h), impermeable
rigid base, step load q (compressive) on top at t = 0+.  With Kv = lam + 2G and the loading efficiency
``eta = alpha M / (Kv + alpha^2 M)``, ``p0 = eta q`` and c = (k/mu) M Kv / (Kv + alpha^2 M):

    p(z, t) = (4 p0 / pi) sum_k (-1)^(k-1)/(2k-1) cos((2k-1) pi z / (2h)) exp(-(2k-1)^2 pi^2 c t / (4 h^2))
    u_z(z, t) = (-q z + alpha int_0^z p dz) / Kv                       (tension positive, z up)
    settlement s(t) = -u_z(h, t),   degree U(t) = (s - s_0) / (s_inf - s_0) = 1 - sum 8/((2k-1)^2 pi^2) e^...

For short times the image (erfc) form is used instead of the slowly converging series.

Mandel (Mandel 1953; Cheng & Detournay 1988; Abousleiman et al. 1996 eqs. 3-5; Cheng 2016 sec. 7.8): slab
|x| <= a between rigid frictionless impermeable plates, drained sides, plates pushed together by a force 2F
per unit thickness (F on each half-width a).  With B, nu, nu_u of the 3D material (plane strain) and alpha_n
the positive roots of tan(alpha) = (1 - nu)/(nu_u - nu) alpha:

    p(x, t) = 2 F B (1 + nu_u) / (3a) sum sin a_n / (a_n - sin a_n cos a_n) (cos(a_n x/a) - cos a_n) e^(-a_n^2 ct/a^2)
    u_x = [F nu/(2Ga) - F nu_u/(Ga) sum sin a_n cos a_n/(a_n - sin a_n cos a_n) e^..] x
          + F/G sum cos a_n/(a_n - sin a_n cos a_n) sin(a_n x/a) e^..
    u_y = [-F(1 - nu)/(2Ga) + F(1 - nu_u)/(Ga) sum sin a_n cos a_n/(a_n - sin a_n cos a_n) e^..] y
"""
from __future__ import annotations

import numpy as np
from scipy.optimize import brentq, minimize_scalar
from scipy.special import erfc

__all__ = ["terzaghi_p0", "terzaghi_pressure", "terzaghi_displacement", "terzaghi_settlement", "terzaghi_degree",
           "mandel_roots", "mandel_pressure", "mandel_displacement", "mandel_peak", "mandel_p0"]


# ---------------------------------------------------------------------------------------------- Terzaghi
def terzaghi_p0(mat, q):
    """Undrained (t = 0+) pressure under a compressive load q [Pa]: alpha M q / (lam + 2G + alpha^2 M)."""
    return mat.loading_efficiency * q


def _tv(mat, t, h):
    return mat.c * np.asarray(t, float) / h ** 2


def terzaghi_pressure(z, t, mat, q, h, n_terms=400):
    """Pore pressure p(z, t) [Pa], z [m] from the impermeable base, t [s] (scalar)."""
    z = np.asarray(z, float)
    p0 = terzaghi_p0(mat, q)
    tv = float(_tv(mat, t, h))
    if tv <= 0:
        return np.where(z < h, p0, 0.0) + 0.0 * z
    if tv < 0.05:  # images: p/p0 = 1 - sum_n (-1)^n [erfc(((2n+1)h - z)/(2 sqrt(ct))) + erfc(((2n+1)h + z)/..)]
        s = 2.0 * np.sqrt(tv) * h
        acc = np.zeros_like(z)
        for n in range(8):
            acc += (-1) ** n * (erfc(((2 * n + 1) * h - z) / s) + erfc(((2 * n + 1) * h + z) / s))
        return p0 * (1.0 - acc)
    k = np.arange(1, n_terms + 1)[:, None]
    m = 2 * k - 1
    terms = (-1.0) ** (k - 1) / m * np.cos(m * np.pi * z.ravel()[None, :] / (2 * h)) \
        * np.exp(-(m ** 2) * np.pi ** 2 * tv / 4.0)
    return (4.0 * p0 / np.pi * terms.sum(axis=0)).reshape(z.shape)


def terzaghi_degree(t, mat, h, n_terms=400):
    """Degree of consolidation U(t) in [0, 1] (50 % at Tv = 0.197, 90 % at Tv = 0.848)."""
    tv = np.atleast_1d(_tv(mat, t, h))
    m = (2 * np.arange(1, n_terms + 1) - 1)[:, None]
    U = 1.0 - np.sum(8.0 / (m ** 2 * np.pi ** 2) * np.exp(-(m ** 2) * np.pi ** 2 * tv[None, :] / 4.0), axis=0)
    small = tv < 1e-3
    U[small] = 2.0 * np.sqrt(tv[small] / np.pi)
    return U if np.ndim(t) else float(U[0])


def terzaghi_settlement(t, mat, q, h):
    """Settlement of the top, positive downward [m]: s0 + (s_inf - s0) U(t), s0 = q h/(Kv + alpha^2 M),
    s_inf = q h / Kv."""
    Kv = mat.constrained_modulus
    s0 = q * h / (Kv + mat.alpha ** 2 * mat.M)
    sinf = q * h / Kv
    return s0 + (sinf - s0) * terzaghi_degree(t, mat, h)


def terzaghi_displacement(z, t, mat, q, h, n_terms=400):
    """Vertical displacement u_z(z, t) [m] (z up, tension positive, so negative under load)."""
    z = np.asarray(z, float)
    p0 = terzaghi_p0(mat, q)
    tv = float(_tv(mat, t, h))
    k = np.arange(1, n_terms + 1)[:, None]
    m = 2 * k - 1
    ip = (4.0 * p0 / np.pi * ((-1.0) ** (k - 1) / m * (2 * h / (m * np.pi))
                              * np.sin(m * np.pi * z.ravel()[None, :] / (2 * h))
                              * np.exp(-(m ** 2) * np.pi ** 2 * tv / 4.0)).sum(axis=0)).reshape(z.shape)
    return (-q * z + mat.alpha * ip) / mat.constrained_modulus


# ---------------------------------------------------------------------------------------------- Mandel
def mandel_roots(mat, n=200):
    """First n positive roots of tan(a) = (1 - nu)/(nu_u - nu) a."""
    k = (1.0 - mat.nu) / (mat.nu_u - mat.nu)
    f = lambda a: np.sin(a) - k * a * np.cos(a)  # noqa: E731
    roots = np.empty(n)
    for i in range(n):
        lo = i * np.pi + 1e-12
        hi = i * np.pi + np.pi / 2.0 - 1e-12
        roots[i] = brentq(f, lo, hi, xtol=1e-15, rtol=1e-15, maxiter=200)
    return roots


def mandel_p0(mat, F, a):
    """Undrained pressure F B (1 + nu_u) / (3a) [Pa]."""
    return F * mat.B * (1.0 + mat.nu_u) / (3.0 * a)


def mandel_pressure(x, t, mat, F, a, n_terms=200, roots=None):
    """Pore pressure p(x, t) [Pa] for |x| <= a; F [N/m] is the force on each half-width (total 2F)."""
    an = mandel_roots(mat, n_terms) if roots is None else roots
    x = np.asarray(x, float)
    tt = float(t)
    coef = np.sin(an) / (an - np.sin(an) * np.cos(an))
    e = np.exp(-an ** 2 * mat.c * tt / a ** 2)
    s = (coef[:, None] * (np.cos(an[:, None] * x.ravel()[None, :] / a) - np.cos(an)[:, None]) * e[:, None]).sum(0)
    return (2.0 * F * mat.B * (1.0 + mat.nu_u) / (3.0 * a) * s).reshape(x.shape)


def mandel_displacement(x, y, t, mat, F, a, n_terms=200, roots=None):
    """(u_x(x, t), u_y(y, t)) [m]; compression makes u_y negative for y > 0."""
    an = mandel_roots(mat, n_terms) if roots is None else roots
    x, y = np.asarray(x, float), np.asarray(y, float)
    G, nu, nuu = mat.G, mat.nu, mat.nu_u
    e = np.exp(-an ** 2 * mat.c * float(t) / a ** 2)
    d = an - np.sin(an) * np.cos(an)
    s1 = np.sum(np.sin(an) * np.cos(an) / d * e)
    ux = (F * nu / (2 * G * a) - F * nuu / (G * a) * s1) * x \
        + F / G * (np.cos(an)[:, None] / d[:, None] * np.sin(an[:, None] * x.ravel()[None, :] / a)
                   * e[:, None]).sum(0).reshape(x.shape)
    uy = (-F * (1 - nu) / (2 * G * a) + F * (1 - nuu) / (G * a) * s1) * y
    return ux, uy


def mandel_peak(mat, F, a, x=0.0):
    """(t_peak [s], p_peak [Pa]) of the Mandel-Cryer rise of p(x, t) (default: the centre)."""
    an = mandel_roots(mat, 200)
    tc = a ** 2 / mat.c
    ts = np.geomspace(1e-6, 1.0, 400) * tc
    ps = np.array([float(mandel_pressure(x, t, mat, F, a, roots=an)) for t in ts])
    i = int(np.argmax(ps))
    lo, hi = ts[max(i - 1, 0)], ts[min(i + 1, len(ts) - 1)]
    r = minimize_scalar(lambda t: -float(mandel_pressure(x, t, mat, F, a, roots=an)), bounds=(lo, hi),
                        method="bounded", options=dict(xatol=1e-10 * tc))
    return float(r.x), float(-r.fun)


try:  # Cryer's sphere lives in its own module (written separately); expose it here when present
    from continuum import analytic_cryer as cryer  # noqa: F401
except Exception:  # pragma: no cover
    cryer = None
