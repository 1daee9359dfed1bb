"""Benchmark (issue 17): a sweep of LAMMPS's own settings for the Lucy pair potential.

The MD of a default ``pyspam expand`` (or ``--side``/``--t-end`` given here), as bare LAMMPS runs
it (one ``run``, no dump, no checks: the loop the settings act on), once per variant, each in a
fresh process, variants interleaved over ``--repeats`` rounds. Per variant: LAMMPS's loop time
(median and range over the rounds, and its ratio to the default's in the same round), the
relative energy error at the end (the total SPAM energy, self terms included) and the force
error of the pair table against the analytic force (LAMMPS's own ``pair_write``, as every run
measures it). The defaults pyspam runs with are the first row; a setting is worth changing only
if it is faster in every round with the errors held.

Variants: the neighbour skin, the neighbour check interval (``neigh_modify every``), the atom
sort interval (``atom_modify sort``), ``newton off``, and the table's style and size.

Usage::

    python benchmarks/lammps_settings.py [--side 64] [--t-end 2] [--repeats 3] [--only skin ...]
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path

from pyspam.lammps_engine import fill_template, setup_commands
from pyspam.pair_spec import TableSpec
from pyspam.run_options import NEIGHBOUR_SKIN
from pyspam.scenes import FreeExpansion

CHILD = r"""
import ctypes, importlib.metadata, json, sys, time
for f in importlib.metadata.files("mpich") or ():
    if str(f).endswith("libmpi.so.12"):
        ctypes.CDLL(str(f.locate()), mode=ctypes.RTLD_GLOBAL)
from lammps import lammps
job = json.load(open("job.json"))
lmp = lammps(cmdargs=["-screen", "none", "-nocite", "-log", "log.lammps"])
for line in job["commands"]:
    lmp.command(line)
lmp.command("thermo_style custom step pe ke")
lmp.command("thermo_modify norm no")
lmp.command("run 0")
e0 = lmp.get_thermo("pe") + lmp.get_thermo("ke") + job["e_self"]
t = time.perf_counter()
lmp.command(f"run {job['steps']}")
loop = time.perf_counter() - t
e1 = lmp.get_thermo("pe") + lmp.get_thermo("ke") + job["e_self"]
print(json.dumps({"loop": loop, "energy_error": (e1 - e0) / e0}))
"""

#: name -> (what changes, the kwargs of the variant)
VARIANTS = {
    "default": {},
    "skin 0.5": {"skin": 0.5},
    "skin 0.75": {"skin": 0.75},
    "skin 1.5": {"skin": 1.5},
    "skin 2.0": {"skin": 2.0},
    "every 2": {"every": 2},
    "every 4": {"every": 4},
    "sort 50": {"sort": 50},
    "sort 200": {"sort": 200},
    "sort 1000": {"sort": 1000},
    "newton off": {"newton": "off"},
    "linear 10000": {"table": ("linear", 10000)},
    "linear 40000": {"table": ("linear", 40000)},
    "spline 20000": {"table": ("spline", 20000)},
}


def prepare(root: Path, name: str, scene: FreeExpansion, state, v: dict) -> Path:
    d = root / name.replace(" ", "-")
    d.mkdir(parents=True)
    style, n = v.get("table", ("linear", 20000))
    pair = TableSpec(scene.kernel, style=style, n=n)
    lines = setup_commands(d, state.x, state.v, state.box_lo, state.box_hi, pair, state.tilt)
    lines = [ln for ln in lines if ln.strip() and not ln.lstrip().startswith("#")]
    if "sort" in v:
        lines = [f"atom_modify     map array sort {v['sort']} 0.0"
                 if ln.startswith("atom_modify") else ln for ln in lines]
    if "newton" in v:
        lines.insert(0, f"newton {v['newton']}")
    body = fill_template("free_expansion", {"skin": v.get("skin", NEIGHBOUR_SKIN), "dt": scene.dt,
                                            "dump_every": scene.dump_every})
    body = [ln for ln in body if ln.strip() and not ln.lstrip().startswith("#")
            and not ln.startswith("thermo")]
    if "every" in v:
        body = [f"neigh_modify    every {v['every']} delay 0 check yes"
                if ln.startswith("neigh_modify") else ln for ln in body]
    # pair_write (the run's table check) runs before the timed loop; its file gives the error
    (d / "job.json").write_text(json.dumps({"commands": lines + body, "steps": scene.steps,
                                            "e_self": pair.self_energy(scene.n)}))
    return d, pair


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--side", type=int, default=64)
    p.add_argument("--t-end", type=float, default=2.0)
    p.add_argument("--repeats", type=int, default=3)
    p.add_argument("--only", nargs="+", default=None, help="variant names (prefixes) to run")
    args = p.parse_args(argv)
    scene = FreeExpansion(side=args.side, t_end=args.t_end)
    state = scene.initial_state()
    names = [n for n in VARIANTS if n == "default" or args.only is None
             or any(n.startswith(o) for o in args.only)]
    env = {**os.environ, "OMP_NUM_THREADS": "1"}
    rows = {n: [] for n in names}
    with tempfile.TemporaryDirectory(prefix="pyspam-settings-") as tmp:
        prepared = {n: prepare(Path(tmp), n, scene, state, VARIANTS[n]) for n in names}
        dirs = {n: d for n, (d, _) in prepared.items()}
        for r in range(args.repeats):
            for n in names:
                load = os.getloadavg()[0]
                out = subprocess.run([sys.executable, "-c", CHILD], cwd=dirs[n], env=env,
                                     capture_output=True, text=True, check=True)
                res = json.loads(out.stdout.strip().splitlines()[-1])
                res["load"] = load
                rows[n].append(res)
                print(f"round {r + 1} {n}: loop {res['loop']:.3f} s, energy error "
                      f"{res['energy_error']:.2e}, load {load:.2f}", file=sys.stderr)
        tables = {n: pair.measured_error(d) for n, (d, pair) in prepared.items()}
    base = [row["loop"] for row in rows["default"]]
    loads = [row["load"] for rr in rows.values() for row in rr]
    print(f"N = {scene.n}, {scene.steps} steps, {args.repeats} rounds, load "
          f"{min(loads):.2f}-{max(loads):.2f}\n")
    print("| variant | loop (s), median (range) | ratio to default, median (range) | "
          "energy error at the end | table force error |")
    print("|---|---|---|---|---|")
    for n in names:
        loops = [row["loop"] for row in rows[n]]
        ratios = [a / b for a, b in zip(loops, base)]
        errs = [row["energy_error"] for row in rows[n]]
        ferr = tables[n].get("table_force_error", float("nan"))
        print(f"| {n} | {statistics.median(loops):.3f} ({min(loops):.3f}-{max(loops):.3f}) | "
              f"{statistics.median(ratios):.3f} ({min(ratios):.3f}-{max(ratios):.3f}) | "
              f"{statistics.median(errs):.2e} | {ferr:.1e} |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
