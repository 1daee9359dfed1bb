"""Benchmark: one ``pyspam`` command, this checkout against another, side by side: whole process,
and for the shear its cost per step.

A ``pyspam shear`` step is LAMMPS's step plus the Gaussian ergostat, a Python callback of ``fix
external`` (:mod:`pyspam.shear_ergostat`); at the small N of Table I the callback is most of the
step. This runs the same ``pyspam`` command (default a shear) from this checkout and from ``--base``
(another checkout: ``git worktree add /tmp/base <commit>``; it is imported through ``PYTHONPATH``,
with this venv's packages, and its LAMMPS templates through a link ``pyspam/lammps_inputs`` the
script makes in a checkout that lacks one), in alternating pairs whose order is drawn at random,
each a fresh process timed from outside, and prints, per code, the medians and ranges of the whole
process's wall time, of its CPU time (user and system of the process and every descendant it waited
for: MPI ranks, and the analysis process of a checkout before fb8a52c; from fb8a52c on the command
ends without waiting for its idle analysis process, whose CPU is then not counted, so compare CPU
only between checkouts on the same side of it), of the MD's time (a shear's microseconds per step,
``us_per_step`` of ``results.h5``: its MD loop, callback included; another run's ``wall_md``) and,
but for the shear, of the wall time outside the MD (wall less ``wall_md``: what a change of the
set-up or the exit moves), and the per-round ratios (this / base) and differences of the last. With
``--callback`` each process also times the ergostat's own call (``GaussianErgostat.__call__``,
wrapped with ``time.perf_counter``: the module's wrapping around it is then outside the figure).
With ``--check`` it also compares the two runs of the first pair with ``benchmarks/compare_runs.py``
(series, physics attributes and the start, bit for bit).

Usage::

    python benchmarks/ab_checkouts.py --base /tmp/base [--pairs 4] [--check] [--callback]
        [-- shear --rate 0.1 --time 50 --side 8]
    python benchmarks/ab_checkouts.py --base /tmp/base -- expand --side 16 --frames 6
"""

from __future__ import annotations

import argparse
import importlib.resources
import os
import random
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import h5py
import numpy as np

HERE = Path(__file__).resolve().parent
DEFAULT = ["shear", "--rate", "0.1", "--time", "50", "--side", "8"]
#: ``python -c`` program: pyspam ARGV with the ergostat's calls timed (us a call to stderr)
TIMED = """import sys, time
import pyspam.shear_ergostat as e
from pyspam import cli
call, acc = e.GaussianErgostat.__call__, [0.0, 0]
def timed(self, *a):
    t = time.perf_counter()
    r = call(self, *a)
    acc[0] += time.perf_counter() - t
    acc[1] += 1
    return r
e.GaussianErgostat.__call__ = timed
code = cli.main(sys.argv[1:])
print("callback_us", acc[0] / max(acc[1], 1) * 1e6, file=sys.stderr)
sys.exit(code)
"""


#: the checkout this venv's editable install imports its LAMMPS templates from
INSTALLED = Path(str(importlib.resources.files("pyspam.lammps_inputs"))).resolve().parent


def run(root: Path | None, args: list[str], out: Path, callback: bool = False) -> dict:
    env = dict(os.environ)
    if root is not None:
        env["PYTHONPATH"] = str(root)
    load = os.getloadavg()[0]
    used = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.perf_counter()
    # from the run's parent directory: ``python -m`` puts its working directory first on sys.path,
    # ahead of PYTHONPATH, so a checkout's root as working directory would win
    head = [sys.executable, "-c", TIMED] if callback else [sys.executable, "-m", "pyspam.cli"]
    p = subprocess.run([*head, *args, "--out", str(out), "--quiet"], env=env,
                       cwd=out.parent, capture_output=True, text=True)
    wall = time.perf_counter() - t0
    now = resource.getrusage(resource.RUSAGE_CHILDREN)
    cpu = (now.ru_utime + now.ru_stime) - (used.ru_utime + used.ru_stime)
    if p.returncode != 0:
        raise SystemExit(f"ab_checkouts: the run in {out} failed: {p.stderr.strip()}")
    with h5py.File(out / "results.h5", "r") as f:
        md = float(f.attrs["us_per_step"] if "us_per_step" in f.attrs else f.attrs["wall_md"])
    code = subprocess.run([sys.executable, "-c", "import importlib.resources, pyspam; "
                           "print(pyspam.__file__); "
                           "print(importlib.resources.files('pyspam.lammps_inputs'))"],
                          env=env, cwd=out.parent, capture_output=True, text=True).stdout.split()
    if root is not None and not all(Path(c).resolve().is_relative_to(root.resolve())
                                    for c in code):
        raise SystemExit(f"ab_checkouts: {root} was not the code run ({' and '.join(code)})")
    row = {"wall": wall, "cpu": cpu, "md": md, "load": load}
    if args[0] != "shear":  # the time outside the MD (wall_md: LAMMPS's set-up and loop)
        row["outside"] = wall - md
    if callback:
        row["callback"] = float(p.stderr.split("callback_us")[-1].split()[0])
    return row


def summary(values) -> str:
    return f"{statistics.median(values):.3f} ({min(values):.3f}-{max(values):.3f})"


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--base", required=True, type=Path, help="the other checkout's root")
    p.add_argument("--this", type=Path, default=HERE.parent,
                   help="this side's checkout (default the one holding this script)")
    p.add_argument("--pairs", type=int, default=4)
    p.add_argument("--check", action="store_true", help="compare the first pair's runs")
    p.add_argument("--callback", action="store_true", help="also time the ergostat's own call")
    p.add_argument("command", nargs="*", default=DEFAULT,
                   help="the pyspam command and its arguments (without --out, --quiet)")
    a = p.parse_args(argv)
    for name in ("base", "this"):
        if not (getattr(a, name) / "pyspam" / "__init__.py").exists():
            p.error(f"--{name}: {getattr(a, name)} holds no pyspam checkout")
        # the checkout's own LAMMPS templates: without this link pyspam.lammps_inputs would come
        # from the editable install (this venv's checkout), whatever PYTHONPATH says
        link = getattr(a, name) / "pyspam" / "lammps_inputs"
        if (not link.exists() and (getattr(a, name) / "lammps_inputs").is_dir()
                and getattr(a, name).resolve() != INSTALLED):
            link.symlink_to(Path("..") / "lammps_inputs")
    here = a.this.resolve()
    rows = {"this": [], "base": []}
    with tempfile.TemporaryDirectory(prefix="shear_cost_") as tmp:
        tmp = Path(tmp)
        for who, root in (("this", here), ("base", a.base)):  # files into the page cache, and
            run(root, a.command, tmp / f"warm-{who}")  # numba's cache written in each checkout
        for k in range(a.pairs):
            order = ["this", "base"]
            random.shuffle(order)
            for who in order:
                out = tmp / f"{who}-{k}"
                rows[who].append(run(here if who == "this" else a.base, a.command, out,
                                     a.callback))
            r = {w: rows[w][-1] for w in rows}
            print(f"round {k + 1} ({order[0]} first, load {r['this']['load']:.2f}): "
                  f"this {r['this']['wall']:.2f} s (MD {r['this']['md']:.4g}), "
                  f"base {r['base']['wall']:.2f} s (MD {r['base']['md']:.4g})", flush=True)
        if a.check:
            c = subprocess.run([sys.executable, str(HERE / "compare_runs.py"), str(tmp / "base-0"),
                                str(tmp / "this-0")], capture_output=True, text=True)
            print("compare_runs:", c.stdout.strip().splitlines()[-1])
            if (tmp / "this-0" / "start.npz").exists():  # a shear's melted start
                za, zb = (np.load(tmp / f"{w}-0" / "start.npz") for w in ("base", "this"))
                print("start x, v identical:",
                      all(np.array_equal(za[k], zb[k]) for k in ("x", "v")))
    print(f"pyspam {' '.join(a.command)}; {a.pairs} pairs")
    shear = a.command[0] == "shear"
    keys = ["wall", "cpu", "md"] + (["callback"] if a.callback else []) + \
        ([] if shear else ["outside"])
    md = "us/step" if shear else "MD (s)"
    print(f"| code | wall (s) | CPU (s) | {md} |" + (" callback us/call |" if a.callback else "")
          + ("" if shear else " wall - MD (s) |"))
    print("|---" * (len(keys) + 1) + "|")
    for who in ("this", "base"):
        print(f"| {who} | " + " | ".join(summary([r[k] for r in rows[who]]) for k in keys) + " |")
    ratios = [summary([t[k] / b[k] for t, b in zip(rows["this"], rows["base"])]) for k in keys]
    print("| this / base | " + " | ".join(ratios) + " |")
    if not shear:  # the time outside the MD, pair by pair: what a change of the set-up moves
        print("| this - base, wall - MD (s) | " + summary(
            [t["outside"] - b["outside"] for t, b in zip(rows["this"], rows["base"])]) + " |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
