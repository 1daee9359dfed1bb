"""Benchmark (issue 17): what the pipeline's own LAMMPS commands cost LAMMPS, chunk against chunk.

Two LAMMPS instances in one process step the same MD side by side: the bare input
(``benchmarks/overhead.py --keep DIR`` writes DIR/bare) and the pipeline's, read from a finished
run's ``in.lammps`` (DIR/run-0: the thermo output, the restart files LAMMPS writes in the run,
the binary frame dump, the energy guard), each from the same initial data. They take turns at
one frame's chunk (``run N pre no`` after a first ``run N``; the order drawn at random per pair),
so the machine's drift over seconds and minutes, larger here than the few per cent in question,
falls on both alike; the per-pair ratio (pipeline chunk / bare chunk) is printed as median,
quartiles and mean, with the sums. No analysis process runs (``contention_ab.py`` measures
that), and no Python work between the chunks is timed.

Usage::

    python benchmarks/overhead.py --keep /tmp/ovh --pairs 1
    python benchmarks/inrun_ab.py /tmp/ovh [--repeats 3]
"""

from __future__ import annotations

import argparse
import os
import random
import re
import shutil
import statistics
import sys
import tempfile
import time
from pathlib import Path

RUN = re.compile(r"^run\s+(\d+)")


def pipeline_setup(in_lammps: Path) -> tuple[list[str], int, int]:
    """The run's commands up to its first chunk, the chunk length and the number of chunks."""
    lines = [ln for ln in in_lammps.read_text().splitlines() if ln.strip()
             and not ln.startswith("#")]
    runs = [i for i, ln in enumerate(lines) if RUN.match(ln)]
    chunk = int(RUN.match(lines[runs[1]]).group(1))  # runs[0] is "run 0"
    return lines[:runs[1]], chunk, len(runs) - 1


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("keep_dir", type=Path, help="overhead.py --keep directory (bare/, run-0/)")
    p.add_argument("--repeats", type=int, default=3)
    p.add_argument("--seed", type=int, default=0)
    args = p.parse_args(argv)
    os.environ["OMP_NUM_THREADS"] = "1"
    from pyspam.lammps_session import load_lammps  # the LAMMPS class, its MPI library loaded

    lammps = load_lammps()

    bare_lines = (args.keep_dir / "bare" / "bare.in").read_text().splitlines()
    bare_lines.pop()  # the one run command
    setup, chunk, n_chunks = pipeline_setup(args.keep_dir / "run-0" / "in.lammps")
    rng = random.Random(args.seed)
    ratios, sums = [], {"bare": 0.0, "pipeline": 0.0}
    with tempfile.TemporaryDirectory(prefix="pyspam-inrun-") as tmp:
        for rep in range(args.repeats):
            work = Path(tmp) / f"r{rep}"
            shutil.copytree(args.keep_dir / "bare", work / "bare")
            (work / "pipe").mkdir()
            for f in ("initial.data", "lucy.table"):
                shutil.copy(args.keep_dir / "run-0" / f, work / "pipe" / f)
            (work / "pipe" / "frames").mkdir()
            inst = {}
            for name, lines, d in (("bare", bare_lines + ["run 0"], work / "bare"),
                                   ("pipeline", setup, work / "pipe")):
                os.chdir(d)
                lmp = lammps(cmdargs=["-screen", "none", "-nocite", "-log", "none"])
                for ln in lines:
                    lmp.command(ln)
                inst[name] = (lmp, d)
            for k in range(n_chunks):
                order = ["bare", "pipeline"]
                rng.shuffle(order)
                t = {}
                for name in order:
                    lmp, d = inst[name]
                    os.chdir(d)
                    t0 = time.perf_counter()
                    lmp.command(f"run {chunk}" + (" pre no" if k else ""))
                    t[name] = time.perf_counter() - t0
                    sums[name] += t[name]
                ratios.append(t["pipeline"] / t["bare"])
            for lmp, _ in inst.values():
                lmp.close()
            os.chdir(tmp)
    q = statistics.quantiles(ratios, n=4)
    print(f"{args.repeats} x {n_chunks} chunks of {chunk} steps, pipeline commands against bare")
    print("| ratio pipeline/bare, median | quartiles | mean | sums (s) pipeline / bare | pairs |")
    print("|---|---|---|---|---|")
    print(f"| **{statistics.median(ratios):.4f}** | {q[0]:.4f}-{q[2]:.4f} | "
          f"{statistics.fmean(ratios):.4f} | {sums['pipeline']:.2f} / {sums['bare']:.2f} = "
          f"{sums['pipeline'] / sums['bare']:.4f} | {len(ratios)} |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
