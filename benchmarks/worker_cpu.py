"""Benchmark (issue 17): the analysis process's CPU over a ``pyspam expand`` run, against the
pipeline's, sampled from outside.

Starts ``pyspam expand --quiet`` (extra arguments are passed on) and samples, every 0.05 s, the
CPU seconds (user + system, ``/proc/PID/stat``) of the command's process and of its analysis
process (its child, ``python -P -m pyspam.analysis_serve``), then prints both at a few wall times
and the LAMMPS loop times summed from the run's log. What the analysis process spends while the MD
runs is what can slow LAMMPS on the machine's other core (issue 17); what it spends after the MD,
the command waits for.

``--variant DIR`` runs ``DIR/.venv/bin/pyspam`` instead (from a scratch directory, as every run
here): for instance a worktree with ``benchmarks/idle_worker.patch`` applied, whose analysis
process does nothing until the MD ends (the patch is c4aa928's worker: ``git worktree add
/tmp/idle c4aa928 && cd /tmp/idle && git apply /path/to/benchmarks/idle_worker.patch && python3
-m venv .venv && .venv/bin/pip install -e .``;
``overhead.py --compare /tmp/idle`` then runs it beside the others).

Usage::

    python benchmarks/worker_cpu.py [--runs 2] [--variant DIR] [-- --side 64 ...]
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from overhead import PYSPAM, loop_seconds  # this directory's

TICK = os.sysconf("SC_CLK_TCK")
AT = (0.5, 1.0, 2.0, 3.0, 4.0, 6.0, 8.0, 12.0, 16.0, 24.0, 32.0)


def cpu_seconds(pid: int | None) -> float | None:
    if pid is None:
        return None
    try:
        fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    except OSError:
        return None
    return (int(fields[11]) + int(fields[12])) / TICK


def child_of(pid: int) -> int | None:
    for entry in os.listdir("/proc"):
        if entry.isdigit():
            try:
                fields = Path(f"/proc/{entry}/stat").read_text().rsplit(")", 1)[1].split()
            except OSError:
                continue
            if int(fields[1]) == pid:
                return int(entry)
    return None


def one_run(pyspam: str, extra: list[str]) -> None:
    work = Path(tempfile.mkdtemp(prefix="pyspam-worker-cpu-"))
    out = work / "run"
    t0 = time.perf_counter()
    proc = subprocess.Popen([pyspam, "expand", "--quiet", "--out", str(out), *extra],
                            stdout=subprocess.DEVNULL, cwd=work)  # no checkout's pyspam there
    worker, samples = None, []
    last = (None, None)
    while proc.poll() is None:
        worker = worker or child_of(proc.pid)
        now = (cpu_seconds(proc.pid), cpu_seconds(worker))
        if None not in now:
            last = now
        samples.append((time.perf_counter() - t0, *last))
        time.sleep(0.05)
    wall = time.perf_counter() - t0
    if proc.returncode:
        raise SystemExit(f"pyspam expand failed ({proc.returncode})")
    loop = loop_seconds(out / "log.lammps")
    print(f"wall {wall:.2f} s, LAMMPS loop {loop:.2f} s")
    print("| wall (s) | pipeline CPU (s) | analysis process CPU (s) |\n|---|---|---|")
    for t in AT:
        seen = [s for s in samples if s[0] <= t and s[2] is not None]
        if seen and t < wall:
            print(f"| {t:g} | {seen[-1][1]:.2f} | {seen[-1][2]:.2f} |")
    print(f"| end ({wall:.2f}) | {last[0]:.2f} | {last[1]:.2f} |")


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--runs", type=int, default=2)
    p.add_argument("--variant", default=None, help="a checkout with its own .venv")
    p.add_argument("extra", nargs="*", help="arguments for pyspam expand (after --)")
    args = p.parse_args(argv)
    pyspam = str(Path(args.variant) / ".venv/bin/pyspam") if args.variant else PYSPAM
    for _ in range(args.runs):
        one_run(pyspam, args.extra)
    return 0


if __name__ == "__main__":
    sys.exit(main())
