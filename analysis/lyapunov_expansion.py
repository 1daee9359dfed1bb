"""The paper's open conjecture, a first look (issue 16): the local Kolmogorov-Sinai entropy of a
small free expansion against its Lagrangian entropy rise.

Hoover and Posch (Sec. V) suggest that the true entropy increase could be related to the excess
local Kolmogorov entropy (the instantaneous sum of the positive Lyapunov exponents) measured
relative to the equilibrium Kolmogorov entropy of the final state. This script runs the full
Lyapunov spectrum (``pyspam.lyapunov.spectrum``, all 4N tangent vectors, the exact tangent map of
velocity Verlet) along small free expansions in the numpy engine (h = 3: boxes of 16 and 24
lattice spacings), first through the expansion (to 2 tau), then on for as long again in the
expanded state, and records per QR interval:

* h_KS(t), the sum of the positive local exponents ln R_ii / dt_QR (per particle);
* S_lag(t) of the same states (pyspam.analysis.frame_quantities), units of k per particle.

It reports the final state's h_KS (the mean over the second half), the excess integral
int_0^{2 tau} [h_KS(t) - h_KS,eq] dt, and the rise Delta S_lag, side by side: numbers for the
conjecture, not a verdict on it. The local exponents fluctuate strongly at these N; the short runs
and small N are a first look, and say so.

Usage::

    python analysis/lyapunov_expansion.py [--sides 8 12] [--out analysis/figures]
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent))

from pyspam.analysis import frame_quantities  # noqa: E402
from pyspam.lyapunov import spectrum  # noqa: E402
from pyspam.scenes import FreeExpansion  # noqa: E402

H = 3.0
QR_EVERY = 5
WARMUP_TAU = 0.5  # the tangent vectors' convergence before t = 0


def run(side: int) -> dict:
    from pyspam import numpy_engine as ne

    scene = FreeExpansion(side=side, h=H)
    st = scene.initial_state()
    box = st.box
    t_rise = 2.0 * scene.tau
    steps = 2 * int(round(t_rise / scene.dt))  # the expansion, then as long again
    # Converged tangent vectors at t = 0: the dynamics is reversible, so run back WARMUP steps
    # (velocities reversed), then carry the vectors forward from there through t = 0; the QR
    # intervals before t = 0 are dropped. (Random vectors started at t = 0 would put their own
    # convergence into the first intervals, right where the expansion is fastest.)
    warmup = QR_EVERY * int(round(WARMUP_TAU * scene.tau / scene.dt / QR_EVERY))
    X, V = ne.sample_trajectory(st.x - st.box_lo, -st.v, box, scene.kernel, dt=scene.dt,
                                every=warmup, samples=2)
    rows = []
    t_qr = QR_EVERY * scene.dt
    t_shift = warmup * scene.dt

    def on_qr(state, ln_r):
        t = state.t - t_shift
        if t <= 0.0:
            return
        lam = ln_r / t_qr
        q = frame_quantities(state.x, state.v, box, scene.kernel, grid_spacing=None)
        rows.append((t, float(np.sum(lam[lam > 0])) / scene.n, q["S_lag"]))

    tic = time.perf_counter()
    res = spectrum(X[-1], -V[-1], box, scene.kernel, dt=scene.dt, steps=warmup + steps,
                   qr_every=QR_EVERY, on_qr=on_qr)
    wall = time.perf_counter() - tic
    t, h_ks, s_lag = (np.array(c) for c in zip(*rows))
    late = t > t_rise
    h_eq = float(np.mean(h_ks[late]))
    early = t <= t_rise
    excess = float(np.sum((h_ks[early] - h_eq) * t_qr))
    s0 = float(frame_quantities(st.x - st.box_lo, st.v, box, scene.kernel,
                                grid_spacing=None)["S_lag"])
    exps = np.sort(res["exponents"])[::-1]
    return {"side": side, "N": scene.n, "h": H, "tau": scene.tau, "steps": steps,
            "warmup_steps": warmup,
            "wall_s": wall, "sum_per_qr": res["sum_per_qr"],
            "lambda_max": float(exps[0]), "h_ks_mean_whole_run": float(np.sum(exps[exps > 0])) / scene.n,
            "h_ks_eq": h_eq, "h_ks_eq_std": float(np.std(h_ks[late])),
            "h_ks_initial_interval": float(h_ks[0]),
            "excess_integral": excess, "S_lag_0": s0,
            "S_lag_final": float(np.mean(s_lag[late])),
            "dS_lag": float(np.mean(s_lag[late])) - s0, "ln4": math.log(4.0),
            "series": {"t": t.tolist(), "h_ks": h_ks.tolist(), "S_lag": s_lag.tolist()}}


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--sides", type=int, nargs="+", default=[8, 12])
    p.add_argument("--out", type=Path, default=HERE / "figures")
    p.add_argument("--quick", action="store_true", help="side 8 only")
    args = p.parse_args(argv)
    sides = [8] if args.quick else args.sides
    args.out.mkdir(parents=True, exist_ok=True)
    results = []
    for side in sides:
        print(f"side {side} (N = {side * side}) ...", file=sys.stderr, flush=True)
        results.append(run(side))
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2, figsize=(11, 4), dpi=80)
    for r in results:
        t = np.array(r["series"]["t"]) / r["tau"]
        axes[0].plot(t, r["series"]["h_ks"], lw=0.8, label=f"N = {r['N']}")
        axes[1].plot(t, np.array(r["series"]["S_lag"]) - r["S_lag_0"], lw=1.0, label=f"N = {r['N']}")
    axes[0].set_xlabel("t / tau")
    axes[0].set_ylabel("local KS entropy per particle (sum of positive local exponents)")
    axes[1].axhline(math.log(4), color="0.6", ls="--", lw=0.8, label="ln 4")
    axes[1].set_xlabel("t / tau")
    axes[1].set_ylabel("S_lag(t) - S_lag(0)  (k per particle)")
    for ax in axes:
        ax.legend(frameon=False, fontsize=8)
    fig.tight_layout()
    fig.savefig(args.out / "lyapunov_expansion.png")
    lines = ["# The local Kolmogorov-Sinai entropy of small free expansions (issue 16, first look)",
             "", f"`python analysis/lyapunov_expansion.py --sides {' '.join(map(str, sides))}`: h = 3,"
             " dt = 0.05, the full spectrum (4N vectors) by the exact tangent map of velocity Verlet,"
             f" QR every {QR_EVERY} steps; the vectors converged over {WARMUP_TAU:g} tau before "
             "t = 0 (run back, then forward through t = 0); 2 tau of expansion, then 2 tau more "
             "in the expanded state. h_KS is the sum of the positive local exponents per "
             "particle, per QR interval; its equilibrium value is the mean over the second "
             "half. The spectrum's time averages (lambda_max) include the warm-up.", "",
             "| N | lambda_max | h_KS,eq | std | excess int (h_KS - h_KS,eq) dt over 2 tau | "
             "Delta S_lag | ln 4 | max per-QR sum ln R_ii | wall (s) |",
             "|---|---|---|---|---|---|---|---|---|"]
    for r in results:
        lines.append(f"| {r['N']} | {r['lambda_max']:.3f} | {r['h_ks_eq']:.4f} | "
                     f"{r['h_ks_eq_std']:.4f} | {r['excess_integral']:.3f} | {r['dS_lag']:.3f} | "
                     f"{r['ln4']:.3f} | {r['sum_per_qr']:.1e} | {r['wall_s']:.0f} |")
    (args.out / "lyapunov_expansion.md").write_text("\n".join(lines) + "\n")
    slim = [{k: v for k, v in r.items() if k != "series"} for r in results]
    (args.out / "lyapunov_expansion.json").write_text(json.dumps(slim, indent=1))
    print("\n".join(lines))


if __name__ == "__main__":
    main()
