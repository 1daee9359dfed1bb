"""Benchmark (issue 17): what each of the pipeline's additions costs LAMMPS itself.

The bare input of a default run (``benchmarks/overhead.py`` writes it: the run's own commands
without outputs and checks, one ``run``) in a fresh process per variant, plus one addition each:
``chunks`` (``run 0`` then 40 runs of 128 steps, each with its set-up, as the pipeline's frames),
``dump`` (the text dump at %.17g every 128 steps), ``restart`` (with chunks: a restart file after
each), ``pairwrite`` (the table check), ``guard`` (the energy guard, fix halt every 10 steps),
``keguard`` (a guard on the kinetic energy alone, every 10 steps), ``all`` (chunks, dump, thermo,
restart files and the per-frame velocity gather, as the pipeline until session 10), and ``inrun``
(the pipeline's chunks since session 10: ``run 0``, ``run 128``, then runs of 128 steps without a
set-up, ``pre no``, LAMMPS writing a restart file in the run every 128 steps). Variants run
interleaved, ``--repeats`` rounds; LAMMPS's own loop time (in-process ``perf_counter`` around the
run commands) and the sum of its Pair and Output times from the log are printed, and the 1-minute
load before each.

Usage::

    python benchmarks/overhead.py --keep /tmp/ovh --pairs 1   # writes /tmp/ovh/bare/bare.in
    python benchmarks/lammps_variants.py /tmp/ovh/bare [--repeats 3] [--variants one guard ...]
"""

from __future__ import annotations

import argparse
import os
import re
import statistics
import subprocess
import sys
from pathlib import Path

CHILD = r"""
import ctypes, importlib.metadata, sys, time
for f in importlib.metadata.files("mpich") or ():
    if str(f).endswith("libmpi.so.12"):
        ctypes.CDLL(str(f.locate()), mode=ctypes.RTLD_GLOBAL)
import numpy as np
from lammps import lammps
v = sys.argv[1]
base = open("bare.in").read().splitlines()
steps = int(base.pop().split()[1])
lmp = lammps(cmdargs=["-screen", "none", "-nocite", "-log", f"log.{v}"])
for line in base:
    lmp.command(line)
if v in ("dump", "all"):
    lmp.command("dump trajectory all custom 128 traj.part id x y z vx vy vz")
    lmp.command("dump_modify trajectory sort id format float %.17g")
if v == "all":
    lmp.command("thermo_style custom step pe ke press")
    lmp.command("thermo_modify norm no format float %.17g")
    lmp.command("thermo 128")
if v == "pairwrite":
    lmp.command("pair_write 1 1 40000 r 1e-06 5.999999994 table_check.txt LUCY")
if v == "guard":
    lmp.command("thermo_modify norm no")
    lmp.command("variable e_drift equal abs((pe+ke+90.541478736722681)/2048.000010198467-1.0)")
    lmp.command('variable unstable equal "v_e_drift > 0.01 || v_e_drift != v_e_drift"')
    lmp.command("fix guard all halt 10 v_unstable > 0.5 error soft message no")
if v == "keguard":
    lmp.command('variable hot equal "ke > 1977.9385315637292 || ke != ke"')
    lmp.command("fix guard all halt 10 v_hot > 0.5 error soft message no")
t0 = time.perf_counter()
if v in ("chunks", "restart", "all"):
    lmp.command("run 0")
    for k in range(steps // 128):
        lmp.command("run 128")
        if v in ("restart", "all"):
            lmp.command(f"write_restart r{k % 2}.restart")
        if v == "all":
            n = lmp.extract_setting("nlocal")
            ids = np.array(lmp.numpy.extract_atom("id")[:n])
            vel = np.array(lmp.numpy.extract_atom("v")[:n, :2])[np.argsort(ids)]
            lmp.get_thermo("pe"), lmp.get_thermo("ke")
elif v == "inrun":
    lmp.command("restart 128 r1.restart r0.restart")
    lmp.command("run 0")
    lmp.command("write_restart r0.restart")
    for k in range(steps // 128):
        lmp.command("run 128" + (" pre no" if k else ""))
else:
    lmp.command(f"run {steps}")
print(time.perf_counter() - t0)
"""
VARIANTS = ("one", "chunks", "dump", "restart", "pairwrite", "guard", "keguard", "all", "inrun")
PART = re.compile(r"^(Pair|Output)\s*\|\s*[0-9.eE+-]+\s*\|\s*([0-9.eE+-]+)", re.M)


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("bare_dir", help="directory with bare.in, initial.data and lucy.table")
    p.add_argument("--repeats", type=int, default=3)
    p.add_argument("--variants", nargs="+", default=list(VARIANTS), choices=VARIANTS)
    args = p.parse_args(argv)
    d = Path(args.bare_dir)
    env = dict(os.environ, OMP_NUM_THREADS="1")
    rows = {v: [] for v in args.variants}
    for _ in range(args.repeats):
        for v in args.variants:
            load = os.getloadavg()[0]
            out = subprocess.run([sys.executable, "-c", CHILD, v], cwd=d, env=env, check=True,
                                 capture_output=True, text=True).stdout
            parts = {}
            for name, t in PART.findall((d / f"log.{v}").read_text()):
                parts[name] = parts.get(name, 0.0) + float(t)
            rows[v].append((float(out.split()[-1]), parts.get("Pair", 0.0),
                            parts.get("Output", 0.0), load))
    print("| variant | run commands (s), median (range) | Pair (s) | Output (s) | load |")
    print("|---|---|---|---|---|")
    for v, r in rows.items():
        wall = [x[0] for x in r]
        print(f"| {v} | {statistics.median(wall):.3f} ({min(wall):.3f}-{max(wall):.3f}) | "
              f"{statistics.median(x[1] for x in r):.3f} | {statistics.median(x[2] for x in r):.3f}"
              f" | {min(x[3] for x in r):.2f}-{max(x[3] for x in r):.2f} |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
