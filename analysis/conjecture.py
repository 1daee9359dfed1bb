"""The paper's open conjecture (Sec. V), tested (issue 16): is the entropy rise of the free
expansion the excess local Kolmogorov-Sinai entropy, measured against the final state's?

For each N (sides 8, 12, 16: N = 64, 144, 256; h = 3, the paper's gas in its 2L x 2L box), seeds
1..5 of the initial velocities and tangent bases 0 and 1, ``pyspam lyapunov`` runs the expansion
to 2 tau with the first 2N tangent vectors (``--vectors ks``) and continues 2 tau in the expanded
state. The comparison, fixed before the runs (REPRODUCTION.md, "The comparison, written down
first"):

* h(t) = h_ks(t) / N, the growth rate of the leading 2N-volume per QR interval (per particle);
* h_eq = the mean of h over the continuation (2 tau, 4 tau], per run;
* E(t) = int_0^t [h(t') - h_eq] dt' per particle, E = E(2 tau);
* Delta S = S_lag(2 tau) - S_lag(0) per particle (k), and ln 4, the ideal gas's rise;
* the late-expansion gap: the mean of h over (1.5 tau, 2 tau] minus h_eq (does h settle, so
  that the integral converges?);
* the correlation over the expansion of dS_lag/dt with h(t) - h_eq.

Each quantity is averaged over the 10 runs of an N, with the standard error of that mean.

Usage::

    python analysis/conjecture.py [--sides 8 12 16] [--seeds 5] [--bases 2] [--h 3]
                                  [--workers 1] [--quick] [--out DIR] [--runs DIR]

Outputs: ``conjecture-h<H>.{csv,md,json,png}`` (one row per run; the table per N); the runs
themselves under ``<runs>/conjecture`` (default ``runs/analysis/conjecture``, git-ignored). Runs
already complete there are read, not redone (``--reuse`` is implied), and every complete run of
that h found there enters the tables, so a larger N can be added later with fewer runs.
``--quick``: N = 36, one seed, two bases (seconds), just that call's runs.
"""

from __future__ import annotations

import csv
import json
import math
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent))

LN4 = math.log(4.0)
T_EXP, T_EQ = 2.0, 2.0  # tau


def run_one(job: tuple) -> Path:
    """One ``pyspam lyapunov`` run (skipped if already complete); its run directory."""
    side, h, seed, basis, root = job
    from pyspam.lyapunov_run import LyapunovScene, run_lyapunov
    from pyspam.results import read_results

    out = Path(root) / f"L{side}-h{h:g}-s{seed}-b{basis}"
    if (out / "results.h5").is_file() and read_results(out / "results.h5")[0].get("complete"):
        return out
    scene = LyapunovScene(side=side, h=h, t_end=T_EXP, equilibrium=T_EQ, vectors="ks",
                          seed=seed, basis_seed=basis)
    run_lyapunov(scene, out, force=True,
             command_line=f"pyspam lyapunov --side {side} --h {h:g} --t-end {T_EXP:g} "
             f"--equilibrium {T_EQ:g} --vectors ks --seed {seed} --basis-seed {basis}")
    return out


def measure(run_dir: Path) -> dict:
    """The pre-registered quantities of one run (module notes)."""
    import h5py

    with h5py.File(run_dir / "results.h5") as f:
        a = dict(f.attrs)
        t, h = f["lyapunov/time"][()], f["lyapunov/h_ks"][()]
        ts, s_lag = f["series/time"][()], f["series/S_lag"][()]
    n, tau = int(a["N"]), float(a["tau"])
    dt_qr = float(a["qr_interval"])
    h = h / n
    t_exp = float(a["t_expansion_end"])
    eq = t > t_exp + 1e-9
    exp_part = (t > 1e-9) & ~eq
    late = exp_part & (t > 0.75 * t_exp + 1e-9)
    h_eq = float(np.mean(h[eq]))
    excess = np.cumsum(np.where(exp_part, h - h_eq, 0.0)) * dt_qr
    i_end = int(np.argmin(np.abs(ts - t_exp)))
    # dS/dt on the frames against h - h_eq averaged over each frame interval
    ds = np.diff(s_lag[: i_end + 1]) / np.diff(ts[: i_end + 1])
    h_frames = np.array([np.mean(h[(t > ts[k] + 1e-9) & (t <= ts[k + 1] + 1e-9)])
                         for k in range(i_end)]) - h_eq
    corr = float(np.corrcoef(ds, h_frames)[0, 1])
    return {"side": int(a["side"]), "N": n, "h": float(a["h"]), "seed": int(a["seed"]),
            "basis_seed": int(a["basis_seed"]), "tau": tau, "h_eq": h_eq,
            "h_eq_std_local": float(np.std(h[eq])), "h_t0": float(np.mean(h[exp_part][:4])),
            "h_min_expansion": float(np.min(h[exp_part])),
            "late_gap": float(np.mean(h[late]) - h_eq),
            "E": float(excess[exp_part][-1]), "delta_S_lag": float(s_lag[i_end] - s_lag[0]),
            "corr_dS_h": corr, "lambda_max": float(a["lambda_max"]),
            "energy_error_max": float(a["energy_error_max"]), "wall_s": float(a["wall_md"]),
            "_curve": (t[exp_part] / tau, h[exp_part], excess[exp_part]),
            "_S": (ts[: i_end + 1] / tau, s_lag[: i_end + 1] - s_lag[0])}


def mean_se(values) -> tuple[float, float]:
    v = np.asarray(values, float)
    return float(v.mean()), float(v.std(ddof=1) / math.sqrt(len(v))) if len(v) > 1 else math.nan


def summarise(rows: list[dict]) -> list[dict]:
    out = []
    for n in sorted({r["N"] for r in rows}):
        group = [r for r in rows if r["N"] == n]
        row = {"N": n, "runs": len(group)}
        for key in ("h_eq", "late_gap", "E", "delta_S_lag", "corr_dS_h", "lambda_max", "h_t0",
                    "h_min_expansion"):
            row[key], row[f"{key}_se"] = mean_se([r[key] for r in group])
        # the spread that matters for E: how far apart the two bases of one seed land
        pairs = {}
        for r in group:
            pairs.setdefault(r["seed"], []).append(r["E"])
        diffs = [abs(v[0] - v[1]) for v in pairs.values() if len(v) == 2]
        row["E_basis_spread"] = float(np.mean(diffs)) if diffs else math.nan
        row["wall_s"] = float(sum(r["wall_s"] for r in group))
        out.append(row)
    return out


def fit_in_side(summary: list[dict]) -> dict:
    """E against the lattice side L by weighted least squares, E = a + b L (the expansion lasts
    2 tau = 4 L / c0, so a deficit of h of fixed depth and a duration proportional to tau gives
    b != 0): a, b and their standard errors; NaN with fewer than three sizes."""
    if len(summary) < 3:
        return {"a": math.nan, "a_se": math.nan, "b": math.nan, "b_se": math.nan}
    L = np.sqrt([r["N"] for r in summary])
    y = np.array([r["E"] for r in summary])
    w = 1.0 / np.array([r["E_se"] for r in summary]) ** 2
    A = np.stack([np.ones_like(L), L], axis=1)
    cov = np.linalg.inv(A.T @ (w[:, None] * A))
    a, b = cov @ (A.T @ (w * y))
    return {"a": float(a), "a_se": float(math.sqrt(cov[0, 0])), "b": float(b),
            "b_se": float(math.sqrt(cov[1, 1]))}


def figure(rows: list[dict], path: Path) -> None:
    import matplotlib
    import matplotlib.ticker

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    sizes = sorted({r["N"] for r in rows})
    fig, ax = plt.subplots(1, 3, figsize=(14, 4.2))
    for n, color in zip(sizes, ("C0", "C1", "C2", "C3")):
        group = [r for r in rows if r["N"] == n]
        tq = group[0]["_curve"][0]
        m = min(len(r["_curve"][0]) for r in group)
        hbar = np.mean([r["_curve"][1][:m] - r["h_eq"] for r in group], axis=0)
        ebar = np.mean([r["_curve"][2][:m] for r in group], axis=0)
        ax[0].plot(tq[:m], hbar, color=color, label=f"N = {n}")
        ax[1].plot(tq[:m], ebar, color=color, label=f"E(t), N = {n}")
        ts = group[0]["_S"][0]
        sbar = np.mean([r["_S"][1] for r in group], axis=0)
        ax[1].plot(ts, sbar, color=color, ls="--", label=f"S_lag - S_lag(0), N = {n}")
        ax[2].errorbar([n], [np.mean([r["E"] for r in group])],
                       yerr=[np.std([r["E"] for r in group], ddof=1) / math.sqrt(len(group))],
                       fmt="o", color=color)
        ax[2].errorbar([n], [np.mean([r["delta_S_lag"] for r in group])], fmt="s", color=color,
                       mfc="none")
    ax[0].axhline(0, color="k", lw=0.5)
    ax[0].set(xlabel="t / tau", ylabel="h(t) - h_eq  (per particle, 1/time)",
              title="local KS entropy against the final state's")
    ax[1].axhline(LN4, color="k", lw=0.5, ls=":")
    ax[1].set(xlabel="t / tau", ylabel="per particle (k)",
              title="excess integral E(t) (solid), Lagrangian rise (dashed)")
    ax[2].axhline(LN4, color="k", lw=0.5, ls=":", label="ln 4")
    ax[2].axhline(0, color="k", lw=0.5)
    ax[2].set(xscale="log", xlabel="N", ylabel="per particle (k)",
              title="E(2 tau) (filled) and Delta S_lag (open)")
    ax[2].set_xticks(sizes, [str(n) for n in sizes])
    ax[2].xaxis.set_minor_formatter(matplotlib.ticker.NullFormatter())
    ax[0].legend(fontsize=8)
    ax[1].legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def markdown(summary: list[dict], h: float) -> str:
    lines = [f"Conjecture study, h = {h:g}: per N the mean over its runs (seeds x tangent bases) "
             "+- the standard error of that mean; per particle, time unit m/(D rho0).", "",
             "| N | runs | h_eq | h(0+) - h_eq | min h - h_eq | late gap h - h_eq | E = int (h - h_eq) dt "
             "| basis spread of E | Delta S_lag | corr(dS/dt, h - h_eq) | lambda_max | wall (s) |",
             "|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for r in summary:
        def pm(k, d=4):
            return f"{r[k]:.{d}f} +- {r[k + '_se']:.{d}f}"
        lines.append(
            f"| {r['N']} | {r['runs']} | {pm('h_eq')} | {r['h_t0'] - r['h_eq']:.4f} | "
            f"{r['h_min_expansion'] - r['h_eq']:.4f} | {pm('late_gap')} | {pm('E', 3)} | "
            f"{r['E_basis_spread']:.3f} | {pm('delta_S_lag', 3)} | {pm('corr_dS_h', 2)} | "
            f"{pm('lambda_max')} | {r['wall_s']:.0f} |")
    fit = fit_in_side(summary)
    if math.isfinite(fit["b"]):
        lines += ["", f"E against the side L (weighted least squares over the sizes): E = "
                  f"{fit['a']:.2f} +- {fit['a_se']:.2f} + ({fit['b']:.4f} +- {fit['b_se']:.4f}) L."]
    lines += ["", f"ln 4 = {LN4:.4f}. wall (s): the runs' own MD time, summed (the call's own "
              "wall time, which depends on what was already done, goes to stderr)."]
    return "\n".join(lines) + "\n"


def main(argv=None) -> int:
    from common import parser, parse_args

    p = parser(__doc__.split("\n\n")[0])
    p.add_argument("--sides", type=int, nargs="+", default=None,
                   help="lattice sides (default 8 12 16; --quick: 6)")
    p.add_argument("--seeds", type=int, default=None, help="velocity seeds 1..S (default 5)")
    p.add_argument("--bases", type=int, default=2, help="tangent bases 0..B-1 (default 2)")
    p.add_argument("--h", type=float, default=3.0, help="Lucy kernel range (default 3)")
    p.add_argument("--workers", type=int, default=1, help="runs at a time (default 1)")
    args = parse_args(p, argv)
    sides = args.sides or ([6] if args.quick else [8, 12, 16])
    seeds = args.seeds or (1 if args.quick else 5)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    root = Path(args.runs) / "conjecture"  # complete runs found here are always read, not redone
    root.mkdir(parents=True, exist_ok=True)
    jobs = [(side, args.h, seed, basis, str(root)) for side in sorted(sides, reverse=True)
            for seed in range(1, seeds + 1) for basis in range(args.bases)]
    tic = time.perf_counter()
    with ProcessPoolExecutor(max_workers=args.workers) as pool:
        dirs = []
        for d in pool.map(run_one, jobs):
            dirs.append(d)
            print(f"done {d.name} ({time.perf_counter() - tic:.0f} s)", file=sys.stderr, flush=True)
    wall = time.perf_counter() - tic
    # every complete run of this h in the runs directory, this call's and earlier calls' (so that
    # a larger N can be added with fewer seeds: --sides 24 --seeds 3 --bases 1)
    from pyspam.results import read_results

    if not args.quick:
        dirs = sorted({*dirs, *(d for d in root.glob(f"L*-h{args.h:g}-s*-b*")
                                if (d / "results.h5").is_file()
                                and read_results(d / "results.h5")[0].get("complete"))})
    rows = [measure(d) for d in dirs]
    stem = f"conjecture-h{args.h:g}"
    keys = [k for k in rows[0] if not k.startswith("_")]
    with open(out / f"{stem}.csv", "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=keys)
        w.writeheader()
        for r in rows:
            w.writerow({k: (f"{r[k]:.6g}" if isinstance(r[k], float) else r[k]) for k in keys})
    summary = summarise(rows)
    text = markdown(summary, args.h)
    print(f"{len(jobs)} runs asked, {wall:.0f} s of wall time", file=sys.stderr)
    (out / f"{stem}.md").write_text(text)
    (out / f"{stem}.json").write_text(json.dumps({"h": args.h, "summary": summary,
                                                  "fit_E_in_L": fit_in_side(summary),
                                                  "runs": [{k: r[k] for k in keys} for r in rows]},
                                                 indent=1))
    figure(rows, out / f"{stem}.png")
    print(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
