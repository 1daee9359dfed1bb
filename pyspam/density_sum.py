"""Kernel and space layer: the SPAM density sum of :func:`pyspam.fastsum.lucy_sums` in numpy, in
the same order, so the same bits.

A 2D block's initial state needs the lattice's densities (its velocities are scaled to the total
energy, :meth:`pyspam.scenes.FreeExpansion.initial_state`). The compiled sums give them in a few
milliseconds, but importing numba and loading its kernels in a fresh process takes 0.4-0.6 s
(numba's first call imports scipy.linalg for its BLAS check: 0.15 s of it), and the run waited
for that before LAMMPS could start (issue 17). This is the same sum without numba: the same cell
list, the same pairs visited in the same order, each particle's partial sums accumulated as the
compiled loop does (one running sum per neighbour cell, added to the particle's total in the
loop's order, the self term last), vectorised over particles. Equal to ``lucy_sums(...)[0][:, 0]``
bit for bit (tested on lattices, random and dense states, small and large boxes); for 2D
rectangular boxes only (the hexagonal cell and 3D take the compiled or pair-list sums).
"""

from __future__ import annotations

import numpy as np

from .errors import ParameterError
from .space import Box

#: above this many particles the compiled sums in the analysis process are ready first: this
#: takes 0.02 s at N = 4096, 0.1 s at 16384 and grows like N (the compiled sums 0.003 s and 0.014
#: s, after the 0.4-0.6 s numba needs to load), measured here
NUMPY_MAX_N = 32768


def _offsets(n: int) -> list[int]:
    """``pyspam.fastsum._neighbour_offsets``: distinct cell offsets, fewer when n < 3."""
    return [-1, 0, 1] if n >= 3 else [0, 1] if n == 2 else [0]


def lattice_density(x, box, kernel, m: float = 1.0) -> np.ndarray:
    """The SPAM density at every particle, ``m sum_j w(r_ij)``, bit for bit what
    :func:`pyspam.fields.particle_fields` gives (``["rho"]``) for the same ``x`` (N, 2) relative
    to the box's lower corner and rectangular periodic ``box`` (2,), each side wider than 2h."""
    box = np.asarray(box, dtype=np.float64)[:2]
    h = float(kernel.h)
    if box.size != 2 or not np.all(np.isfinite(box)) or np.any(box <= 2.0 * h):
        raise ParameterError("box", f"wider than 2h = {2 * h:g} in x and y", tuple(box.tolist()))
    xw = np.ascontiguousarray(Box(box).wrap(x))
    return m * lucy_density_sums(xw, box, h, float(kernel.w0))


def lucy_density_sums(x, box, h: float, w0: float) -> np.ndarray:
    """``sum_j w(r_ij)`` at every particle (self term included), as ``lucy_sums`` computes it.

    ``x`` (N, 2) float64 in ``[0, box)``, ``box`` (2,) with both sides > 2h, Lucy's w with range
    ``h`` and ``w0 = w(0)``.
    """
    x = np.ascontiguousarray(x, dtype=np.float64)
    n = len(x)
    lx, ly = float(box[0]), float(box[1])
    h2 = h * h
    ncx, ncy = max(1, int(lx // h)), max(1, int(ly // h))
    # the cell list: cells in x-major order, particles in each cell in index order
    cx = np.minimum((x[:, 0] / lx * ncx).astype(np.int64), ncx - 1)
    cy = np.minimum((x[:, 1] / ly * ncy).astype(np.int64), ncy - 1)
    cell = cx * ncy + cy
    order = np.argsort(cell, kind="stable")
    counts = np.bincount(cell, minlength=ncx * ncy)
    start = np.concatenate([[0], np.cumsum(counts)])
    xs = x[order]
    a_ci, a_cj = cx[order], cy[order]
    fixed = ncx >= 3 and ncy >= 3
    rows = np.arange(n)
    total = np.zeros(n)  # per particle, in cell order
    for ox in _offsets(ncx):
        for oy in _offsets(ncy):
            sx = np.where(a_ci + ox < 0, -lx, np.where(a_ci + ox >= ncx, lx, 0.0)) if fixed else 0.0
            sy = np.where(a_cj + oy < 0, -ly, np.where(a_cj + oy >= ncy, ly, 0.0)) if fixed else 0.0
            nb = ((a_ci + ox) % ncx) * ncy + (a_cj + oy) % ncy
            b0, cnt = start[nb], counts[nb]
            xi, yi = xs[:, 0] - sx, xs[:, 1] - sy
            s = np.zeros(n)
            for k in range(int(cnt.max(initial=0))):  # the k-th particle of each neighbour cell
                inside = k < cnt
                b = np.where(inside, b0 + k, 0)
                dx = xi - xs[b, 0]
                dy = yi - xs[b, 1]
                if not fixed:
                    dx -= lx * np.rint(dx / lx)
                    dy -= ly * np.rint(dy / ly)
                r2 = dx * dx + dy * dy
                take = inside & (r2 < h2) & (b != rows)
                q = np.sqrt(np.where(take, r2, 0.0)) / h
                p = 1.0 - q
                w = w0 * (1.0 + 3.0 * q) * p * p * p  # pyspam.kernels.lucy_weight's order
                s = np.where(take, s + w, s)
            total += s
    out = np.empty(n)
    out[order] = total
    out += w0
    return out
