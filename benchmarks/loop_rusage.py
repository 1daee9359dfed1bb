"""Benchmark (issue 17): what the thread running LAMMPS's loop spends, pyspam against its own input
replayed: user and system CPU seconds, page faults and context switches of that thread
(``getrusage(RUSAGE_THREAD)`` around every ``run`` command), beside the loop's wall time.

If pyspam's loop were slower for a reason of the operating system's (page faults from a
different heap, the thread preempted by the analysis process or by another thread of its own,
system calls), it would show here as system time, faults or involuntary switches; user time
close to the wall time says the loop is computing all along, and a difference in it is in the
computing itself (caches, the machine's speed).

Takes the ``bare`` directory that ``overhead.py --also replay --keep DIR`` leaves (``DIR/bare``:
the run's ``replay.in``, data file and pair table). Every round runs each contestant once, in a
fresh process and an order drawn at random (``--seed``):

- ``pyspam``: ``pyspam expand --quiet`` through ``pyspam.cli.console``, as the command runs;
- ``replay``: a bare Python running ``replay.in`` line by line through the LAMMPS module;
- ``--variant NAME:pyspam:VAR=VALUE`` (or ``NAME:replay:...``, several ``VAR=VALUE`` joined by
  commas): either with these environment variables added, for instance
  ``m128k:pyspam:MALLOC_MMAP_THRESHOLD_=131072`` (glibc's mmap threshold held at its default,
  which numpy's large arrays freed before LAMMPS starts would otherwise raise).

Prints each run's figures and, over the rounds, the medians of each contestant's user time
against the replay's in the same round.

Usage::

    python benchmarks/overhead.py --pairs 1 --also replay --keep /tmp/ovh
    python benchmarks/loop_rusage.py /tmp/ovh/bare [--rounds 8] [--seed 3]
        [--variant m128k:pyspam:MALLOC_MMAP_THRESHOLD_=131072]
"""

from __future__ import annotations

import argparse
import json
import os
import random
import shutil
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path

from overhead import BARE, PYSPAM  # this directory's: the replay is overhead.py's

#: the thread's rusage summed over LAMMPS ``run`` commands, printed as one JSON line at the end
PROBE = r"""
import json, resource, sys, time
T = {"wall": 0.0, "utime": 0.0, "stime": 0.0, "minflt": 0, "majflt": 0, "nvcsw": 0, "nivcsw": 0}
def timed(call, line):
    if not line.startswith("run"):
        return call(line)
    r0, t0 = resource.getrusage(resource.RUSAGE_THREAD), time.perf_counter()
    try:
        return call(line)
    finally:
        r1 = resource.getrusage(resource.RUSAGE_THREAD)
        T["wall"] += time.perf_counter() - t0
        for k in T:
            if k != "wall":
                T[k] += getattr(r1, "ru_" + k) - getattr(r0, "ru_" + k)
"""

PYSPAM_PROBE = PROBE + r"""
import pyspam.cli as cli
from pyspam.analysis_worker import start_early
start_early()  # as the console script does for expand
import pyspam.lammps_session as session
command = session.LammpsSession.command
session.LammpsSession.command = lambda self, line, *a, **k: timed(
    lambda l: command(self, l, *a, **k), line)
rc = cli.main(["expand", "--quiet", "--out", sys.argv[1], "--force"])
print(json.dumps(T), file=sys.stderr, flush=True)
import os; os._exit(rc)  # as cli.console ends
"""

#: overhead.py's bare program, its input given line by line with the rusage taken around the runs
assert "lmp.file(sys.argv[1])\n" in BARE, "overhead.BARE changed: adapt REPLAY_PROBE"
REPLAY_PROBE = PROBE + BARE.replace("lmp.file(sys.argv[1])\n", r"""
for line in open(sys.argv[1]):
    timed(lmp.command, line.rstrip("\n"))
""") + "print(json.dumps(T), file=sys.stderr, flush=True)\n"


def run_one(kind: str, env_extra: dict, bare: Path, work: Path) -> dict:
    env = dict(os.environ, OMP_NUM_THREADS=os.environ.get("OMP_NUM_THREADS", "1"), **env_extra)
    if kind == "pyspam":
        python = Path(PYSPAM).parent / "python"
        cmd, cwd = [str(python), "-c", PYSPAM_PROBE, str(work / "run")], work
    else:
        frames = bare / "frames"  # the replay's binary frames, which nothing converts
        shutil.rmtree(frames, ignore_errors=True)
        frames.mkdir()
        cmd, cwd = [sys.executable, "-c", REPLAY_PROBE, "replay.in", "log.replay"], bare
    proc = subprocess.run(cmd, cwd=cwd, env=env, stdout=subprocess.DEVNULL,
                          stderr=subprocess.PIPE, text=True)
    if proc.returncode:
        raise SystemExit(f"{kind} failed ({proc.returncode}): {proc.stderr[-2000:]}")
    return json.loads(proc.stderr.strip().splitlines()[-1])


def parse_variant(text: str) -> tuple[str, str, dict]:
    try:
        name, kind, assignments = text.split(":", 2)
        env = dict(a.split("=", 1) for a in assignments.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r}: give NAME:pyspam|replay:VAR=VALUE[,...]")
    if kind not in ("pyspam", "replay") or name in ("pyspam", "replay"):
        raise argparse.ArgumentTypeError(f"{text!r}: the kind is pyspam or replay, the name new")
    return name, kind, env


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("bare", type=Path, help="the bare directory overhead.py --keep leaves")
    p.add_argument("--rounds", type=int, default=4)
    p.add_argument("--seed", type=int, default=3)
    p.add_argument("--variant", type=parse_variant, action="append", default=[])
    args = p.parse_args(argv)
    if not (args.bare / "replay.in").exists():
        p.error(f"{args.bare}/replay.in does not exist (run overhead.py --also replay --keep)")
    contestants = {"pyspam": ("pyspam", {}), "replay": ("replay", {})}
    contestants.update({name: (kind, env) for name, kind, env in args.variant})
    rng = random.Random(args.seed)
    rows = []
    with tempfile.TemporaryDirectory(prefix="pyspam-rusage-") as tmp:
        for k in range(args.rounds):
            order = list(contestants)
            rng.shuffle(order)
            row = {w: run_one(*contestants[w], args.bare, Path(tmp)) for w in order}
            rows.append(row)
            for w in order:
                r = row[w]
                print(f"round {k + 1} {w:>8}: wall {r['wall']:.3f} s, user {r['utime']:.3f} s, "
                      f"system {r['stime']:.3f} s, faults {r['minflt']} minor {r['majflt']} "
                      f"major, switches {r['nvcsw']} voluntary {r['nivcsw']} involuntary",
                      flush=True)
    print(f"\n{args.rounds} rounds (seed {args.seed}); user time / the replay's in the same "
          "round, median (range):")
    for w in contestants:
        if w == "replay":
            continue
        ratios = [r[w]["utime"] / r["replay"]["utime"] for r in rows]
        print(f"  {w}: {statistics.median(ratios):.3f} ({min(ratios):.3f}-{max(ratios):.3f})")
    user_share = [r[w]["utime"] / r[w]["wall"] for r in rows for w in contestants]
    print(f"user time / wall time of the loop, all runs: {min(user_share):.4f}-"
          f"{max(user_share):.4f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
