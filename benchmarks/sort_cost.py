"""Benchmark: what LAMMPS's in-memory atom sorting buys on a mixed state, side by side.

Reads the last checkpoint of a pyspam expand run directory (restart file, lucy.table) and runs
100 steps three times from it: atoms unsorted (``atom_modify sort 0``, pyspam's setting before
session 2), sorted every 50 steps, unsorted again. Usage (one LAMMPS thread):

    OMP_NUM_THREADS=1 python benchmarks/sort_cost.py RUN_DIR

Recorded in benchmarks/RESULTS.md (N = 262144 at t = 1.55 tau, step 31744: 102 s and 99 s unsorted, 16.6 s
sorted).
"""
import json
import sys
import time
from pathlib import Path

from pyspam.kernels import Lucy
from pyspam.lammps_engine import fill_template, load_lammps
from pyspam.pair_spec import TableSpec

run = Path(sys.argv[1])
ck = json.loads((run / "checkpoint.json").read_text())
lammps = load_lammps()
spec = TableSpec(Lucy(6.0))
for label, sort in (("sort 0 (pyspam before session 2)", "0 0.0"), ("sort every 50 steps", "50 0.0"), ("sort 0 again", "0 0.0")):
    l = lammps(cmdargs=["-log", "none", "-screen", "none"])
    l.command(f"read_restart {run / ck['restart_file']}")
    l.command(f"atom_modify sort {sort}")
    for c in fill_template(spec.template, spec.template_values()):
        l.command(c.replace("lucy.table", str(run / "lucy.table")).replace("table_check.txt", "/tmp/tc.txt"))
    for c in ("neighbor 1.0 bin", "neigh_modify every 1 delay 0 check yes", "timestep 0.05", "fix integrate all nve", "thermo 0"):
        l.command(c)
    l.command("run 51")
    t = time.perf_counter(); l.command("run 100 pre no post no"); dt = time.perf_counter() - t
    print(f"{label}: {dt:.2f} s for 100 steps, {dt / 100 / l.get_natoms() * 1e6:.3f} us/atom-step", flush=True)
    l.close()
