"""Benchmark (issue 17): LAMMPS's loop time chunk by chunk, pyspam against its own input replayed.

Takes the ``bare`` directory that ``overhead.py --also replay --keep DIR`` leaves (``DIR/bare``:
the run's ``replay.in``, its data file and pair table) and runs, in every round and in an order
drawn at random (``--seed``), each in a fresh process:

- ``pyspam``: ``pyspam expand --quiet`` (defaults, as ``overhead.py`` ran it);
- ``replay``: a bare Python running ``replay.in`` through the LAMMPS module (``lmp.file``), as
  ``overhead.py``'s replay does;
- ``lines``: the same line by line (``lmp.command``) in a Python that has imported numpy and
  ``pyspam.runs`` first (the pipeline's process without the pipeline);
- ``work``: ``lines`` with, after each chunk, what the pipeline does there: the velocities
  gathered and summed, the thermo read and appended to a record as one JSON line, a small JSON
  record of the frame written and renamed;
- ``numpy``, ``passive``, ``probe`` (with ``--modes``): the replay, each with one thing of the
  pipeline's process added: numpy imported first; ``OMP_WAIT_POLICY=passive`` in the
  environment (which ``load_lammps`` sets); a throw-away LAMMPS instance started and closed
  before the run's own (``load_lammps``'s probe).

The 41 chunks' ``Loop time`` lines of each log give, by the median over the rounds, the sums over
ranges of chunks: the first chunks (the gas dense, the analysis process importing beside them)
apart from the later ones; then the ratios of whole loops within each round, pyspam against the
replay, the replay's environment (``lines``) and the pipeline's per-chunk work (``work``) apart.

``--pyspam-args`` are given to ``pyspam expand`` (they must be those of the overhead.py run that
wrote the replay: ``--t-end 0.5`` to both gives rounds a quarter as long).

Usage::

    python benchmarks/overhead.py --pairs 1 --also replay --keep /tmp/ovh
    python benchmarks/chunk_profile.py /tmp/ovh/bare [--rounds 5] [--seed 5]
        [--modes pyspam replay lines numpy passive probe] [--pyspam-args "--t-end 0.5"]
"""

from __future__ import annotations

import argparse
import os
import random
import shlex
import shutil
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path

from overhead import BARE, LOOP, PYSPAM  # this directory's: the replay is overhead.py's

#: ``lines`` and ``work``: overhead.py's bare program, its input given line by line after numpy
#: and pyspam.runs are imported, and for ``work`` the pipeline's per-chunk Python after each run
assert "lmp.file(sys.argv[1])\n" in BARE, "overhead.BARE changed: adapt LINES"
LINES = "import json, os\nimport numpy as np, pyspam.runs  # noqa: F401\n" + BARE.replace(
    "lmp.file(sys.argv[1])\n", r"""
n, frame, thermo = None, 0, open("thermo.jsonl", "w")
for line in open(sys.argv[1]):
    lmp.command(line.rstrip("\n"))
    if sys.argv[3] == "work" and line.startswith("run ") and not line.startswith("run 0"):
        n = n or lmp.get_natoms()
        v = np.ctypeslib.as_array(lmp.gather_atoms("v", 1, 3), shape=(3 * n,))
        ke = 0.5 * float(np.sum(v * v))
        thermo.write(json.dumps([lmp.get_thermo("step"), lmp.get_thermo("pe"), ke,
                                 lmp.get_thermo("press")]) + "\n")
        thermo.flush()
        with open(".record.tmp", "w") as out:
            out.write(json.dumps({"frame": frame, "wall_md": 0.0}, indent=1, sort_keys=True))
        os.replace(".record.tmp", "record.json")
        frame += 1
""")
#: ``numpy`` and ``probe``: the replay after one thing the pipeline's process does first
assert "lmp = lammps(" in BARE, "overhead.BARE changed: adapt PROBE"
NUMPY = "import numpy  # noqa: F401\n" + BARE
PROBE = BARE.replace("lmp = lammps(", 'lammps(cmdargs=["-log", "none", "-screen", "none", '
                     '"-nocite"]).close()\nlmp = lammps(', 1)
#: each bare mode's program and the variables it adds to the environment
PROGRAMS = {"replay": (BARE, {}), "lines": (LINES, {}), "work": (LINES, {}),
            "numpy": (NUMPY, {}), "passive": (BARE, {"OMP_WAIT_POLICY": "passive"}),
            "probe": (PROBE, {})}
MODES = ("pyspam", *PROGRAMS)
RANGES = ((1, 4), (4, 12), (12, 41), (0, 41))


def loops(log: Path) -> list[float]:
    return [float(t) for t in LOOP.findall(log.read_text())]


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("bare", type=Path, help="overhead.py --keep DIR's bare/ directory")
    p.add_argument("--rounds", type=int, default=5)
    p.add_argument("--seed", type=int, default=5)
    p.add_argument("--modes", nargs="+", choices=MODES, default=["pyspam", "replay", "lines",
                                                                 "work"])
    p.add_argument("--pyspam-args", default="", help="extra arguments for pyspam expand")
    args = p.parse_args(argv)
    if "replay" not in args.modes:
        p.error("--modes: the replay is every ratio's reference; include it")
    if not (args.bare / "replay.in").exists():
        p.error(f"{args.bare}/replay.in does not exist (run overhead.py --also replay --keep)")
    work = Path(tempfile.mkdtemp(prefix="pyspam-chunks-"))
    bare = work / "bare"
    shutil.copytree(args.bare, bare, ignore=shutil.ignore_patterns("frames"))
    (bare / "frames").mkdir()

    # one LAMMPS thread, as overhead.py runs every contestant
    base_env = dict(os.environ, OMP_NUM_THREADS=os.environ.get("OMP_NUM_THREADS", "1"))

    def run(kind: str, k) -> list[float]:
        if kind == "pyspam":
            out = work / f"pyspam-{k}"
            subprocess.run([PYSPAM, "expand", "--quiet", "--out", str(out),
                            *shlex.split(args.pyspam_args)],
                           check=True, cwd=work, stdout=subprocess.DEVNULL, env=base_env)
            return loops(out / "log.lammps")
        log = work / f"log.{kind}-{k}"
        program, env = PROGRAMS[kind]
        subprocess.run([sys.executable, "-c", program, "replay.in", str(log), kind], cwd=bare,
                       check=True, env={**base_env, **env})
        return loops(log)

    kinds = list(dict.fromkeys(args.modes))
    res: dict[str, list[list[float]]] = {k: [] for k in kinds}
    run("pyspam", "warm")
    rng = random.Random(args.seed)
    for r in range(args.rounds):
        order = list(kinds)
        rng.shuffle(order)
        for kind in order:
            res[kind].append(run(kind, r))
        print(f"round {r + 1}: " + ", ".join(f"{k} {sum(res[k][-1]):.3f} s" for k in kinds),
              flush=True)
    print(f"\n{args.rounds} rounds (seed {args.seed}); LAMMPS loop seconds, medians over the "
          "rounds\n")
    print("| chunks | " + " | ".join(kinds) + " |\n|---|" + "---|" * len(kinds))
    for lo, hi in RANGES:
        cells = [f"{statistics.median(sum(x[lo:hi]) for x in res[k]):.3f}" for k in kinds]
        print(f"| {lo}-{hi - 1} | " + " | ".join(cells) + " |")
    print("\nround by round (the machine's drift falls on both of a pair alike), medians "
          "(ranges):\n")
    pairs = [(k, "replay") for k in kinds if k != "replay"] + [
        (a, b) for a, b in (("work", "lines"), ("pyspam", "work")) if {a, b} <= set(kinds)]
    for a, b in pairs:
        ratios = [sum(x) / sum(y) for x, y in zip(res[a], res[b])]
        print(f"- {a} / {b}: {statistics.median(ratios):.3f} "
              f"({min(ratios):.3f}-{max(ratios):.3f})")
    shutil.rmtree(work, ignore_errors=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
