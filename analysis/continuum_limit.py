"""Past the paper: the continuum limit of the Lagrangian entropy rise, Delta S_lag against h.

Thermodynamics gives k ln 4 per particle for the fourfold expansion of an ideal gas; with h = 6 the
SPAM estimator falls short. We run h = 3, 4, 6, 8, 12 at a fixed ratio L/h = 32/3 (sides 32, 43, 64,
85, 128; grid spacing h/6; dt = 0.05; to 2 tau) and explain the shortfall with numbers computed here,
with numpy, from the last quarter of each dump (t >= 1.5 tau).

Every state has e_i/rho_i = D^2/2m = 1/2, so S_lag = mean_i ln[1/2 + k_i/rho_i], k_i = (<v^2>_i -
|<v>_i|^2)/2, and a uniform state in which all of E/N = rho0 D^2/2 beyond e is heat has
S = ln[(E/N)/rho]. The ladder of final-state estimates (every rise from the run's own S_lag(0)):

(a) ideal: S_lag(0) + ln 4, i.e. ln 4 from a cold lattice at S = ln(1/2).
(0) S_lag(0) - ln(1/2) > 0: the random velocities that make E/N = 1/2 in a finite block (the
    missing surface energy, a fraction ~ h/L) start the run above the cold lattice.
(b) uniform, with the self term: a uniform gas at rho0/4 has SPAM density rho0/4 + m w(0), so
    S_b = ln[(1/2)/(1/4 + w(0))]; against ln 4 this costs -ln(1 - s), s = m w(0)/rho the self weight.
(b') ... and the weighted-variance bias: for independent velocities E[k_i] = (1 - sum_j p_ij^2) k,
    p_ij = m w_ij/rho_i: S = ln[1/2 + (1 - sum p^2) k/rho] (sum p^2 of the Poisson gas of (c)).
(c) a Poisson gas at rho0/4 with Maxwell velocities making E/N exactly 1/2, through the same
    estimator: adds the fluctuations of rho_i and k_i (Jensen: a mean of logs is below the log of the
    mean);
(d) the run's own final positions with Maxwell velocities: the positions are not Poisson;
(d') the run's own positions with its own velocities permuted at random among the particles: the
    velocity distribution is not yet Maxwell's (kurtosis of a component < 3 at 2 tau);
(e) the run: adds the spatial correlations of its velocities (mean flow not yet heat).

Diagnostics on the run's own final frames: S_lag with the self term excluded from <v>_i and <v^2>_i,
S_lag with the weighted variance divided by (1 - sum_j p_ij^2) (unbiased for independent
velocities), both; the mean self weight, sum p^2 and neighbour count, the velocity kurtosis.

Outputs in --out: continuum_limit.png, continuum_table.csv, continuum_table.md, continuum.json.

    python analysis/continuum_limit.py [--reuse]    # about 8 min on one core
    python analysis/continuum_limit.py --quick      # h = 3, 4.5, 6 at L/h = 16/3; seconds
"""

from __future__ import annotations

import math
import sys
import time

import numpy as np

import common
from common import LN4

HS = (3.0, 4.0, 6.0, 8.0, 12.0)
QUICK_HS = (3.0, 4.5, 6.0)
L_OVER_H = 32.0 / 3.0
QUICK_L_OVER_H = 16.0 / 3.0
MC_SAMPLES = 3


def scene_for(h: float, l_over_h: float):
    from pyspam.scenes import FreeExpansion

    return FreeExpansion(side=int(round(l_over_h * h)), h=h, dt=0.05, t_end=2.0, frames=41, seed=1,
                         grid=h / 6.0)


def estimators(x, v, box, kernel) -> dict:
    """S_lag and its variants on one frame (numpy; m = D = 1); positions in [0, box).

    ``S_lag`` is the library's estimator (self term included; checked against the results file);
    ``S_lag_noself`` takes <v>_i and <v^2>_i over j != i only (weights renormalised by rho_i - m w0);
    ``S_lag_unbiased`` divides the weighted variance by 1 - sum_j p_ij^2, which makes it unbiased for
    independent velocities; ``S_lag_noself_unbiased`` does both. Particles with no neighbour (or a
    single one, for the unbiased variants) are left out of the variants that cannot use them.
    """
    from pyspam.analysis import particle_pairs, wrap

    x = wrap(x, box)
    v = np.asarray(v, dtype=np.float64)[:, :2]
    n = len(x)
    i, j, _, r = particle_pairs(x, box, kernel.h)
    w = kernel.w(r)
    w0 = kernel.w0

    def nb(fi, fj):  # sum over j != i of w_ij f_j
        return np.bincount(i, w * fj[j], n) + np.bincount(j, w * fi[i], n)

    ones = np.ones(n)
    v2 = np.einsum("ij,ij->i", v, v)
    rho_nb = nb(ones, ones)
    rho = w0 + rho_nb
    sw = [nb(v[:, c], v[:, c]) for c in range(2)]
    sv2 = nb(v2, v2)
    w2 = np.bincount(i, w * w, n) + np.bincount(j, w * w, n)  # sum_{j != i} w_ij^2
    count = np.bincount(i, minlength=n) + np.bincount(j, minlength=n)
    vm = np.stack([(w0 * v[:, c] + sw[c]) / rho for c in range(2)], 1)
    var = (w0 * v2 + sv2) / rho - np.einsum("ij,ij->i", vm, vm)
    a = (w0**2 + w2) / rho**2
    has = rho_nb > 0
    safe = np.where(has, rho_nb, 1.0)
    vm_ns = np.stack([sw[c] / safe for c in range(2)], 1)
    var_ns = sv2 / safe - np.einsum("ij,ij->i", vm_ns, vm_ns)
    a_ns = np.where(has, w2 / safe**2, 1.0)

    def S(k, mask=None):
        mask = np.ones(n, bool) if mask is None else mask
        return float(np.mean(np.log(0.5 + 0.5 * k[mask] / rho[mask])))

    ok_u, ok_nu = a < 0.999, a_ns < 0.999
    unb = np.where(ok_u, var / np.where(ok_u, 1 - a, 1.0), 0.0)
    unb_ns = np.where(ok_nu, var_ns / np.where(ok_nu, 1 - a_ns, 1.0), 0.0)
    vc = v - v.mean(0)
    return {"S_lag": S(var), "S_lag_noself": S(var_ns, has), "S_lag_unbiased": S(unb, ok_u),
            "S_lag_noself_unbiased": S(unb_ns, ok_nu),
            "self_weight": float(np.mean(w0 / rho)), "sum_p2": float(np.mean(a)),
            "sum_p2_noself": float(np.mean(a_ns[has])), "neighbours": float(np.mean(count)),
            "rho_mean": float(np.mean(rho)), "K_lab": 0.5 * float(np.sum(v2)) / n,
            "K_comoving": 0.5 * float(np.sum(var)) / n, "E_internal": 0.5 * float(np.mean(rho)),
            "kurtosis": float(np.mean(vc**4) / np.mean(vc**2) ** 2),
            "left_out": int(np.count_nonzero(~ok_nu))}


def maxwell(x, box, kernel, rng, energy: float = 0.5) -> np.ndarray:
    """Zero-sum Maxwell velocities (N, 2) giving positions ``x`` the total energy N * ``energy``."""
    from pyspam.analysis import particle_fields

    n = len(x)
    rho = particle_fields(x, np.zeros_like(x), box, kernel)["rho"]
    k = n * energy - 0.5 * float(np.sum(rho))
    v = rng.standard_normal((n, 2))
    v -= v.mean(0)
    return v * math.sqrt(k / (0.5 * float(np.sum(v * v))))


def mean_of(dicts) -> dict:
    return {k: float(np.mean([d[k] for d in dicts])) for k in dicts[0]}


def study(run, rng) -> dict:
    from pyspam.analysis import open_dump, wrap

    scene, s = run.scene, run.series
    kernel = scene.kernel
    u = open_dump(run.dump, dt=scene.dt)
    t = s["t_over_tau"]
    late = np.flatnonzero(t >= 1.5 - 1e-9)
    own, perm, mxw = [], [], []
    for k in late:
        ts = u.trajectory[int(k)]
        box = np.asarray(ts.dimensions[:2], dtype=np.float64)
        x = wrap(u.atoms.positions[:, :2], box)
        v = np.asarray(u.atoms.velocities[:, :2], dtype=np.float64)
        own.append(estimators(x, v, box, kernel))
        perm.append(estimators(x, v[rng.permutation(len(v))], box, kernel))
        mxw.append(estimators(x, maxwell(x, box, kernel, rng), box, kernel))
    box = np.asarray(u.trajectory.ts.dimensions[:2], dtype=np.float64)
    mc = []
    for _ in range(MC_SAMPLES):
        xp = rng.uniform(0.0, 1.0, (scene.n, 2)) * box
        mc.append(estimators(xp, maxwell(xp, box, kernel, rng), box, kernel))
    fin, fperm, fmx, fmc = mean_of(own), mean_of(perm), mean_of(mxw), mean_of(mc)
    s0 = float(s["S_lag"][0])
    h, w0 = scene.h, kernel.w0
    rho_b = 0.25 + w0
    k_b = 0.5 - 0.5 * rho_b
    S_b = math.log(0.5 / rho_b)
    S_bias = math.log(0.5 + (1.0 - fmc["sum_p2"]) * k_b / rho_b)
    r = lambda S: (S - s0) / LN4  # noqa: E731
    out = {
        "h": h, "side": scene.side, "N": scene.n, "L_over_h": scene.side / h, "w0": w0,
        "S_lag_0": s0, "S0_offset_ln4": (s0 - math.log(0.5)) / LN4,
        "dS_lag_ln4": common.rise(s, "S_lag")["rise_ln4"],
        "dS_check_ln4": r(fin["S_lag"]),  # numpy re-computation on the same frames
        "dS_b_ln4": r(S_b), "dS_bias_ln4": r(S_bias),
        "dS_mc_ln4": r(fmc["S_lag"]), "mc_std_ln4": float(np.std([m["S_lag"] for m in mc])) / LN4,
        "dS_pos_ln4": r(fmx["S_lag"]), "dS_perm_ln4": r(fperm["S_lag"]),
        "dS_noself_ln4": r(fin["S_lag_noself"]), "dS_unbiased_ln4": r(fin["S_lag_unbiased"]),
        "dS_noself_unbiased_ln4": r(fin["S_lag_noself_unbiased"]),
        "dS_mc_unbiased_ln4": r(fmc["S_lag_unbiased"]),
        "dS_from_half_ln4": (fin["S_lag"] - math.log(0.5)) / LN4,
        **{k: fin[k] for k in ("self_weight", "sum_p2", "sum_p2_noself", "neighbours", "rho_mean",
                               "K_lab", "K_comoving", "E_internal", "kurtosis")},
        "sum_p2_poisson": fmc["sum_p2"], "rho_mean_poisson": fmc["rho_mean"],
        "comoving_share": fin["K_comoving"] / fin["K_lab"],
        "wall_md_s": float(run.attrs["wall_md"]), "wall_total_s": float(run.attrs["wall_total"]),
        "energy_error": float(run.attrs["energy_error_max"]),
    }
    # the shortfall 1 - Delta S_lag / ln 4, split along the ladder (a) -> (b) -> ... -> the run
    out["short_total"] = 1.0 - out["dS_lag_ln4"]
    out["short_initial"] = out["S0_offset_ln4"]
    out["short_self"] = 1.0 - (S_b - math.log(0.5)) / LN4
    out["short_variance"] = out["dS_b_ln4"] - out["dS_bias_ln4"]
    out["short_jensen"] = out["dS_bias_ln4"] - out["dS_mc_ln4"]
    out["short_positions"] = out["dS_mc_ln4"] - out["dS_pos_ln4"]
    out["short_vdist"] = out["dS_pos_ln4"] - out["dS_perm_ln4"]
    out["short_vcorr"] = out["dS_perm_ln4"] - out["dS_lag_ln4"]
    return out


COLUMNS = [
    ("h", "h", "g"), ("side", "L", "d"), ("N", "N", "d"), ("dS_lag_ln4", "Delta S_lag / ln 4", ".3f"),
    ("dS_b_ln4", "(b) uniform + self", ".3f"), ("dS_bias_ln4", "(b') + variance bias", ".3f"),
    ("dS_mc_ln4", "(c) Poisson + Maxwell", ".3f"), ("dS_pos_ln4", "(d) own x + Maxwell", ".3f"),
    ("dS_perm_ln4", "(d') own x + permuted v", ".3f"),
    ("dS_noself_ln4", "run, no self in <v>", ".3f"), ("dS_unbiased_ln4", "run, unbiased var", ".3f"),
    ("dS_noself_unbiased_ln4", "run, both", ".3f"),
    ("S0_offset_ln4", "(S_lag(0) - ln 1/2) / ln 4", ".3f"), ("self_weight", "m w(0)/rho", ".3f"),
    ("sum_p2", "sum p^2", ".3f"), ("sum_p2_noself", "sum p^2, no self", ".3f"),
    ("neighbours", "neighbours", ".1f"), ("kurtosis", "kurtosis of v_x", ".2f"),
    ("comoving_share", "K_comoving / K_lab", ".3f"), ("energy_error", "energy error", ".1e"),
    ("wall_total_s", "wall (s)", ".0f"),
]

NOTES = ("Rises from the run's own S_lag(0), in units of ln 4; the run's final value is the mean over "
         "t >= 1.5 tau (11 frames), as are (d), (d') and the diagnostics; (c) is the mean of "
         f"{MC_SAMPLES} Poisson samples. (b): ln[(1/2)/(1/4 + w(0))]; (b'): ln[1/2 + (1 - sum p^2) "
         "k/rho] with rho = 1/4 + w(0), k = 1/2 - rho/2; (c): a Poisson gas at rho0/4 with Maxwell "
         "velocities (E/N = 1/2), the same estimator; (d): the run's final positions with Maxwell "
         "velocities; (d'): the run's final positions and velocities, the velocities permuted among "
         "the particles. Run diagnostics: the self term excluded from <v>_i and <v^2>_i; the weighted "
         "variance divided by 1 - sum_j p_ij^2; both. m w(0)/rho, sum p^2 = sum_j (m w_ij/rho_i)^2 "
         "(self included; 'no self': over j != i, renormalised) and the neighbour count (j != i, "
         "r < h) are means over the final particles; kurtosis <v_x^4>/<v_x^2>^2 (Maxwell: 3).")

PARTS = [("short_initial", "S_lag(0) above ln 1/2 (finite block)"),
         ("short_self", "self term in rho"), ("short_variance", "weighted-variance bias"),
         ("short_jensen", "fluctuations (Jensen)"), ("short_positions", "positions vs Poisson"),
         ("short_vdist", "velocity distribution vs Maxwell"),
         ("short_vcorr", "velocity correlations (flow)")]


def plot(res, path):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import matplotlib.ticker

    h = np.array([r["h"] for r in res])
    fig, (ax, bx) = plt.subplots(1, 2, figsize=(10, 3.8), dpi=90)
    hh = np.linspace(0.8 * h.min(), 1.25 * h.max(), 200)
    ax.plot(hh, np.log(1.0 / (0.25 + 5 / (np.pi * hh**2))) / LN4, "-", color="0.5", lw=1,
            label="(b) uniform + self term, from ln 1/2")
    series = [("dS_lag_ln4", "o-", "C0", "run: Delta S_lag"),
              ("dS_mc_ln4", "^--", "C1", "(c) Poisson + Maxwell"),
              ("dS_unbiased_ln4", "D:", "C5", "run, unbiased variance"),
              ("dS_noself_ln4", "v:", "C4", "run, no self in <v>"),
              ("dS_from_half_ln4", "x-", "C3", "run, from ln 1/2")]
    for key, style, c, lab in series:
        ax.plot(h, [r[key] for r in res], style, color=c, ms=4, lw=1, label=lab)
    ax.axhline(1.0, color="k", lw=0.7, ls="--")
    ax.set_xscale("log")
    ax.xaxis.set_minor_formatter(matplotlib.ticker.NullFormatter())
    ax.set_xticks(h)
    ax.set_xticklabels([f"{x:g}" for x in h])
    ax.set_xlabel(f"h  (L/h = {res[0]['L_over_h']:.2f})")
    ax.set_ylabel(r"$\Delta S_{\rm Lag}/(k \ln 4)$")
    ax.legend(frameon=False, fontsize=7, loc="lower right")
    ax.set_title("Lagrangian rise against the kernel range", fontsize=10)
    parts = PARTS
    bottom_pos = np.zeros(len(res))
    bottom_neg = np.zeros(len(res))
    xs = np.arange(len(res))
    for k, (key, lab) in enumerate(parts):
        val = np.array([r[key] for r in res])
        bottom = np.where(val >= 0, bottom_pos, bottom_neg)
        bx.bar(xs, val, 0.6, bottom=bottom, color=f"C{k}", label=lab)
        bottom_pos += np.maximum(val, 0)
        bottom_neg += np.minimum(val, 0)
    bx.plot(xs, [r["short_total"] for r in res], "k_", ms=20, mew=2, label="total shortfall")
    bx.axhline(0, color="k", lw=0.6)
    bx.set_xticks(xs)
    bx.set_xticklabels([f"h = {r['h']:g}" for r in res])
    bx.set_ylabel(r"$1 - \Delta S_{\rm Lag}/(k\ln 4)$")
    bx.set_title("where the shortfall comes from", fontsize=10)
    bx.legend(frameon=False, fontsize=7)
    fig.tight_layout()
    return common.save_figure(fig, path)


def fit_shortfall(res) -> dict:
    """Least squares short_total = c0 + c2 / h^2 (and the self-term part alone)."""
    h = np.array([r["h"] for r in res])
    y = np.array([r["short_total"] for r in res])
    A = np.column_stack([np.ones_like(h), h**-2.0])
    c, *_ = np.linalg.lstsq(A, y, rcond=None)
    return {"c0": float(c[0]), "c2": float(c[1]),
            "rms": float(np.sqrt(np.mean((A @ c - y) ** 2)))}


def main(argv=None):
    p = common.parser(__doc__.split("\n\n")[0])
    p.add_argument("--hs", type=float, nargs="+", default=None, help="kernel ranges h")
    args = common.parse_args(p, argv)
    t0 = time.perf_counter()
    hs = args.hs or (QUICK_HS if args.quick else HS)
    l_over_h = QUICK_L_OVER_H if args.quick else L_OVER_H
    print(f"continuum_limit: h = {', '.join(f'{h:g}' for h in hs)} at L/h = {l_over_h:.3f}")
    rng = np.random.default_rng(12345)
    res = []
    for h in hs:
        run = common.get_run(scene_for(h, l_over_h), args.runs, args.reuse, args.verbose)
        res.append(study(run, rng))
    fit = fit_shortfall(res) if len(res) >= 2 else {}
    png = plot(res, args.out / "continuum_limit.png")
    csv_path, md_path = common.write_table(res, COLUMNS, args.out / "continuum_table",
                                           "Continuum limit: Delta S_lag against h", NOTES)
    if fit:
        with open(md_path, "a") as fh:
            fh.write(f"\nFit of the shortfall 1 - Delta S_lag/ln 4 = c0 + c2/h^2: c0 = "
                     f"{fit['c0']:.3f}, c2 = {fit['c2']:.2f} (rms {fit['rms']:.3f}).\n")
    common.write_json(args.out / "continuum.json", {
        "script": "continuum_limit.py", "quick": args.quick, "command": common.command_line(),
        "L_over_h": l_over_h, "rows": res, "fit": fit, "wall_script_s": time.perf_counter() - t0})
    print(open(md_path).read())
    print(f"wrote {png}, {csv_path}, {md_path} ({time.perf_counter() - t0:.0f} s)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
