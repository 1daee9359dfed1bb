"""Benchmark: error and cost of the ways LAMMPS can evaluate the Lucy potential (h = 6).

For each pair style (table linear/spline at several sizes, and the exact Lepton formula): the
maximum force error (of F_max) and energy error (of phi(0)) from LAMMPS's own pair_write against the
analytic form, and the cost of 200 velocity-Verlet steps of a warm N = 4096 lattice, side by side in
one run, as a ratio to the default table. Prints machine and versions. Usage:

    python benchmarks/table_error.py [--steps 200]
"""

from __future__ import annotations

import argparse
import platform
import tempfile
import time
from pathlib import Path

import numpy as np

from pyspam.kernels import Lucy
from pyspam.lammps_engine import LammpsSession, lammps_version, setup_commands
from pyspam.pair_spec import LeptonSpec, TableSpec


def measure(pair, steps: int, workdir: Path):
    side = 64
    g = np.arange(side) + 0.5
    gx, gy = np.meshgrid(g, g, indexing="ij")
    x = np.column_stack([gx.ravel(), gy.ravel()])
    v = np.random.default_rng(1).normal(0, 0.3, x.shape)
    with LammpsSession(workdir) as s:
        s.commands(setup_commands(workdir, x, v, [0, 0], [side, side], pair))
        s.commands(["neighbor 1.0 bin", "neigh_modify every 1 delay 0 check yes",
                    "timestep 0.05", "fix 1 all nve", "thermo 0", "run 20"])
        t = time.perf_counter()
        s.command(f"run {steps}")
        wall = time.perf_counter() - t
    err = pair.measured_error(workdir)
    return err["table_force_error"], err["table_energy_error"], wall / steps / len(x) * 1e6


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=200)
    args = ap.parse_args()
    k = Lucy(6.0)
    pairs = [TableSpec(k, style=s, n=n) for s in ("linear", "spline") for n in (2000, 20000, 100000)]
    pairs.append(LeptonSpec(k))
    print(f"# {platform.node()} {platform.processor() or platform.machine()}, python "
          f"{platform.python_version()}, LAMMPS {lammps_version()}, numpy {np.__version__}")
    print(f"{'pair style':<22} {'force err':>10} {'energy err':>10} {'us/atom-step':>13} {'ratio':>6}")
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for p in pairs:
            d = Path(tmp) / p.name
            d.mkdir()
            rows.append((p, *measure(p, args.steps, d)))
    base = next(r[3] for r in rows if r[0] == TableSpec(k))
    for p, fe, ee, us in rows:
        print(f"{p.pair_style:<22} {fe:10.2e} {ee:10.2e} {us:13.3f} {us / base:6.2f}")


if __name__ == "__main__":
    main()
