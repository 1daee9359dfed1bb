"""Past the paper, in 3D (issue 14): the Lagrangian entropy rise of the eightfold free expansion.

``pyspam expand --dim 3`` runs an L^3 simple cubic lattice (spacing 1, rho0 = 1, N = L^3) in the middle
of a periodic (2L)^3 box, the monatomic ideal gas P = K rho^(5/3) (sound speed 1 at rho0, K = 3/5,
e = (3/2) K rho^(2/3)) as an embedded-atom table in LAMMPS, Lucy's 3D kernel. The gas expands into
8 times its volume: thermodynamics says Delta S = k ln 8 per particle. We run h = 3, 4, 6 and
L = 8, 12, 16, 24, 32 (L > h), each to t = 2 tau (tau = 2L/c0) with 21 frames, serially on one core,
one ``pyspam expand`` process per run (``OMP_NUM_THREADS=1``, no --np, no --threads), and tabulate
the rise Delta S_lag / ln 8 (final = mean of the last 5 frames, t = 1.6 ... 2.0 tau), the times of
50% and 90% of the rise, the energy errors and the wall times.

The shortfall 1 - Delta S_lag / ln 8 is split as in ``continuum_limit.py`` (2D), with numpy from the
last 5 frames of each dump. With e(rho) = (9/10) rho^(2/3), every particle has
S_i = (3/2) ln[e_i + k_i] - ln rho_i = (3/2) ln(9/10) + (3/2) ln(1 + k_i/e_i), so a cold lattice has
S_cold = (3/2) ln(9/10) whatever its densities; E/N = e(rho0) = 9/10 (self terms included). Ladder
(each as a rise from the run's own S_lag(0), in units of ln 8):

(a) ideal: S_cold + ln 8, i.e. ln 8 from a cold lattice;
(0) S_lag(0) - S_cold > 0: the random velocities that make E/N = 9/10 in a finite block (its
    missing surface energy: in 3D a block of side L has a fraction ~ 3h/L of its particles within
    h of a face);
(b) a uniform gas at rho0/8 with all of E/N beyond e as heat: SPAM density rho0/8 + m w(0), so
    S_b = (3/2) ln(9/10) - ln(1/8 + w(0)); against ln 8 this costs ln(1 + 8 w(0)) / ln 8;
(b') ... with the weighted-variance bias (1 - sum_j p_ij^2) on the heat (sum p^2 of (c));
(c) a Poisson gas at rho0/8 with Maxwell velocities making E/N exactly 9/10, the same estimator;
(d) the run's own final positions with Maxwell velocities;
(d') the run's own positions with its own velocities permuted among the particles;
(e) the run.

Outputs in --out (default analysis/figures): expansion_3d.png, expansion_3d.csv, expansion_3d.md,
expansion_3d.json. Run directories go under --runs (default /tmp/study3d_runs, outside the
repository), one per case, ``3d-h{H}-L{L}``; a case whose results.h5 is complete is not run again
(so the script can be resumed), and a run that takes longer than --max-run-seconds is stopped and
dropped (listed in the table's notes).

    python analysis/expansion_3d.py              # 15 runs, about 20-40 min on one core
    python analysis/expansion_3d.py --quick      # h = 3, 4 and L = 8, 10; seconds
"""

from __future__ import annotations

import argparse
import csv
import json
import math
import os
import shlex
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

import common

HS = (3.0, 4.0, 6.0)
SIDES = (8, 12, 16, 24, 32)
QUICK_HS = (3.0, 4.0)
QUICK_SIDES = (8, 10)
T_END = 2.0
FRAMES = 21
#: "final" = mean over the last FINAL_FRAMES frames (t = 1.6, 1.7, ..., 2.0 tau)
FINAL_FRAMES = 5
LN8 = math.log(8.0)
MC_SAMPLES = 3
DEFAULT_RUNS = Path("/tmp/study3d_runs")
DEFAULT_MAX_RUN_S = 1200.0


def run_name(h: float, side: int) -> str:
    return f"3d-h{h:g}-L{side}"


def expand_args(h: float, side: int, run_dir: Path) -> list[str]:
    """The ``pyspam expand`` arguments of one case (one core: no --np, no --threads)."""
    return ["expand", "--dim", "3", "--side", str(side), "--h", f"{h:g}", "--t-end", f"{T_END:g}",
            "--frames", str(FRAMES), "--quiet", "--out", str(run_dir)]


def complete(res: Path, h: float, side: int) -> bool:
    """Whether ``res`` is a complete results.h5 of this case."""
    import h5py

    if not res.is_file():
        return False
    try:
        with h5py.File(res, "r") as f:
            a = f.attrs
            return (bool(a.get("complete", 0)) and int(a["dim"]) == 3 and int(a["side"]) == side
                    and math.isclose(float(a["h"]), h) and int(a["frames"]) == FRAMES
                    and math.isclose(float(a["t_end_tau"]), T_END))
    except (OSError, KeyError):
        return False


def make_run(h: float, side: int, runs: Path, max_s: float, log=print) -> dict:
    """Run one case with ``pyspam expand`` in a subprocess (unless its results are there).

    Returns {"status": "reused" | "ran" | "failed" | "timeout", "command", "seconds", ...}."""
    run_dir = runs / run_name(h, side)
    res = run_dir / "results.h5"
    args = expand_args(h, side, run_dir)
    shown = "OMP_NUM_THREADS=1 pyspam " + " ".join(shlex.quote(a) for a in args)
    if complete(res, h, side):
        log(f"  h = {h:g}, L = {side}: reused {run_dir}")
        return {"status": "reused", "command": shown, "seconds": math.nan}
    if run_dir.exists():  # an incomplete or stopped run: start it again from scratch
        args.append("--force")
        shown += " --force"
    runs.mkdir(parents=True, exist_ok=True)
    logs = runs / "logs"
    logs.mkdir(exist_ok=True)
    env = dict(os.environ, OMP_NUM_THREADS="1")
    log(f"  h = {h:g}, L = {side}, N = {side ** 3}: {shown}", flush=True)
    t0 = time.perf_counter()
    with open(logs / f"{run_name(h, side)}.log", "w") as out:
        out.write(shown + "\n")
        out.flush()
        try:
            p = subprocess.run([sys.executable, "-m", "pyspam.cli", *args], stdout=out,
                               stderr=subprocess.STDOUT, env=env, timeout=max_s)
            rc = p.returncode
        except subprocess.TimeoutExpired:  # subprocess.run has killed the child (its own pid)
            dt = time.perf_counter() - t0
            log(f"    stopped after {dt:.0f} s (> {max_s:g} s): case dropped", flush=True)
            return {"status": "timeout", "command": shown, "seconds": dt}
    dt = time.perf_counter() - t0
    if rc != 0 or not complete(res, h, side):
        tail = (logs / f"{run_name(h, side)}.log").read_text().strip().splitlines()[-3:]
        log(f"    failed (exit {rc}, {dt:.0f} s): {' / '.join(tail)}", flush=True)
        return {"status": "failed", "command": shown, "seconds": dt, "exit": rc,
                "tail": "\n".join(tail)}
    log(f"    done in {dt:.0f} s", flush=True)
    return {"status": "ran", "command": shown, "seconds": dt}


def read_h5(res: Path) -> tuple[dict, dict]:
    import h5py

    with h5py.File(res, "r") as f:
        attrs = {k: (v.item() if hasattr(v, "item") and np.ndim(v) == 0 else v)
                 for k, v in f.attrs.items()}
        series = {k: np.asarray(f["series"][k]) for k in f["series"]}
    return attrs, series


def row_for(h: float, side: int, attrs: dict, s: dict) -> dict:
    t, lag = s["t_over_tau"], s["S_lag"]
    s0 = float(lag[0])
    sf = float(np.mean(lag[-FINAL_FRAMES:]))
    d = sf - s0
    lab0, labf = float(s["S_lab"][0]), float(np.mean(s["S_lab"][-FINAL_FRAMES:]))
    return {
        "h": h, "side": side, "N": int(attrs["N"]), "L_over_h": side / h,
        "S_lag_0": s0, "S_lag_final": sf, "dS_lag_ln8": d / LN8,
        "t50_tau": common.crossing_time(t, lag, s0 + 0.5 * d),
        "t90_tau": common.crossing_time(t, lag, s0 + 0.9 * d),
        "S_lag_final_std": float(np.std(lag[-FINAL_FRAMES:])),
        "S_lag_max": float(np.max(lag)), "t_max_tau": float(t[int(np.argmax(lag))]),
        "S_lab_0": lab0, "S_lab_final": labf, "dS_lab_ln8": (labf - lab0) / LN8,
        "energy_error": float(np.max(np.abs(s["energy_error"]))),
        "md_energy_error": float(attrs["md_energy_error_max"]),
        "table_force_error": float(attrs["table_force_error"]),
        "pairs_0": float(s["pairs_per_particle"][0]),
        "pairs_final": float(s["pairs_per_particle"][-1]),
        "finite": bool(all(np.all(np.isfinite(s[k])) for k in
                           ("S_lag", "S_lab", "E_total", "energy_error"))),
        "wall_md_s": float(attrs["wall_md"]), "wall_total_s": float(attrs["wall_total"]),
    }


# ---------------------------------------------------------------- the shortfall, from the dumps

def geometry(x, box, kernel, eos):
    """Pairs, weights, densities and energies of one set of positions (numpy; m = 1)."""
    from pyspam.fields import particle_pairs, wrap

    x = wrap(np.asarray(x, dtype=np.float64), box)
    n = len(x)
    i, j, _, r = particle_pairs(x, box, kernel.h)
    w = kernel.w(r)
    w0 = kernel.w0
    rho = w0 + np.bincount(i, w, n) + np.bincount(j, w, n)
    w2 = np.bincount(i, w * w, n) + np.bincount(j, w * w, n)
    count = np.bincount(i, minlength=n) + np.bincount(j, minlength=n)
    e = eos.energy_per_mass(rho)
    return {"n": n, "i": i, "j": j, "w": w, "w0": w0, "rho": rho, "e": e,
            "a": (w0 * w0 + w2) / rho**2, "count": count}


def estimate(g, v) -> dict:
    """S_lag of the positions of ``g`` with velocities ``v`` (self term included, as the library),
    and with the weighted variance divided by 1 - sum_j p_ij^2; velocity diagnostics."""
    i, j, w, w0, rho, e, n = g["i"], g["j"], g["w"], g["w0"], g["rho"], g["e"], g["n"]
    v = np.asarray(v, dtype=np.float64)

    def wsum(f):  # sum_j w_ij f_j, self term included
        return w0 * f + np.bincount(i, w * f[j], n) + np.bincount(j, w * f[i], n)

    v2 = np.einsum("ij,ij->i", v, v)
    vm = np.stack([wsum(v[:, c]) / rho for c in range(v.shape[1])], 1)
    var = np.maximum(wsum(v2) / rho - np.einsum("ij,ij->i", vm, vm), 0.0)
    unb = var / (1.0 - g["a"])
    S = lambda k: float(np.mean(1.5 * np.log(e + 0.5 * k) - np.log(rho)))  # noqa: E731
    vc = v - v.mean(0)
    return {"S_lag": S(var), "S_lag_unbiased": S(unb),
            "K_lab": 0.5 * float(np.sum(v2)) / n, "K_comoving": 0.5 * float(np.sum(var)) / n,
            "kurtosis": float(np.mean(np.mean(vc**4, 0) / np.mean(vc**2, 0) ** 2))}


def diagnostics(g) -> dict:
    return {"self_weight": float(np.mean(g["w0"] / g["rho"])), "sum_p2": float(np.mean(g["a"])),
            "neighbours": float(np.mean(g["count"])), "rho_mean": float(np.mean(g["rho"])),
            "E_internal": float(np.mean(g["e"]))}


def maxwell(g, energy: float, rng) -> np.ndarray:
    """Zero-sum Maxwell velocities (N, 3) giving the positions of ``g`` the energy N * ``energy``."""
    n = g["n"]
    k = n * energy - float(np.sum(g["e"]))
    v = rng.standard_normal((n, 3))
    v -= v.mean(0)
    return v * math.sqrt(k / (0.5 * float(np.sum(v * v))))


def mean_of(dicts) -> dict:
    return {k: float(np.mean([d[k] for d in dicts])) for k in dicts[0]}


def decompose(h: float, side: int, run_dir: Path, row: dict, attrs: dict, series: dict,
              rng) -> dict:
    """The ladder (a) ... (e) of the module docstring for one run, from its last frames."""
    from pyspam.analysis import open_dump
    from pyspam.fields import wrap
    from pyspam.scenes import FreeExpansion

    scene = FreeExpansion(side=side, h=h, dt=float(attrs["dt"]), t_end=T_END, frames=FRAMES,
                          seed=int(attrs["seed"]), dim=3)
    kernel, eos = scene.kernel, scene.eos
    energy = float(attrs["energy_per_particle"])
    assert math.isclose(energy, scene.energy, rel_tol=1e-12), (energy, scene.energy)
    u = open_dump(run_dir / "trajectory.lammpstrj", dt=scene.dt)
    nf = len(u.trajectory)
    own, perm, mxw, diag = [], [], [], []
    for k in range(nf - FINAL_FRAMES, nf):
        ts = u.trajectory[k]
        box = np.asarray(ts.dimensions[:3], dtype=np.float64)
        x = wrap(np.asarray(u.atoms.positions, dtype=np.float64), box)
        v = np.asarray(u.atoms.velocities, dtype=np.float64)
        g = geometry(x, box, kernel, eos)
        own.append(estimate(g, v))
        perm.append(estimate(g, v[rng.permutation(len(v))]))
        mxw.append(estimate(g, maxwell(g, energy, rng)))
        diag.append(diagnostics(g))
    box = np.asarray(u.trajectory.ts.dimensions[:3], dtype=np.float64)
    mc, mcd = [], []
    for _ in range(MC_SAMPLES):
        g = geometry(rng.uniform(0.0, 1.0, (scene.n, 3)) * box, box, kernel, eos)
        mc.append(estimate(g, maxwell(g, energy, rng)))
        mcd.append(diagnostics(g))
    fin, fperm, fmx, fmc, fd, fmcd = (mean_of(d) for d in (own, perm, mxw, mc, diag, mcd))
    s0 = row["S_lag_0"]
    w0 = kernel.w0
    s_cold = 1.5 * math.log(float(eos.energy_per_mass(1.0)))
    rho_bar = scene.n / float(np.prod(box))  # 1/8
    rho_b = rho_bar + w0
    e_b = float(eos.energy_per_mass(rho_b))
    k_b = energy - e_b
    S_b = 1.5 * math.log(e_b + k_b) - math.log(rho_b)
    S_bias = 1.5 * math.log(e_b + (1.0 - fmcd["sum_p2"]) * k_b) - math.log(rho_b)
    r = lambda S: (S - s0) / LN8  # noqa: E731
    out = {
        "h": h, "side": side, "N": scene.n, "L_over_h": side / h, "w0": w0, "rho_bar": rho_bar,
        "S_cold": s_cold, "S0_offset_ln8": (s0 - s_cold) / LN8,
        "dS_lag_ln8": row["dS_lag_ln8"], "dS_check_ln8": r(fin["S_lag"]),
        "dS_b_ln8": r(S_b), "dS_bias_ln8": r(S_bias), "dS_mc_ln8": r(fmc["S_lag"]),
        "mc_std_ln8": float(np.std([m["S_lag"] for m in mc])) / LN8,
        "dS_pos_ln8": r(fmx["S_lag"]), "dS_perm_ln8": r(fperm["S_lag"]),
        "dS_unbiased_ln8": r(fin["S_lag_unbiased"]),
        "dS_mc_unbiased_ln8": r(fmc["S_lag_unbiased"]),
        "dS_from_cold_ln8": (fin["S_lag"] - s_cold) / LN8,
        "mc_from_cold_ln8": (fmc["S_lag"] - s_cold) / LN8,
        **fd, "kurtosis": fin["kurtosis"], "comoving_share": fin["K_comoving"] / fin["K_lab"],
        "sum_p2_poisson": fmcd["sum_p2"], "self_weight_poisson": fmcd["self_weight"],
        "neighbours_poisson": fmcd["neighbours"],
    }
    out["short_total"] = 1.0 - out["dS_lag_ln8"]
    out["short_initial"] = out["S0_offset_ln8"]
    out["short_self"] = 1.0 - (S_b - s_cold) / LN8  # = ln(1 + 8 w0) / ln 8
    out["short_variance"] = out["dS_b_ln8"] - out["dS_bias_ln8"]
    out["short_jensen"] = out["dS_bias_ln8"] - out["dS_mc_ln8"]
    out["short_positions"] = out["dS_mc_ln8"] - out["dS_pos_ln8"]
    out["short_vdist"] = out["dS_pos_ln8"] - out["dS_perm_ln8"]
    out["short_vcorr"] = out["dS_perm_ln8"] - out["dS_check_ln8"]
    out["short_estimator"] = out["short_self"] + out["short_variance"] + out["short_jensen"]
    out["closure"] = (sum(out[k] for k, _ in PARTS) - out["short_total"])
    return out


def cached_decomposition(h, side, run_dir, row, attrs, series, rng, log=print) -> dict:
    """:func:`decompose`, cached as ``decomposition.json`` next to the run's results.h5."""
    cache = run_dir.parent / f"{run_dir.name}.decomposition.json"
    res = run_dir / "results.h5"
    if cache.is_file() and cache.stat().st_mtime >= res.stat().st_mtime:
        d = json.loads(cache.read_text())
        if d.get("FINAL_FRAMES") == FINAL_FRAMES and d.get("MC_SAMPLES") == MC_SAMPLES:
            return d["row"]
    t0 = time.perf_counter()
    d = decompose(h, side, run_dir, row, attrs, series, rng)
    d["wall_decomposition_s"] = time.perf_counter() - t0
    log(f"  decomposition of h = {h:g}, L = {side}: {d['wall_decomposition_s']:.0f} s", flush=True)
    common.write_json(cache, {"FINAL_FRAMES": FINAL_FRAMES, "MC_SAMPLES": MC_SAMPLES, "row": d})
    return json.loads(cache.read_text())["row"]


PARTS = [("short_initial", "S_lag(0) above S_cold (finite block)"),
         ("short_self", "self term in rho"), ("short_variance", "weighted-variance bias"),
         ("short_jensen", "fluctuations (Jensen)"), ("short_positions", "positions vs Poisson"),
         ("short_vdist", "velocity distribution vs Maxwell"),
         ("short_vcorr", "velocity correlations (flow)")]


def fit(x, y, cols) -> dict:
    """Least squares y = sum_k c_k cols_k(x); coefficients and rms residual."""
    x, y = np.asarray(x, float), np.asarray(y, float)
    A = np.column_stack([c(x) for c in cols])
    c, *_ = np.linalg.lstsq(A, y, rcond=None)
    return {"c": [float(v) for v in c], "rms": float(np.sqrt(np.mean((A @ c - y) ** 2))),
            "n": int(len(y))}


def studies(rows: list[dict], dec: list[dict]) -> dict:
    """How the shortfall depends on N at fixed h, on h at fixed L/h, and its parts' trends."""
    out: dict = {"fixed_h": {}, "fixed_L_over_h": {}}
    by = {(d["h"], d["side"]): d for d in dec}
    for h in sorted({d["h"] for d in dec}):
        ds = sorted((d for d in dec if d["h"] == h), key=lambda d: d["side"])
        if len(ds) < 2:
            continue
        L = [d["side"] for d in ds]
        f_tot = fit(L, [d["short_total"] for d in ds], [np.ones_like, lambda x: 1.0 / x])
        f_init = fit(L, [d["short_initial"] for d in ds], [lambda x: 1.0 / x])
        rest = [d["short_total"] - d["short_initial"] for d in ds]
        out["fixed_h"][f"{h:g}"] = {
            "L": L, "short_total": [d["short_total"] for d in ds],
            "short_initial": [d["short_initial"] for d in ds], "short_rest": rest,
            "short_estimator": [d["short_estimator"] for d in ds],
            "fit_total_a_plus_b_over_L": f_tot, "fit_initial_b_over_L": f_init,
            "initial_times_L_over_h": [d["short_initial"] * d["side"] / h for d in ds],
            "rest_mean_largest_two_L": float(np.mean(rest[-2:])),
            "estimator_mean": float(np.mean([d["short_estimator"] for d in ds])),
        }
    groups: dict = {}
    for (h, side), d in by.items():
        groups.setdefault(round(side / h, 6), []).append(d)
    for q, ds in sorted(groups.items()):
        if len(ds) < 2:
            continue
        ds = sorted(ds, key=lambda d: d["h"])
        out["fixed_L_over_h"][f"{q:.3f}"] = [
            {"h": d["h"], "side": d["side"], "N": d["N"], "short_total": d["short_total"],
             "short_initial": d["short_initial"], "short_estimator": d["short_estimator"],
             "short_rest": d["short_total"] - d["short_initial"]} for d in ds]
    if len(dec) >= 3:  # one model for all runs: initial ~ a h/L, the rest ~ c0 + c3/h^3
        out["fit_all_initial_a_h_over_L"] = fit([d["h"] / d["side"] for d in dec],
                                                [d["short_initial"] for d in dec],
                                                [lambda x: x])
        out["fit_all_initial_a_h_over_L_plus_b"] = fit(
            [d["h"] / d["side"] for d in dec], [d["short_initial"] for d in dec],
            [lambda x: x, lambda x: x * x])
        big = [d for d in dec if d["side"] >= 16]
        if len({d["h"] for d in big}) >= 2:
            out["fit_rest_c0_plus_c3_over_h3_L_ge_16"] = fit(
                [d["h"] for d in big], [d["short_total"] - d["short_initial"] for d in big],
                [np.ones_like, lambda x: x**-3.0])
    return out


# ---------------------------------------------------------------- outputs

COLUMNS = [
    ("h", "h", "g"), ("side", "L", "d"), ("N", "N", "d"), ("S_lag_0", "S_lag(0)", ".4f"),
    ("S_lag_final", "S_lag final", ".4f"), ("dS_lag_ln8", "Delta S_lag / ln 8", ".3f"),
    ("t50_tau", "t50 / tau", ".3f"), ("t90_tau", "t90 / tau", ".3f"),
    ("energy_error", "max abs energy error (dump)", ".1e"),
    ("md_energy_error", "md_energy_error_max (LAMMPS)", ".1e"),
    ("table_force_error", "table_force_error", ".1e"),
    ("wall_md_s", "wall_md (s)", ".1f"), ("wall_total_s", "wall_total (s)", ".1f"),
]
CSV_EXTRA = [("L_over_h", "L/h", ".3f"), ("S_lag_final_std", "std of S_lag final", ".4f"),
             ("S_lag_max", "max S_lag", ".4f"), ("t_max_tau", "t of max / tau", ".2f"),
             ("S_lab_0", "S_lab(0)", ".4f"), ("S_lab_final", "S_lab final", ".4f"),
             ("dS_lab_ln8", "Delta S_lab / ln 8", ".3f"), ("pairs_0", "pairs/particle t=0", ".1f"),
             ("pairs_final", "pairs/particle final", ".1f"), ("finite", "all finite", "")]

DEC_COLUMNS = [
    ("h", "h", "g"), ("side", "L", "d"), ("N", "N", "d"), ("L_over_h", "L/h", ".2f"),
    ("dS_lag_ln8", "Delta S_lag / ln 8", ".3f"), ("dS_from_cold_ln8", "run, from S_cold", ".3f"),
    ("short_total", "shortfall", ".3f"),
    *[(k, lab, ".3f") for k, lab in PARTS],
    ("dS_mc_ln8", "(c) Poisson + Maxwell", ".3f"), ("mc_from_cold_ln8", "(c) from S_cold", ".3f"),
    ("dS_unbiased_ln8", "run, unbiased var", ".3f"),
    ("self_weight", "m w(0)/rho", ".3f"), ("sum_p2", "sum p^2", ".3f"),
    ("neighbours", "neighbours", ".1f"), ("kurtosis", "kurtosis of v", ".2f"),
    ("comoving_share", "K_comoving / K_lab", ".3f"),
]


def notes(dropped: list[dict]) -> str:
    text = ("3D, `pyspam expand --dim 3 --side L --h H --t-end 2 --frames 21 --quiet` (dt = 0.05, seed "
            "1, the monatomic ideal gas P = (3/5) rho^(5/3) as an EAM table in LAMMPS, velocity "
            "Verlet), one process per run on one core (OMP_NUM_THREADS=1). N = L^3 in a (2L)^3 box: "
            "an eightfold expansion. Entropies per particle in units of k. Final = mean of the last "
            f"{FINAL_FRAMES} frames (t = 1.6 ... 2.0 tau; frames every tau/10); Delta = final - "
            "initial; t50, t90: first time S_lag reaches S_lag(0) + 0.5 (0.9) Delta, linear "
            "interpolation between frames. Energy errors: max |E_total(t)/E_total(0) - 1| of the "
            "float32 dump's analysis, and the attribute md_energy_error_max (LAMMPS's float64 "
            "thermo); table_force_error: the EAM table against the numpy SPAM sums. Wall times: "
            "the results file's wall_md and wall_total (one core of a shared 2-core machine).")
    if dropped:
        text += " Not in the table: " + "; ".join(
            f"h = {d['h']:g}, L = {d['side']} ({d['status']} after {d['seconds']:.0f} s)"
            for d in dropped) + "."
    return text


def plot(rows, dec, path):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import matplotlib.ticker

    fig, (ax, bx) = plt.subplots(1, 2, figsize=(10, 3.9), dpi=90)
    hs = sorted({r["h"] for r in rows})
    for k, h in enumerate(hs):
        rs = sorted((r for r in rows if r["h"] == h), key=lambda r: r["N"])
        ax.plot([r["N"] for r in rs], [r["dS_lag_ln8"] for r in rs], "o-", color=f"C{k}", ms=4,
                lw=1.2, label=f"h = {h:g}")
        ds = sorted((d for d in dec if d["h"] == h), key=lambda d: d["N"])
        if ds:
            ax.plot([d["N"] for d in ds], [d["dS_from_cold_ln8"] for d in ds], "x:", color=f"C{k}",
                    ms=4, lw=0.8)
    if dec:
        ax.plot([], [], "kx:", lw=0.8, ms=4, label="same, from cold lattice")
    ax.axhline(1.0, color="k", lw=0.7, ls="--")
    ax.set_xscale("log")
    ns = sorted({r["N"] for r in rows})
    ax.set_xticks(ns)
    ax.set_xticklabels([f"{n}" for n in ns], fontsize=8)
    ax.xaxis.set_minor_formatter(matplotlib.ticker.NullFormatter())
    ax.set_xlabel("N = L^3")
    ax.set_ylabel(r"$\Delta S_{\rm Lag}/(k \ln 8)$")
    ax.set_title("3D Lagrangian rise against N (final: last 5 frames)", fontsize=10)
    ax.legend(frameon=False, fontsize=7, loc="lower right")
    lmax = max(r["side"] for r in rows)
    rs = sorted((r for r in rows if r["side"] == lmax), key=lambda r: r["h"])
    bx.plot([r["h"] for r in rs], [r["dS_lag_ln8"] for r in rs], "o-", color="C0", ms=5,
            label="run: Delta S_lag")
    ds = sorted((d for d in dec if d["side"] == lmax), key=lambda d: d["h"])
    if ds:
        h = [d["h"] for d in ds]
        hh = np.linspace(0.9 * min(h), 1.1 * max(h), 100)
        bx.plot(hh, 1 - np.log1p(8 * 105 / (16 * np.pi * hh**3)) / LN8, "-", color="0.5", lw=1,
                label="(b) uniform + self term, from cold")
        bx.plot(h, [d["mc_from_cold_ln8"] for d in ds], "^--", color="C1", ms=4,
                label="(c) Poisson + Maxwell, from cold")
        bx.plot(h, [d["dS_from_cold_ln8"] for d in ds], "x:", color="C3", ms=5,
                label="run, from cold lattice")
        bx.plot(h, [d["dS_mc_ln8"] for d in ds], "v--", color="C2", ms=4,
                label="(c) from the run's S_lag(0)")
    bx.axhline(1.0, color="k", lw=0.7, ls="--")
    bx.set_xticks([r["h"] for r in rs])
    bx.set_xlabel(f"h  (L = {lmax}, N = {lmax ** 3})")
    bx.set_ylabel(r"$\Delta S_{\rm Lag}/(k \ln 8)$")
    bx.set_title(f"against the kernel range at L = {lmax}", fontsize=10)
    bx.legend(frameon=False, fontsize=7, loc="best")
    fig.tight_layout()
    return common.save_figure(fig, path)


def two_d_reference() -> list[dict]:
    """The 2D continuum study's rows (analysis/figures/continuum.json), if it is there."""
    p = common.DEFAULT_OUT / "continuum.json"
    if not p.is_file():
        return []
    return json.loads(p.read_text()).get("rows", [])


def study_text(st: dict, dec: list[dict]) -> str:
    lines = ["", "## The shortfall 1 - Delta S_lag / ln 8, split", "",
             "Parts in units of ln 8, from the last 5 frames of each dump (numpy; (c) is the mean "
             f"of {MC_SAMPLES} Poisson samples at rho0/8). S_cold = (3/2) ln(9/10) is a cold "
             "lattice's S_lag whatever its densities. The parts are differences along the ladder, so "
             "they add up to the shortfall of the numpy re-computation of the run's S_lag, which "
             "matches the results file's to "
             f"{max(abs(d['dS_check_ln8'] - d['dS_lag_ln8']) for d in dec):.1e} ln 8 (largest "
             "difference over the runs).", ""]
    lines.append("| " + " | ".join(h for _, h, _ in DEC_COLUMNS) + " |")
    lines.append("|" + "---|" * len(DEC_COLUMNS))
    fmt = lambda v, f: (format(v, f) if f and isinstance(v, (int, float)) else str(v))  # noqa: E731
    for d in sorted(dec, key=lambda d: (d["h"], d["side"])):
        lines.append("| " + " | ".join(fmt(d[k], f) for k, _, f in DEC_COLUMNS) + " |")
    lines += ["", "### At fixed h, against L (N = L^3)", ""]
    for h, s in st["fixed_h"].items():
        a, b = s["fit_total_a_plus_b_over_L"]["c"]
        bi = s["fit_initial_b_over_L"]["c"][0]
        lines.append(
            f"- h = {h}: shortfall {', '.join(f'{v:.3f}' for v in s['short_total'])} for L = "
            f"{', '.join(map(str, s['L']))}; fit a + b/L: a = {a:.3f}, b = {b:.2f} (rms "
            f"{s['fit_total_a_plus_b_over_L']['rms']:.3f}); the finite-block part alone ~ b/L with "
            f"b = {bi:.2f} (rms {s['fit_initial_b_over_L']['rms']:.3f}); shortfall minus that part: "
            f"{', '.join(f'{v:.3f}' for v in s['short_rest'])}; the estimator's parts (self + "
            f"variance + Jensen) {s['estimator_mean']:.3f}.")
    if st["fixed_L_over_h"]:
        lines += ["", "### At fixed L/h, against h", ""]
        for q, ds in st["fixed_L_over_h"].items():
            lines.append(f"- L/h = {q}: " + "; ".join(
                f"h = {d['h']:g} (L = {d['side']}): shortfall {d['short_total']:.3f} = finite block "
                f"{d['short_initial']:.3f} + rest {d['short_rest']:.3f}" for d in ds))
    if "fit_all_initial_a_h_over_L" in st:
        f1, f2 = st["fit_all_initial_a_h_over_L"], st["fit_all_initial_a_h_over_L_plus_b"]
        lines += ["", f"All runs: finite-block part = a h/L with a = {f1['c'][0]:.3f} (rms "
                      f"{f1['rms']:.3f}); a h/L + b (h/L)^2: a = {f2['c'][0]:.3f}, b = "
                      f"{f2['c'][1]:.3f} (rms {f2['rms']:.3f})."]
    if "fit_rest_c0_plus_c3_over_h3_L_ge_16" in st:
        f = st["fit_rest_c0_plus_c3_over_h3_L_ge_16"]
        lines.append(f"Runs with L >= 16: shortfall minus the finite-block part = c0 + c3/h^3 with "
                     f"c0 = {f['c'][0]:.3f}, c3 = {f['c'][1]:.2f} (rms {f['rms']:.3f}, "
                     f"{f['n']} runs).")
    ref = two_d_reference()
    if ref:
        lines += ["", "### 2D, for comparison (analysis/figures/continuum.json, "
                      "`python analysis/continuum_limit.py`, L/h = 32/3, units of ln 4)", ""]
        for r in ref:
            lines.append(f"- h = {r['h']:g}, N = {r['N']}: shortfall {r['short_total']:.3f} = "
                         f"finite block {r['short_initial']:.3f} + self {r['short_self']:.3f} + "
                         f"variance {r['short_variance']:.3f} + Jensen {r['short_jensen']:.3f} + "
                         f"positions {r['short_positions']:.3f} + velocities "
                         f"{r['short_vdist'] + r['short_vcorr']:.3f}")
    return "\n".join(lines) + "\n"


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--quick", action="store_true", help="h = 3, 4 and L = 8, 10: seconds")
    p.add_argument("--out", type=Path, default=None,
                   help="directory for the figure and tables (default analysis/figures; with "
                        "--quick RUNS/quick-figures, so that a quick run never replaces them)")
    p.add_argument("--runs", type=Path, default=DEFAULT_RUNS,
                   help=f"scratch directory of the run directories (default {DEFAULT_RUNS})")
    p.add_argument("--hs", type=float, nargs="+", default=None, help="kernel ranges h")
    p.add_argument("--sides", type=int, nargs="+", default=None, help="lattice sides L")
    p.add_argument("--max-run-seconds", type=float, default=DEFAULT_MAX_RUN_S,
                   help="stop a run that takes longer and drop its case (default 1200)")
    p.add_argument("--no-decomposition", action="store_true",
                   help="skip the split of the shortfall (which reads the dumps)")
    args = p.parse_args(argv)
    if args.out is None:
        args.out = args.runs / "quick-figures" if args.quick else common.DEFAULT_OUT
    hs = args.hs or (QUICK_HS if args.quick else HS)
    sides = args.sides or (QUICK_SIDES if args.quick else SIDES)
    cases = [(h, L) for h in hs for L in sides if L > h]
    skipped = [(h, L) for h in hs for L in sides if L <= h]
    cases.sort(key=lambda c: c[1] ** 4 * c[0] ** 3)  # cheapest first: N steps neighbours
    t0 = time.perf_counter()
    import pyspam

    print(f"expansion_3d: {len(cases)} runs (h = {', '.join(f'{h:g}' for h in hs)}; L = "
          f"{', '.join(map(str, sides))}) under {args.runs}; pyspam from "
          f"{Path(pyspam.__file__).parent}", flush=True)
    runs_info, rows, dec, dropped = [], [], [], []
    for h, L in cases:
        info = make_run(h, L, args.runs, args.max_run_seconds)
        info.update(h=h, side=L, run_dir=str(args.runs / run_name(h, L)))
        runs_info.append(info)
        if info["status"] not in ("ran", "reused"):
            dropped.append(info)
    rng = np.random.default_rng(20260314)
    for info in runs_info:
        if info["status"] not in ("ran", "reused"):
            continue
        h, L = info["h"], info["side"]
        run_dir = Path(info["run_dir"])
        attrs, series = read_h5(run_dir / "results.h5")
        row = row_for(h, L, attrs, series)
        rows.append(row)
        if not args.no_decomposition:
            dec.append(cached_decomposition(h, L, run_dir, row, attrs, series, rng))
    rows.sort(key=lambda r: (r["h"], r["side"]))
    dec.sort(key=lambda d: (d["h"], d["side"]))
    out = args.out
    png = plot(rows, dec, out / "expansion_3d.png")
    csv_path, md_path = common.write_table(rows, COLUMNS, out / "expansion_3d",
                                           "3D free expansion: Delta S_lag against N and h",
                                           notes(dropped))
    with open(csv_path, "w", newline="") as fh:  # the csv has the extra columns as well
        w = csv.writer(fh)
        w.writerow([k for k, _, _ in COLUMNS + CSV_EXTRA])
        for r in rows:
            w.writerow([r[k] for k, _, _ in COLUMNS + CSV_EXTRA])
    st = studies(rows, dec) if dec else {}
    if dec:
        with open(md_path, "a") as fh:
            fh.write(study_text(st, dec))
    if skipped:
        with open(md_path, "a") as fh:
            fh.write("\nNot run (L <= h): " + ", ".join(f"h = {h:g}, L = {L}" for h, L in skipped)
                     + ".\n")
    js = common.write_json(out / "expansion_3d.json", {
        "script": "expansion_3d.py", "quick": args.quick, "command": common.command_line(),
        "pyspam": str(Path(pyspam.__file__).parent), "final_frames": FINAL_FRAMES,
        "rows": rows, "decomposition": dec, "studies": st, "runs": runs_info,
        "skipped_L_le_h": skipped, "wall_script_s": time.perf_counter() - t0})
    print(md_path.read_text())
    print(f"wrote {png}, {csv_path}, {md_path}, {js} ({time.perf_counter() - t0:.0f} s)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
