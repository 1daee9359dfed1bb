"""SPAM sums of the numpy engine (Hoover and Posch, Sec. II): densities by summation, the SPAM
accelerations with P/rho^2 from an equation of state, the total SPAM energy, and
:class:`SpamForce`, the acceleration function with a cached Verlet list.

.. math::

    \\rho_i = m \\sum_j w(r_{ij}), \\qquad
    m \\dot v_i = -m^2 \\sum_j \\Bigl[\\Bigl(\\frac{P}{\\rho^2}\\Bigr)_i
    + \\Bigl(\\frac{P}{\\rho^2}\\Bigr)_j\\Bigr] \\nabla_i w_{ij}

(self term included in rho; pairs from :mod:`pyspam.neighbours`).
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from .errors import ParameterError
from .kernels import Lucy, check_positive
from .neighbours import (NeighbourList, as_box, as_pairs, as_positions, build_neighbour_list,
                         check_box_vs_cutoff, check_sheared_box, check_skin, is_tilted,
                         needs_rebuild,
                         neighbour_pairs, pair_components, positions_in, sheared_pairs,
                         columns)
from .space import Box

# --------------------------------------------------------------------------------------------------
# densities and forces


def _kernel_terms(kernel, r, want_w: bool = True):
    """``(w(r), f_over_r(r))`` for an array of distances; a fused evaluation for :class:`Lucy`."""
    if type(kernel) is Lucy:
        h = kernel.h
        q = r / h  # r / h (not r * (1/h)): r >= h gives q >= 1 exactly, hence exact zeros
        np.minimum(q, 1.0, out=q)
        omq = np.subtract(1.0, q)
        omq2 = omq * omq
        fr = omq2 * kernel.fr0
        if not want_w:
            return None, fr
        w = q  # reuse q's buffer: w0 (1 + 3q)(1 - q)^3
        w *= 3.0
        w += 1.0
        w *= omq2
        w *= omq
        w *= kernel.w0
        return w, fr
    fr = np.asarray(kernel.f_over_r(r), dtype=np.float64)
    w = np.asarray(kernel.w(r), dtype=np.float64) if want_w else None
    return w, fr


def _setup(x, box, kernel, m, pairs):
    """Checked inputs; ``box`` is the sides (2,) or a :class:`pyspam.space.Box` (a sheared
    Lees-Edwards box included: the same sums, its own pairs and images)."""
    m = check_positive("m", m)
    radius = check_positive("kernel.radius", kernel.radius)
    if is_tilted(box):
        x = as_positions(x, dim=2)
        if box.dim != 2:
            raise ParameterError("box", "a 2D box", box.lengths)
        check_sheared_box(box.sides, radius)
        if pairs is None:
            pairs = sheared_pairs(x, box.sides, box.tilt, radius)
    else:
        x, box = positions_in(x, box.sides if isinstance(box, Box) else box)
        check_box_vs_cutoff(box, radius)
        if pairs is None:
            pairs = neighbour_pairs(x, box, radius, 0.0)
    if getattr(kernel, "dim", x.shape[1]) != x.shape[1]:
        raise ParameterError("kernel", f"a {x.shape[1]}D kernel for {x.shape[1]}D positions",
                             f"{kernel.dim}D")
    n = x.shape[0]
    i, j = as_pairs(pairs, n)
    return x, box, m, n, i, j


def density(x, box, kernel, m=1.0, pairs=None) -> np.ndarray:
    """Smooth-particle densities ``rho_i = m sum_j w(r_ij)``, self term ``m w(0)`` included.

    Parameters
    ----------
    x : array_like, shape (N, d)
        Positions, lattice spacings.
    box : array_like, shape (d,)
        Periodic box side lengths, lattice spacings; each > ``2 * kernel.radius`` (d = 1, 2, 3,
        the kernel's dimension; or, in 2D, a tilted :class:`pyspam.space.Box`).
    kernel : Lucy
        Weight function (``w``, ``f_over_r``, ``w0``, ``radius``).
    m : float, optional
        Particle mass.
    pairs : tuple of (ndarray, ndarray) or NeighbourList, optional
        Pair list containing every pair closer than ``kernel.radius`` exactly once (extra, more
        distant pairs are harmless). Default: built with :func:`neighbour_pairs`.

    Returns
    -------
    ndarray, shape (N,)
        Mass density, mass per area (paper Sec. II).
    """
    x, box, m, n, i, j = _setup(x, box, kernel, m, pairs)
    _, r2 = pair_components(columns(x), box, i, j)
    w, _ = _kernel_terms(kernel, np.sqrt(r2))
    rho = np.bincount(i, weights=w, minlength=n).astype(np.float64, copy=False)  # int if no pairs
    rho += np.bincount(j, weights=w, minlength=n)
    rho += float(kernel.w0)
    rho *= m
    return rho


def spam_accelerations(x, box, kernel, eos, m=1.0, pairs=None):
    """SPAM accelerations and densities (Hoover & Posch, Sec. II, smooth-particle equation of motion).

    .. math::

        \\dot v_i = -m \\sum_j \\bigl[(P/\\rho^2)_i + (P/\\rho^2)_j\\bigr] \\nabla_i w_{ij}
                  = m \\sum_j \\bigl[(P/\\rho^2)_i + (P/\\rho^2)_j\\bigr] F(r_{ij})\\, r_{ij},

    where :math:`F(r) = -w'(r)/r` (``kernel.f_over_r``), :math:`r_{ij} = r_i - r_j` (minimum image),
    :math:`\\rho_i = m \\sum_j w_{ij}` including the self term, and :math:`P/\\rho^2` comes from
    ``eos.p_over_rho2``. Coincident particles (:math:`r_{ij} = 0`) exert zero force on each other.

    Parameters
    ----------
    x : array_like, shape (N, d)
        Positions, lattice spacings.
    box : array_like, shape (d,)
        Periodic box side lengths, lattice spacings; each > ``2 * kernel.radius`` (d = 1, 2, 3,
        the kernel's dimension; or, in 2D, a tilted :class:`pyspam.space.Box`).
    kernel : Lucy
        Weight function.
    eos : pyspam.eos.EquationOfState
        Supplies ``p_over_rho2(rho)``.
    m : float, optional
        Particle mass.
    pairs : tuple of (ndarray, ndarray) or NeighbourList, optional
        As in :func:`density`.

    Returns
    -------
    a : ndarray, shape (N, d)
        Accelerations, lattice spacings per time unit squared.
    rho : ndarray, shape (N,)
        Densities used, mass per area.
    """
    a, rho, _ = _spam_sums(x, box, kernel, eos, m, pairs, False)
    return a, rho


def spam_forces_virial(x, box, kernel, eos, m=1.0, pairs=None):
    """SPAM forces, densities and the pair virial (the sums of :func:`spam_accelerations`).

    Parameters
    ----------
    x, box, kernel, eos, m, pairs
        As in :func:`spam_accelerations`; ``box`` may be a tilted :class:`pyspam.space.Box`
        (Lees-Edwards images, the shear scene).

    Returns
    -------
    f : ndarray, shape (N, 2)
        Forces ``m a_i``.
    rho : ndarray, shape (N,)
        Densities.
    virial : ndarray, shape (3,)
        ``sum_{i<j} r_ij F_ij`` components xx, xy, yy (energy units): the potential part of
        ``P V``.
    """
    a, rho, (d0, d1, f0, f1) = _spam_sums(x, box, kernel, eos, m, pairs, True)
    m = float(m)
    virial = m * np.array([np.dot(d0, f0), np.dot(d0, f1), np.dot(d1, f1)])
    return m * a, rho, virial


def _spam_sums(x, box, kernel, eos, m, pairs, keep_pairs: bool):
    """Accelerations and densities; with ``keep_pairs`` also the pair separations and the pair
    accelerations ``(d0, d1, a0_ij, a1_ij)`` (for the virial). The operations of the accelerations
    are the same either way (the same bits)."""
    x, box, m, n, i, j = _setup(x, box, kernel, m, pairs)
    comps, r2 = pair_components(columns(x), box, i, j)
    w, fr = _kernel_terms(kernel, np.sqrt(r2, out=r2))
    rho = np.bincount(i, weights=w, minlength=n).astype(np.float64, copy=False)  # int if no pairs
    rho += np.bincount(j, weights=w, minlength=n)
    rho += float(kernel.w0)
    rho *= m
    A = np.asarray(eos.p_over_rho2(rho), dtype=np.float64)
    if A.shape != (n,):
        raise ParameterError("eos", "an equation of state whose p_over_rho2 keeps the shape of rho", A.shape)
    a0 = A[0] if n else 0.0
    if n and np.all(A == a0):
        # (P/rho^2)_i + (P/rho^2)_j is the same for every pair (e.g. the isomorphic gas): a scalar
        # gives bit-for-bit the same products as the per-pair array, without the two gathers.
        fr *= m * (a0 + a0)
    else:
        coef = np.take(A, i)
        coef += np.take(A, j)
        coef *= m
        fr *= coef
    a = np.empty((n, len(comps)))
    kept = tuple(dc.copy() for dc in comps) if keep_pairs else None
    for k, dc in enumerate(comps):
        dc *= fr
        a[:, k] = np.bincount(i, weights=dc, minlength=n)
        a[:, k] -= np.bincount(j, weights=dc, minlength=n)
    return a, rho, (kept + tuple(comps) if keep_pairs else None)


class SpamForce:
    """Acceleration function ``x -> a`` for the integrators, with a cached Verlet neighbour list.

    The list (cutoff ``kernel.radius``, the given ``skin``) is rebuilt only when some particle has
    moved more than ``skin / 2`` since the last build. Because the pairs of a fresh list are a
    sub-sequence of the cached list (both sorted by ``(i, j)``) and the extra pairs contribute exact
    zeros, the accelerations equal those of a fresh build bit for bit.

    Parameters
    ----------
    box : array_like, shape (2,), or Box
        Periodic box side lengths, lattice spacings; each > ``2 * kernel.radius``; or a
        :class:`pyspam.space.Box` with a fixed tilt (the hexagonal cell), each side wider than
        twice ``kernel.radius + skin`` stretched by the tilt (:func:`check_sheared_box`).
    kernel : Lucy
        Weight function.
    eos : pyspam.eos.EquationOfState
        Equation of state.
    m : float, optional
        Particle mass.
    skin : float, optional
        Verlet skin, lattice spacings (>= 0; 0 rebuilds whenever anything moved).

    Attributes
    ----------
    n_builds : int
        Neighbour-list builds so far.
    n_calls : int
        Force evaluations so far.
    rho : ndarray, shape (N,) or None
        Densities of the last evaluation.
    """

    def __init__(self, box, kernel, eos, m=1.0, skin=1.0):
        self.kernel = kernel
        self.eos = eos
        self.m = check_positive("m", m)
        self.skin = check_skin(skin)
        self.cutoff = check_positive("kernel.radius", kernel.radius)
        if is_tilted(box):  # the hexagonal cell: sheared images, a tilt fixed in time
            check_sheared_box(box.sides, self.cutoff + self.skin)
            self.box = box
        else:
            self.box = as_box(box.sides if isinstance(box, Box) else box)
            if getattr(kernel, "dim", self.box.size) != self.box.size:
                raise ParameterError("kernel", f"a {self.box.size}D kernel for a "
                                     f"{self.box.size}D box", f"{kernel.dim}D")
            check_box_vs_cutoff(self.box, self.cutoff)
        self.nbrs: NeighbourList | None = None
        self.n_builds = 0
        self.n_calls = 0
        self.rho = None

    def neighbours(self, x) -> NeighbourList:
        """The cached list, rebuilt first if it is not valid at ``x`` (shape (N, d))."""
        if self.nbrs is None or needs_rebuild(self.nbrs, x):
            self.nbrs = build_neighbour_list(x, self.box, self.cutoff, self.skin)
            self.n_builds += 1
        return self.nbrs

    def __call__(self, x) -> np.ndarray:
        """Accelerations, shape (N, d), at positions ``x`` (shape (N, d))."""
        a, self.rho = spam_accelerations(x, self.box, self.kernel, self.eos, self.m, self.neighbours(x))
        self.n_calls += 1
        return a

    def density(self, x) -> np.ndarray:
        """Densities, shape (N,), at positions ``x`` (shape (N, d)), using the cached list."""
        return density(x, self.box, self.kernel, self.m, self.neighbours(x))

    def energy(self, x, v) -> "Energies":
        """:func:`spam_energy` at ``(x, v)`` using the cached list."""
        return spam_energy(x, v, self.box, self.kernel, self.eos, self.m, pairs=self.neighbours(x))


# --------------------------------------------------------------------------------------------------
# energies and driver


class Energies(NamedTuple):
    """Internal and kinetic energy of the system (a 2-tuple)."""

    internal: float
    kinetic: float

    @property
    def total(self) -> float:
        """``internal + kinetic``, conserved by the SPAM equations (paper Sec. II)."""
        return self.internal + self.kinetic


def spam_energy(x, v, box, kernel, eos, m=1.0, pairs=None) -> Energies:
    """Internal energy ``sum_i m e(rho_i)`` and kinetic energy ``sum_i m v_i^2 / 2``.

    For the isomorphic gas ``e_i = D^2 rho_i / (2m)`` with the self term included in ``rho_i``, so
    the internal energy is the pair-potential energy ``m D^2 sum_{i<j} w_ij`` plus the constant
    ``N m D^2 w(0) / 2`` (paper Sec. II).

    Parameters
    ----------
    x, v : array_like, shape (N, d)
        Positions (lattice spacings) and velocities (lattice spacings per time unit).
    box : array_like, shape (d,)
        Periodic box side lengths, lattice spacings.
    kernel : Lucy
        Weight function.
    eos : pyspam.eos.EquationOfState
        Supplies ``energy_per_mass(rho)``.
    m : float, optional
        Particle mass.
    pairs : tuple of (ndarray, ndarray) or NeighbourList, optional
        As in :func:`density`.

    Returns
    -------
    Energies
        ``(internal, kinetic)``, reduced energy units (``m = D = 1``: energy per particle ``D^2 rho_0``).
    """
    v = as_positions(v, "v")
    rho = density(x, box, kernel, m, pairs)
    if v.shape != np.shape(x):
        raise ParameterError("v", f"an array of shape {np.shape(x)}", v.shape)
    m = float(m)
    internal = m * float(np.sum(eos.energy_per_mass(rho)))
    kinetic = 0.5 * m * float(np.sum(v * v))
    return Energies(internal, kinetic)
