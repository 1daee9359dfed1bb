"""Analysis layer, its sums: the smooth-particle fields of a frame, per particle and on a grid.

Per frame, with Lucy's weight ``w`` (paper Secs. II and IV; sums include the self term ``j = i``)::

    rho_i   = m sum_j w_ij                          smooth-particle density
    <v>_i   = sum_j m w_ij v_j / rho_i              local mean velocity
    <v^2>_i = sum_j m w_ij v_j.v_j / rho_i

and on a regular periodic grid of points ``(k + 1/2) * spacing`` from the box's lower corner
rho_g = m sum_i w_ig, (rho v)_g = m sum_i v_i w_ig, (rho v.v)_g likewise. The sums run in compiled
loops over a periodic cell list (:mod:`pyspam.fastsum`, numba); the numpy references
(:func:`particle_fields_pairs`, pairs from :class:`scipy.spatial.cKDTree`, and
:func:`grid_fields_numpy`) agree with them to round-off. A 60-degree hexagonal cell is summed as
the rectangle that holds it twice (:func:`hex_as_rectangle`, exact). The minimum image is unique
only for boxes wider than ``2h``, which is checked.

This module needs only the kernel, the box and the compiled sums, so the layers below the analysis
(a scene's initial energy, the LAMMPS engine's close-pair check) use it too; the entropies and the
MDAnalysis driver are :mod:`pyspam.analysis`.
"""

from __future__ import annotations

import math

import numpy as np

from .errors import ParameterError
from .fastsum import grid_sums, lucy_sums
from .kernels import Lucy
from .space import Box


def wrap(x, box):
    """Positions wrapped into ``[0, box)`` (:meth:`pyspam.space.Box.wrap`)."""
    return Box(box).wrap(x)


def check_box(box, h: float, dim: int = 2) -> np.ndarray:
    """Return ``box`` as float64 (dim,) if every side exceeds ``2h``, else raise ParameterError."""
    box = np.asarray(box, dtype=np.float64)[:dim]
    if box.size != dim or not np.all(np.isfinite(box)) or np.any(box <= 2.0 * h):
        where = "x and y" if dim == 2 else "every direction"
        raise ParameterError("box", f"wider than 2h = {2 * h:g} in {where}", tuple(box.tolist()))
    return box


def particle_pairs(x, box, cutoff: float):
    """All pairs i < j closer than ``cutoff`` (periodic), with float64 minimum-image geometry.

    Parameters
    ----------
    x : ndarray, shape (N, d)
        Positions in ``[0, box)``.
    box : ndarray, shape (d,)
        Box sides, each wider than ``2 * cutoff``.

    Returns
    -------
    i, j : ndarray of int, shape (M,)
    dx : ndarray, shape (M, d)
        ``x_i - x_j``, minimum image.
    r : ndarray, shape (M,)
    """
    # unbalanced tree with big leaves: 2x faster on the lattice-like states of this problem
    from scipy.spatial import cKDTree  # the numpy references' only (its import: 0.2 s)

    tree = cKDTree(x, leafsize=64, boxsize=box, balanced_tree=False, compact_nodes=False)
    pairs = tree.query_pairs(cutoff, output_type="ndarray")
    i, j = pairs[:, 0], pairs[:, 1]
    dx = Box(box).minimum_image(x[i] - x[j])
    r = np.sqrt(np.einsum("ij,ij->i", dx, dx))
    keep = r < cutoff
    return i[keep], j[keep], dx[keep], r[keep]


def check_tilt(box, tilt: float) -> float:
    """``tilt`` (the xy tilt of a 2D triclinic cell) as a float: 0 for an orthorhombic box, or the
    60-degree hexagonal cell's ``box[0] / 2`` with height ``box[0] sqrt(3)/2``; others refused."""
    box = np.asarray(box, dtype=np.float64)
    if abs(tilt) <= 1e-9 * box[0]:
        return 0.0
    if abs(tilt - box[0] / 2) > 1e-6 * box[0] or abs(box[1] - box[0] * math.sqrt(3) / 2) > 1e-6 * box[0]:
        raise ParameterError("box", "orthorhombic or a 60-degree hexagonal cell (tilt = side/2, "
                             "height = side sqrt(3)/2)", (tuple(box.tolist()), tilt))
    return float(tilt)


def hex_as_rectangle(x, box, tilt: float):
    """The same periodic system, from a 60-degree rhombic cell to a rectangle holding it twice.

    The hexagonal image lattice {n A1 + m A2}, A1 = (lx, 0), A2 = (tilt, ly), contains the
    rectangular one {n A1 + m (2 A2 - A1)} = {(n lx, 2 m ly)}: the system is periodic in the
    rectangle lx x 2 ly with each particle present twice (at x and at x + A2). Every pair of the
    hexagonal cell appears twice there and every per-particle sum is the same for both copies, so
    an orthorhombic analysis of the 2N particles, restricted to the first N, is exact.

    Parameters
    ----------
    x : ndarray, shape (N, 2)
        Positions relative to the cell's origin (lower-left corner).
    box : array_like, shape (2,)
        ``(lx, ly)`` of the cell; ``tilt`` its xy tilt (``lx / 2``).

    Returns
    -------
    x2 : ndarray, shape (2N, 2)
        Positions in ``[0, lx) x [0, 2 ly)``; rows ``:N`` are the originals.
    rect : ndarray, shape (2,)
        ``(lx, 2 ly)``.
    """
    x = np.asarray(x, dtype=np.float64)
    lx, ly = float(box[0]), float(box[1])
    w = x[:, 1] / ly
    u = (x[:, 0] - w * tilt) / lx
    u, w = u - np.floor(u), w - np.floor(w)
    prim = np.column_stack([u * lx + w * tilt, w * ly])
    rect = np.array([lx, 2.0 * ly])
    x2 = np.concatenate([prim, prim + (tilt, ly)])
    return wrap(x2, rect), rect


def particle_fields(x, v, box, kernel: Lucy, m: float = 1.0, tilt: float = 0.0):
    """Smooth-particle density, local mean velocity and mean square speed at every particle.

    The sums run in compiled loops over a cell list (:func:`pyspam.fastsum.lucy_sums`); the
    numpy pair-list version, :func:`particle_fields_pairs`, gives the same numbers to round-off
    (tested) and is the reference.

    Parameters
    ----------
    x : ndarray, shape (N, 2)
        Positions relative to the box's lower corner (any precision; computed in float64).
    v : ndarray, shape (N, 2)
        Velocities.
    box : array_like, shape (2,)
        Periodic box sides, each wider than ``2h``.
    kernel : Lucy
    m : float
        Particle mass.
    tilt : float
        xy tilt of a 60-degree hexagonal cell (:func:`hex_as_rectangle`), 0 for a rectangle.

    Returns
    -------
    dict
        ``rho`` (N,), ``v_mean`` (N, 2) = <v>_i, ``v2_mean`` (N,) = <v^2>_i, ``n_pairs`` (pairs with
        r < h).
    """
    if getattr(kernel, "dim", 2) != 2:  # the compiled sums are 2D: the pair-list sums
        return particle_fields_pairs(x, v, box, kernel, m, tilt)
    tilt = check_tilt(box, tilt)
    if tilt:
        return _hex_fields(particle_fields, x, v, box, kernel, m, tilt)
    box = check_box(box, kernel.h)
    x = np.ascontiguousarray(wrap(x, box))
    v = np.ascontiguousarray(np.asarray(v, dtype=np.float64)[:, :2])
    sums, n_pairs = lucy_sums(x, v, box, float(kernel.h), float(kernel.w0))
    rho = m * sums[:, 0]
    return {"rho": rho, "v_mean": m * sums[:, 1:3] / rho[:, None], "v2_mean": m * sums[:, 3] / rho,
            "v2": np.einsum("ij,ij->i", v, v), "n_pairs": int(n_pairs)}


def _hex_fields(fields, x, v, box, kernel: Lucy, m: float, tilt: float):
    """``fields`` of a hexagonal cell, through the rectangle holding it twice."""
    n = len(x)
    x2, rect = hex_as_rectangle(x, box, tilt)
    v = np.asarray(v, dtype=np.float64)[:, :2]
    f = fields(x2, np.concatenate([v, v]), rect, kernel, m)
    out = {k: f[k][:n] for k in ("rho", "v_mean", "v2_mean", "v2")}
    out["n_pairs"] = f["n_pairs"] // 2
    return out


def particle_fields_pairs(x, v, box, kernel: Lucy, m: float = 1.0, tilt: float = 0.0):
    """:func:`particle_fields` from an explicit pair list (scipy's cKDTree) and numpy sums: the
    reference for the compiled version (about 10x slower on a dense frame)."""
    dim = getattr(kernel, "dim", 2)
    tilt = check_tilt(box, tilt) if dim == 2 else float(tilt)
    if tilt:
        return _hex_fields(particle_fields_pairs, x, v, box, kernel, m, tilt)
    box = check_box(box, kernel.h, dim)
    x = wrap(np.asarray(x, dtype=np.float64)[:, :dim], box)
    v = np.asarray(v, dtype=np.float64)[:, :dim]
    n = len(x)
    i, j, _, r = particle_pairs(x, box, kernel.h)
    w = kernel.w(r)
    w0 = kernel.w0

    def pair_sum(fi, fj):
        """sum_j w_ij f_j, self term included: f_i w0 + sum over pairs in both directions."""
        return fi * w0 + np.bincount(i, w * fj[j], n) + np.bincount(j, w * fi[i], n)

    ones = np.ones(n)
    rho = m * pair_sum(ones, ones)
    v2 = np.einsum("ij,ij->i", v, v)
    v_mean = np.empty((n, dim))
    for c in range(dim):
        v_mean[:, c] = m * pair_sum(v[:, c], v[:, c]) / rho
    v2_mean = m * pair_sum(v2, v2) / rho
    return {"rho": rho, "v_mean": v_mean, "v2_mean": v2_mean, "v2": v2,
            "n_pairs": int(np.count_nonzero(r < kernel.h))}


def grid_shape(box, spacing: float) -> tuple[int, int]:
    """Number of grid points in x and y: the box side over ``spacing``, rounded, at least 1."""
    return tuple(max(1, int(round(float(b) / spacing))) for b in np.asarray(box)[:2])


def grid_fields(x, v, box, kernel: Lucy, spacing: float, m: float = 1.0):
    """Grid fields rho_g, (rho v)_g, (rho v.v)_g on the periodic grid (paper Sec. IV).

    Grid points sit at ``(k + 1/2) * dg`` from the lower corner, ``dg = box / n`` with
    ``n = round(box / spacing)``; each particle adds to every grid point within ``h``. Compiled
    (:func:`pyspam.fastsum.grid_sums`); :func:`grid_fields_numpy` is the numpy reference.

    Returns
    -------
    dict
        ``rho`` (nx, ny), ``rho_v`` (nx, ny, 2), ``rho_v2`` (nx, ny), ``dA``, ``shape``.
    """
    box = np.asarray(box, dtype=np.float64)[:2]
    x = np.ascontiguousarray(wrap(x, box))
    v = np.ascontiguousarray(np.asarray(v, dtype=np.float64)[:, :2])
    nx, ny = grid_shape(box, spacing)
    acc = grid_sums(x, v, box, float(kernel.h), float(kernel.w0), nx, ny)
    return _grid_dict(m * acc, box, nx, ny)


def _grid_dict(acc, box, nx: int, ny: int) -> dict:
    dg = box / (nx, ny)
    return {"rho": acc[0].reshape(nx, ny), "rho_v": np.stack([acc[1], acc[2]], -1).reshape(nx, ny, 2),
            "rho_v2": acc[3].reshape(nx, ny), "dA": float(dg[0] * dg[1]), "shape": (nx, ny)}


def grid_fields_numpy(x, v, box, kernel: Lucy, spacing: float, m: float = 1.0):
    """Grid fields rho_g, (rho v)_g, (rho v.v)_g on the periodic grid (paper Sec. IV), in numpy.

    Grid points sit at ``(k + 1/2) * dg`` from the lower corner, ``dg = box / n`` with
    ``n = round(box / spacing)``. Each particle adds to every grid point within ``h`` (all periodic
    images), by a stencil of grid offsets around its cell.

    Returns
    -------
    dict
        ``rho`` (nx, ny), ``rho_v`` (nx, ny, 2), ``rho_v2`` (nx, ny), ``dA``, ``shape``.
    """
    box = np.asarray(box, dtype=np.float64)[:2]
    x = wrap(x, box)
    v = np.asarray(v, dtype=np.float64)[:, :2]
    nx, ny = grid_shape(box, spacing)
    dg = box / (nx, ny)
    v2 = np.einsum("ij,ij->i", v, v)
    k0 = np.floor(x / dg - 0.5).astype(np.int64)  # grid point just below each particle
    reach = np.ceil(kernel.h / dg).astype(int) + 1
    acc = np.zeros((4, nx * ny))
    for a in range(-reach[0] + 1, reach[0] + 1):
        kx = k0[:, 0] + a
        ddx = x[:, 0] - (kx + 0.5) * dg[0]
        # a particle lies in [0, dg) above its grid point k0: offsets that no particle can have
        # within h of it (the stencil's corners) are skipped
        gap_x = max(0.0, (abs(a - 0.5) - 0.5) * dg[0])
        for b in range(-reach[1] + 1, reach[1] + 1):
            gap_y = max(0.0, (abs(b - 0.5) - 0.5) * dg[1])
            if gap_x * gap_x + gap_y * gap_y >= kernel.h**2:
                continue
            ky = k0[:, 1] + b
            ddy = x[:, 1] - (ky + 0.5) * dg[1]
            r2 = ddx * ddx + ddy * ddy
            near = np.flatnonzero(r2 < kernel.h**2)
            if near.size == 0:
                continue
            w = kernel.w(np.sqrt(r2[near]))
            g = (kx[near] % nx) * ny + ky[near] % ny
            acc[0] += np.bincount(g, w, nx * ny)
            acc[1] += np.bincount(g, w * v[near, 0], nx * ny)
            acc[2] += np.bincount(g, w * v[near, 1], nx * ny)
            acc[3] += np.bincount(g, w * v2[near], nx * ny)
    acc *= m
    return _grid_dict(acc, box, nx, ny)
