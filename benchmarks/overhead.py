"""Benchmark (issue 17): the whole pipeline against bare LAMMPS running the same MD, process
against process.

``pyspam expand --quiet`` (defaults, or ``--side``/``--t-end`` given here) in a fresh process,
against a fresh Python that loads the LAMMPS module (with the MPI library it links to, the one
step it cannot do without) and runs that very run's own ``in.lammps`` with the dump, the restart
files, ``pair_write``, the energy guard and the thermo output removed and all its ``run``
commands merged into one. Both are timed from outside, start to exit (``time.perf_counter``
around ``subprocess.run``). One warm-up pair, then ``--pairs`` rounds, each running every
contestant once in an order drawn at random (``--seed``), so that a drift of the machine falls on
all alike (until session 13 pyspam always went first); the machine's 1-minute load
(``os.getloadavg``) is recorded before and after each process, and the cores' time the
hypervisor took meanwhile (``/proc/stat``'s steal, which no load average shows). The ratio is
taken pair by pair (pyspam / bare of the same pair); the table gives medians and ranges. Each
process's LAMMPS loop times (the sum of the ``Loop time`` lines of its ``log.lammps``) split its
wall time in two: the MD loop, whose ratio holds the machine's noise and the analysis's share
of the cores, and the rest (start-up, set-up, the time after the MD), whose difference, pyspam's
minus bare's, is the pipeline's fixed cost, hardly touched by the noise of the loop. Extra
settings (``--setting skin=0.5`` ...) are not taken: this measures the pipeline as a user runs it.

``--also after`` adds to every round ``pyspam expand`` with the analysis after the MD (the API's
``concurrent_analysis=False``; the command still starts its analysis process, which then waits
unused), so that the analysis process's share of the machine can be told from the rest;
``--also replay`` adds bare LAMMPS running the run's own ``in.lammps`` as the pipeline issued it
(its 41 chunks, binary frames, restart files, guard and thermo output), so that what the
pipeline's LAMMPS commands cost can be told from what its Python process costs.

``--compare DIR`` adds, to every round, the same ``pyspam expand`` run from another checkout
with its own virtual environment (``DIR/.venv/bin/pyspam``; for instance ``git worktree add
/tmp/perf_base <commit> && python3 -m venv /tmp/perf_base/.venv && /tmp/perf_base/.venv/bin/pip
install -e /tmp/perf_base``: ``PYTHONPATH=DIR`` would give the other code this checkout's LAMMPS
templates, which an editable install maps), so that a change is measured against the code
before it under the same load.

pyspam's modules are compiled to bytecode first (``compileall``), as Python does on the first
import unless ``PYTHONDONTWRITEBYTECODE`` is set, as it is on this machine.

Usage::

    python benchmarks/overhead.py [--side 64] [--t-end T] [--pairs 3] [--large] [--json FILE]
                                  [--pyspam-args "--np 2"] [--compare DIR]
                                  [--also after replay] [--seed 13] [--keep DIR]

``--large`` runs N = 65536 (side 256) instead (to 2 tau unless ``--t-end``: about 10 minutes a
process here).
"""

from __future__ import annotations

import argparse
import compileall
import json
import os
import random
import re
import shlex
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

VENV_BIN = Path(sys.executable).parent
PYSPAM = str(VENV_BIN / "pyspam")

#: in.lammps lines a bare run leaves out (outputs and checks the pipeline adds)
DROP = re.compile(r"^(dump|dump_modify|undump|write_restart|restart|pair_write|thermo|thermo_style|"
                  r"thermo_modify|fix\s+guard|variable\s+(e_drift|unstable))\b")
RUN = re.compile(r"^run\s+(\d+)")
#: ``pyspam`` with the analysis after the MD (``--also after``)
AFTER = ("import functools\nimport pyspam.cli, pyspam.runs\n"
         "pyspam.runs.expand = functools.partial(pyspam.runs.expand, concurrent_analysis=False)\n"
         "pyspam.cli.console()  # as the pyspam command runs main\n")

BARE = r"""
import ctypes, importlib.metadata, sys
for f in importlib.metadata.files("mpich") or ():
    if str(f).endswith("libmpi.so.12"):
        ctypes.CDLL(str(f.locate()), mode=ctypes.RTLD_GLOBAL)
from lammps import lammps
lmp = lammps(cmdargs=["-screen", "none", "-nocite", "-log", sys.argv[2]])
lmp.file(sys.argv[1])
lmp.close()
"""


def bare_input(in_lammps: str) -> str:
    """The run's own commands minus outputs and checks, its runs merged into one."""
    lines, steps = [], 0
    for line in in_lammps.splitlines():
        s = line.strip()
        if not s or s.startswith("#") or DROP.match(s):
            continue
        m = RUN.match(s)
        if m:
            steps += int(m.group(1))
            continue
        lines.append(s)
    return "\n".join(lines + [f"run {steps}"]) + "\n"


def prepare_bare(run: Path, bare_dir: Path) -> Path:
    """``bare_dir`` made ready for bare LAMMPS: the pyspam run's data file and pair table,
    ``bare.in`` (its ``in.lammps`` by :func:`bare_input`) and ``replay.in`` (as it ran)."""
    bare_dir.mkdir(parents=True, exist_ok=True)
    for f in ("initial.data", "lucy.table"):
        shutil.copy(run / f, bare_dir / f)
    ran = (run / "in.lammps").read_text()
    (bare_dir / "bare.in").write_text(bare_input(ran))
    (bare_dir / "replay.in").write_text(ran)
    return bare_dir


LOOP = re.compile(r"^Loop time of ([0-9.eE+-]+)", re.M)


def loop_seconds(log: Path) -> float:
    """The summed ``Loop time`` of a LAMMPS log (every ``run``'s MD loop, without its set-up)."""
    return sum(float(t) for t in LOOP.findall(log.read_text()))


def stolen() -> float:
    """CPU seconds the hypervisor has taken from this machine's cores since boot (the ``steal``
    column of ``/proc/stat``, all cores): time a virtual core was ready to run and its host ran
    something else, which the load average does not show."""
    fields = Path("/proc/stat").read_text().split("\n", 1)[0].split()
    return int(fields[8]) / os.sysconf("SC_CLK_TCK") if len(fields) > 8 else 0.0


def machine() -> str:
    """The processor as ``/proc/cpuinfo`` names it (its first core), with the number of cores:
    these VMs come in kinds whose whole-process ratios differ (family 23 and 25 of AMD's EPYC so
    far), which the model name alone ("AMD EPYC") does not tell apart."""
    info = {}
    for line in Path("/proc/cpuinfo").read_text().split("\n\n", 1)[0].splitlines():
        key, _, value = line.partition(":")
        info[key.strip()] = value.strip()
    return (f"{info.get('model name', '?')} family {info.get('cpu family', '?')} model "
            f"{info.get('model', '?')}, {os.cpu_count()} cores")


def timed(cmd, cwd, env=None) -> dict:
    load0, steal0 = os.getloadavg()[0], stolen()
    tic = time.perf_counter()
    proc = subprocess.run(cmd, cwd=cwd, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                          text=True)
    wall = time.perf_counter() - tic
    load1, steal1 = os.getloadavg()[0], stolen()
    if proc.returncode:
        raise SystemExit(f"{shlex.join(cmd)} failed ({proc.returncode}): {proc.stderr[-2000:]}")
    return {"wall": wall, "load_before": load0, "load_after": load1, "steal": steal1 - steal0}


def med_range(values) -> str:
    return f"{statistics.median(values):.3f} ({min(values):.3f}-{max(values):.3f})"


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--side", type=int, default=None)
    p.add_argument("--t-end", type=float, default=None)
    p.add_argument("--pairs", type=int, default=3)
    p.add_argument("--large", action="store_true", help="N = 65536 (side 256)")
    p.add_argument("--pyspam-args", default="", help="extra arguments for pyspam expand")
    p.add_argument("--compare", default=None, metavar="DIR",
                   help="also run DIR/.venv/bin/pyspam (another checkout) in every round")
    p.add_argument("--json", default=None)
    p.add_argument("--keep", default=None, help="keep the work directory here")
    p.add_argument("--also", nargs="+", default=[], choices=("after", "replay"),
                   help="also, in every round: after, pyspam with the analysis after the MD; "
                        "replay, bare LAMMPS running the run's own in.lammps")
    p.add_argument("--seed", type=int, default=13, help="seed of the rounds' orders")
    args = p.parse_args(argv)
    if args.compare and not (Path(args.compare) / ".venv/bin/pyspam").exists():
        p.error(f"--compare: {args.compare}/.venv/bin/pyspam does not exist (give the checkout "
                "a virtual environment of its own, with pip install -e)")
    side = args.side or (256 if args.large else None)
    extra = (["--side", str(side)] if side else []) + \
        (["--t-end", repr(args.t_end)] if args.t_end is not None else []) + \
        shlex.split(args.pyspam_args)
    # pyspam's bytecode compiled, as a Python writes it on the first import (this machine sets
    # PYTHONDONTWRITEBYTECODE=1, which made every run compile pyspam's modules again: 0.04-0.07 s
    # of imports; bare LAMMPS imports nothing of pyspam's)
    import pyspam

    for root in [Path(pyspam.__file__).parent] + ([Path(args.compare) / "pyspam"]
                                                   if args.compare else []):
        compileall.compile_dir(str(root), quiet=1)
    work = Path(args.keep or tempfile.mkdtemp(prefix="pyspam-overhead-"))
    work.mkdir(parents=True, exist_ok=True)
    env = dict(os.environ, OMP_NUM_THREADS=os.environ.get("OMP_NUM_THREADS", "1"))

    def pyspam_run(tag, checkout=None, after=False):
        out = work / f"run-{tag}"
        exe = PYSPAM if checkout is None else str(Path(checkout).resolve() / ".venv/bin/pyspam")
        cmd = [sys.executable, "-c", AFTER] if after else [exe]
        t = timed([*cmd, "expand", "--quiet", "--out", str(out), "--force", *extra],
                  cwd=work, env=env)
        t["loop"] = loop_seconds(out / "log.lammps")
        return t, out

    # the warm-up pyspam run also gives the in.lammps the bare run replays
    warm, out = pyspam_run("warm")
    bare_dir = prepare_bare(out, work / "bare")

    def lammps_run(name):
        """Bare LAMMPS running ``name``.in (``bare``, or ``replay``: the run's own in.lammps)."""
        frames = bare_dir / "frames"  # the replay's binary frames, which nothing converts
        shutil.rmtree(frames, ignore_errors=True)
        frames.mkdir()
        t = timed([sys.executable, "-c", BARE, f"{name}.in", f"log.{name}"], cwd=bare_dir, env=env)
        t["loop"] = loop_seconds(bare_dir / f"log.{name}")
        return t

    contestants = {"pyspam": lambda k: pyspam_run(k % 2)[0], "bare": lambda k: lammps_run("bare")}
    if args.compare:
        contestants["other"] = lambda k: pyspam_run(f"other-{k % 2}", args.compare)[0]
        pyspam_run("warm-other", args.compare)
    if "after" in args.also:
        contestants["after"] = lambda k: pyspam_run(f"after-{k % 2}", after=True)[0]
    if "replay" in args.also:
        contestants["replay"] = lambda k: lammps_run("replay")
        lammps_run("replay")
    lammps_run("bare")
    rng = random.Random(args.seed)
    rows = []
    for k in range(args.pairs):
        order = list(contestants)
        rng.shuffle(order)
        row = {w: contestants[w](k) for w in order}
        row["order"] = order
        row["ratio"] = row["pyspam"]["wall"] / row["bare"]["wall"]
        rows.append(row)
        print(f"round {k + 1}: " + ", ".join(
            f"{w} {row[w]['wall']:.3f} s, loop {row[w]['loop']:.3f} s (load "
            f"{row[w]['load_before']:.2f}->{row[w]['load_after']:.2f}, steal "
            f"{row[w]['steal']:.2f} s)" for w in order)
            + f"; ratio {row['ratio']:.3f}", flush=True)
    attrs = json.loads((out / "run.json").read_text())
    n = (side or 64) ** 2
    loads = [r[w][x] for r in rows for w in contestants for x in ("load_before", "load_after")]
    steal = [r[w]["steal"] / r[w]["wall"] for r in rows for w in contestants]
    print(f"\nN = {n}, pyspam expand --quiet {shlex.join(extra)}, {args.pairs} rounds after a "
          f"warm-up, each in an order drawn at random (seed {args.seed}); load "
          f"{min(loads):.2f}-{max(loads):.2f}; cores' time stolen by the host "
          f"{min(steal):.1%}-{max(steal):.1%} of a process's wall time (all cores); "
          f"{machine()}\n")
    what = " ".join(["pyspam expand --quiet", *map(shlex.quote, extra)])
    names = {"pyspam": f"`{what}`", "other": f"the same from {args.compare}",
             "after": "the same, the analysis after the MD (`concurrent_analysis=False`)",
             "replay": "bare LAMMPS running the run's own in.lammps (chunks, dumps, restarts, "
                       "guard, thermo)",
             "bare": "bare LAMMPS, same MD"}
    print("| what | wall (s) | LAMMPS loop (s) | outside the loop (s) | wall / bare's | "
          "loop / bare's | outside the loop - bare's (s) |\n|---|---|---|---|---|---|---|")
    for w in [c for c in ("pyspam", "other", "after", "replay", "bare") if c in contestants]:
        outside = [r[w]["wall"] - r[w]["loop"] for r in rows]
        cells = [med_range([r[w]["wall"] for r in rows]), med_range([r[w]["loop"] for r in rows]),
                 med_range(outside)]
        if w != "bare":
            cells += [med_range([r[w]["wall"] / r["bare"]["wall"] for r in rows]),
                      med_range([r[w]["loop"] / r["bare"]["loop"] for r in rows]),
                      med_range([(r[w]["wall"] - r[w]["loop"]) - (r["bare"]["wall"]
                                                                 - r["bare"]["loop"])
                                 for r in rows])]
            if w == "pyspam":
                cells[3] = f"**{cells[3]}**"
        else:
            cells += ["-", "-", "-"]
        print(f"| {names[w]} | " + " | ".join(cells) + " |")
    if args.json:
        Path(args.json).write_text(json.dumps({"n": n, "extra": extra, "rows": rows,
                                               "warm": warm, "run": attrs,
                                               "machine": machine()}, indent=1))
    if not args.keep:
        shutil.rmtree(work, ignore_errors=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
