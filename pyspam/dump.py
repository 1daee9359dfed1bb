"""Storage layer, trajectories: the one LAMMPS text-dump format every engine writes.

Columns ``id x y z vx vy vz`` (``z`` and ``vz`` are zero: MDAnalysis's LAMMPS reader needs them even
in 2D), atoms sorted by id, floats at full double precision (``%.17g``), the plain 9-line header that
MDAnalysis parses. The LAMMPS engine asks LAMMPS for exactly this format
(``dump_modify sort id format float %.17g``); other engines write it with :func:`write_frame`.
Reading is :class:`pyspam.dump_reader.FastDumpReader`, kept apart because it imports MDAnalysis,
which the engines, writing only, do not need (and it imports this module's columns, not the other
way round).
"""

from __future__ import annotations

import numpy as np

COLUMNS = ("id", "x", "y", "z", "vx", "vy", "vz")
FLOAT_FORMAT = "%.17g"
#: z bounds of a 2D LAMMPS box (LAMMPS's own default for ``dimension 2``)
Z_BOUNDS = (-0.5, 0.5)


def write_frame(fh, step: int, box_lo, box_hi, x, v, ids=None, tilt: float = 0.0) -> None:
    """Append one frame to an open text file ``fh``.

    Parameters
    ----------
    fh : text file
        Open for writing.
    step : int
        MD step number of the frame.
    box_lo, box_hi : array_like, shape (2,)
        Lower and upper box bounds in x and y (lattice spacings).
    x, v : ndarray, shape (N, d), d = 1, 2 or 3
        Positions (lattice spacings) and velocities (lattice spacing per time unit); the columns
        a lower dimension lacks are written as 0 and their bounds as :data:`Z_BOUNDS`, as LAMMPS
        does for z in 2D (1D systems are the numpy engine's only).
    ids : ndarray of int, shape (N,), optional
        Atom ids; default ``1..N`` in row order. Rows are written sorted by id.
    tilt : float, optional
        xy tilt of a triclinic cell (``box_hi - box_lo`` then its base and height): written as
        LAMMPS writes it, ``ITEM: BOX BOUNDS xy xz yz`` with the bounding box and the tilts.
    """
    x = np.asarray(x, dtype=np.float64)
    v = np.asarray(v, dtype=np.float64)
    n = x.shape[0]
    dim = x.shape[1] if x.ndim == 2 else 0
    if dim not in (1, 2, 3) or v.shape != x.shape or len(box_lo) != dim:
        raise ValueError(f"x and v must have shape (N, d), d = 1, 2 or 3, and the box as many "
                         f"bounds, got {x.shape}, {v.shape} and {len(box_lo)} bounds")
    ids = np.arange(1, n + 1) if ids is None else np.asarray(ids)
    order = np.argsort(ids, kind="stable")
    fh.write(f"ITEM: TIMESTEP\n{int(step)}\nITEM: NUMBER OF ATOMS\n{n}\n")
    tilt = float(tilt)
    if tilt == 0.0:
        fh.write("ITEM: BOX BOUNDS pp pp pp\n")
        for lo, hi in zip(box_lo, box_hi):
            fh.write(f"{float(lo):.17g} {float(hi):.17g}\n")
        for _ in range(3 - dim):  # the empty directions of a 1D or 2D system, as LAMMPS's 2D
            fh.write(f"{Z_BOUNDS[0]:.17g} {Z_BOUNDS[1]:.17g}\n")
    else:  # LAMMPS's triclinic header: x bounds of the whole cell, then xy, xz = yz = 0
        (xlo, ylo), (xhi, yhi) = box_lo, box_hi
        fh.write("ITEM: BOX BOUNDS xy xz yz pp pp pp\n")
        fh.write(f"{float(xlo) + min(0.0, tilt):.17g} {float(xhi) + max(0.0, tilt):.17g} "
                 f"{tilt:.17g}\n")
        fh.write(f"{float(ylo):.17g} {float(yhi):.17g} 0\n")
        fh.write(f"{Z_BOUNDS[0]:.17g} {Z_BOUNDS[1]:.17g} 0\n")
    fh.write("ITEM: ATOMS " + " ".join(COLUMNS) + "\n")
    table = np.zeros((n, 7))
    table[:, 0] = ids[order]
    table[:, 1:1 + dim] = x[order]
    table[:, 4:4 + dim] = v[order]
    np.savetxt(fh, table, fmt=["%d"] + [FLOAT_FORMAT] * 6)
