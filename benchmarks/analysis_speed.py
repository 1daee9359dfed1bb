"""Benchmark: seconds per frame of the SPAM analysis against N, side by side in one run.

For each N, on the dense initial frame of the free expansion (the costliest: about 56 pairs per
particle), one core:

* particle fields (densities, <v>, <v^2>): the compiled cell-list sums (``particle_fields``,
  pyspam.fastsum) against the numpy reference (``particle_fields_pairs``: scipy cKDTree pairs,
  then ``np.bincount``), and the reference's pair search alone;
* grid fields at spacing 1: compiled against ``grid_fields_numpy``;
* reading one frame of a dump written at full precision: pyspam's ``FastDumpReader`` against
  MDAnalysis's stock ``DumpReader`` (both through an MDAnalysis Universe);
* the whole per-frame analysis (``frame_quantities``: fields, energies, S_lab, S_lag, S_grid).

Best of ``--repeats`` (the machine is shared: compare the columns of one row, which ran
interleaved, rather than absolute seconds). Prints machine, versions and load. Usage:

    OMP_NUM_THREADS=1 python benchmarks/analysis_speed.py [--sides 64 128 256 512] [--repeats 3]
"""

from __future__ import annotations

import argparse
import os
import platform
import tempfile
import time
import warnings
from pathlib import Path

import MDAnalysis as mda
import numba
import numpy as np
import scipy

from pyspam import fastsum
from pyspam.analysis import (frame_quantities, grid_fields, grid_fields_numpy, open_dump,
                             particle_fields, particle_fields_pairs, particle_pairs, wrap)
from pyspam.dump import write_frame
from pyspam.scenes import FreeExpansion


def best(f, repeats):
    out = []
    for _ in range(repeats):
        t = time.perf_counter()
        f()
        out.append(time.perf_counter() - t)
    return min(out)


def read_first(path, stock: bool):
    if stock:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            u = mda.Universe(str(path), format="LAMMPSDUMP", topology_format="LAMMPSDUMP",
                             dt=0.05)
    else:
        u = open_dump(path, dt=0.05)
    return lambda: u.trajectory[0]


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sides", type=int, nargs="+", default=[64, 128, 256, 512])
    ap.add_argument("--repeats", type=int, default=3)
    args = ap.parse_args()
    print(f"machine: {platform.node()} {platform.machine()}, {os.cpu_count()} cores, python "
          f"{platform.python_version()}, numpy {np.__version__}, scipy {scipy.__version__}, "
          f"numba {numba.__version__}, MDAnalysis {mda.__version__}, "
          f"load {os.getloadavg()[0]:.2f}")
    fastsum.warm_up()
    print("| N | fields compiled (s) | fields numpy (s) | ratio | pair search alone (s) | "
          "grid compiled (s) | grid numpy (s) | ratio | read fast (s) | read stock (s) | ratio | "
          "whole frame (s) | load |")
    print("|" + "---|" * 13)
    for side in args.sides:
        sc = FreeExpansion(side=side)
        st = sc.initial_state()
        x, v, box, k = st.x - st.box_lo, st.v, st.box, sc.kernel
        r = args.repeats
        tf = best(lambda: particle_fields(x, v, box, k), r)
        tn = best(lambda: particle_fields_pairs(x, v, box, k), r)
        tp = best(lambda: particle_pairs(wrap(x, box), box, k.h), r)
        tg = best(lambda: grid_fields(x, v, box, k, 1.0), r)
        tgn = best(lambda: grid_fields_numpy(x, v, box, k, 1.0), r)
        with tempfile.TemporaryDirectory() as d:
            path = Path(d) / "frame.lammpstrj"
            with open(path, "w") as fh:
                write_frame(fh, 0, st.box_lo, st.box_hi, st.x, st.v)
            trf = best(read_first(path, stock=False), r)
            trs = best(read_first(path, stock=True), r)
        tq = best(lambda: frame_quantities(x, v, box, k, grid_spacing=1.0), r)
        print(f"| {sc.n} | {tf:.4f} | {tn:.4f} | {tn / tf:.1f} | {tp:.4f} | {tg:.4f} | "
              f"{tgn:.4f} | {tgn / tg:.1f} | {trf:.4f} | {trs:.4f} | {trs / trf:.1f} | {tq:.4f} | "
              f"{os.getloadavg()[0]:.2f} |", flush=True)


if __name__ == "__main__":
    main()
