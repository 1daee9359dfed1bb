"""Neighbour layer of the numpy engine: the periodic geometry of pairs and the pair lists.

Pair separations are the minimum image of :class:`pyspam.space.Box`; pair lists ``(i, j)`` hold every
unordered pair once with ``i < j``, sorted by ``(i, j)``, found by a periodic cell list
(:func:`neighbour_pairs`) and cached as a Verlet list with a skin (:class:`NeighbourList`). The
minimum image is exact when every box side exceeds twice the cutoff; why a Verlet list with skin
stays exact for sides between ``2 cutoff`` and ``2 (cutoff + skin)`` is in :mod:`pyspam.numpy_engine`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .errors import ParameterError
from .kernels import check_positive
from .space import Box, reduce_tilt, shear_stretch

# --------------------------------------------------------------------------------------------------
# validation helpers


def as_positions(x, name: str = "x", dim: int | None = None) -> np.ndarray:
    """``x`` as a float64 (N, d) array (d = ``dim``, or 1 to 3), finite, else ParameterError."""
    arr = np.asarray(x, dtype=np.float64)
    if arr.ndim != 2 or not (arr.shape[1] == dim if dim else 1 <= arr.shape[1] <= 3):
        want = f"(N, {dim})" if dim else "(N, d), d = 1, 2 or 3"
        raise ParameterError(name, f"an array of shape {want}", getattr(x, "shape", x))
    if not np.all(np.isfinite(arr)):
        raise ParameterError(name, "finite", "an array with non-finite entries")
    return arr


def is_tilted(box) -> bool:
    """Whether ``box`` is a :class:`pyspam.space.Box` with a nonzero tilt."""
    return isinstance(box, Box) and box.tilt != 0.0


def as_box(box, dim: int | None = None) -> np.ndarray:
    """Box side lengths as a float64 (d,) array (d = ``dim``, or 1 to 3), finite and > 0."""
    arr = np.asarray(box, dtype=np.float64)
    ok = arr.ndim == 1 and (arr.size == dim if dim else 1 <= arr.size <= 3)
    if not ok or not np.all(np.isfinite(arr)) or np.any(arr <= 0.0):
        what = {1: "one", 2: "two", 3: "three"}.get(dim, "1 to 3")
        raise ParameterError("box", f"{what} finite side lengths > 0", box)
    return arr


def positions_in(x, box, name: str = "x") -> tuple[np.ndarray, np.ndarray]:
    """``(x, box)`` checked together: positions (N, d) for a box of d sides."""
    box = as_box(box)
    return as_positions(x, name, box.size), box


def check_box_vs_cutoff(box: np.ndarray, cutoff: float) -> None:
    if np.any(box <= 2.0 * cutoff):
        raise ParameterError(
            "box",
            f"larger than 2*cutoff = {2.0 * cutoff!r} in both directions "
            "(the minimum-image convention needs it)",
            tuple(float(b) for b in box),
        )


def as_pairs(pairs, n: int):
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


def check_skin(value) -> float:
    try:
        skin = float(value)
    except (TypeError, ValueError):
        raise ParameterError("skin", "a finite number >= 0", value) from None
    if not math.isfinite(skin) or skin < 0.0:
        raise ParameterError("skin", "a finite number >= 0", value)
    return skin


# --------------------------------------------------------------------------------------------------
# geometry


def wrap_positions(x, box) -> np.ndarray:
    """Positions wrapped into the periodic box, every component in ``[0, box)``
    (:meth:`pyspam.space.Box.wrap`).

    Parameters
    ----------
    x : array_like, shape (N, d)
        Positions, lattice spacings.
    box : array_like, shape (d,)
        Box side lengths, lattice spacings.

    Returns
    -------
    ndarray, shape (N, d)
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


def pair_components(cols, box, i, j):
    """Minimum-image separation components (a list of d arrays of shape (M,)) and the squared
    distances; ``cols`` the d contiguous position columns, ``box`` the sides (d,) or a
    :class:`pyspam.space.Box` (a tilted one included)."""
    comps = []
    for c in cols:
        dc = np.take(c, i)
        dc -= np.take(c, j)
        comps.append(dc)
    b = box if isinstance(box, Box) else Box(box)
    tmp = b.minimum_image_components(comps)
    r2 = np.multiply(comps[0], comps[0], out=tmp)
    for dc in comps[1:]:
        r2 += dc * dc
    return comps, r2


def columns(x) -> list[np.ndarray]:
    """The contiguous columns of positions ``x`` (N, d): what :func:`pair_components` takes."""
    return [np.ascontiguousarray(x[:, k]) for k in range(x.shape[1])]


def pair_vectors(x, box, i, j):
    """Minimum-image pair separations ``r_i - r_j`` and distances.

    Parameters
    ----------
    x : array_like, shape (N, d)
        Positions, lattice spacings (need not be wrapped).
    box : array_like, shape (d,)
        Periodic box side lengths, lattice spacings.
    i, j : array_like of int, shape (M,)
        Pair indices.

    Returns
    -------
    dx : ndarray, shape (M, d)
        Minimum-image ``x[i] - x[j]``, lattice spacings.
    r : ndarray, shape (M,)
        ``|dx|``, lattice spacings.
    """
    x, box = positions_in(x, box)
    i = np.asarray(i, dtype=np.intp)
    j = np.asarray(j, dtype=np.intp)
    comps, r2 = pair_components(columns(x), box, i, j)
    return np.stack(comps, axis=1), np.sqrt(r2)


def _cells_per_side(length: float, rc: float, cap: int) -> int:
    # Cells at least rc wide (with a relative margin so that rounding in the cell index can never
    # put two particles closer than rc into cells two apart); at most ``cap`` per side.
    n = int(math.floor(length / (rc * (1.0 + 1e-9))))
    return max(1, min(n, cap))


def _half_shell_offsets(ncell):
    """Cell offsets covering every pair of neighbouring cells once.

    Returns a list of ``(offset, same)``: offsets (a tuple, one entry per dimension) reduced
    modulo the cell counts, one of each ``{s, -s}``; ``same`` is True for self-inverse offsets
    (``s == -s`` modulo ``ncell``, e.g. the home cell), for which both orders of a pair are
    generated and only ``a < b`` is kept.
    """
    import itertools

    choices = [sorted({o % int(n) for o in (-1, 0, 1)}) for n in ncell]
    chosen = []
    seen = set()
    for s in itertools.product(*choices):
        neg = tuple((-o) % int(n) for o, n in zip(s, ncell))
        if s in seen or neg in seen:
            continue
        seen.add(s)
        chosen.append((s, s == neg))
    return chosen


def neighbour_pairs(x, box, cutoff, skin=0.0):
    """All unordered pairs closer than ``cutoff + skin`` (minimum image), by a periodic cell list.

    Parameters
    ----------
    x : array_like, shape (N, d)
        Positions, lattice spacings (need not be wrapped; they are wrapped internally for binning).
    box : array_like, shape (d,)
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
    x, box = positions_in(x, box)
    cutoff = check_positive("cutoff", cutoff)
    skin = check_skin(skin)
    check_box_vs_cutoff(box, cutoff)
    n, dim = x.shape
    empty = np.zeros(0, dtype=np.intp)
    if n < 2:
        return empty, empty.copy()
    rc = cutoff + skin
    rc2 = rc * rc
    cap = max(1, int(round(n ** (1.0 / dim) * 2 ** (2.0 / dim))) + 1)  # 2 sqrt(N) + 1 in 2D
    if dim == 2:
        cap = max(1, int(math.isqrt(4 * n)) + 1)
    ncell = tuple(_cells_per_side(box[k], rc, cap) for k in range(dim))
    xw = wrap_positions(x, box)
    cell = np.stack([np.minimum((xw[:, k] * (ncell[k] / box[k])).astype(np.intp), ncell[k] - 1)
                     for k in range(dim)])
    cid = np.ravel_multi_index(tuple(cell), ncell)
    order = np.argsort(cid, kind="stable").astype(np.intp)
    counts = np.bincount(cid, minlength=int(np.prod(ncell)))
    starts = np.zeros(counts.size, dtype=np.intp)
    np.cumsum(counts[:-1], out=starts[1:])
    # iterate over particles in cell order (better locality of the candidate blocks)
    a_all = order
    cell_s = cell[:, order]
    cols = columns(x)
    out_i, out_j = [], []
    for offset, same in _half_shell_offsets(ncell):
        ncid = np.ravel_multi_index(tuple((cell_s[k] + offset[k]) % ncell[k]
                                          for k in range(dim)), ncell)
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
        _, r2 = pair_components(cols, box, a, b)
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
    x_ref : ndarray, shape (N, d)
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
    x : array_like, shape (N, d)
        Positions, lattice spacings (stored as given, as ``x_ref``).
    box : array_like, shape (d,), or Box
        Periodic box side lengths, lattice spacings; each > ``2 * cutoff``; or a tilted
        :class:`pyspam.space.Box` (pairs by :func:`sheared_pairs`, kept as the list's ``box``).
    cutoff : float
        Interaction range, lattice spacings (> 0), normally ``kernel.radius``.
    skin : float, optional
        Verlet skin, lattice spacings (>= 0).

    Returns
    -------
    NeighbourList
    """
    x = as_positions(x)
    if is_tilted(box):  # a fixed triclinic cell (the hexagonal one): its own images
        i, j = sheared_pairs(x, box.sides, box.tilt, float(cutoff) + float(skin))
        return NeighbourList(i=i, j=j, x_ref=x.copy(), box=box, cutoff=float(cutoff),
                             skin=float(skin))
    box = as_box(box)
    i, j = neighbour_pairs(x, box, cutoff, skin)
    return NeighbourList(i=i, j=j, x_ref=x.copy(), box=box.copy(), cutoff=float(cutoff), skin=float(skin))


def needs_rebuild(nbrs: NeighbourList, x) -> bool:
    """True if some particle moved more than ``skin / 2`` since the build (or N changed).

    The displacement is the plain difference ``x - x_ref`` (no minimum image), so a position that
    was re-wrapped by a box length also triggers a rebuild: conservative, never stale.

    Parameters
    ----------
    nbrs : NeighbourList
    x : ndarray, shape (N, d)
        Current positions, lattice spacings.
    """
    x = np.asarray(x, dtype=np.float64)
    if x.shape != nbrs.x_ref.shape:
        return True
    d = x - nbrs.x_ref
    d *= d
    disp2 = d[:, 0] + d[:, 1] if d.shape[1] == 2 else d.sum(axis=1)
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


def check_sheared_box(box, cutoff: float) -> np.ndarray:
    """``box`` (2,) as float64 if both sides exceed twice ``cutoff`` stretched by the largest
    Lees-Edwards tilt (half the box), else ParameterError."""
    box = np.asarray(box, dtype=np.float64)
    if box.shape != (2,) or not np.all(np.isfinite(box)) or np.any(box <= 0):
        raise ParameterError("box", "two finite side lengths > 0", box)
    if np.any(box <= 2.0 * cutoff * shear_stretch(0.5 * box[0] / box[1])):
        raise ParameterError("box", f"wider than {2.0 * cutoff * shear_stretch(0.5):.4g} (twice the "
                             "cutoff stretched by the Lees-Edwards tilt)", tuple(box.tolist()))
    return box


def sheared_pairs(x, box, tilt: float, cutoff: float):
    """All pairs ``i < j`` closer than ``cutoff`` under Lees-Edwards images with tilt ``tilt``.

    Parameters
    ----------
    x : array_like, shape (N, 2)
        Positions (lattice spacings; unwrapped positions are fine).
    box : array_like, shape (2,)
        ``(Lx, Ly)``, each wider than ``2 * cutoff * shear_stretch(Lx / (2 Ly))``.
    tilt : float
        Current tilt.
    cutoff : float
        Pair distance bound (kernel radius plus any skin).

    Returns
    -------
    i, j : ndarray of intp, shape (M,)
        Sorted by ``(i, j)``, ``i < j``.
    """
    x = np.asarray(x, dtype=np.float64)
    cutoff = check_positive("cutoff", cutoff)
    box = check_sheared_box(box, cutoff)
    t = reduce_tilt(tilt, box[0])
    s = t / box[1]
    xp = x.copy()
    xp[:, 0] -= s * x[:, 1]
    i, j = neighbour_pairs(xp, box, cutoff * shear_stretch(s) * (1.0 + 1e-12), 0.0)
    d = Box(box, t).minimum_image(x[i] - x[j])
    keep = np.einsum("ij,ij->i", d, d) < cutoff * cutoff
    return i[keep], j[keep]
