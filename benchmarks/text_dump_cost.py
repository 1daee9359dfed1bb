"""Benchmark (issue 17): one text frame written by LAMMPS against the same frame made by pyspam.

A square lattice of ``--side``^2 atoms (default 128^2 = 16384, the scale-out runs' N), displaced
and given velocities at random so that every coordinate needs its 17 digits, is dumped in one
process, alternating, ``--repeats`` times each:

- ``lammps text``: LAMMPS's own ``write_dump ... custom id x y z vx vy vz`` with ``sort id`` and
  ``format float %.17g`` (what the pipeline's serial path writes, on the MD's core);
- ``lammps binary``: the same frame as a binary file (a ``.bin`` name), what the MD's core writes
  when the analysis runs in its own process (``lammps_inputs/dump_frames.in``);
- ``pyspam append``: :class:`pyspam.dump_frames.TextDump` making that binary file the text frame
  (read, checks, :func:`pyspam.text_frame.format_frame`, write), on the analysis's core.

The two text frames are compared byte for byte. Median and range of each, in ms. Usage::

    OMP_NUM_THREADS=1 python benchmarks/text_dump_cost.py [--side 128] [--repeats 7]
"""

from __future__ import annotations

import argparse
import os
import statistics
import tempfile
import time
from pathlib import Path

from pyspam.dump_frames import TextDump
from pyspam.lammps_engine import load_lammps
from pyspam.lammps_session import DUMP_PART


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--side", type=int, default=128)
    ap.add_argument("--repeats", type=int, default=7, help="timed rounds (at least 1)")
    args = ap.parse_args(argv)
    if args.repeats < 1 or args.side < 2:
        ap.error("--repeats must be at least 1 and --side at least 2")
    lmp = load_lammps()(cmdargs=["-log", "none", "-screen", "none", "-nocite"])
    s = args.side
    for c in ("units lj", "dimension 2", "atom_style atomic", "boundary f f p",
              "lattice sq 1.0", f"region box block 0 {s} 0 {s} -0.5 0.5",
              "create_box 1 box", "create_atoms 1 box", "mass 1 1.0",
              "displace_atoms all random 0.3 0.3 0.0 4821", "velocity all create 1.0 9137",
              "pair_style zero 1.0", "pair_coeff * *"):
        lmp.command(c)
    n = lmp.get_natoms()
    times = {"lammps text": [], "lammps binary": [], "pyspam append": []}
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        cols = "id x y z vx vy vz"
        for k in range(args.repeats + 1):  # the first round warms up (numba's cache, the files)
            t = time.perf_counter()
            lmp.command(f"write_dump all custom {tmp}/lammps.txt {cols} "
                        "modify sort id format float %.17g")
            dt_text = time.perf_counter() - t
            t = time.perf_counter()
            lmp.command(f"write_dump all custom {tmp}/frame.bin {cols} modify sort id")
            dt_bin = time.perf_counter() - t
            (tmp / DUMP_PART).unlink(missing_ok=True)
            t = time.perf_counter()
            with TextDump(tmp, 2) as text:
                text.append(tmp / "frame.bin")
            dt_append = time.perf_counter() - t
            same = (tmp / DUMP_PART).read_bytes() == (tmp / "lammps.txt").read_bytes()
            if not same:
                print("the two text frames differ")
                return 1
            if k:
                for key, dt in zip(times, (dt_text, dt_bin, dt_append)):
                    times[key].append(dt * 1e3)
    lmp.close()
    print(f"N = {n}, {args.repeats} repeats, load {os.getloadavg()[0]:.2f}; the text frames are "
          "byte for byte the same")
    for key, ts in times.items():
        print(f"{key:14s} {statistics.median(ts):7.1f} ms ({min(ts):.1f}-{max(ts):.1f})")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
