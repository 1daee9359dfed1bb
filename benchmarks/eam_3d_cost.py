"""Benchmark: the cost of the 3D embedded-atom run per atom-step against N and h (issue 14).

The 3D free expansion's initial state (an L^3 cube at rho0 in a (2L)^3 box, the monatomic ideal
gas as ``eam/alloy``), one core, LAMMPS's own loop time over a short velocity-Verlet run after a
warm-up, for each L and h; side by side in one run so that the ratios hold on a noisy machine.
Also the neighbours per atom (LAMMPS's own count), which sets the cost. Prints machine, versions
and a markdown table. Usage:

    OMP_NUM_THREADS=1 python benchmarks/eam_3d_cost.py [--sides 8 12 16 24 32] [--hs 4 6]
        [--steps 40]
"""

from __future__ import annotations

import argparse
import os
import platform
import re
import tempfile
import time
from pathlib import Path

from pyspam.lammps_engine import LOG_FILE, LammpsSession, lammps_version, setup_commands
from pyspam.run_options import pair_spec
from pyspam.scenes import FreeExpansion


def measure(side: int, h: float, steps: int, workdir: Path) -> dict:
    scene = FreeExpansion(dim=3, side=side, h=h)
    st = scene.initial_state()
    spec = pair_spec(scene, "eam")
    with LammpsSession(workdir) as s:
        s.commands(setup_commands(workdir, st.x, st.v, st.box_lo, st.box_hi, spec))
        s.commands(["neighbor 1.0 bin", "neigh_modify every 1 delay 0 check yes",
                    "timestep 0.05", "fix 1 all nve", "thermo 0", "run 5"])
        t = time.perf_counter()
        s.command(f"run {steps}")
        wall = time.perf_counter() - t
    log = (Path(workdir) / LOG_FILE).read_text()
    neigh = float(re.findall(r"^Ave neighs/atom = ([0-9.eE+-]+)", log, re.M)[-1])
    return {"N": scene.n, "us_per_atom_step": wall / (steps * scene.n) * 1e6,
            "neighbours": neigh, "s_per_step": wall / steps}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sides", type=int, nargs="+", default=[8, 12, 16, 24, 32])
    ap.add_argument("--hs", type=float, nargs="+", default=[4.0, 6.0])
    ap.add_argument("--steps", type=int, default=40)
    args = ap.parse_args()
    print(f"# {platform.node()} {platform.machine()}, {os.cpu_count()} cores, Python "
          f"{platform.python_version()}, LAMMPS {lammps_version()}, OMP_NUM_THREADS="
          f"{os.environ.get('OMP_NUM_THREADS', 'unset')}, load {os.getloadavg()[0]:.2f} at start")
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for h in args.hs:
            for side in args.sides:
                if side <= h:
                    continue
                r = measure(side, h, args.steps, Path(tmp) / f"h{h:g}-L{side}")
                rows.append((h, side, r))
    print(f"# load {os.getloadavg()[0]:.2f} at the end; {args.steps} steps after 5 of warm-up\n")
    print("| h | L | N | neighbours/atom (half list) | us/atom-step | s/step |")
    print("|---|---|---|---|---|---|")
    for h, side, r in rows:
        print(f"| {h:g} | {side} | {r['N']} | {r['neighbours']:.0f} | "
              f"{r['us_per_atom_step']:.2f} | {r['s_per_step']:.3g} |")


if __name__ == "__main__":
    main()
