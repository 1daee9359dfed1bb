"""Benchmark: the embedded-atom table against the pair table on the same 2D rho^2 scene (issue 14).

The paper's gas P = rho^2/2 can run in LAMMPS either as the pair potential phi = m D^2 w
(``pair_style table``, pyspam's default) or, like every other equation of state, as the EAM system
with f = m w and F(rho_bar) = m u(rho_bar + m w(0)) (``pair_style eam/alloy``, ``--pair eam``).
Both are exact forms of the same forces; this measures what EAM costs. Side by side in one run,
alternating, one core: a velocity-Verlet loop of a warm lattice (LAMMPS's own loop time per
atom-step, no dumps) and the whole ``pyspam expand --quiet`` process. Prints machine, versions, a
markdown table of medians (and ranges), and the ratio EAM / table. Usage:

    OMP_NUM_THREADS=1 python benchmarks/eam_cost.py [--side 64] [--steps 400] [--repeats 3]
"""

from __future__ import annotations

import argparse
import os
import platform
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from pyspam.eos import make_eos
from pyspam.kernels import Lucy
from pyspam.lammps_engine import LammpsSession, lammps_version, setup_commands
from pyspam.pair_spec import EamSpec, TableSpec
from pyspam.scenes import square_lattice


def loop_time(pair, side: int, steps: int, workdir: Path) -> float:
    """Seconds per atom-step of a velocity-Verlet loop of a jittered lattice filling its box."""
    x = square_lattice(side, 1.0, 0.5)
    x += np.random.default_rng(1).uniform(-0.2, 0.2, x.shape)
    v = np.random.default_rng(2).normal(0.0, 0.3, x.shape)
    box = np.full(2, float(side))
    with LammpsSession(workdir) as s:
        s.commands(setup_commands(workdir, x % side, v, [0, 0], box, pair))
        s.commands(["neighbor 1.0 bin", "neigh_modify every 1 delay 0 check yes",
                    "timestep 0.05", "fix 1 all nve", "thermo 0", "run 10"])
        t = time.perf_counter()
        s.command(f"run {steps} pre no post no")
        wall = time.perf_counter() - t
    return wall / (steps * len(x))


def whole_process(extra, out: Path) -> float:
    t = time.perf_counter()
    subprocess.run([sys.executable, "-m", "pyspam.cli", "expand", "--quiet", "--force",
                    "--out", str(out), *extra], check=True, capture_output=True)
    return time.perf_counter() - t


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--side", type=int, default=64)
    ap.add_argument("--steps", type=int, default=400)
    ap.add_argument("--repeats", type=int, default=3)
    args = ap.parse_args()
    k = Lucy(6.0)
    pairs = {"table": TableSpec(k), "eam": EamSpec(k, make_eos("ideal"))}
    loops = {name: [] for name in pairs}
    procs = {name: [] for name in pairs}
    print(f"# {platform.node()} {platform.machine()}, {os.cpu_count()} cores, Python "
          f"{platform.python_version()}, LAMMPS {lammps_version()}, OMP_NUM_THREADS="
          f"{os.environ.get('OMP_NUM_THREADS', 'unset')}, load {os.getloadavg()[0]:.2f} at start")
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        whole_process([], tmp / "warm")  # numba's compile cache and the disk, once
        for r in range(args.repeats):
            for name, pair in pairs.items():
                loops[name].append(loop_time(pair, args.side, args.steps, tmp / f"{name}-{r}"))
                extra = [] if name == "table" else ["--pair", "eam"]
                procs[name].append(whole_process(extra, tmp / f"run-{name}-{r}"))
    print(f"# load {os.getloadavg()[0]:.2f} at the end; N = {args.side**2}, h = 6, "
          f"{args.steps} steps, {args.repeats} alternating repeats, medians (min-max)\n")
    print("| pair | loop (us/atom-step) | whole `pyspam expand --quiet` (s) |")
    print("|---|---|---|")
    for name in pairs:
        lo, pr = loops[name], procs[name]
        print(f"| {name} | {statistics.median(lo) * 1e6:.3f} ({min(lo) * 1e6:.3f}-"
              f"{max(lo) * 1e6:.3f}) | {statistics.median(pr):.2f} ({min(pr):.2f}-{max(pr):.2f}) |")
    print(f"\nratio eam / table: loop {statistics.median(loops['eam']) / statistics.median(loops['table']):.2f}, "
          f"whole process {statistics.median(procs['eam']) / statistics.median(procs['table']):.2f}")


if __name__ == "__main__":
    main()
