"""The paper's further claims (Secs. III-IV), each checked by a number.

1. ``rarefaction``: the lab-frame entropy rises during the nearly isentropic rarefaction, the
   Lagrangian one only once the fans meet. The fans meet when the density on the midlines between
   the block and its periodic images (x = +-L, y = +-L) leaves zero; we measure that density from the
   dump with the kernel projected onto the line, rho_line = m sum_i W1(d_i) / (4L), W1(d) =
   int w(sqrt(d^2 + y^2)) dy (both midlines averaged), and take t_meet as the first time it passes
   1% of rho0 (the continuum, gamma = 2 fan fronts move at 2 c0 and meet at tau/8). Numbers: the
   fraction of each rise made by t_meet, and the times at which each made 5% of its rise.
2. ``one_tau``: most of the increase happens within about one tau, independent of N: the fraction of
   the Lagrangian rise made by t = tau, and t50, t90, for every N.
3. ``grid``: grid and particle entropies agree closely from a few thousand particles: the largest
   |S_grid - S_lag| for t >= tau/2, in units of ln 4, against N.
4. ``long``: a long run (N = 1024, 40 tau) shows fluctuations but no further systematic increase: the
   least-squares slope of S_lag over the last 10 tau (as the change it implies over 10 tau) against
   the standard deviation of S_lag there, with the slope's standard error from the residuals'
   integrated autocorrelation time; block means of S_lag over the run.
5. ``pairs``: the pair count per particle falls from about 60 to about 15 (pairs i < j with r < h,
   over N).
6. ``upper``: the paper calls S_lab the upper curve. With the README's S_lab (the particle's own
   v_i^2) that holds only early; we give the time S_lab drops below S_lag and the same entropy with
   the smoothed <v^2>_i in place of v_i^2, which is >= S_lag at every frame by construction.
7. ``hex``: the hexagonal cell gives nearly the same histories: made by ``analysis/hex_vs_square.py``;
   its numbers are quoted here if its hex.json is in --out.

Runs: the Fig. 3 runs (``fig3_entropy.py``; reuse them with --reuse) and the long run.
Outputs in --out: claims.md, claims.json, long_run.png.

    python analysis/claims.py --reuse     # after fig3_entropy.py: the long run (about 1 min) + analysis
    python analysis/claims.py --quick     # N = 256 and 1024, long run N = 256 to 20 tau; seconds
"""

from __future__ import annotations

import json
import math
import sys
import time

import numpy as np

import common
import fig3_entropy
from common import LN4

RHO_MEET = 0.01  # rho0: threshold of the midline density that marks the fans' meeting
EXTRA_FILE = "claims_extra.npz"


def projected_kernel(kernel, n: int = 2001):
    """(d, W1(d)) on [0, h]: Lucy's w integrated along a line at distance d (Gauss-Legendre)."""
    h = kernel.h
    d = np.linspace(0.0, h, n)
    xg, wg = np.polynomial.legendre.leggauss(64)
    ymax = np.sqrt(np.maximum(h * h - d * d, 0.0))
    y = 0.5 * (xg[None, :] + 1.0) * ymax[:, None]
    vals = kernel.w(np.sqrt(d[:, None] ** 2 + y**2))
    return d, 2.0 * 0.5 * ymax * (vals @ wg)


def extra_series(run, reuse: bool) -> dict:
    """Per frame, from the dump: the midline density rho_line and S_lab with the smoothed <v^2>_i
    (cached in the run directory as claims_extra.npz)."""
    from pyspam.analysis import open_dump, particle_fields, wrap

    cache = run.run_dir / EXTRA_FILE
    if reuse and cache.is_file() and cache.stat().st_mtime >= run.dump.stat().st_mtime:
        with np.load(cache) as z:
            return {k: z[k] for k in z.files}
    scene = run.scene
    kernel = scene.kernel
    dgrid, W1 = projected_kernel(kernel)
    u = open_dump(run.dump, dt=scene.dt)
    L = float(scene.side)
    rho_line, s_smooth = [], []
    for ts in u.trajectory:
        box = np.asarray(ts.dimensions[:2], dtype=np.float64)
        x = wrap(u.atoms.positions[:, :2], box)
        v = np.asarray(u.atoms.velocities[:, :2], dtype=np.float64)
        d = np.minimum(x, box - x)  # distance to the box edge = the midline between images
        rho_line.append(float(np.sum(np.interp(d, dgrid, W1, right=0.0))) / (2 * 2 * L))
        f = particle_fields(x, v, box, kernel)
        e = 0.5 * f["rho"]
        s_smooth.append(float(np.mean(np.log((e + 0.5 * f["v2_mean"]) / f["rho"]))))
    out = {"rho_line": np.array(rho_line), "S_lab_smooth": np.array(s_smooth)}
    np.savez(cache, **out)
    return out


def grid_gap_equilibrium(run, rng) -> float:
    """S_grid - S_lag of a Poisson gas at the run's mean density with Maxwell velocities (E/N = 1/2)
    in the run's box, same kernel and grid: the two estimators' difference at equilibrium."""
    from continuum_limit import maxwell

    from pyspam.analysis import frame_quantities

    scene = run.scene
    box = scene.box_hi - scene.box_lo
    x = rng.uniform(0.0, 1.0, (scene.n, 2)) * box
    q = frame_quantities(x, maxwell(x, box, scene.kernel, rng), box, scene.kernel,
                         grid_spacing=scene.grid)
    return q["S_grid"] - q["S_lag"]


def frac(series, key, t):
    r = common.rise(series, key)
    return (common.value_at(series, key, t) - r["initial"]) / r["rise"]


def autocorr_time(x) -> float:
    """Integrated autocorrelation time (in samples) of ``x``, summed to the first negative value."""
    x = np.asarray(x, float) - np.mean(x)
    n = len(x)
    c = np.correlate(x, x, "full")[n - 1:] / (np.arange(n, 0, -1) * np.var(x))
    tau = 0.5
    for k in range(1, n // 2):
        if c[k] <= 0:
            break
        tau += c[k]
    return float(tau)


def long_run_numbers(s, window: float = 10.0) -> dict:
    t, y = s["t_over_tau"], s["S_lag"]
    t_end = float(t[-1])
    last = t >= t_end - window - 1e-9
    tt, yy = t[last], y[last]
    b, a = np.polyfit(tt, yy, 1)
    resid = yy - (a + b * tt)
    sigma = float(np.std(yy))
    tau_int = autocorr_time(resid)
    n_eff = max(len(tt) / (2.0 * tau_int), 2.0)
    se_b = float(np.std(resid, ddof=2) / (np.std(tt) * math.sqrt(n_eff)))
    edges = [2.0] + [float(e) for e in np.arange(5.0, t_end + 1e-9, 5.0)]
    if edges[-1] < t_end - 1e-9:
        edges.append(t_end)
    blocks = [{"from": float(lo), "to": float(hi),
               "mean_rise_ln4": float((np.mean(y[(t >= lo) & (t <= hi)]) - y[0]) / LN4),
               "std_ln4": float(np.std(y[(t >= lo) & (t <= hi)]) / LN4)}
              for lo, hi in zip(edges[:-1], edges[1:])]
    return {"t_end_tau": t_end, "window_tau": window, "slope_per_tau": float(b),
            "change_over_window": float(b * window), "std_in_window": sigma,
            "change_over_std": float(abs(b * window) / sigma),
            "slope_stderr_per_tau": se_b, "slope_over_stderr": float(abs(b) / se_b),
            "autocorr_time_tau": float(tau_int * (t[1] - t[0])), "n_eff": float(n_eff),
            "blocks": blocks, "dS_lag_ln4_2tau": float((common.value_at(s, "S_lag", 2.0) - y[0]) / LN4)}


def kurtosis_at(run, t_over_tau: float) -> float:
    """<v_x^4>/<v_x^2>^2 (and the same for v_y, averaged) at the frame nearest ``t_over_tau``: 3 for
    Maxwell's distribution."""
    from pyspam.analysis import open_dump

    u = open_dump(run.dump, dt=run.scene.dt)
    k = int(np.argmin(np.abs(run.series["t_over_tau"] - t_over_tau)))
    v = np.asarray(u.trajectory[k].velocities[:, :2], dtype=np.float64)
    v = v - v.mean(0)
    return float(np.mean(np.mean(v**4, 0) / np.mean(v**2, 0) ** 2))


def plot_long(s, nums, path, n):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7, 3.2), dpi=90)
    t = s["t_over_tau"]
    y0 = s["S_lag"][0]
    ax.plot(t, (s["S_lab"] - y0) / LN4, "-", color="C3", lw=0.8, label=r"$S_{\rm lab}$")
    ax.plot(t, (s["S_lag"] - y0) / LN4, "-", color="C0", lw=0.9, label=r"$S_{\rm Lag}$")
    ax.plot(t, (s["S_grid"] - y0) / LN4, ".", color="k", ms=1.5, label=r"$S_{\rm grid}$")
    lo = nums["t_end_tau"] - nums["window_tau"]
    tt = np.array([lo, nums["t_end_tau"]])
    last = t >= lo - 1e-9
    b = nums["slope_per_tau"]
    a = np.mean(s["S_lag"][last]) - b * np.mean(t[last])
    ax.plot(tt, (a + b * tt - y0) / LN4, "-", color="orange", lw=2,
            label=f"fit, last {nums['window_tau']:g} tau: {nums['change_over_window'] / LN4:+.4f} ln 4")
    ax.axhline(1.0, color="0.6", ls="--", lw=0.7)
    ax.set_xlabel(r"$t/\tau$")
    ax.set_ylabel(r"$[S(t) - S_{\rm Lag}(0)]/\ln 4$")
    ax.set_title(f"Long run, N = {n}, h = 6", fontsize=10)
    ax.set_ylim(-0.05, 1.1)
    ax.set_xlim(0, t[-1])
    ax.legend(frameon=False, fontsize=8, loc="lower right", ncol=2)
    fig.tight_layout()
    return common.save_figure(fig, path)


def main(argv=None):
    p = common.parser(__doc__.split("\n\n")[0])
    p.add_argument("--sides", type=int, nargs="+", default=None,
                   help="lattice sides of the Fig. 3 runs (default as fig3_entropy.py)")
    p.add_argument("--long-tau", type=float, default=None,
                   help="length of the long run in tau (default 40, --quick 20)")
    args = common.parse_args(p, argv)
    t0 = time.perf_counter()
    sides = args.sides or (fig3_entropy.QUICK_SIDES if args.quick else fig3_entropy.SIDES)
    long_side = 16 if args.quick else 32
    long_tau = args.long_tau or (20.0 if args.quick else 40.0)
    print(f"claims: N = {', '.join(str(s * s) for s in sides)}; long run N = {long_side**2}, "
          f"{long_tau:g} tau")
    runs = [common.get_run(fig3_entropy.scene_for(side), args.runs, args.reuse, args.verbose)
            for side in sides]
    from pyspam.scenes import FreeExpansion

    long_scene = FreeExpansion(side=long_side, h=6.0, dt=0.05, t_end=long_tau,
                               frames=int(round(long_tau * 10)) + 1, seed=1, grid=1.0)
    long_run = common.get_run(long_scene, args.runs, args.reuse, args.verbose)

    per_n = []
    rng = np.random.default_rng(2024)
    for run in runs:
        s = run.series
        ex = extra_series(run, args.reuse)
        t = s["t_over_tau"]
        t_meet = common.crossing_time(t, ex["rho_line"], RHO_MEET)
        lag, lab = common.rise(s, "S_lag"), common.rise(s, "S_lab")
        dgrid = np.abs(s["S_grid"] - s["S_lag"])[t >= 0.5]
        below = np.flatnonzero((s["S_lab"] < s["S_lag"]) & (t > 0.05))
        per_n.append({
            "N": run.scene.n, "t_meet_tau": t_meet,
            "lab_frac_at_meet": frac(s, "S_lab", t_meet), "lag_frac_at_meet": frac(s, "S_lag", t_meet),
            "lab_frac_at_eighth": frac(s, "S_lab", 0.125), "lag_frac_at_eighth": frac(s, "S_lag", 0.125),
            "t05_lab": common.crossing_time(t, s["S_lab"], lab["initial"] + 0.05 * lab["rise"]),
            "t05_lag": common.crossing_time(t, s["S_lag"], lag["initial"] + 0.05 * lag["rise"]),
            "lag_frac_at_tau": frac(s, "S_lag", 1.0), "t50": lag["t50"], "t90": lag["t90"],
            "dS_lag_ln4": lag["rise_ln4"], "dS_lab_ln4": lab["rise_ln4"],
            "grid_diff_ln4": float(np.max(dgrid) / LN4),
            "grid_diff_final_ln4": float(np.mean((s["S_grid"] - s["S_lag"])[t >= 1.5]) / LN4),
            "grid_diff_equilibrium_ln4": grid_gap_equilibrium(run, rng) / LN4,
            "pairs_0": float(s["pairs_per_particle"][0]),
            "pairs_final": float(s["pairs_per_particle"][-1]),
            "t_lab_below_lag": float(t[below[0]]) if below.size else math.nan,
            "smooth_lab_minus_lag_min": float(np.min(ex["S_lab_smooth"] - s["S_lag"])),
            "S_lab_final_minus_S_lag_final": lab["final"] - lag["final"],
            "S_lab_smooth_final_minus_S_lag_final":
                float(np.mean(ex["S_lab_smooth"][t >= 1.5]) - lag["final"]),
        })
    long = long_run_numbers(long_run.series)
    long["N"] = long_scene.n
    long["energy_error"] = float(long_run.attrs["energy_error_max"])
    long["wall_total_s"] = float(long_run.attrs["wall_total"])
    long["kurtosis_2tau"] = kurtosis_at(long_run, 2.0)
    long["kurtosis_end"] = kurtosis_at(long_run, long_tau)
    png = plot_long(long_run.series, long, args.out / "long_run.png", long_scene.n)

    big = per_n[-1]
    many = [r for r in per_n if r["N"] >= 4096] or per_n[-1:]
    lines = ["# The paper's further claims, checked by numbers", "",
             f"Runs: h = 6, dt = 0.05, seed 1; N = {', '.join(str(r['N']) for r in per_n)} to 2 tau "
             f"(the Fig. 3 runs) and N = {long_scene.n} to {long_tau:g} tau. Rises are per particle, "
             "in units of ln 4; final = mean over t >= 1.5 tau.", "",
             "## 1. S_lab rises during the rarefaction, S_lag only once the fans meet", "",
             f"t_meet: first time the midline density passes {RHO_MEET:g} rho0 (continuum: tau/8). "
             "f(t): fraction of the rise made by t; t05: time of 5% of the rise.", "",
             "| N | t_meet/tau | f_lab(t_meet) | f_lag(t_meet) | f_lab(tau/8) | f_lag(tau/8) "
             "| t05 lab | t05 lag |",
             "|---|---|---|---|---|---|---|---|"]
    for r in per_n:
        lines.append(f"| {r['N']} | {r['t_meet_tau']:.3f} | {r['lab_frac_at_meet']:.2f} | "
                     f"{r['lag_frac_at_meet']:.3f} | {r['lab_frac_at_eighth']:.2f} | "
                     f"{r['lag_frac_at_eighth']:.3f} | {r['t05_lab']:.3f} | {r['t05_lag']:.3f} |")
    lines += ["", "## 2. Most of the increase within about one tau, independent of N", "",
              "| N | Delta S_lag / ln 4 | fraction of the rise by tau | t50/tau | t90/tau |",
              "|---|---|---|---|---|"]
    for r in per_n:
        lines.append(f"| {r['N']} | {r['dS_lag_ln4']:.3f} | {r['lag_frac_at_tau']:.3f} | "
                     f"{r['t50']:.3f} | {r['t90']:.3f} |")
    t90s = [r["t90"] for r in per_n]
    lines += ["", f"t90 ranges over {min(t90s):.3f} .. {max(t90s):.3f} tau across N "
              f"(spread {max(t90s) - min(t90s):.3f} tau).", "",
              "## 3. Grid and particle entropies agree from a few thousand particles", "",
              "The last column is the same difference for a Poisson gas at rho0/4 with Maxwell "
              "velocities (E/N = 1/2) in the same box, grid and kernel: what the two estimators "
              "give at equilibrium (the grid density has no self term).", "",
              "| N | max abs(S_grid - S_lag), t >= tau/2 (ln 4) | mean S_grid - S_lag, t >= 1.5 tau "
              "(ln 4) | equilibrium S_grid - S_lag (ln 4) |",
              "|---|---|---|---|"]
    for r in per_n:
        lines.append(f"| {r['N']} | {r['grid_diff_ln4']:.4f} | {r['grid_diff_final_ln4']:+.4f} | "
                     f"{r['grid_diff_equilibrium_ln4']:+.4f} |")
    lines += ["", f"## 4. Long run: N = {long_scene.n}, {long_tau:g} tau", "",
              f"Last {long['window_tau']:g} tau: slope {long['slope_per_tau']:+.2e} k per tau, i.e. "
              f"{long['change_over_window']:+.4f} k ({long['change_over_window'] / LN4:+.4f} ln 4) over "
              f"the window, against a standard deviation of S_lag of {long['std_in_window']:.4f} k "
              f"(ratio {long['change_over_std']:.2f}); slope / standard error = "
              f"{long['slope_over_stderr']:.2f} (autocorrelation time {long['autocorr_time_tau']:.2f} "
              f"tau, {long['n_eff']:.0f} effective samples). Energy error over the run "
              f"{long['energy_error']:.1e}. Kurtosis of the velocity components (Maxwell: 3): "
              f"{long['kurtosis_2tau']:.2f} at 2 tau, {long['kurtosis_end']:.2f} at {long_tau:g} tau.", "",
              "| block (tau) | mean rise (ln 4) | std (ln 4) |", "|---|---|---|"]
    for b in long["blocks"]:
        lines.append(f"| {b['from']:g}-{b['to']:g} | {b['mean_rise_ln4']:.4f} | {b['std_ln4']:.4f} |")
    lines += ["", "## 5. Pairs per particle fall from about 60 to about 15", "",
              "| N | pairs/N at t = 0 | pairs/N at the end |", "|---|---|---|"]
    for r in per_n:
        lines.append(f"| {r['N']} | {r['pairs_0']:.1f} | {r['pairs_final']:.1f} |")
    lines += ["", "## 6. Is S_lab the upper curve?", "",
              "| N | first t/tau with S_lab < S_lag | S_lab - S_lag, final (k) | smoothed S_lab - "
              "S_lag, final (k) | min over frames of smoothed S_lab - S_lag (k) |",
              "|---|---|---|---|---|"]
    for r in per_n:
        lines.append(f"| {r['N']} | {r['t_lab_below_lag']:.3f} | {r['S_lab_final_minus_S_lag_final']:+.4f} | "
                     f"{r['S_lab_smooth_final_minus_S_lag_final']:+.4f} | "
                     f"{r['smooth_lab_minus_lag_min']:+.2e} |")
    lines += ["", "## 7. Hexagonal cell", ""]
    hex_json = args.out / "hex.json"
    hex_pairs = json.loads(hex_json.read_text())["pairs"] if hex_json.is_file() else []
    for hp in hex_pairs:
        lines.append(f"N = {hp['N_square']} (square) / {hp['N_hex']} (hex): Delta S_lag / ln 4 = "
                     f"{hp['square']['dS_lag_ln4']:.3f} / {hp['hex']['dS_lag_ln4']:.3f}, t90 = "
                     f"{hp['square']['t90']:.3f} / {hp['hex']['t90']:.3f} tau; largest difference of "
                     f"the S_lag rises {hp['max_diff_S_lag_ln4']:.3f} ln 4 (from hex_vs_square.py).")
    if not hex_pairs:
        lines.append("Run `analysis/hex_vs_square.py` with the same --out to quote its numbers here.")
    lines.append("")
    verdicts = {
        "rarefaction": bool(all(r["lab_frac_at_meet"] > 3 * max(r["lag_frac_at_meet"], 0.0)
                                and r["lag_frac_at_meet"] < 0.1 for r in per_n)),
        "one_tau": bool(all(r["lag_frac_at_tau"] > 0.9 for r in per_n)),
        "grid": bool(all(r["grid_diff_ln4"] < 0.05 for r in many)),
        "long": bool(long["change_over_std"] < 1.0),
        "pairs": bool(50 < big["pairs_0"] < 65 and 12 < big["pairs_final"] < 17),
    }
    if hex_pairs:
        verdicts["hex"] = bool(all(hp["max_diff_S_lag_ln4"] < 0.1 for hp in hex_pairs))
    lines += ["## Verdicts", "", "| claim | holds here |", "|---|---|"]
    lines += [f"| {k} | {'yes' if v else 'no'} |" for k, v in verdicts.items()]
    md = args.out / "claims.md"
    md.parent.mkdir(parents=True, exist_ok=True)
    md.write_text("\n".join(lines) + "\n")
    common.write_json(args.out / "claims.json", {
        "script": "claims.py", "quick": args.quick, "command": common.command_line(),
        "per_n": per_n, "long": long, "verdicts": verdicts, "rho_meet": RHO_MEET,
        "long_run_dir": common.rel(long_run.run_dir), "wall_script_s": time.perf_counter() - t0})
    print("\n".join(lines))
    print(f"wrote {md}, {png} ({time.perf_counter() - t0:.0f} s)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
