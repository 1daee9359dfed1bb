"""Long shear runs (issue 12): Table I at the paper's run length for eps = 0.1, the other rates 3x
longer than analysis/table1.py, each with the energy-balance identity over the whole run.

Until issue 12 the isoenergetic SLLOD scheme had a period-2 mode of the Gaussian multiplier that
grew as exp(zeta t) and, past about 1100 time units at eps = 0.1, left the fluid in a state without
shear stress (pyspam.numpy_shear, module notes). This script runs (or reuses) the long runs with the
fixed scheme and writes ``analysis/long_shear_results.md`` and ``.csv`` next to itself.

Usage::

    python analysis/long_shear.py [--out runs/long-shear] [--runs 0.1:30000 0.05:2400 ...]

Each run is ``pyspam shear --rate EPS --time T`` (N = 1024, dt = 0.005, seed 1, the embedded
defaults) in ``OUT/eps<EPS>-t<T>``; one whose results.h5 exists is read back, not run again (runs
are independent: start several of these scripts, or ``pyspam shear`` by hand into the same
layout, to use more cores).
"""

from __future__ import annotations

import argparse
import csv
import platform
import sys
from dataclasses import replace
from pathlib import Path

import numpy as np

from table1 import table_md

from pyspam.results import read_results
from pyspam.runs import versions
from pyspam.shear import Shear
from pyspam.shear_pipeline import RESULTS_FILE, shear

HERE = Path(__file__).resolve().parent
#: (rate, time): eps = 0.1 at the paper's 30000 (and the issue's 3000 check); the other rates at
#: 3x analysis/table1.py's
DEFAULT_RUNS = ("0.1:30000", "0.1:3000", "0.05:2400", "0.02:4800", "0.01:9000", "0.005:12000",
                "0.0005:15000")
#: the identity the issue asks of the whole run, and of the 3000-unit check at eps = 0.1
IDENTITY_GOAL = 1e-4

#: measured before the fix (commit d4ddd1d, the scheme that reused the constraint's multiplier in
#: the next first half kick), against the fixed scheme: same command, same start
BEFORE_AFTER = [
    ("`pyspam shear --rate 0.1 --time 1500 --side 12` (N = 144)", "0.1741 ± 0.07", "-1.4e-01",
     "0.294 ± 0.003", "-1.3e-09"),
    ("`pyspam shear --rate 0.1 --time 1500` (N = 1024; issue 12)", "0.1595 ± 0.069", "-1.5e-01",
     "not rerun (the runs below go longer)", ""),
    ("`pyspam shear --rate 0.1 --time 3000` (N = 1024; issue 12)", "0.0013", "order 1",
     "0.308 ± 0.0014", "-3.3e-09"),
]
#: the period-2 amplitude of zeta before the fix (numpy engine, N = 144, eps = 0.1, the start of
#: the first row above; half the difference of the even- and odd-step means over 10 time units)
ALTERNATION_BEFORE = ((100, 1.2e-5), (400, 2.1e-3), (700, 0.31), (900, 9.8), (1050, 134),
                      (1150, 399))


def parse_runs(specs) -> list[tuple[float, float]]:
    out = []
    for s in specs:
        rate, _, t = s.partition(":")
        out.append((float(rate), float(t)))
    return out


def get(out: Path, rate: float, t: float) -> dict:
    run_dir = out / f"eps{rate:g}-t{t:g}"
    path = run_dir / RESULTS_FILE
    if not path.is_file():
        print(f"running eps = {rate:g} to t = {t:g} in {run_dir}", flush=True)
        shear(replace(Shear(), rate=rate, time=t), run_dir, force=True, verbose=True,
              command_line=f"pyspam shear --rate {rate:g} --time {t:g} --out {run_dir}")
    attrs, series = read_results(path)
    attrs = dict(attrs)
    # a run made before the guard existed has no valid flag: it must be complete, and its
    # identity is checked from the series below like every other run's
    if not attrs.get("complete", False) or not attrs.get("valid", True):
        raise SystemExit(f"{path}: not a complete valid run ({attrs.get('invalid_reason', '')})")
    attrs["identity_whole_run"] = whole_run_identity(series)
    return attrs


def whole_run_identity(series) -> float:
    """<zeta>/<zeta_G> - 1 over the whole run from the stored per-sample means, weighted by 2K
    (the guard's definition; an independent check of what the guard kept during the run)."""
    k, z, zg = (np.asarray(series[q], dtype=np.float64) for q in ("K", "zeta", "zeta_gauss"))
    return float(np.sum(k * z) / np.sum(k * zg) - 1.0)


def report(rows: list[dict]) -> list[str]:
    v = versions()
    lines = ["# Long shear runs (recorded output of analysis/long_shear.py)", "",
             f"Machine: {platform.machine()}, Python {platform.python_version()}; LAMMPS "
             f"{v['version_lammps']}; each run on one core (two ran at a time on the 2-core "
             "machine, so the wall times include that contention).", "",
             "N = 1024, h = 6, rho0/4, E = N/2, dt = 0.005, seed 1 (`pyspam shear` defaults); "
             "averages over the last half, errors the larger of the 10- and 5-block standard "
             "errors; z as in table1_results.md.", "",
             "## The defect and the fix", "",
             "The isoenergetic constraint fixes only a whole step's friction. The scheme before "
             "issue 12 reused the constraint's multiplier zeta in the next first half kick, so a "
             "perturbation of one step's zeta was answered by the opposite one in the next: a "
             "period-2 mode of the multiplier with a factor -(1 + zeta dt) per step, growing as "
             "exp(zeta t) (zeta = 0.017 at eps = 0.1, the rate the issue measured), seeded at "
             "O(dt^2). Its sample means cancelled, so the identity looked fine until the "
             "alternating half kicks were large enough to wipe out the velocity correlations that "
             "carry P_xy. Now the first half kick takes the continuous Gaussian multiplier of the "
             "state, and the constraint sets the second half kick alone (pyspam.numpy_shear, "
             "module notes; the LAMMPS callback sets the half-step velocities for it).", "",
             "Period-2 amplitude of zeta before the fix (numpy engine, N = 144, eps = 0.1): "
             + ", ".join(f"{a:.2g} at t = {t}" for t, a in ALTERNATION_BEFORE)
             + "; after the fix the step-to-step second difference of zeta stays at the "
             "integrator's O(dt^2) level (tests/test_shear_stability.py).", "",
             "| command | eta before | <zeta>/<zeta_G> - 1 before | eta after | after |",
             "|---|---|---|---|---|"]
    lines += [f"| {c} | {b} | {bw} | {a} | {aw} |" for c, b, bw, a, aw in BEFORE_AFTER]
    lines += ["", "## Runs with the fixed scheme", ""]
    lines += table_md([("", r) for r in rows])
    lines += ["", "The identity and the guard of each run: <zeta>/<zeta_G> - 1 over the averaged "
              "half (`work_balance`) and over the whole run (from the stored samples, weighted by "
              "2K as the guard does), the largest energy error of a step (rms over a sample, "
              "kept by the guard) and LAMMPS's own "
              f"energy error at the checkpoints. The issue asks |identity| < {IDENTITY_GOAL:g}.",
              "",
              "| eps | time | identity, last half | identity, whole run | largest step energy "
              "error | energy error (LAMMPS) | us/step |", "|---|---|---|---|---|---|---|"]
    for a in rows:
        step = (f"{a['guard_step_error_max']:.1e}" if "guard_step_error_max" in a
                else "(started with the fixed scheme before the guard was added)")
        lines.append(f"| {a['rate']:g} | {a['time']:g} | {a['work_balance']:.1e} | "
                     f"{a['identity_whole_run']:.1e} | {step} | "
                     f"{a['energy_error_max']:.1e} | {a['us_per_step']:.0f} |")
    worst = max(max(abs(a["work_balance"]), abs(a["identity_whole_run"])) for a in rows)
    lines += ["", f"Largest |identity| over these runs: {worst:.1e} "
              f"({'within' if worst < IDENTITY_GOAL else 'NOT within'} {IDENTITY_GOAL:g})."]
    return lines


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default="runs/long-shear", help="run directories")
    ap.add_argument("--runs", nargs="+", default=list(DEFAULT_RUNS), metavar="EPS:T")
    args = ap.parse_args(argv)
    out = Path(args.out)
    rows = [get(out, r, t) for r, t in parse_runs(args.runs)]
    lines = report(rows)
    (HERE / "long_shear_results.md").write_text("\n".join(lines) + "\n")
    keys = ["rate", "time", "eta", "eta_error", "eta_z", "kT", "Pxx_kin", "Pxx_pot", "Pxy_kin",
            "Pxy_pot", "Pyy_kin", "Pyy_pot", "work_balance", "identity_whole_run",
            "guard_step_error_max", "energy_error_max", "wall_md", "us_per_step"]
    with open(HERE / "long_shear_results.csv", "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(keys)
        for a in rows:
            w.writerow([a.get(k, "") for k in keys])
    print("\n".join(lines))
    return 0


if __name__ == "__main__":
    sys.exit(main())
