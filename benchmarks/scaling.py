"""Benchmark: LAMMPS scale-out of the free expansion (issue 7), side by side in one run.

1. MD throughput, us per atom-step, at N = 16384 and 65536 (sides 128, 256) for: 1 rank; 2 MPI
   ranks on LAMMPS's default brick decomposition; 2 ranks balanced by recursive bisection once
   (static) and every 100 steps (dynamic); 2 OpenMP threads (waiting threads sleep, pyspam's
   default OMP_WAIT_POLICY=passive) and the same with spinning threads (active). Each is the
   pipeline's own engine call (``run_free_expansion``, or ``run_mpi`` for ranks) on the
   free-expansion initial state, in a fresh process: a warm-up chunk of ``--chunk`` steps (the
   expansion starts), then a measured chunk of as many steps, timed by LAMMPS's "Loop time". The
   configurations run interleaved, ``--repeats`` rounds, so that a change in the machine's load
   falls on all of them; the table gives the best and the median.
2. Load balance: atoms per rank (max/mean) of the default decomposition and of rcb for K = 2, 3,
   4, 8 ranks at t = 0 (LAMMPS's own decomposition, oversubscribed: counts, not times), and of
   the default brick grid for K up to 64 along a whole expansion (from the dump of part 3).
3. Pipeline overhead: ``pyspam expand`` on the default scene (N = 4096, 41 frames), serially and
   with 2 ranks: everything but LAMMPS's own MD loop (template filling, set-up, dump writing and
   reading, analysis, HDF5; from the wall_* attributes and LAMMPS's "Output" timing) over the MD
   loop time. Also the per-chunk MD cost along the run (for estimating long runs).
4. Peak memory, from short runs of each configuration: the process that builds the initial
   state and calls the engine, MPI rank 0 (resource.getrusage in the rank), and LAMMPS's own
   allocation per rank ("Per MPI rank memory allocation" in its log). A child's getrusage
   figure would not do for the ranks: Linux carries a parent's peak into a forked child's.

Prints machine, versions and load, markdown tables, and writes everything to ``--out`` (JSON).
Usage::

    python benchmarks/scaling.py [--sides 128 256] [--chunk 200] [--repeats 2] [--out FILE]
                                 [--parts md memory balance pipeline]

(``--repeats`` also repeats the pipeline runs; ``--parts pipeline`` measures only the overhead.)
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import re
import resource
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

CONFIGS = [  # label, ranks, threads, balance, extra environment
    ("1 rank", 1, 1, "none", {}),
    ("2 ranks, default decomposition", 2, 1, "none", {}),
    ("2 ranks, static rcb", 2, 1, "static", {}),
    ("2 ranks, dynamic rcb", 2, 1, "dynamic", {}),
    ("2 threads (passive wait)", 1, 2, "none", {}),
    ("2 threads (active wait)", 1, 2, "none", {"OMP_WAIT_POLICY": "active"}),
]
LOOP = re.compile(r"^Loop time of ([0-9.eE+-]+) on \d+ procs for (\d+) steps with (\d+) atoms",
                  re.M)
OUTPUT = re.compile(r"^Output\s*\|\s*[0-9.eE+-]+\s*\|\s*([0-9.eE+-]+)", re.M)
LAMMPS_MB = re.compile(r"Per MPI rank memory allocation \(min/avg/max\) = \S+ \| \S+ \| (\S+) Mbytes")


def peak_mb() -> dict:
    """Peak resident memory (MB) of this process."""
    return {"self_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024}


# ---------------------------------------------------------------- children (fresh processes)

def child_md(side: int, nprocs: int, threads: int, balance: str, chunk: int, frames: int) -> dict:
    """One engine call: ``frames`` frames ``chunk`` steps apart; LAMMPS's loop time per run."""
    from pyspam.lammps_engine import LOG_FILE, run_free_expansion
    from pyspam.mpi_worker import run_mpi
    from pyspam.scenes import FreeExpansion
    from pyspam.pair_spec import TableSpec

    scene = FreeExpansion(side=side)
    state = scene.initial_state()
    load = os.getloadavg()
    with tempfile.TemporaryDirectory() as tmp:
        kwargs = dict(pair=TableSpec(scene.kernel), dt=scene.dt, dump_every=chunk,
                      frames=frames, skin=1.0, tilt=float(getattr(state, "tilt", 0.0)),
                      threads=threads, balance=balance)
        t = time.perf_counter()
        if nprocs > 1:
            md = run_mpi(tmp, state.x, state.v, state.box_lo, state.box_hi, nprocs=nprocs,
                         **kwargs)
        else:
            md = run_free_expansion(tmp, state.x, state.v, state.box_lo, state.box_hi, **kwargs)
        wall = time.perf_counter() - t
        log = (Path(tmp) / LOG_FILE).read_text()
    loops = [(float(s), int(n), int(a)) for s, n, a in LOOP.findall(log)]
    runs = [lp for lp in loops if lp[1] > 0]
    return {"side": side, "N": scene.n, "np": nprocs, "threads": threads, "balance": balance,
            "us_per_atom_step": runs[-1][0] / runs[-1][1] / runs[-1][2] * 1e6 if runs else None,
            "chunk_seconds": [lp[0] for lp in runs], "wall": wall,
            "atoms_per_rank_start": md.extra.get("atoms_per_rank_start"),
            "atoms_per_rank_end": md.extra.get("atoms_per_rank_end"),
            "rank0_mb": md.extra.get("peak_rss_mb_rank0"),
            "lammps_mb": max((float(v) for v in LAMMPS_MB.findall(log)), default=None),
            "load_before": load, "load_after": os.getloadavg(), **peak_mb()}


def child_pipeline(nprocs: int) -> dict:
    """``pyspam expand`` on the default scene; its wall_* attributes and LAMMPS's timings."""
    from pyspam.lammps_engine import LOG_FILE
    from pyspam.runs import expand
    from pyspam.scenes import FreeExpansion

    load = os.getloadavg()
    tmp = tempfile.mkdtemp(prefix="pyspam-scaling-")
    report = expand(FreeExpansion(), Path(tmp) / "run", nprocs=nprocs,
                    oversubscribe=True)
    log = (report.run_dir / LOG_FILE).read_text()
    a = report.attrs
    loops = [(float(s), int(n), int(at)) for s, n, at in LOOP.findall(log)]
    output = sum(float(v) for v in OUTPUT.findall(log))  # dump writing, inside LAMMPS's runs
    loop_md = sum(lp[0] for lp in loops)
    return {"np": nprocs, "N": int(a["N"]), "frames": int(a["frames"]), "steps": int(a["steps"]),
            "wall_total": a["wall_total"], "wall_md": a["wall_md"],
            "wall_md_setup": a["wall_md_setup"], "wall_analysis": a["wall_analysis"],
            "lammps_loop": loop_md, "lammps_output": output,
            "chunk_us_per_atom_step": [lp[0] / lp[1] / lp[2] * 1e6 for lp in loops if lp[1]],
            "rank0_mb": a.get("peak_rss_mb_rank0"),
            "run_dir": str(report.run_dir), "load_before": load, "load_after": os.getloadavg(),
            **peak_mb()}


def run_child(kind: str, args: dict, env: dict | None = None) -> dict:
    cmd = [sys.executable, __file__, "--child", kind, json.dumps(args)]
    p = subprocess.run(cmd, capture_output=True, text=True, env={**os.environ, **(env or {})})
    if p.returncode != 0:
        raise RuntimeError(f"{kind} {args} failed:\n{p.stderr[-3000:]}")
    return json.loads(p.stdout.strip().splitlines()[-1])


# ---------------------------------------------------------------- brick imbalance along a run

def brick_grid(k: int) -> tuple[int, int]:
    """LAMMPS's default 2D grid for k ranks on a square box: the factor pair closest to square
    (the least sub-domain perimeter); which of the two orientations does not matter here."""
    return min(((px, k // px) for px in range(1, k + 1) if k % px == 0),
               key=lambda g: (g[0] + g[1], g[0]))


def brick_imbalance(dump: Path, ks) -> dict:
    """max/mean atoms per rank of the uniform brick grid, per frame of a dump."""
    import warnings

    import MDAnalysis as mda

    warnings.filterwarnings("ignore", module="MDAnalysis")
    u = mda.Universe(str(dump), format="LAMMPSDUMP", topology_format="LAMMPSDUMP")
    out = {k: [] for k in ks}
    for ts in u.trajectory:
        box = ts.dimensions[:2]
        x = np.mod(u.atoms.positions[:, :2], box) / box  # in [0, 1)
        for k in ks:
            px, py = brick_grid(k)
            cell = (np.minimum((x[:, 0] * px).astype(int), px - 1) * py
                    + np.minimum((x[:, 1] * py).astype(int), py - 1))
            counts = np.bincount(cell, minlength=k)
            out[k].append(float(counts.max() / counts.mean()))
    return out


# ---------------------------------------------------------------- main

def machine() -> dict:
    from pyspam.lammps_engine import lammps_version

    cpu = next((ln.split(":", 1)[1].strip() for ln in open("/proc/cpuinfo")
                if ln.startswith("model name")), platform.processor())
    mpich = subprocess.run([str(Path(sys.executable).parent / "mpichversion")],
                           capture_output=True, text=True).stdout.split("\n")[0]
    import MDAnalysis

    return {"host": platform.node(), "cpu": cpu, "cores": os.cpu_count(),
            "python": platform.python_version(), "numpy": np.__version__,
            "lammps": lammps_version(), "mdanalysis": MDAnalysis.__version__,
            "mpich": mpich.split(":")[-1].strip(), "load_start": os.getloadavg(),
            "date": time.strftime("%Y-%m-%d %H:%M")}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sides", type=int, nargs="+", default=[128, 256])
    ap.add_argument("--chunk", type=int, default=200, help="steps per chunk (warm-up, measure)")
    ap.add_argument("--repeats", type=int, default=2)
    ap.add_argument("--out", default="scaling.json")
    ap.add_argument("--skip-md", action="store_true", help="only parts 2-4")
    ap.add_argument("--parts", nargs="+", default=["md", "memory", "balance", "pipeline"],
                    choices=["md", "memory", "balance", "pipeline"],
                    help="which parts to run (default all)")
    ap.add_argument("--child", nargs=2, help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.child:
        kind, params = args.child[0], json.loads(args.child[1])
        print(json.dumps(child_md(**params) if kind == "md" else child_pipeline(**params)))
        return

    info = {"machine": machine()}
    print("machine:", json.dumps(info["machine"]), flush=True)

    # 1. throughput, interleaved rounds
    md = []
    if not args.skip_md and "md" in args.parts:
        for side in args.sides:
            for rep in range(args.repeats):
                for label, k, t, bal, env in CONFIGS:
                    r = run_child("md", {"side": side, "nprocs": k, "threads": t, "balance": bal,
                                         "chunk": args.chunk, "frames": 3}, env)
                    r.update(label=label, repeat=rep)
                    md.append(r)
                    print(f"N={r['N']:6d} {label:32s} {r['us_per_atom_step']:.3f} us/atom-step "
                          f"(load {r['load_before'][0]:.2f}->{r['load_after'][0]:.2f})",
                          flush=True)
    info["md"] = md

    # 4. memory of every configuration (short runs: memory does not depend on the load)
    mem = []
    for side in args.sides if "memory" in args.parts else []:
        for label, k, t, bal, env in CONFIGS[:5]:
            r = run_child("md", {"side": side, "nprocs": k, "threads": t, "balance": bal,
                                 "chunk": 20, "frames": 2}, env)
            r.update(label=label)
            mem.append(r)
    info["memory"] = mem

    # 2. decomposition balance at t = 0, K ranks (counts only; oversubscribed)
    balance = []
    for k in (2, 3, 4, 8) if "balance" in args.parts else []:
        for bal in ("none", "static"):
            r = run_child("md", {"side": 128, "nprocs": k, "threads": 1, "balance": bal,
                                 "chunk": 1, "frames": 2})
            counts = r["atoms_per_rank_start"]
            balance.append({"K": k, "balance": bal, "atoms_per_rank": counts,
                            "imbalance": max(counts) / (sum(counts) / len(counts))})
            print(f"K={k} {bal:7s} atoms per rank {counts}", flush=True)
    info["balance_t0"] = balance

    # 3. pipeline overhead on the default scene
    pipe = [run_child("pipeline", {"nprocs": k}) for _ in range(args.repeats)
            for k in (1, 2)] if "pipeline" in args.parts else []
    for p in pipe:
        # the ratio: everything but LAMMPS's `run` commands (wall_md) over wall_md
        p["overhead_ratio"] = (p["wall_total"] - p["wall_md"]) / p["wall_md"]
        # stricter: dump writing (inside the runs) and the runs' own set-up count as overhead too
        md_loop = p["lammps_loop"] - p["lammps_output"]
        p["overhead_ratio_strict"] = (p["wall_total"] - md_loop) / md_loop
        p["wall_other"] = p["wall_total"] - p["wall_md"] - p["wall_md_setup"] - p["wall_analysis"]
        print(f"pipeline np={p['np']}: total {p['wall_total']:.2f} s, wall_md {p['wall_md']:.2f} "
              f"s, overhead ratio {p['overhead_ratio']:.3f} (strict: "
              f"{p['overhead_ratio_strict']:.3f})", flush=True)
    info["pipeline"] = pipe
    ks = (2, 3, 4, 8, 16, 32, 64)
    info["brick_imbalance"] = ({str(k): v for k, v in brick_imbalance(
        Path(pipe[0]["run_dir"]) / "trajectory.lammpstrj", ks).items()}
        if pipe and "balance" in args.parts else {})
    for p in pipe:  # the pipeline runs' directories (dump, restarts) are not needed any more
        shutil.rmtree(Path(p["run_dir"]).parent, ignore_errors=True)
    info["machine"]["load_end"] = os.getloadavg()
    Path(args.out).write_text(json.dumps(info, indent=1))
    print_tables(info)


def print_tables(info: dict) -> None:
    m = info["machine"]
    print(f"\nMachine: {m['cpu']}, {m['cores']} cores; Python {m['python']}, numpy {m['numpy']}, "
          f"LAMMPS {m['lammps']}, MPICH {m['mpich']}, MDAnalysis {m['mdanalysis']}; "
          f"{m['date']}; load average at start {m['load_start'][0]:.2f}, at end "
          f"{m['load_end'][0]:.2f}\n")
    if info["md"]:
        print("| N | configuration | us/atom-step best | median | speed-up (best) | speed-up "
              "(median) | atoms per rank, start -> end | load |")
        print("|---|---|---|---|---|---|---|---|")
        for n in sorted({r["N"] for r in info["md"]}):
            rows = [r for r in info["md"] if r["N"] == n]
            base = [r["us_per_atom_step"] for r in rows if r["label"] == "1 rank"]
            for label, *_ in CONFIGS:
                us = [r["us_per_atom_step"] for r in rows if r["label"] == label]
                rr = [r for r in rows if r["label"] == label]
                apr = rr[0]["atoms_per_rank_start"]
                apr = f"{apr} -> {rr[0]['atoms_per_rank_end']}" if apr else "-"
                loads = ", ".join(f"{r['load_before'][0]:.1f}" for r in rr)
                print(f"| {n} | {label} | {min(us):.3f} | {statistics.median(us):.3f} | "
                      f"{min(base) / min(us):.2f} | "
                      f"{statistics.median(base) / statistics.median(us):.2f} | {apr} | "
                      f"{loads} |")
    if info["memory"]:
        print("\n| N | configuration | peak RSS MB, calling process | rank 0 | LAMMPS per rank |")
        print("|---|---|---|---|---|")
        for r in info["memory"]:
            rank0 = f"{r['rank0_mb']:.0f}" if r["rank0_mb"] else "(same process)"
            print(f"| {r['N']} | {r['label']} | {r['self_mb']:.0f} | {rank0} | "
                  f"{r['lammps_mb']:.1f} |")
    if info["balance_t0"]:
        print("\n| K ranks | decomposition | atoms per rank at t = 0 | max/mean |")
        print("|---|---|---|---|")
        for b in info["balance_t0"]:
            name = "default brick grid" if b["balance"] == "none" else "rcb (static)"
            print(f"| {b['K']} | {name} | {b['atoms_per_rank']} | {b['imbalance']:.2f} |")
    imb = info["brick_imbalance"]
    if imb:
        frames = len(next(iter(imb.values())))
        picks = sorted({0, frames // 8, frames // 4, frames // 2, frames - 1})
        t = np.linspace(0.0, 2.0, frames)
        print("\nDefault brick grid, max/mean atoms per rank along the expansion (N = 4096 dump; "
              "the expansion is self-similar in t/tau):\n")
        print("| K (grid) | " + " | ".join(f"t/tau = {t[i]:.2f}" for i in picks) + " | mean |")
        print("|---|" + "---|" * (len(picks) + 1))
        for k, v in imb.items():
            px, py = brick_grid(int(k))
            print(f"| {k} ({px}x{py}) | " + " | ".join(f"{v[i]:.2f}" for i in picks)
                  + f" | {np.mean(v):.2f} |")
    if not info["pipeline"]:
        return
    print("\n| pipeline | N | wall_total s | wall_md s | wall_md_setup s | wall_analysis s | "
          "other s | (total - wall_md) / wall_md | LAMMPS loop s (dump writing s) | strict "
          "ratio | peak RSS MB (rank 0) | load |")
    print("|---|---|---|---|---|---|---|---|---|---|---|---|")
    for p in info["pipeline"]:
        print(f"| np {p['np']} | {p['N']} | {p['wall_total']:.2f} | {p['wall_md']:.2f} | "
              f"{p['wall_md_setup']:.2f} | {p['wall_analysis']:.2f} | {p['wall_other']:.2f} | "
              f"{p['overhead_ratio']:.3f} | {p['lammps_loop']:.2f} ({p['lammps_output']:.2f}) | "
              f"{p['overhead_ratio_strict']:.3f} | {p['self_mb']:.0f} "
              f"({p['rank0_mb'] or 0:.0f}) | {p['load_before'][0]:.1f} |")
    c = info["pipeline"][0]["chunk_us_per_atom_step"]
    print("\nMD cost along the default run (1 rank), us/atom-step per frame interval: first "
          f"{c[0]:.3f}, quarter {c[len(c) // 4]:.3f}, half {c[len(c) // 2]:.3f}, last {c[-1]:.3f}, "
          f"mean {np.mean(c):.3f}")

if __name__ == "__main__":
    main()
