"""Storage layer, trajectories, reading: MDAnalysis's LAMMPS dump reader, with the atom block
parsed in one numpy call (the format is :mod:`pyspam.dump`'s)."""

from __future__ import annotations

import numpy as np
from MDAnalysis.coordinates.LAMMPS import DumpReader as _DumpReader
from MDAnalysis.lib import mdamath

from .dump import COLUMNS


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
