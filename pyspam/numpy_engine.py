"""Pure-numpy reference engine: smooth-particle (SPAM) dynamics of a barotropic gas in a periodic 2D box.

The engine integrates the SPAM equation of motion of Hoover & Posch, Sec. II,

.. math::

    m \\dot v_i = -m^2 \\sum_j \\Bigl[\\Bigl(\\frac{P}{\\rho^2}\\Bigr)_i + \\Bigl(\\frac{P}{\\rho^2}\\Bigr)_j\\Bigr]
    \\nabla_i w_{ij}, \\qquad \\rho_i = m \\sum_j w(r_{ij}) \\ \\text{(self term included)},

with :math:`P(\\rho)` from an equation-of-state object (:mod:`pyspam.eos`). For the isomorphic gas
:math:`P = (D^2/2m)\\rho^2` this equals molecular dynamics with the pair potential
:math:`\\phi = m D^2 w`; the engine nevertheless evaluates the SPAM form (densities first, then
:math:`P/\\rho^2`), so that equality is something the project can test, not something assumed.

Design (in the style of jax-md): small pure functions over arrays, a frozen :class:`State`, and
integrators ``step(state, dt, accel_fn) -> State`` that know nothing about kernels or neighbour
lists. The only mutable object is :class:`SpamForce`, the acceleration function used by :func:`run`,
which caches a Verlet neighbour list and rebuilds it only when some particle has moved more than
half the skin since the last build.

Conventions
-----------
* Reduced units, ``m = D = 1`` by default, lengths in initial lattice spacings, 2D.
* ``x`` and ``v`` have shape (N, 2), float64. ``box`` has shape (2,): the side lengths of a periodic
  box whose lower corner is at the origin. Positions need not lie inside the box: every pair
  separation is reduced by the minimum-image convention, and the integrators never wrap positions
  (so trajectories stay continuous and exactly time-reversible). :func:`run` writes positions wrapped
  into ``[0, box)`` to the dump.
* ``r_ij = r_i - r_j``; ``grad_i w_ij = w'(r) r_ij / r = -f_over_r(r) r_ij``, which is finite (zero)
  for coincident particles.
* Pair lists ``(i, j)`` hold every unordered pair once with ``i < j``, sorted by ``(i, j)``.

Minimum image and small boxes
-----------------------------
The interaction is evaluated with the minimum-image convention, which is exact only if no particle
can see two images of another, i.e. every box side is larger than ``2 * cutoff`` (twice the kernel
radius). Smaller boxes are refused with :class:`~pyspam.errors.ParameterError` naming ``box``.
A Verlet list with skin is built as "all pairs whose minimum-image distance is below
``cutoff + skin``"; this stays exact even when a side lies between ``2 * cutoff`` and
``2 * (cutoff + skin)``: a pair that comes within ``cutoff`` (through its unique near image) before
the next rebuild was within ``cutoff + skin`` of that image at the build, hence its minimum-image
distance then was below ``cutoff + skin`` and it is in the list. Only the pair's identity is stored,
the image is re-chosen at each evaluation.
"""

from __future__ import annotations

import math
import numbers
import time
from dataclasses import dataclass, field
from typing import Callable, NamedTuple

import numpy as np

from .dump import write_frame
from .errors import ParameterError
from .space import Box
from .kernels import Lucy, check_positive

__all__ = [
    "wrap_positions",
    "minimum_image",
    "neighbour_pairs",
    "pair_vectors",
    "density",
    "spam_accelerations",
    "NeighbourList",
    "build_neighbour_list",
    "needs_rebuild",
    "update_neighbour_list",
    "SpamForce",
    "State",
    "init_state",
    "verlet_step",
    "rk4_step",
    "INTEGRATORS",
    "Energies",
    "spam_energy",
    "RunRecord",
    "run",
    "sample_trajectory",
]

# --------------------------------------------------------------------------------------------------
# validation helpers


def _as_positions(x, name: str = "x") -> np.ndarray:
    arr = np.asarray(x, dtype=np.float64)
    if arr.ndim != 2 or arr.shape[1] != 2:
        raise ParameterError(name, "an array of shape (N, 2)", getattr(x, "shape", x))
    if not np.all(np.isfinite(arr)):
        raise ParameterError(name, "finite", "an array with non-finite entries")
    return arr


def _as_box(box) -> np.ndarray:
    arr = np.asarray(box, dtype=np.float64)
    if arr.shape != (2,) or not np.all(np.isfinite(arr)) or np.any(arr <= 0.0):
        raise ParameterError("box", "two finite side lengths > 0", box)
    return arr


def _check_box_vs_cutoff(box: np.ndarray, cutoff: float) -> None:
    if np.any(box <= 2.0 * cutoff):
        raise ParameterError(
            "box",
            f"larger than 2*cutoff = {2.0 * cutoff!r} in both directions "
            "(the minimum-image convention needs it)",
            tuple(float(b) for b in box),
        )


def _as_pairs(pairs, n: int):
    if isinstance(pairs, NeighbourList):
        return pairs.i, pairs.j
    try:
        i, j = pairs
    except (TypeError, ValueError):
        raise ParameterError("pairs", "a tuple (i, j) of integer arrays or a NeighbourList", pairs) from None
    i = np.asarray(i)
    j = np.asarray(j)
    if i.shape != j.shape or i.ndim != 1 or not np.issubdtype(i.dtype, np.integer) or not np.issubdtype(
        j.dtype, np.integer
    ):
        raise ParameterError("pairs", "two 1D integer arrays of equal length", (i.shape, j.shape))
    if i.size and (min(i.min(), j.min()) < 0 or max(i.max(), j.max()) >= n):
        raise ParameterError("pairs", f"particle indices in [0, {n})", (int(i.min()), int(i.max())))
    return i, j


def _check_skin(value) -> float:
    try:
        skin = float(value)
    except (TypeError, ValueError):
        raise ParameterError("skin", "a finite number >= 0", value) from None
    if not math.isfinite(skin) or skin < 0.0:
        raise ParameterError("skin", "a finite number >= 0", value)
    return skin


def _check_int(name: str, value, minimum: int) -> int:
    if isinstance(value, bool) or not isinstance(value, numbers.Integral) or int(value) < minimum:
        raise ParameterError(name, f"an integer >= {minimum}", value)
    return int(value)


# --------------------------------------------------------------------------------------------------
# geometry


def wrap_positions(x, box) -> np.ndarray:
    """Positions wrapped into the periodic box, every component in ``[0, box)``
    (:meth:`pyspam.space.Box.wrap`).

    Parameters
    ----------
    x : array_like, shape (N, 2)
        Positions, lattice spacings.
    box : array_like, shape (2,)
        Box side lengths, lattice spacings.

    Returns
    -------
    ndarray, shape (N, 2)
        Wrapped copy.
    """
    return Box(box).wrap(x)


def minimum_image(dx, box) -> np.ndarray:
    """Minimum-image reduction of separation vectors (:meth:`pyspam.space.Box.minimum_image`).

    Parameters
    ----------
    dx : array_like, shape (M, 2)
        Separations, lattice spacings.
    box : array_like, shape (2,)
        Box side lengths, lattice spacings.

    Returns
    -------
    ndarray, shape (M, 2)
        ``dx - box * floor(dx / box + 1/2)``, each component in ``[-box/2, box/2]`` (up to rounding).
    """
    return Box(box).minimum_image(dx)


def _pair_components(x0, x1, box, i, j):
    """Minimum-image separation components ``(dx0, dx1)`` (each shape (M,)) and squared distance."""
    dx0 = np.take(x0, i)
    dx0 -= np.take(x0, j)
    dx1 = np.take(x1, i)
    dx1 -= np.take(x1, j)
    tmp = Box(box).minimum_image_components((dx0, dx1))
    r2 = np.multiply(dx0, dx0, out=tmp)
    r2 += dx1 * dx1
    return dx0, dx1, r2


def pair_vectors(x, box, i, j):
    """Minimum-image pair separations ``r_i - r_j`` and distances.

    Parameters
    ----------
    x : array_like, shape (N, 2)
        Positions, lattice spacings (need not be wrapped).
    box : array_like, shape (2,)
        Periodic box side lengths, lattice spacings.
    i, j : array_like of int, shape (M,)
        Pair indices.

    Returns
    -------
    dx : ndarray, shape (M, 2)
        Minimum-image ``x[i] - x[j]``, lattice spacings.
    r : ndarray, shape (M,)
        ``|dx|``, lattice spacings.
    """
    x = _as_positions(x)
    box = _as_box(box)
    i = np.asarray(i, dtype=np.intp)
    j = np.asarray(j, dtype=np.intp)
    dx0, dx1, r2 = _pair_components(np.ascontiguousarray(x[:, 0]), np.ascontiguousarray(x[:, 1]), box, i, j)
    return np.stack((dx0, dx1), axis=1), np.sqrt(r2)


def _cells_per_side(length: float, rc: float, cap: int) -> int:
    # Cells at least rc wide (with a relative margin so that rounding in the cell index can never
    # put two particles closer than rc into cells two apart); at most ``cap`` per side.
    n = int(math.floor(length / (rc * (1.0 + 1e-9))))
    return max(1, min(n, cap))


def _half_shell_offsets(ncell):
    """Cell offsets covering every pair of neighbouring cells once.

    Returns a list of ``(ox, oy, same)``: offsets reduced modulo the cell counts, one of each
    ``{s, -s}``; ``same`` is True for self-inverse offsets (``s == -s`` modulo ``ncell``, e.g. the
    home cell), for which both orders of a pair are generated and only ``a < b`` is kept.
    """
    nx, ny = int(ncell[0]), int(ncell[1])
    ux = sorted({o % nx for o in (-1, 0, 1)})
    uy = sorted({o % ny for o in (-1, 0, 1)})
    chosen = []
    seen = set()
    for ox in ux:
        for oy in uy:
            s = (ox, oy)
            neg = ((-ox) % nx, (-oy) % ny)
            if s in seen or neg in seen:
                continue
            seen.add(s)
            chosen.append((ox, oy, s == neg))
    return chosen


def neighbour_pairs(x, box, cutoff, skin=0.0):
    """All unordered pairs closer than ``cutoff + skin`` (minimum image), by a periodic cell list.

    Parameters
    ----------
    x : array_like, shape (N, 2)
        Positions, lattice spacings (need not be wrapped; they are wrapped internally for binning).
    box : array_like, shape (2,)
        Periodic box side lengths (lower corner at the origin), lattice spacings. Each side must
        exceed ``2 * cutoff`` (see the module notes); sides between ``2 * cutoff`` and
        ``2 * (cutoff + skin)`` are handled exactly.
    cutoff : float
        Interaction range (kernel radius), lattice spacings, > 0.
    skin : float, optional
        Verlet skin added to ``cutoff``, lattice spacings, >= 0.

    Returns
    -------
    i, j : ndarray of intp, shape (M,)
        Each pair with minimum-image distance ``< cutoff + skin`` once, ``i < j``, sorted by
        ``(i, j)``. Distances are computed from ``x`` exactly as :func:`pair_vectors` does, so
        membership agrees with the distances the force routines see.

    Raises
    ------
    ParameterError
        Bad shapes, non-positive ``cutoff``, negative ``skin``, or a box side ``<= 2 * cutoff``.

    Notes
    -----
    Particles are binned into cells at least ``cutoff + skin`` wide and sorted by cell; for each of
    the (at most 5) half-shell cell offsets all candidate pairs are generated at once with array
    operations. When a side holds fewer than 3 cells, offsets that coincide modulo the number of
    cells are used once, so no pair is counted twice.
    """
    x = _as_positions(x)
    box = _as_box(box)
    cutoff = check_positive("cutoff", cutoff)
    skin = _check_skin(skin)
    _check_box_vs_cutoff(box, cutoff)
    n = x.shape[0]
    empty = np.zeros(0, dtype=np.intp)
    if n < 2:
        return empty, empty.copy()
    rc = cutoff + skin
    rc2 = rc * rc
    cap = max(1, int(math.isqrt(4 * n)) + 1)
    ncell = (_cells_per_side(box[0], rc, cap), _cells_per_side(box[1], rc, cap))
    nx, ny = ncell
    xw = wrap_positions(x, box)
    cx = np.minimum((xw[:, 0] * (nx / box[0])).astype(np.intp), nx - 1)
    cy = np.minimum((xw[:, 1] * (ny / box[1])).astype(np.intp), ny - 1)
    cid = cx * ny + cy
    order = np.argsort(cid, kind="stable").astype(np.intp)
    counts = np.bincount(cid, minlength=nx * ny)
    starts = np.zeros(nx * ny, dtype=np.intp)
    np.cumsum(counts[:-1], out=starts[1:])
    # iterate over particles in cell order (better locality of the candidate blocks)
    a_all = order
    cx_s, cy_s = cx[order], cy[order]
    x0 = np.ascontiguousarray(x[:, 0])
    x1 = np.ascontiguousarray(x[:, 1])
    out_i, out_j = [], []
    for ox, oy, same in _half_shell_offsets(ncell):
        ncid = ((cx_s + ox) % nx) * ny + (cy_s + oy) % ny
        cnt = counts[ncid]
        total = int(cnt.sum())
        if total == 0:
            continue
        a = np.repeat(a_all, cnt)
        # ragged arange: for each particle, the indices starts[ncid] .. starts[ncid] + cnt - 1
        ends = np.cumsum(cnt)
        shift = np.repeat(starts[ncid] - (ends - cnt), cnt)
        b = order[np.arange(total, dtype=np.intp) + shift]
        if same:
            keep = a < b
            a, b = a[keep], b[keep]
        _, _, r2 = _pair_components(x0, x1, box, a, b)
        keep = r2 < rc2
        a, b = a[keep], b[keep]
        out_i.append(np.minimum(a, b))
        out_j.append(np.maximum(a, b))
    if not out_i:
        return empty, empty.copy()
    i = np.concatenate(out_i)
    j = np.concatenate(out_j)
    key = i.astype(np.int64) * n + j
    srt = np.argsort(key, kind="stable")
    return i[srt], j[srt]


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
    x = _as_positions(x)
    box = _as_box(box)
    m = check_positive("m", m)
    radius = check_positive("kernel.radius", kernel.radius)
    _check_box_vs_cutoff(box, radius)
    n = x.shape[0]
    if pairs is None:
        i, j = neighbour_pairs(x, box, radius, 0.0)
    else:
        i, j = _as_pairs(pairs, n)
    return x, box, m, n, i, j


def density(x, box, kernel, m=1.0, pairs=None) -> np.ndarray:
    """Smooth-particle densities ``rho_i = m sum_j w(r_ij)``, self term ``m w(0)`` included.

    Parameters
    ----------
    x : array_like, shape (N, 2)
        Positions, lattice spacings.
    box : array_like, shape (2,)
        Periodic box side lengths, lattice spacings; each > ``2 * kernel.radius``.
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
    dx0, dx1, r2 = _pair_components(np.ascontiguousarray(x[:, 0]), np.ascontiguousarray(x[:, 1]), box, i, j)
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
    x : array_like, shape (N, 2)
        Positions, lattice spacings.
    box : array_like, shape (2,)
        Periodic box side lengths, lattice spacings; each > ``2 * kernel.radius``.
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
    a : ndarray, shape (N, 2)
        Accelerations, lattice spacings per time unit squared.
    rho : ndarray, shape (N,)
        Densities used, mass per area.
    """
    x, box, m, n, i, j = _setup(x, box, kernel, m, pairs)
    dx0, dx1, r2 = _pair_components(np.ascontiguousarray(x[:, 0]), np.ascontiguousarray(x[:, 1]), box, i, j)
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
    a = np.empty((n, 2))
    dx0 *= fr
    dx1 *= fr
    a[:, 0] = np.bincount(i, weights=dx0, minlength=n)
    a[:, 0] -= np.bincount(j, weights=dx0, minlength=n)
    a[:, 1] = np.bincount(i, weights=dx1, minlength=n)
    a[:, 1] -= np.bincount(j, weights=dx1, minlength=n)
    return a, rho


# --------------------------------------------------------------------------------------------------
# Verlet neighbour list


@dataclass(frozen=True, eq=False)
class NeighbourList:
    """A Verlet pair list: all pairs closer than ``cutoff + skin`` at the positions ``x_ref``.

    Valid (contains every pair closer than ``cutoff``) as long as no particle has moved more than
    ``skin / 2`` from ``x_ref``. Build with :func:`build_neighbour_list`; refresh with
    :func:`update_neighbour_list`.

    Attributes
    ----------
    i, j : ndarray of intp, shape (M,)
        Pair indices, ``i < j``, sorted by ``(i, j)``.
    x_ref : ndarray, shape (N, 2)
        Positions at the build (as given, not wrapped), lattice spacings.
    box : ndarray, shape (2,)
        Box side lengths, lattice spacings.
    cutoff, skin : float
        Interaction range and skin, lattice spacings.
    """

    i: np.ndarray
    j: np.ndarray
    x_ref: np.ndarray
    box: np.ndarray
    cutoff: float
    skin: float

    @property
    def pairs(self):
        """``(i, j)``."""
        return self.i, self.j


def build_neighbour_list(x, box, cutoff, skin=1.0) -> NeighbourList:
    """Build a :class:`NeighbourList` at positions ``x`` with :func:`neighbour_pairs`.

    Parameters
    ----------
    x : array_like, shape (N, 2)
        Positions, lattice spacings (stored as given, as ``x_ref``).
    box : array_like, shape (2,)
        Periodic box side lengths, lattice spacings; each > ``2 * cutoff``.
    cutoff : float
        Interaction range, lattice spacings (> 0), normally ``kernel.radius``.
    skin : float, optional
        Verlet skin, lattice spacings (>= 0).

    Returns
    -------
    NeighbourList
    """
    x = _as_positions(x)
    box = _as_box(box)
    i, j = neighbour_pairs(x, box, cutoff, skin)
    return NeighbourList(i=i, j=j, x_ref=x.copy(), box=box.copy(), cutoff=float(cutoff), skin=float(skin))


def needs_rebuild(nbrs: NeighbourList, x) -> bool:
    """True if some particle moved more than ``skin / 2`` since the build (or N changed).

    The displacement is the plain difference ``x - x_ref`` (no minimum image), so a position that
    was re-wrapped by a box length also triggers a rebuild: conservative, never stale.

    Parameters
    ----------
    nbrs : NeighbourList
    x : ndarray, shape (N, 2)
        Current positions, lattice spacings.
    """
    x = np.asarray(x, dtype=np.float64)
    if x.shape != nbrs.x_ref.shape:
        return True
    d = x - nbrs.x_ref
    d *= d
    disp2 = d[:, 0] + d[:, 1]
    half = 0.5 * nbrs.skin
    return bool(disp2.size and disp2.max() > half * half)


def update_neighbour_list(nbrs: NeighbourList, x) -> NeighbourList:
    """``nbrs`` itself if still valid at ``x``, else a fresh build with the same parameters.

    Parameters
    ----------
    nbrs : NeighbourList
    x : array_like, shape (N, 2)
        Current positions, lattice spacings.

    Returns
    -------
    NeighbourList
    """
    if needs_rebuild(nbrs, x):
        return build_neighbour_list(x, nbrs.box, nbrs.cutoff, nbrs.skin)
    return nbrs


class SpamForce:
    """Acceleration function ``x -> a`` for the integrators, with a cached Verlet neighbour list.

    The list (cutoff ``kernel.radius``, the given ``skin``) is rebuilt only when some particle has
    moved more than ``skin / 2`` since the last build. Because the pairs of a fresh list are a
    sub-sequence of the cached list (both sorted by ``(i, j)``) and the extra pairs contribute exact
    zeros, the accelerations equal those of a fresh build bit for bit.

    Parameters
    ----------
    box : array_like, shape (2,)
        Periodic box side lengths, lattice spacings; each > ``2 * kernel.radius``.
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
        self.box = _as_box(box)
        self.kernel = kernel
        self.eos = eos
        self.m = check_positive("m", m)
        self.skin = _check_skin(skin)
        self.cutoff = check_positive("kernel.radius", kernel.radius)
        _check_box_vs_cutoff(self.box, self.cutoff)
        self.nbrs: NeighbourList | None = None
        self.n_builds = 0
        self.n_calls = 0
        self.rho = None

    def neighbours(self, x) -> NeighbourList:
        """The cached list, rebuilt first if it is not valid at ``x`` (shape (N, 2))."""
        if self.nbrs is None or needs_rebuild(self.nbrs, x):
            self.nbrs = build_neighbour_list(x, self.box, self.cutoff, self.skin)
            self.n_builds += 1
        return self.nbrs

    def __call__(self, x) -> np.ndarray:
        """Accelerations, shape (N, 2), at positions ``x`` (shape (N, 2))."""
        a, self.rho = spam_accelerations(x, self.box, self.kernel, self.eos, self.m, self.neighbours(x))
        self.n_calls += 1
        return a

    def density(self, x) -> np.ndarray:
        """Densities, shape (N,), at positions ``x`` (shape (N, 2)), using the cached list."""
        return density(x, self.box, self.kernel, self.m, self.neighbours(x))

    def energy(self, x, v) -> "Energies":
        """:func:`spam_energy` at ``(x, v)`` using the cached list."""
        return spam_energy(x, v, self.box, self.kernel, self.eos, self.m, pairs=self.neighbours(x))


# --------------------------------------------------------------------------------------------------
# state and integrators


@dataclass(frozen=True, eq=False)
class State:
    """Frozen dynamical state.

    Attributes
    ----------
    x : ndarray, shape (N, 2)
        Positions, lattice spacings (continuous, not wrapped).
    v : ndarray, shape (N, 2)
        Velocities, lattice spacings per time unit.
    t : float
        Time, units of ``m / (D rho_0)``.
    a : ndarray, shape (N, 2), or None
        Cached acceleration at ``x`` (``None``: not yet computed; the integrators compute it).
    step : int
        Number of steps taken.
    """

    x: np.ndarray
    v: np.ndarray
    t: float = 0.0
    a: np.ndarray | None = field(default=None, repr=False)
    step: int = 0


AccelFn = Callable[[np.ndarray], np.ndarray]


def init_state(x, v, accel_fn: AccelFn | None = None, t: float = 0.0) -> State:
    """A :class:`State` from positions and velocities (copied), with ``a = accel_fn(x)`` if given.

    Parameters
    ----------
    x : array_like, shape (N, 2)
        Positions, lattice spacings.
    v : array_like, shape (N, 2)
        Velocities, lattice spacings per time unit.
    accel_fn : callable, optional
        ``accel_fn(x) -> a`` (shape (N, 2)); without it ``a`` is left ``None`` and the first step
        computes it.
    t : float, optional
        Initial time.

    Returns
    -------
    State
    """
    x = _as_positions(x, "x").copy()
    v = _as_positions(v, "v").copy()
    if v.shape != x.shape:
        raise ParameterError("v", f"an array of the shape of x {x.shape}", v.shape)
    a = None if accel_fn is None else accel_fn(x)
    return State(x=x, v=v, t=float(t), a=a)


def _accel(state: State, accel_fn: AccelFn) -> np.ndarray:
    return accel_fn(state.x) if state.a is None else state.a


def verlet_step(state: State, dt: float, accel_fn: AccelFn) -> State:
    """One velocity-Verlet step (kick-drift-kick, as LAMMPS ``fix nve``).

    ``v += a dt/2; x += v dt; a = accel_fn(x); v += a dt/2``. One force evaluation per step
    (the acceleration at the new positions is cached in the returned state).

    Parameters
    ----------
    state : State
    dt : float
        Time step, > 0 (not validated here; :func:`run` validates).
    accel_fn : callable
        ``accel_fn(x) -> a``, both shape (N, 2).

    Returns
    -------
    State
    """
    a = _accel(state, accel_fn)
    half = 0.5 * dt
    v = state.v + half * a
    x = state.x + dt * v
    a_new = accel_fn(x)
    v += half * a_new
    return State(x=x, v=v, t=state.t + dt, a=a_new, step=state.step + 1)


def rk4_step(state: State, dt: float, accel_fn: AccelFn) -> State:
    """One classical fourth-order Runge-Kutta step on ``(x, v)``, ``dx/dt = v``, ``dv/dt = a(x)``.

    The paper's integrator (Sec. IV). Four force evaluations per step: the stage-1 acceleration is
    the one cached in ``state`` (computed if absent) and the acceleration at the new positions is
    cached in the returned state for the next step.

    Parameters
    ----------
    state : State
    dt : float
        Time step, > 0.
    accel_fn : callable
        ``accel_fn(x) -> a``, both shape (N, 2).

    Returns
    -------
    State
    """
    x, v = state.x, state.v
    a1 = _accel(state, accel_fn)
    half = 0.5 * dt
    v2 = v + half * a1
    a2 = accel_fn(x + half * v)
    v3 = v + half * a2
    a3 = accel_fn(x + half * v2)
    v4 = v + dt * a3
    a4 = accel_fn(x + dt * v3)
    sixth = dt / 6.0
    x_new = x + sixth * (v + 2.0 * (v2 + v3) + v4)
    v_new = v + sixth * (a1 + 2.0 * (a2 + a3) + a4)
    return State(x=x_new, v=v_new, t=state.t + dt, a=accel_fn(x_new), step=state.step + 1)


INTEGRATORS = {"verlet": verlet_step, "rk4": rk4_step}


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
    x, v : array_like, shape (N, 2)
        Positions (lattice spacings) and velocities (lattice spacings per time unit).
    box : array_like, shape (2,)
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
    v = _as_positions(v, "v")
    rho = density(x, box, kernel, m, pairs)
    if v.shape != (rho.shape[0], 2):
        raise ParameterError("v", f"an array of shape {(rho.shape[0], 2)}", v.shape)
    m = float(m)
    internal = m * float(np.sum(eos.energy_per_mass(rho)))
    kinetic = 0.5 * m * float(np.sum(v * v))
    return Energies(internal, kinetic)


@dataclass(frozen=True, eq=False)
class RunRecord:
    """Summary of a :func:`run`.

    Attributes
    ----------
    steps : int
        Steps taken.
    wall_time : float
        Wall-clock seconds of the integration loop (dumps and energies included).
    integrator : str
        Name of the integrator.
    dt : float
        Time step.
    dump_steps : ndarray of int, shape (F,)
        Step numbers of the dumped frames.
    times : ndarray, shape (F,)
        Times of the dumped frames.
    internal, kinetic : ndarray, shape (F,)
        Internal and kinetic energies at the dumped frames.
    neighbour_builds, force_evaluations : int
        Work counters.
    """

    steps: int
    wall_time: float
    integrator: str
    dt: float
    dump_steps: np.ndarray
    times: np.ndarray
    internal: np.ndarray
    kinetic: np.ndarray
    neighbour_builds: int
    force_evaluations: int

    @property
    def total(self) -> np.ndarray:
        """Total energy at the dumped frames, shape (F,)."""
        return self.internal + self.kinetic


def run(
    x0,
    v0,
    box,
    kernel,
    eos,
    dt,
    steps,
    dump_every,
    integrator="verlet",
    m=1.0,
    dump=None,
    progress=None,
    *,
    skin=1.0,
    energy_threshold=None,
    rho_max=1.0,
    v_max=None,
    start=None,
    on_frame=None,
    stop=None,
):
    """Integrate the SPAM equations of motion with a fixed time step.

    Parameters
    ----------
    x0, v0 : array_like, shape (N, 2)
        Initial positions (lattice spacings) and velocities (lattice spacings per time unit).
    box : array_like, shape (2,)
        Periodic box side lengths, lower corner at the origin; each > ``2 * kernel.radius``.
    kernel : Lucy
        Weight function.
    eos : pyspam.eos.EquationOfState
        Equation of state.
    dt : float
        Time step (finite, > 0), units ``m / (D rho_0)``.
    steps : int
        Number of steps (>= 0).
    dump_every : int
        Frame interval (>= 1): frames (and energies) at steps 0, dump_every, 2 dump_every, ...
    integrator : {"verlet", "rk4"}
        Velocity Verlet (as LAMMPS ``fix nve``) or classical RK4 (the paper's choice).
    m : float, optional
        Particle mass.
    dump : text file, optional
        Open file; each frame is written with :func:`pyspam.dump.write_frame`, box ``(0, 0)`` to
        ``box``, positions wrapped into ``[0, box)``.
    progress : callable, optional
        ``progress(step, steps)``, called after each frame.
    skin : float, optional
        Verlet-list skin, lattice spacings (keyword only).
    energy_threshold : float, optional
        If given, the relative total-energy error is checked every ``min(dump_every, 10)`` steps
        and the run stops with :class:`~pyspam.errors.InstabilityError` once it passes the
        threshold or is not finite (keyword only).
    rho_max, v_max : float, optional
        Densest state and fastest speed expected, for the stability estimate in that message.
    start : dict, optional
        Resume from a checkpoint: ``x``, ``v``, ``t``, ``step`` of the last frame and the lists
        ``frames``, ``times``, ``internal``, ``kinetic`` up to it (as given to ``on_frame``).
        The forces are recomputed from ``x``, which gives bit-identical continuations (a fresh
        neighbour list gives the same forces as a cached one).
    on_frame : callable, optional
        ``on_frame(state, records)`` after each frame is written (for checkpoints).
    stop : pyspam.interrupt.StopRequest, optional
        Checked after each frame: if a signal arrived, :class:`~pyspam.errors.Interrupted` is
        raised there.

    Returns
    -------
    state : State
        Final state (positions continuous, not wrapped).
    record : RunRecord
        Steps, wall time and energies at the dumped frames.
    """
    dt = check_positive("dt", dt)
    steps = _check_int("steps", steps, 0)
    dump_every = _check_int("dump_every", dump_every, 1)
    if not isinstance(integrator, str) or integrator not in INTEGRATORS:
        raise ParameterError("integrator", "one of " + ", ".join(repr(k) for k in sorted(INTEGRATORS)), integrator)
    step_fn = INTEGRATORS[integrator]
    box = _as_box(box)
    force = SpamForce(box, kernel, eos, m=m, skin=skin)
    x0 = _as_positions(x0, "x0")
    v0 = _as_positions(v0, "v0")
    if v0.shape != x0.shape:
        raise ParameterError("v0", f"an array of the shape of x0 {x0.shape}", v0.shape)
    lo = (0.0, 0.0)
    hi = (float(box[0]), float(box[1]))
    frames, times, internal, kinetic = [], [], [], []
    if start is not None:
        frames, times = list(start["frames"]), list(start["times"])
        internal, kinetic = list(start["internal"]), list(start["kinetic"])

    def frame(state: State) -> None:
        e = force.energy(state.x, state.v)
        frames.append(state.step)
        times.append(state.t)
        internal.append(e.internal)
        kinetic.append(e.kinetic)
        if dump is not None:
            write_frame(dump, state.step, lo, hi, wrap_positions(state.x, box), state.v)
        if progress is not None:
            progress(state.step, steps)
        if on_frame is not None:
            on_frame(state, {"frames": frames, "times": times, "internal": internal,
                             "kinetic": kinetic})
        if stop is not None and stop.requested:
            from .errors import Interrupted

            raise Interrupted(f"interrupted by {stop.describe()} at step {state.step}",
                              stop.signum, state.step)

    t0 = time.perf_counter()
    if start is None:
        state = init_state(x0, v0, force)
        frame(state)
    else:
        state = init_state(np.asarray(start["x"], float), np.asarray(start["v"], float), force,
                           t=float(start["t"]))
        state = State(x=state.x, v=state.v, t=state.t, a=state.a, step=int(start["step"]))
    e0 = internal[0] + kinetic[0]
    check_every = max(1, min(dump_every, 10))
    if v_max is None:
        v_max = max(float(np.max(np.hypot(v0[:, 0], v0[:, 1]))), math.sqrt(2.0))
    while state.step < steps:
        state = step_fn(state, dt, force)
        if state.step % dump_every == 0:
            frame(state)
        if energy_threshold is not None and state.step % check_every == 0:
            e = force.energy(state.x, state.v).total if np.all(np.isfinite(state.x)) else math.nan
            drift = abs(e / e0 - 1.0)
            if not drift <= energy_threshold:  # also catches NaN
                from .errors import InstabilityError
                from .stability import instability_message

                what = (f"energy error {drift:.2e} > {energy_threshold:g}" if math.isfinite(drift)
                        else "the energy is not finite")
                raise InstabilityError(instability_message(
                    state.step, state.t, what, dt, kernel.h, rho_max, v_max), state.step)
    wall = time.perf_counter() - t0
    record = RunRecord(
        steps=steps,
        wall_time=wall,
        integrator=integrator,
        dt=dt,
        dump_steps=np.asarray(frames, dtype=np.int64),
        times=np.asarray(times),
        internal=np.asarray(internal),
        kinetic=np.asarray(kinetic),
        neighbour_builds=force.n_builds,
        force_evaluations=force.n_calls,
    )
    return state, record


def sample_trajectory(x, v, box, kernel, eos=None, *, dt, every, samples, reverse_at=None,
                      integrator="verlet", m=1.0, skin=1.0, timing: dict | None = None):
    """Counterpart of :func:`pyspam.lammps_engine.sample_trajectory`: ``(X, V)`` of shape
    (samples, N, 2) every ``every`` steps, the start included, velocities negated after sample
    ``reverse_at`` if given. Positions are continuous, not wrapped. ``eos`` defaults to the
    isomorphic ideal gas; ``timing['run']`` receives the seconds spent stepping."""
    if eos is None:
        from .eos import IsomorphicIdealGas

        eos = IsomorphicIdealGas(m=m)
    force = SpamForce(box, kernel, eos, m=m, skin=skin)
    state = init_state(np.asarray(x, float), np.asarray(v, float), force)
    step = INTEGRATORS[integrator]
    X, V = [state.x], [state.v]
    wall = 0.0
    for k in range(1, samples):
        if reverse_at is not None and k == reverse_at + 1:
            state = State(x=state.x, v=-state.v, t=state.t, a=state.a, step=state.step)
        tic = time.perf_counter()
        for _ in range(every):
            state = step(state, dt, force)
        wall += time.perf_counter() - tic
        X.append(state.x)
        V.append(state.v)
    if timing is not None:
        timing["run"] = wall
    return np.array(X), np.array(V)
