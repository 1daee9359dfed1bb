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


# ------------------------------------------------------------------------------------------------
# reading: MDAnalysis's LAMMPS dump reader, with the atom block parsed in one numpy call

from MDAnalysis.coordinates.LAMMPS import DumpReader as _DumpReader  # noqa: E402
from MDAnalysis.lib import mdamath  # noqa: E402


class FastDumpReader(_DumpReader):
    """MDAnalysis's LAMMPS ``DumpReader`` (format ``"PYSPAMDUMP"``) for dumps with the columns
    ``id x y z vx vy vz`` (any order, others ignored), the atom block parsed by one
    :func:`numpy.loadtxt` call instead of a Python loop over lines.

    Everything else is MDAnalysis's: the frame offsets, ``Universe``, the Timestep (float32
    positions and velocities, parsed as float64 and rounded once, then shifted to the box's
    origin, as the stock reader does: the same numbers, tested), the box convention, the parallel
    backends. On the default scene's dump
    (4096 atoms) a frame takes about 6 ms here against 37 ms with the stock reader, which would
    otherwise cost more than the analysis itself.
    """

    format = "PYSPAMDUMP"

    def _read_next_timestep(self):
        f = self._file
        ts = self.ts
        ts.frame += 1
        if ts.frame >= len(self):
            raise EOFError
        f.readline()  # ITEM: TIMESTEP
        step = int(f.readline())
        ts.data["step"] = step
        ts.data["time"] = step * ts.dt
        f.readline()  # ITEM: NUMBER OF ATOMS
        n = int(f.readline())
        if n != self.n_atoms:
            raise ValueError("Number of atoms in trajectory changed this is not supported in "
                             "MDAnalysis")
        if len(f.readline().split()) == 9:  # ITEM: BOX BOUNDS xy xz yz ...: as the stock reader
            xlo_b, xhi_b, xy = map(float, f.readline().split())
            ylo_b, yhi_b, xz = map(float, f.readline().split())
            zlo, zhi, yz = map(float, f.readline().split())
            xlo = xlo_b - min(0.0, xy, xz, xy + xz)
            xhi = xhi_b - max(0.0, xy, xz, xy + xz)
            ylo = ylo_b - min(0.0, yz)
            yhi = yhi_b - max(0.0, yz)
            box = np.array([[xhi - xlo, 0.0, 0.0], [xy, yhi - ylo, 0.0], [xz, yz, zhi - zlo]])
            ts.dimensions = mdamath.triclinic_box(*box)
        else:
            xlo, xhi = map(float, f.readline().split())
            ylo, yhi = map(float, f.readline().split())
            zlo, zhi = map(float, f.readline().split())
            ts.dimensions = xhi - xlo, yhi - ylo, zhi - zlo, 90.0, 90.0, 90.0
        attrs = f.readline().split()[2:]  # ITEM: ATOMS ...
        try:
            cols = [attrs.index(c) for c in COLUMNS]
        except ValueError:
            raise ValueError(f"the dump's columns {' '.join(attrs)} lack some of "
                             f"{' '.join(COLUMNS)}") from None
        lines = [f.readline() for _ in range(n)]
        table = np.loadtxt(lines, dtype=np.float64, ndmin=2)
        if table.shape != (n, len(attrs)):
            raise ValueError(f"frame {ts.frame}: expected {n} rows of {len(attrs)} numbers")
        ids = table[:, cols[0]]
        if not np.array_equal(ids, np.rint(ids)):
            raise ValueError(f"frame {ts.frame}: atom ids are not integers")
        rows = table[np.argsort(ids.astype(np.int64), kind="stable")]  # in id order
        ts.positions = rows[:, cols[1:4]].astype(np.float32)
        ts.positions -= np.array([xlo, ylo, zlo])[None, :]  # to the origin, as the stock reader
        ts.has_velocities = True
        ts.velocities = rows[:, cols[4:7]].astype(np.float32)
        return ts
