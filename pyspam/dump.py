"""Storage layer, trajectories: the one LAMMPS text-dump format every engine writes.

Columns ``id x y z vx vy vz`` (``z`` and ``vz`` are zero: MDAnalysis's LAMMPS reader needs them even
in 2D), atoms sorted by id, floats at full double precision (``%.17g``), the plain 9-line header that
MDAnalysis parses. The LAMMPS engine asks LAMMPS for exactly this format
(``dump_modify sort id format float %.17g``); other engines write it with :func:`write_frame`.
"""

from __future__ import annotations

import numpy as np

COLUMNS = ("id", "x", "y", "z", "vx", "vy", "vz")
FLOAT_FORMAT = "%.17g"
#: z bounds of a 2D LAMMPS box (LAMMPS's own default for ``dimension 2``)
Z_BOUNDS = (-0.5, 0.5)


def write_frame(fh, step: int, box_lo, box_hi, x, v, ids=None) -> None:
    """Append one frame to an open text file ``fh``.

    Parameters
    ----------
    fh : text file
        Open for writing.
    step : int
        MD step number of the frame.
    box_lo, box_hi : array_like, shape (2,)
        Lower and upper box bounds in x and y (lattice spacings).
    x, v : ndarray, shape (N, 2)
        Positions (lattice spacings) and velocities (lattice spacing per time unit).
    ids : ndarray of int, shape (N,), optional
        Atom ids; default ``1..N`` in row order. Rows are written sorted by id.
    """
    x = np.asarray(x, dtype=np.float64)
    v = np.asarray(v, dtype=np.float64)
    n = x.shape[0]
    if x.shape != (n, 2) or v.shape != (n, 2):
        raise ValueError(f"x and v must have shape (N, 2), got {x.shape} and {v.shape}")
    ids = np.arange(1, n + 1) if ids is None else np.asarray(ids)
    order = np.argsort(ids, kind="stable")
    fh.write(f"ITEM: TIMESTEP\n{int(step)}\nITEM: NUMBER OF ATOMS\n{n}\n")
    fh.write("ITEM: BOX BOUNDS pp pp pp\n")
    for lo, hi in zip(box_lo, box_hi):
        fh.write(f"{float(lo):.17g} {float(hi):.17g}\n")
    fh.write(f"{Z_BOUNDS[0]:.17g} {Z_BOUNDS[1]:.17g}\n")
    fh.write("ITEM: ATOMS " + " ".join(COLUMNS) + "\n")
    table = np.zeros((n, 7))
    table[:, 0] = ids[order]
    table[:, 1:3] = x[order]
    table[:, 4:6] = v[order]
    np.savetxt(fh, table, fmt=["%d"] + [FLOAT_FORMAT] * 6)
