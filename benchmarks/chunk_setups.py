"""Benchmark and check (issue 17): what a frame's own LAMMPS ``run`` set-up costs, and whether a
run resumed from a restart file written *inside* one ``run`` repeats it bit for bit.

Part 1, in one LAMMPS process on the default run's bare input (``benchmarks/overhead.py --keep
DIR`` writes it: ``DIR/bare``): ``run 0`` (a set-up: neighbour build and forces), ``run 1`` and
``run 1 pre no post no`` (one step without a set-up), each ten times a round, ``--rounds`` rounds;
medians and minima per call.

Part 2: the first ``--steps`` steps in one ``run`` with ``restart 256``, then again from the
restart file at step ``steps - 256``, for two sort intervals: 128 (divides the restart interval)
and 100 (the default's). LAMMPS rebuilds its neighbour lists on every restart step
(``Neighbor::decide``), and with a sort interval dividing the restart interval it sorts there
too, so a resumed run's set-up repeats exactly what the uninterrupted run did at that step;
printed: whether the final positions and velocities are identical, and the largest difference.

Part 3: the same ``run`` with a ``fix external pf/callback 128 1`` whose callback does nothing
but look: whether the trajectory is the same bit for bit, and, at each callback's step, whether
that step's frame is dumped yet (it is not: the callback comes after the forces, the dump at the
step's end), so a callback at step n can announce the frame of step n - 128.

Usage::

    python benchmarks/overhead.py --keep /tmp/ovh --pairs 1
    python benchmarks/chunk_setups.py /tmp/ovh/bare [--rounds 5] [--steps 1024]
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
from pathlib import Path

CHILD = r"""
import ctypes, importlib.metadata, json, sys, time
import numpy as np
for f in importlib.metadata.files("mpich") or ():
    if str(f).endswith("libmpi.so.12"):
        ctypes.CDLL(str(f.locate()), mode=ctypes.RTLD_GLOBAL)
from lammps import lammps
bare, part, arg = sys.argv[1], sys.argv[2], sys.argv[3:]
base = [l for l in open(bare + "/bare.in").read().splitlines() if not l.startswith("run")]
base = [l.replace("read_data       initial.data", f"read_data {bare}/initial.data")
         .replace("lucy.table", f"{bare}/lucy.table") for l in base]
lmp = lammps(cmdargs=["-screen", "none", "-nocite", "-log", "none"])
if part == "setup":
    for l in base:
        lmp.command(l)
    lmp.command("run 0")
    res = {"run 0": [], "run 1": [], "run 1 pre no post no": []}
    for _ in range(int(arg[0])):
        for k in res:
            t = time.perf_counter()
            for _ in range(10):
                lmp.command(k)
            res[k].append((time.perf_counter() - t) / 10)
    print(json.dumps(res))
else:
    mode, sort, steps = arg[0], arg[1], int(arg[2])
    seen = []
    if mode in ("whole", "callback"):
        for l in base:
            lmp.command(l.replace("sort 100 0.0", f"sort {sort} 0.0"))
        lmp.command("restart 256 r.a r.b")
        if mode == "callback":
            import os
            lmp.command("dump d all custom 128 t.*.bin id x y z vx vy vz")
            lmp.command("fix tick all external pf/callback 128 1")

            def tick(caller, step, nlocal, ids, x, fext):
                seen.append([int(step), os.path.exists(f"t.{int(step)}.bin")])

            lmp.set_fix_external_callback("tick", tick, None)
        lmp.command(f"run {steps}")
    else:
        lmp.command(f"read_restart {mode}")
        lmp.command(f"atom_modify sort {sort} 0.0")
        for l in base:
            if l.split() and l.split()[0] in ("pair_style", "pair_coeff", "neighbor",
                                               "neigh_modify", "timestep", "fix"):
                lmp.command(l)
        lmp.command("restart 256 s.a s.b")
        lmp.command(f"run {steps - int(lmp.get_thermo('step'))}")
    n = lmp.extract_setting("nlocal")
    order = np.argsort(np.array(lmp.numpy.extract_atom("id")[:n]))
    print(json.dumps(seen))
    np.savez(f"final.{mode if mode in ('whole', 'callback') else 'resumed'}.npz",
             x=np.array(lmp.numpy.extract_atom("x")[:n])[order],
             v=np.array(lmp.numpy.extract_atom("v")[:n])[order])
"""


def child(args, cwd) -> str:
    env = dict(os.environ, OMP_NUM_THREADS="1")
    return subprocess.run([sys.executable, "-c", CHILD, *map(str, args)], cwd=cwd, env=env,
                          check=True, capture_output=True, text=True).stdout


def main(argv=None) -> int:
    import json
    import statistics

    import numpy as np

    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("bare_dir", help="directory with bare.in, initial.data and lucy.table")
    p.add_argument("--rounds", type=int, default=5)
    p.add_argument("--steps", type=int, default=1024, help="a multiple of 256, at least 512")
    args = p.parse_args(argv)
    bare = Path(args.bare_dir).resolve()
    if args.steps % 256 or args.steps < 512:
        p.error("--steps must be a multiple of 256, at least 512")
    res = json.loads(child([bare, "setup", args.rounds], bare))
    print("| call | median (ms) | min (ms) |\n|---|---|---|")
    for k, v in res.items():
        print(f"| `{k}` | {1000 * statistics.median(v):.2f} | {1000 * min(v):.2f} |")
    print()
    for sort in (128, 100):
        with tempfile.TemporaryDirectory(prefix="pyspam-restart-") as tmp:
            child([bare, "resume", "whole", sort, args.steps], tmp)
            # r.a / r.b alternate: the file of step steps - 256 is r.a if steps / 256 is even
            first = "r.a" if (args.steps // 256) % 2 == 0 else "r.b"
            child([bare, "resume", Path(tmp) / first, sort, args.steps], tmp)
            a, b = np.load(Path(tmp) / "final.whole.npz"), np.load(Path(tmp) / "final.resumed.npz")
            same = np.array_equal(a["x"], b["x"]) and np.array_equal(a["v"], b["v"])
            diff = max(float(np.abs(a["x"] - b["x"]).max()), float(np.abs(a["v"] - b["v"]).max()))
            print(f"sort every {sort}, restart every 256, resumed from step {args.steps - 256} to "
                  f"{args.steps}: identical {same}, largest difference {diff:.3g}")
            if sort == 128:
                seen = json.loads(child([bare, "resume", "callback", sort, args.steps], tmp))
                c = np.load(Path(tmp) / "final.callback.npz")
                same = np.array_equal(a["x"], c["x"]) and np.array_equal(a["v"], c["v"])
                print(f"with a fix external callback every 128 steps: identical {same}; at each "
                      f"callback (step, that step's frame dumped yet): {seen}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
