"""Compiled pair and grid sums of the analysis (numba): the kernel sums of :mod:`pyspam.analysis`
in one pass over a periodic cell list, without building a pair list.

For every particle i (self term included, paper Secs. II and IV)::

    sums[i] = sum_j w(r_ij) * (1, vx_j, vy_j, |v_j|^2)

and, on the grid, ``acc[g] = sum_i w(r_ig) * (1, vx_i, vy_i, |v_i|^2)``. The callers multiply by m
and divide by rho. Everything is float64; the loops visit pairs in a fixed order (particles sorted
by cell), so results are the same bits on every run. One thread: parallelism is over frames
(MDAnalysis's backends).

Why compiled: the analysis must keep up with LAMMPS (issue 7: at most 10% of the MD time on the
default scene, 0.25 s for a dense frame of N = 65536). The numpy version (scipy's cKDTree pair list,
then ``np.bincount`` per field) spends most of its time building and indexing 3.7 million pairs;
these loops touch each pair once, in cache order, and need no pair storage. The numpy version stays
as :func:`pyspam.analysis.particle_fields_pairs`, the reference the tests compare against.
Compiled functions are cached on disk (``cache=True``), so only the first call on a machine pays the
compilation (a few seconds); later processes load the cache on their first call.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from .kernels import lucy_weight

_weight = njit(cache=True, inline="always")(lucy_weight)


@njit(cache=True)
def _neighbour_offsets(n: int) -> np.ndarray:
    """Distinct cell offsets -1, 0, +1 modulo ``n`` cells (fewer when n < 3: no cell twice)."""
    if n >= 3:
        return np.array([-1, 0, 1])
    if n == 2:
        return np.array([0, 1])
    return np.array([0])


@njit(cache=True)
def _cell_list(x, box, h):
    """Cells of side >= h: (ncx, ncy, order of particles by cell, start of each cell in it)."""
    n = x.shape[0]
    ncx = max(1, int(box[0] // h))
    ncy = max(1, int(box[1] // h))
    cell = np.empty(n, dtype=np.int64)
    for i in range(n):
        cx = min(int(x[i, 0] / box[0] * ncx), ncx - 1)
        cy = min(int(x[i, 1] / box[1] * ncy), ncy - 1)
        cell[i] = cx * ncy + cy
    start = np.zeros(ncx * ncy + 1, dtype=np.int64)
    for i in range(n):
        start[cell[i] + 1] += 1
    fill = np.empty(ncx * ncy, dtype=np.int64)
    for c in range(ncx * ncy):  # the running sum by hand: np.cumsum's compile took 0.4 s more
        fill[c] = start[c]
        start[c + 1] += start[c]
    order = np.empty(n, dtype=np.int64)
    for i in range(n):
        order[fill[cell[i]]] = i
        fill[cell[i]] += 1
    return ncx, ncy, order, start


@njit(cache=True)
def _image_shift(c: int, n: int, length: float) -> float:
    """Shift of the periodic image of cell ``c`` (one of -1 .. n) of ``n`` cells of a side."""
    if c < 0:
        return -length
    if c >= n:
        return length
    return 0.0


@njit(cache=True)
def lucy_sums(x, v, box, h, w0):
    """Per-particle kernel sums (N, 4) and the number of pairs with r < h (each counted once).

    ``x`` (N, 2) in ``[0, box)``, ``v`` (N, 2), float64; ``box`` (2,) with both sides > 2h (the
    minimum image is then unique). Lucy's w with range h and ``w0 = w(0)``
    (:func:`pyspam.kernels.lucy_weight`, :attr:`pyspam.kernels.Lucy.w0`).
    """
    n = x.shape[0]
    h2 = h * h
    lx, ly = box[0], box[1]
    ncx, ncy, order, start = _cell_list(x, box, h)
    offx, offy = _neighbour_offsets(ncx), _neighbour_offsets(ncy)
    # with 3 or more cells a side, the image of a neighbour cell is known from the offset (a
    # fixed shift); with 2, either image can be the nearest: take the minimum image per pair
    fixed = ncx >= 3 and ncy >= 3
    xs = np.empty((n, 2))  # positions in cell order, for memory locality
    vs = np.empty((n, 2))
    for a in range(n):
        xs[a, 0], xs[a, 1] = x[order[a], 0], x[order[a], 1]
        vs[a, 0], vs[a, 1] = v[order[a], 0], v[order[a], 1]
    sorted_sums = np.zeros((n, 4))
    pairs = 0
    for ci in range(ncx):
        for cj in range(ncy):
            a0, a1 = start[ci * ncy + cj], start[ci * ncy + cj + 1]
            for ox in offx:
                sx = _image_shift(ci + ox, ncx, lx) if fixed else 0.0
                for oy in offy:
                    sy = _image_shift(cj + oy, ncy, ly) if fixed else 0.0
                    nb = ((ci + ox) % ncx) * ncy + (cj + oy) % ncy
                    b0, b1 = start[nb], start[nb + 1]
                    for a in range(a0, a1):
                        xi, yi = xs[a, 0] - sx, xs[a, 1] - sy
                        s0 = s1 = s2 = s3 = 0.0
                        for b in range(b0, b1):
                            if b == a:
                                continue
                            dx = xi - xs[b, 0]
                            dy = yi - xs[b, 1]
                            if not fixed:
                                dx -= lx * np.rint(dx / lx)
                                dy -= ly * np.rint(dy / ly)
                            r2 = dx * dx + dy * dy
                            if r2 < h2:
                                w = _weight(w0, math.sqrt(r2) / h)
                                vx, vy = vs[b, 0], vs[b, 1]
                                s0 += w
                                s1 += w * vx
                                s2 += w * vy
                                s3 += w * (vx * vx + vy * vy)
                                pairs += 1
                        sorted_sums[a, 0] += s0
                        sorted_sums[a, 1] += s1
                        sorted_sums[a, 2] += s2
                        sorted_sums[a, 3] += s3
    sums = np.empty((n, 4))
    for a in range(n):  # element by element: a row assignment here cost 5 s of the cold compile
        for k in range(4):
            sums[order[a], k] = sorted_sums[a, k]
    for i in range(n):
        vx, vy = v[i, 0], v[i, 1]
        sums[i, 0] += w0
        sums[i, 1] += w0 * vx
        sums[i, 2] += w0 * vy
        sums[i, 3] += w0 * (vx * vx + vy * vy)
    return sums, pairs // 2


@njit(cache=True)
def grid_sums(x, v, box, h, w0, nx, ny):
    """Grid kernel sums (4, nx * ny) on points ``(k + 1/2) box/n`` (periodic; every image of a
    particle within h of a point adds once: box sides > 2h); Lucy's w as in :func:`lucy_sums`."""
    h2 = h * h
    dgx, dgy = box[0] / nx, box[1] / ny
    rx, ry = int(math.ceil(h / dgx)) + 1, int(math.ceil(h / dgy)) + 1
    acc = np.zeros((4, nx * ny))
    for i in range(x.shape[0]):
        xi, yi = x[i, 0], x[i, 1]
        vx, vy = v[i, 0], v[i, 1]
        v2 = vx * vx + vy * vy
        kx0 = int(math.floor(xi / dgx - 0.5))
        ky0 = int(math.floor(yi / dgy - 0.5))
        for a in range(-rx + 1, rx + 1):
            kx = kx0 + a
            ddx = xi - (kx + 0.5) * dgx
            if ddx * ddx >= h2:
                continue
            gx = kx % nx
            for b in range(-ry + 1, ry + 1):
                ky = ky0 + b
                ddy = yi - (ky + 0.5) * dgy
                r2 = ddx * ddx + ddy * ddy
                if r2 < h2:
                    w = _weight(w0, math.sqrt(r2) / h)
                    g = gx * ny + ky % ny
                    acc[0, g] += w
                    acc[1, g] += w * vx
                    acc[2, g] += w * vy
                    acc[3, g] += w * v2
    return acc


def warm_up() -> None:
    """Load (or compile) the compiled functions now, on a tiny state, so that a timing that
    follows does not include numba's first call in the process (0.1 to 0.5 s loading its cache,
    a few seconds compiling). Loading them in a background thread during the MD was tried and
    measured: it cost more than it hid (the thread takes the GIL from the Python between the
    frame runs), so the pipeline does not."""
    x = np.array([[1.0, 1.0], [2.0, 1.5], [7.0, 6.0]])
    v = np.zeros((3, 2))
    box = np.array([13.0, 13.0])
    lucy_sums(x, v, box, 6.0, 5.0 / (math.pi * 36.0))
    grid_sums(x, v, box, 6.0, 5.0 / (math.pi * 36.0), 2, 2)
