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
        f.readline()  # ITEM: NUMBER OF ATOMS
        n = int(f.readline())
        if n != self.n_atoms:
            raise ValueError("Number of atoms in trajectory changed this is not supported in "
                             "MDAnalysis")
        if len(f.readline().split()) == 9:  # ITEM: BOX BOUNDS xy xz yz ...
            xlo_b, xhi_b, xy = map(float, f.readline().split())
            ylo_b, yhi_b, xz = map(float, f.readline().split())
            zlo, zhi, yz = map(float, f.readline().split())
            bounds, tilt = (xlo_b, xhi_b, ylo_b, yhi_b, zlo, zhi), (xy, xz, yz)
        else:
            bounds = tuple(float(b) for _ in range(3) for b in f.readline().split())
            tilt = None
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
        set_frame(ts, step, bounds, tilt, rows[:, cols[1:4]], rows[:, cols[4:7]])
        return ts


def set_frame(ts, step: int, bounds, tilt, x, v) -> None:
    """Fill the MDAnalysis Timestep ``ts`` with one frame, as :class:`FastDumpReader` does from
    a text dump (the stock reader's conventions): ``bounds`` xlo xhi ylo yhi zlo zhi (the
    bounding box if ``tilt``, xy xz yz, is given: a triclinic cell), ``x`` and ``v`` (N, 3)
    float64 in id order, rounded once to float32; the positions shifted to the box's origin.

    The analysis process fills its Timesteps from the run's binary frames through this
    (:mod:`pyspam.analysis_worker`): the same doubles as the text dump's ``%.17g`` digits (and
    its box's ``%.16e``), which parse back to them exactly, so the same float32 numbers as
    reading that text back (tested), without parsing it."""
    xlo, xhi, ylo, yhi, zlo, zhi = (float(b) for b in bounds)
    if tilt is not None:  # from the bounding box to the cell, as the stock reader
        xy, xz, yz = (float(t) for t in tilt)
        xlo -= min(0.0, xy, xz, xy + xz)
        xhi -= max(0.0, xy, xz, xy + xz)
        ylo -= min(0.0, yz)
        yhi -= max(0.0, yz)
        box = np.array([[xhi - xlo, 0.0, 0.0], [xy, yhi - ylo, 0.0], [xz, yz, zhi - zlo]])
        ts.dimensions = mdamath.triclinic_box(*box)
    else:
        ts.dimensions = xhi - xlo, yhi - ylo, zhi - zlo, 90.0, 90.0, 90.0
    ts.data["step"] = step
    ts.data["time"] = step * ts.dt
    ts.positions = np.asarray(x).astype(np.float32)
    ts.positions -= np.array([xlo, ylo, zlo])[None, :]  # to the origin, as the stock reader
    ts.has_velocities = True
    ts.velocities = np.asarray(v).astype(np.float32)
