"""Benchmark (issue 17): how OpenMP's waiting threads cost a ``--threads`` run, whole process
against whole process.

``pyspam expand --quiet --threads T`` (N = 16384 to 1 tau unless ``--side``/``--t-end``) in a
fresh process per run, with the wait settings of each contestant in its environment, against
bare LAMMPS running the same MD with the same threads (overhead.py's bare program and input: the
warm-up run's ``in.lammps`` without outputs and checks, its runs merged into one), whose
environment carries no OpenMP wait setting, so libgomp's own default (poll 300,000 times, then
sleep) as a LAMMPS user meets it:

- ``default``: pyspam as it runs (:func:`pyspam.lammps_session.omp_wait_environment`);
- ``passive``: ``OMP_WAIT_POLICY=passive``, a waiting thread sleeps at once;
- ``spin300k``: ``GOMP_SPINCOUNT=300000``, libgomp's default count under pyspam's passive policy;
- ``--variant NAME:VAR=VALUE[,VAR=VALUE]`` adds more, for instance ``spin3k:GOMP_SPINCOUNT=3000``.

``--busy`` runs a Python busy loop (nice 0) through all the rounds: the case of a machine whose
other core another job takes. One warm-up run, then ``--rounds`` rounds, each running every
contestant once in an order drawn at random (``--seed``). The table gives medians and ranges of
the wall time, LAMMPS's loop time (its log's ``Loop time`` lines) and the time outside the loop
(start-up, set-up, and an analysis that follows the MD), and of each run's wall time over bare's
in the same round.

Usage::

    python benchmarks/omp_wait.py [--side 128] [--t-end 1] [--threads 2] [--rounds 3]
                                  [--seed 23] [--busy] [--variant spin3k:GOMP_SPINCOUNT=3000]
"""

from __future__ import annotations

import argparse
import os
import random
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

from overhead import BARE, PYSPAM, loop_seconds, machine, med_range, prepare_bare, timed

WAIT_VARS = ("OMP_WAIT_POLICY", "GOMP_SPINCOUNT")
BUILTIN = {"default": {}, "passive": {"OMP_WAIT_POLICY": "passive"},
           "spin300k": {"GOMP_SPINCOUNT": "300000"}}


def parse_variant(text: str) -> tuple[str, dict]:
    try:
        name, assignments = text.split(":", 1)
        env = dict(a.split("=", 1) for a in assignments.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r}: give NAME:VAR=VALUE[,VAR=VALUE]")
    if not name or name in BUILTIN or name == "bare":
        raise argparse.ArgumentTypeError(f"{text!r}: the name must be new")
    return name, env


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--side", type=int, default=128)
    p.add_argument("--t-end", type=float, default=1.0)
    p.add_argument("--threads", type=int, default=2)
    p.add_argument("--rounds", type=int, default=3)
    p.add_argument("--seed", type=int, default=23)
    p.add_argument("--busy", action="store_true", help="a busy loop on a core all along")
    p.add_argument("--variant", type=parse_variant, action="append", default=[])
    args = p.parse_args(argv)
    contestants = {**BUILTIN, **dict(args.variant)}
    base = {k: v for k, v in os.environ.items() if k not in WAIT_VARS}
    base["OMP_NUM_THREADS"] = "1"  # as overhead.py: LAMMPS's threads are --threads' alone
    work = Path(tempfile.mkdtemp(prefix="pyspam-ompwait-"))
    extra = ["--side", str(args.side), "--t-end", repr(args.t_end), "--threads",
             str(args.threads)]

    def pyspam_run(name):
        out = work / "run"
        t = timed([PYSPAM, "expand", "--quiet", "--out", str(out), "--force", *extra],
                  cwd=work, env={**base, **contestants.get(name, {})})
        t["loop"] = loop_seconds(out / "log.lammps")
        return t

    def bare_run(_name):
        t = timed([sys.executable, "-c", BARE, "bare.in", "log.bare"], cwd=bare_dir, env=base)
        t["loop"] = loop_seconds(bare_dir / "log.bare")
        return t

    busy = subprocess.Popen([sys.executable, "-c", "while True: pass"]) if args.busy else None
    try:
        pyspam_run("default")  # the warm-up, whose in.lammps the bare run takes
        bare_dir = prepare_bare(work / "run", work / "bare")
        rng = random.Random(args.seed)
        rows = []
        for k in range(args.rounds):
            order = [*contestants, "bare"]
            rng.shuffle(order)
            row = {w: (bare_run if w == "bare" else pyspam_run)(w) for w in order}
            rows.append(row)
            print(f"round {k + 1}: " + ", ".join(
                f"{w} {row[w]['wall']:.3f} s (loop {row[w]['loop']:.3f} s)" for w in order),
                flush=True)
    finally:
        if busy is not None:
            busy.kill()
        shutil.rmtree(work, ignore_errors=True)
    loads = [r[w][x] for r in rows for w in r for x in ("load_before", "load_after")]
    print(f"\nN = {args.side ** 2}, pyspam expand --quiet {' '.join(extra)}, {args.rounds} rounds "
          f"after a warm-up (seed {args.seed}){', a busy loop on a core' if args.busy else ''}; "
          f"load {min(loads):.2f}-{max(loads):.2f}; {machine()}\n")
    print("| contestant | environment | wall (s) | LAMMPS loop (s) | outside the loop (s) | "
          "wall / bare's |\n|---|---|---|---|---|---|")
    for w in [*contestants, "bare"]:
        env = ("libgomp's default" if w == "bare" else
               ", ".join(f"{k}={v}" for k, v in contestants[w].items()) or "pyspam's own")
        cells = [med_range([r[w]["wall"] for r in rows]), med_range([r[w]["loop"] for r in rows]),
                 med_range([r[w]["wall"] - r[w]["loop"] for r in rows]),
                 "-" if w == "bare" else med_range([r[w]["wall"] / r["bare"]["wall"]
                                                    for r in rows])]
        print(f"| {w} | {env} | " + " | ".join(cells) + " |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
