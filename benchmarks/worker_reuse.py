"""Benchmark (issue 17, short jobs): several runs in one process, with the analysis process kept
between runs (the default, :func:`pyspam.analysis_worker.release`) against a fresh one for every
run, and against the analysis after the MD.

Each mode is a fresh Python that runs ``--runs`` free expansions (``--side``, ``--t-end``,
``--frames``) one after another through :func:`pyspam.expand`, as a library caller's scan or
``pyspam bench exact`` does; timed from outside, start to exit (``time.perf_counter`` around
``subprocess.run``). Modes:

- ``kept``: the default; the second and later runs take the first run's worker, imports paid;
- ``fresh``: the idle worker ended after each run (``analysis_worker._close_idle()``), so every
  run starts its own: the code before the worker was kept;
- ``after``: ``concurrent_analysis=False``, the analysis in the caller's process after each MD.

``--pairs`` rounds after a warm-up round, the modes' order drawn at random in each; the table
gives medians and ranges of the whole processes and of the ratios to ``kept`` within a round.

Usage::

    python benchmarks/worker_reuse.py [--runs 8] [--side 12] [--t-end 0.25] [--frames 5]
                                      [--pairs 3]
"""

from __future__ import annotations

import argparse
import os
import random
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

CHILD = r"""
import sys
from pathlib import Path
from pyspam import analysis_worker
from pyspam.runs import expand
from pyspam.scenes import FreeExpansion
mode, out, runs, side, t_end, frames = sys.argv[1:]
scene = FreeExpansion(side=int(side), t_end=float(t_end), frames=int(frames))
for k in range(int(runs)):
    expand(scene, Path(out) / f"run-{k}", force=True, concurrent_analysis=mode != "after")
    if mode == "fresh":
        analysis_worker._close_idle()
"""
MODES = ("kept", "fresh", "after")


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--runs", type=int, default=8)
    p.add_argument("--side", type=int, default=12)
    p.add_argument("--t-end", type=float, default=0.25)
    p.add_argument("--frames", type=int, default=5)
    p.add_argument("--pairs", type=int, default=3)
    p.add_argument("--seed", type=int, default=1)
    args = p.parse_args(argv)
    rng = random.Random(args.seed)
    walls = {m: [] for m in MODES}
    ratios = {m: [] for m in MODES if m != "kept"}
    with tempfile.TemporaryDirectory(prefix="pyspam-reuse-") as tmp:
        for r in range(args.pairs + 1):
            order = list(MODES)
            rng.shuffle(order)
            got = {}
            for mode in order:
                load = os.getloadavg()[0]
                tic = time.perf_counter()
                subprocess.run([sys.executable, "-c", CHILD, mode, str(Path(tmp) / mode),
                                str(args.runs), str(args.side), str(args.t_end),
                                str(args.frames)], check=True, capture_output=True)
                got[mode] = time.perf_counter() - tic
                print(f"round {r}{' (warm-up)' if r == 0 else ''}: {mode} {got[mode]:.3f} s "
                      f"(load {load:.2f})", flush=True)
            if r == 0:
                continue
            for m in MODES:
                walls[m].append(got[m])
            for m in ratios:
                ratios[m].append(got[m] / got["kept"])
    print(f"\n{args.runs} runs of N = {args.side ** 2}, to t = {args.t_end:g} tau, {args.frames} "
          f"frames, in one process; {args.pairs} rounds after a warm-up\n")
    print("| mode | whole process (s), median (range) | against kept, median (range) |")
    print("|---|---|---|")
    for m in MODES:
        w = walls[m]
        rr = ratios.get(m)
        rtext = "1" if rr is None else (f"{statistics.median(rr):.2f} "
                                         f"({min(rr):.2f}-{max(rr):.2f})")
        print(f"| {m} | {statistics.median(w):.2f} ({min(w):.2f}-{max(w):.2f}) | {rtext} |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
