"""Stability estimates and the run guard: how large a time step a Lucy-fluid run can take.

Two limits, whichever is smaller (measured against real blow-ups in ``pyspam bench stability``):

* **Phonons.** Velocity Verlet is stable for omega dt < 2. The fastest vibration of a dense state is
  the top of the phonon band of a square lattice at the density rho, with the pair potential
  phi = m D^2 w: omega_max^2 is the largest eigenvalue over the Brillouin zone of the dynamical
  matrix D_ab(k) = (1/m) sum_j (1 - cos k.r_j) [phi''(r) u_a u_b + phi'(r)/r (delta_ab - u_a u_b)].
  For Lucy's kernel omega_max ~ 2.78 D sqrt(rho/m) / h (h = 6, rho = 1: 0.463, so dt < 4.3).
* **Collisions.** Particles must not cross a large part of the kernel in one step: dt < h/(2 v_max).

A run is declared unstable when its relative total-energy error passes :data:`ENERGY_THRESHOLD`
or any value is not finite; it then stops and says so (:func:`instability_message`).
"""

from __future__ import annotations

import math
from functools import lru_cache

import numpy as np

from .kernels import Lucy


#: relative total-energy error past which a run counts as blown up (the default free expansion
#: conserves energy to ~1e-6; 1e-2 is far outside anything a usable run shows)
ENERGY_THRESHOLD = 1e-2


@lru_cache(maxsize=64)
def phonon_omega_max(h: float, rho: float = 1.0, m: float = 1.0, D: float = 1.0, nk: int = 41) -> float:
    """Top of the phonon band of the square lattice at density ``rho`` with phi = m D^2 w_Lucy."""
    a = math.sqrt(m / rho)
    R = int(h / a) + 1
    n = np.arange(-R, R + 1)
    gx, gy = np.meshgrid(n, n)
    r = np.column_stack([gx.ravel(), gy.ravel()]) * a
    d = np.hypot(r[:, 0], r[:, 1])
    keep = (d > 0) & (d < h)
    r, d = r[keep], d[keep]
    kernel = Lucy(h)
    phi1 = m * D * D * kernel.dwdr(d)                   # phi'(r)
    phi2 = m * D * D * kernel.d2wdr2(d)                 # phi''(r)
    u = r / d[:, None]
    ks = np.linspace(0.0, math.pi / a, nk)              # the square lattice's symmetry: a quarter
    kx, ky = np.meshgrid(ks, ks)
    k = np.column_stack([kx.ravel(), ky.ravel()])
    one_minus_cos = 1.0 - np.cos(k @ r.T)               # (nk^2, n_neighbours)
    radial, transverse = phi2, phi1 / d
    M = np.empty((len(k), 2, 2))
    for A in range(2):
        for B in range(2):
            coef = radial * u[:, A] * u[:, B] + transverse * ((A == B) - u[:, A] * u[:, B])
            M[:, A, B] = one_minus_cos @ coef
    return float(math.sqrt(max(np.linalg.eigvalsh(M / m).max(), 0.0)))


def stable_dt(h: float, rho_max: float, v_max: float, m: float = 1.0, D: float = 1.0) -> float:
    """The stability estimate: min(2 / omega_max(rho_max), h / (2 v_max))."""
    limits = [2.0 / phonon_omega_max(float(h), float(rho_max), m, D)]
    if v_max > 0:
        limits.append(h / (2.0 * v_max))
    return min(limits)


def suggested_dt(h: float, rho_max: float, v_max: float) -> float:
    """A comfortable time step: a tenth of the estimate, rounded down to 1, 2 or 5 times a power of 10."""
    x = 0.1 * stable_dt(h, rho_max, v_max)
    p = 10.0 ** math.floor(math.log10(x))
    return max(f * p for f in (1, 2, 5) if f * p <= x)


def instability_message(step: int, t: float, what: str, dt: float, h: float, rho_max: float,
                        v_max: float) -> str:
    return (f"the run went unstable at step {step} (t = {t:g}): {what}; dt = {dt:g} is past the "
            f"stability estimate min(2/omega_max, h/2v_max) = {stable_dt(h, rho_max, v_max):.3g} "
            f"(h = {h:g}, densest rho = {rho_max:.3g}, fastest v = {v_max:.3g}) or too close to "
            f"it; try --dt {suggested_dt(h, rho_max, v_max):g}")
