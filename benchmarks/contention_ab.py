"""Benchmark (issue 17): how much work on the other core slows LAMMPS, chunk against chunk.

Whole-process rounds cannot resolve a few per cent on these machines (the same bare MD took
9.9-15.0 s within one session, drifting over minutes). Here one LAMMPS process (the bare input
that ``benchmarks/overhead.py --keep DIR`` writes) runs the MD in chunks of ``--chunk`` steps,
and a companion process on the other core is stopped (SIGSTOP to its process group) before one
chunk of each pair and continued (SIGCONT) before the other, the order drawn at random per pair.
Drift over minutes then cancels in each pair's ratio (chunk with the companion running / chunk
with it stopped); the medians and quartiles of those ratios are printed per companion:

- ``analyze``: ``pyspam analyze`` of a finished run, in a loop (fresh processes: imports, the
  MDAnalysis read of the text trajectory, the SPAM sums, results.h5 and the figure: what the
  analysis worker does beside the MD, and more of it, since it never waits for a frame);
- ``spin``: a Python busy loop (the other core busy, hardly any memory traffic): the control
  that separates the machine's response to a busy sibling core from memory and cache contention;
- ``none``: no companion (both chunks of a pair alike): the method's own spread;
- ``bind``: the ``analyze`` companion always running, at the analysis worker's SCHED_IDLE policy
  and free to run on either core; what alternates is LAMMPS itself, bound to its core for one
  chunk of the pair and free for the other (the ratio is then bound/free): whether binding the
  MD to a core pays when the worker beside it is not bound.

In the first three LAMMPS and the companion are bound to different cores
(``os.sched_setaffinity``), as the scheduler would place them, so that a migration does not count
as contention.

Usage::

    python benchmarks/overhead.py --keep /tmp/ovh --pairs 1   # writes /tmp/ovh/bare and run-0
    python benchmarks/contention_ab.py /tmp/ovh/bare --run /tmp/ovh/run-0 [--pairs 20]
        [--chunk 128] [--companions none spin analyze bind]
"""

from __future__ import annotations

import argparse
import os
import random
import shutil
import signal
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

VENV_BIN = Path(sys.executable).parent

SPIN = "while True:\n    pass\n"


def start_companion(kind: str, run_dir: Path | None, tmp: Path, cpu: int | None):
    if kind == "none":
        return None

    def place():
        if cpu is None:  # the analysis worker's policy (pyspam.analysis_serve.idle)
            os.sched_setscheduler(0, os.SCHED_IDLE, os.sched_param(0))
        else:
            os.sched_setaffinity(0, {cpu})

    if kind == "spin":
        cmd = [sys.executable, "-c", SPIN]
    else:
        dump = tmp / "trajectory.lammpstrj"
        shutil.copy(run_dir / "trajectory.lammpstrj", dump)
        cmd = ["bash", "-c", f"while true; do {VENV_BIN / 'pyspam'} analyze --quiet --force "
               f"--out {tmp / 'again.h5'} {dump} > /dev/null 2>&1 || exit 1; done"]
    proc = subprocess.Popen(cmd, start_new_session=True, stdout=subprocess.DEVNULL,
                            preexec_fn=place)
    time.sleep(1.0)
    if proc.poll() is not None:
        raise SystemExit(f"companion {kind} exited at once ({proc.returncode})")
    return proc


def set_companion(proc, running: bool) -> None:
    if proc is not None:
        os.killpg(proc.pid, signal.SIGCONT if running else signal.SIGSTOP)


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("bare_dir", help="directory with bare.in, initial.data and lucy.table")
    p.add_argument("--run", type=Path, default=None,
                   help="a finished pyspam run directory (for the analyze companion)")
    p.add_argument("--pairs", type=int, default=20)
    p.add_argument("--chunk", type=int, default=128)
    p.add_argument("--companions", nargs="+", default=["none", "spin", "analyze"],
                   choices=["none", "spin", "analyze", "bind"])
    p.add_argument("--seed", type=int, default=0)
    args = p.parse_args(argv)
    if {"analyze", "bind"} & set(args.companions) and args.run is None:
        p.error("--run: the analyze and bind companions need a finished run directory")
    cpus = os.sched_getaffinity(0)
    if len(cpus) < 2:
        p.error("needs two cores")
    cpu_md, cpu_other = sorted(cpus)[:2]
    os.environ["OMP_NUM_THREADS"] = "1"
    from pyspam.lammps_session import load_lammps  # the LAMMPS class, its MPI library loaded

    lammps = load_lammps()

    bare = Path(args.bare_dir)
    lines = (bare / "bare.in").read_text().splitlines()
    lines.pop()  # the one run command
    rng = random.Random(args.seed)
    os.chdir(bare)
    print(f"chunks of {args.chunk} steps, {args.pairs} pairs per companion, LAMMPS on cpu "
          f"{cpu_md}, the companion on cpu {cpu_other} (bind: both free but LAMMPS's bound chunks)")
    print("| companion | ratio running/stopped (bind: bound/free), median | quartiles | mean | "
          "range | pairs | load |")
    print("|---|---|---|---|---|---|---|")
    with tempfile.TemporaryDirectory(prefix="pyspam-contention-") as tmp:
        for kind in args.companions:
            bind = kind == "bind"
            os.sched_setaffinity(0, cpus if bind else {cpu_md})
            lmp = lammps(cmdargs=["-screen", "none", "-nocite", "-log", "none"])
            for line in lines:
                lmp.command(line)
            lmp.command("run 0")
            comp = start_companion("analyze" if bind else kind, args.run, Path(tmp),
                                   None if bind else cpu_other)
            ratios, loads = [], []
            try:
                for _ in range(args.pairs):
                    order = [True, False]
                    rng.shuffle(order)
                    t = {}
                    for running in order:
                        if bind:  # "running" here: bound
                            os.sched_setaffinity(0, {cpu_md} if running else cpus)
                        else:
                            set_companion(comp, running)
                        t0 = time.perf_counter()
                        lmp.command(f"run {args.chunk} pre no post no")
                        t[running] = time.perf_counter() - t0
                    ratios.append(t[True] / t[False])
                    loads.append(os.getloadavg()[0])
            finally:
                if comp is not None:
                    os.killpg(comp.pid, signal.SIGKILL)
                    comp.wait()
                lmp.close()
            q = statistics.quantiles(ratios, n=4)
            print(f"| {kind} | **{statistics.median(ratios):.4f}** | {q[0]:.4f}-{q[2]:.4f} | "
                  f"{statistics.fmean(ratios):.4f} | "
                  f"{min(ratios):.4f}-{max(ratios):.4f} | {len(ratios)} | "
                  f"{min(loads):.2f}-{max(loads):.2f} |", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
