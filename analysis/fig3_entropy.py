"""Paper Fig. 3: S_lab, S_lag and S_grid against t/tau for N = 256 ... 65536, and its table.

One panel per N (h = 6, dt = 0.05, to t = 2 tau, tau = 2L/c0), each spanning an entropy range of
k ln 4 per particle (N k ln 4 in all) from S_lag(0), as in the paper; a sixth panel overlays the
Lagrangian rises (S_lag - S_lag(0)) / ln 4 of all N. The table gives for every N the initial and final
S_lag and S_lab (final: mean over t >= 1.5 tau), the rise Delta S_lag in units of k ln 4, the times at
which S_lag made 50% and 90% of its rise, the largest |S_grid - S_lag|, the energy errors and the
wall times.

Outputs in --out: fig3_entropy.png, fig3_table.csv, fig3_table.md, fig3.json.

    python analysis/fig3_entropy.py            # N = 256 ... 65536, about 25 min on one core
    python analysis/fig3_entropy.py --quick    # N = 256 and 1024, seconds
"""

from __future__ import annotations

import math
import sys
import time

import numpy as np

import common
from common import LN4

SIDES = (16, 32, 64, 128, 256)
QUICK_SIDES = (16, 32)


def frames_for(side: int) -> int:
    """81 frames (every tau/40) up to N = 16384, so that Fig. 1's times 1/8 tau ... are frames;
    41 for N = 65536 (every tau/20) to keep its analysis and its 230 MB dump in bounds."""
    return 41 if side >= 256 else 81


def scene_for(side: int, t_end: float = 2.0):
    from pyspam.scenes import FreeExpansion

    return FreeExpansion(side=side, h=6.0, dt=0.05, t_end=t_end, frames=frames_for(side), seed=1,
                         grid=1.0)


def row_for(run) -> dict:
    s, a = run.series, run.attrs
    lag, lab = common.rise(s, "S_lag"), common.rise(s, "S_lab")
    dgrid = np.abs(s["S_grid"] - s["S_lag"])
    late = s["t_over_tau"] >= 0.5
    return {
        "N": int(a["N"]), "side": int(a["side"]), "frames": int(a["frames"]),
        "S_lag_0": lag["initial"], "S_lag_final": lag["final"],
        "S_lab_0": lab["initial"], "S_lab_final": lab["final"],
        "dS_lag_ln4": lag["rise_ln4"], "dS_lab_ln4": lab["rise_ln4"],
        "t50_tau": lag["t50"], "t90_tau": lag["t90"],
        "max_grid_minus_lag": float(np.max(dgrid)),
        "max_grid_minus_lag_late": float(np.max(dgrid[late])),
        "S_lag_final_std": lag["final_std"],
        "pairs_0": float(s["pairs_per_particle"][0]), "pairs_final": float(s["pairs_per_particle"][-1]),
        "energy_error": float(a["energy_error_max"]), "md_energy_error": float(a["md_energy_error_max"]),
        "wall_md_s": float(a["wall_md"]), "wall_total_s": float(a["wall_total"]),
    }


COLUMNS = [
    ("N", "N", "d"), ("S_lag_0", "S_lag(0)", ".4f"), ("S_lag_final", "S_lag final", ".4f"),
    ("S_lab_0", "S_lab(0)", ".4f"), ("S_lab_final", "S_lab final", ".4f"),
    ("dS_lag_ln4", "Delta S_lag / ln 4", ".3f"), ("t50_tau", "t50 / tau", ".3f"),
    ("t90_tau", "t90 / tau", ".3f"), ("max_grid_minus_lag", "max abs(S_grid - S_lag)", ".4f"),
    ("max_grid_minus_lag_late", "same, t >= tau/2", ".4f"),
    ("energy_error", "energy error (dump)", ".1e"), ("md_energy_error", "energy error (LAMMPS)", ".1e"),
    ("wall_md_s", "MD wall (s)", ".0f"), ("wall_total_s", "total wall (s)", ".0f"),
]

NOTES = ("h = 6, dt = 0.05, seed 1, LAMMPS velocity Verlet with the Lucy table, grid spacing 1. "
         "Entropies per particle in units of k. Final = mean over t >= 1.5 tau; Delta = final - "
         "initial; t50, t90: first time S_lag reaches S_lag(0) + 0.5 (0.9) Delta, interpolated "
         "between frames (every tau/40, tau/20 for N = 65536). Energy errors: largest relative "
         "drift of the total SPAM energy over the run, from the float32 dump and from LAMMPS's "
         "float64 thermo. Wall times: one core of the shared 2-core machine.")


def plot(runs, path):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    n = len(runs)
    ncol = 3 if n > 2 else n + 1
    nrow = math.ceil((n + 1) / ncol)
    fig, axes = plt.subplots(nrow, ncol, figsize=(4.0 * ncol, 3.1 * nrow), dpi=90, squeeze=False)
    axes = axes.ravel()
    for ax, run in zip(axes, runs):
        s = run.series
        t = s["t_over_tau"]
        s0 = s["S_lag"][0]
        ax.plot(t, s["S_lab"], "-", color="C3", lw=1.3, label=r"$S_{\rm lab}$")
        ax.plot(t, s["S_lag"], "-", color="C0", lw=1.3, label=r"$S_{\rm Lag}$")
        ax.plot(t, s["S_grid"], "o", color="k", ms=2.2, label=r"$S_{\rm grid}$")
        for y in (s0, s0 + LN4):
            ax.axhline(y, color="0.6", lw=0.7, ls="--")
        ax.set_ylim(s0 - 0.03 * LN4, s0 + 1.03 * LN4)
        ax.set_xlim(0, t[-1])
        ax.set_title(f"N = {run.scene.n}", fontsize=10)
        ax.set_xlabel(r"$t/\tau$")
        ax.set_ylabel(r"$S/Nk$ (range $\ln 4$)")
        ax.tick_params(labelsize=8)
    axes[0].legend(frameon=False, fontsize=8, loc="lower right")
    ax = axes[n]
    for k, run in enumerate(runs):
        s = run.series
        ax.plot(s["t_over_tau"], (s["S_lag"] - s["S_lag"][0]) / LN4, "-", lw=1.1, color=f"C{k}",
                label=f"N = {run.scene.n}")
    ax.axhline(1.0, color="0.6", lw=0.7, ls="--")
    ax.set_ylim(-0.03, 1.03)
    ax.set_xlim(0, max(r.series["t_over_tau"][-1] for r in runs))
    ax.set_title(r"$[S_{\rm Lag}(t) - S_{\rm Lag}(0)]/\ln 4$", fontsize=10)
    ax.set_xlabel(r"$t/\tau$")
    ax.legend(frameon=False, fontsize=7, loc="lower right")
    ax.tick_params(labelsize=8)
    for ax in axes[n + 1:]:
        ax.set_visible(False)
    fig.suptitle("Free expansion, Lucy h = 6: lab-frame (red), Lagrangian (blue) and grid (dots) "
                 "entropies", fontsize=10)
    fig.tight_layout()
    return common.save_figure(fig, path)


def main(argv=None):
    p = common.parser(__doc__.split("\n\n")[0])
    p.add_argument("--sides", type=int, nargs="+", default=None,
                   help=f"lattice sides L (N = L^2); default {' '.join(map(str, SIDES))}, "
                        f"--quick {' '.join(map(str, QUICK_SIDES))}")
    args = common.parse_args(p, argv)
    sides = args.sides or (QUICK_SIDES if args.quick else SIDES)
    t0 = time.perf_counter()
    print(f"fig3_entropy: N = {', '.join(str(s * s) for s in sides)}")
    runs = [common.get_run(scene_for(side), args.runs, args.reuse, args.verbose) for side in sides]
    rows = [row_for(r) for r in runs]
    out = args.out
    png = plot(runs, out / "fig3_entropy.png")
    csv_path, md_path = common.write_table(rows, COLUMNS, out / "fig3_table",
                                           "Fig. 3 table: entropy rises per N", NOTES)
    common.write_json(out / "fig3.json", {
        "script": "fig3_entropy.py", "quick": args.quick, "command": common.command_line(),
        "rows": rows, "run_dirs": [common.rel(r.run_dir) for r in runs],
        "reused": [r.reused for r in runs], "wall_script_s": time.perf_counter() - t0})
    print(open(md_path).read())
    print(f"wrote {png}, {csv_path}, {md_path} ({time.perf_counter() - t0:.0f} s)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
