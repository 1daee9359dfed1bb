"""Benchmark: one force evaluation and one velocity-Verlet step, numpy SPAM engine against LAMMPS.

Same configuration for both (the free-expansion initial state: an L x L lattice in a 2L x 2L
periodic box, h = 6, dt = 0.05, neighbour skin 1.0), one core each, side by side in one run, at
N = 1024, 4096, 16384. LAMMPS's force time is the "Pair" line of its own timing breakdown; the
step time is the wall time of a steady run over the number of steps (neighbour rebuilds included in
both engines). Prints machine and versions and a markdown table. Usage:

    OMP_NUM_THREADS=1 python benchmarks/engines.py [--steps 100] [--sides 32 64 128]
"""

from __future__ import annotations

import argparse
import platform
import re
import tempfile
import time
from pathlib import Path

import numpy as np

from pyspam import numpy_engine as ne
from pyspam.eos import IsomorphicIdealGas
from pyspam.lammps_engine import LOG_FILE, LammpsSession, lammps_version, setup_commands
from pyspam.scenes import FreeExpansion
from pyspam.pair_spec import TableSpec


def bench_lammps(st, kernel, steps, workdir):
    with LammpsSession(workdir) as s:
        s.commands(setup_commands(workdir, st.x, st.v, st.box_lo, st.box_hi, TableSpec(kernel)))
        s.commands(["neighbor 1.0 bin", "neigh_modify every 1 delay 0 check yes",
                    "timestep 0.05", "fix 1 all nve", "thermo 0", "run 10"])
        t = time.perf_counter()
        s.command(f"run {steps}")
        wall = time.perf_counter() - t
    log = (Path(workdir) / LOG_FILE).read_text()
    pair = float(re.findall(r"^Pair\s*\|\s*([0-9.eE+-]+)", log, re.M)[-1])
    return pair / steps, wall / steps


def bench_numpy(st, kernel, steps):
    x0 = st.x - st.box_lo
    force = ne.SpamForce(st.box, kernel, IsomorphicIdealGas(), skin=1.0)
    state = ne.init_state(x0, st.v, force)
    for _ in range(10):
        state = ne.verlet_step(state, 0.05, force)
    nbrs = force.neighbours(state.x)
    reps = []
    for _ in range(5):
        t = time.perf_counter()
        ne.spam_accelerations(state.x, st.box, kernel, force.eos, 1.0, nbrs)
        reps.append(time.perf_counter() - t)
    t = time.perf_counter()
    for _ in range(steps):
        state = ne.verlet_step(state, 0.05, force)
    return min(reps), (time.perf_counter() - t) / steps


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=100)
    ap.add_argument("--sides", type=int, nargs="+", default=[32, 64, 128])
    args = ap.parse_args()
    print(f"machine: {platform.node()}, {platform.machine()}, python {platform.python_version()}, "
          f"numpy {np.__version__}, LAMMPS {lammps_version()}")
    print("| N | numpy force (ms) | LAMMPS force (ms) | ratio | numpy step (ms) | LAMMPS step (ms) | ratio |")
    print("|---|---|---|---|---|---|---|")
    with tempfile.TemporaryDirectory() as tmp:
        for side in args.sides:
            scene = FreeExpansion(side=side)
            st = scene.initial_state()
            fl, sl = bench_lammps(st, scene.kernel, args.steps, Path(tmp) / f"L{side}")
            fn, sn = bench_numpy(st, scene.kernel, args.steps)
            print(f"| {scene.n} | {fn * 1e3:.2f} | {fl * 1e3:.2f} | {fn / fl:.1f} | "
                  f"{sn * 1e3:.2f} | {sl * 1e3:.2f} | {sn / sl:.1f} |", flush=True)


if __name__ == "__main__":
    main()
