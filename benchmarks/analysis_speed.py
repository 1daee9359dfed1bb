"""Benchmark: seconds per frame of the SPAM analysis against N, pair search, particle fields and
grid apart, on the dense initial frame of the free expansion (the costliest: about 56 pairs per
particle). One core. Prints machine, versions and load. Usage:

    OMP_NUM_THREADS=1 python benchmarks/analysis_speed.py [--sides 64 128 256]
"""

from __future__ import annotations

import argparse
import os
import platform
import time

import numpy as np
import scipy

from pyspam.analysis import grid_fields, particle_fields, particle_pairs, wrap
from pyspam.scenes import FreeExpansion


def best(f, repeats=3):
    out = []
    for _ in range(repeats):
        t = time.perf_counter()
        f()
        out.append(time.perf_counter() - t)
    return min(out)


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sides", type=int, nargs="+", default=[64, 128, 256])
    args = ap.parse_args()
    print(f"machine: {platform.node()} {platform.machine()}, python {platform.python_version()}, "
          f"numpy {np.__version__}, scipy {scipy.__version__}, load {os.getloadavg()[0]:.2f}")
    print("| N | pairs (s) | particle fields incl. pairs (s) | grid fields, spacing 1 (s) |")
    print("|---|---|---|---|")
    for side in args.sides:
        sc = FreeExpansion(side=side)
        st = sc.initial_state()
        x, v, box, k = st.x - st.box_lo, st.v, st.box, sc.kernel
        tp = best(lambda: particle_pairs(wrap(x, box), box, k.h))
        tf = best(lambda: particle_fields(x, v, box, k))
        tg = best(lambda: grid_fields(x, v, box, k, 1.0))
        print(f"| {sc.n} | {tp:.3f} | {tf:.3f} | {tg:.3f} |", flush=True)


if __name__ == "__main__":
    main()
