"""Study layer: SPAM against exact continuum solutions, and the error against resolution
(``pyspam bench exact [--quick] --out DIR``, issue 15).

Two exact scenes (:mod:`pyspam.exact`), each run at several resolutions L at h = 6 (h/L falls):

* the slab (the paper's gas, gamma = 2): Ritter's rarefaction into vacuum. At t = t_valid/3,
  2 t_valid/3 and t_valid the particles' SPAM densities against the exact profile, as L1 (mean),
  L2 (rms) and Linf (largest) of |rho_i - rho_exact(x_i)| / rho0 and the L1 of the velocity; and
  the collapse: the particle densities of the largest L at the three times against
  xi = s / (c0 t) fall on the one exact curve.
* the ball (the 2D ideal gas, gamma = 2): the density error, the radius R(t) measured from the
  positions alone, R = sqrt(<r^2> (2d + 2)/d), against sqrt(R0^2 + d c0^2 t^2), and the
  Lagrange-Jacobi residual (I(t) - I(0) - I'(0) t - E t^2) / I(t) with I = sum m r^2 / 2 and E the
  run's total SPAM energy (an identity of the continuum for gamma = 1 + 2/d in free space).

A third case, ``slab-h``, holds N fixed (L = 128, width 17) and changes h: the order in h at
fixed N. The slab's density is also compared with the exact profile smoothed by the kernel
(``rho_smooth_L1``: what a perfect particle representation of the exact flow would have).
Orders are least-squares slopes of log(error) against log(h/L). Writes ``exact.csv`` (one row per
run and time), ``exact_orders.csv``, ``exact.json`` and ``exact.png``.
"""

from __future__ import annotations

import csv
import json
import math
import time
from pathlib import Path

import numpy as np

from .errors import OutputExistsError

SLAB_SIDES, QUICK_SLAB_SIDES = (32, 64, 128, 256), (32, 64)
BALL_SIDES, QUICK_BALL_SIDES = (24, 48, 96), (24, 48)
H = 6.0
FRAMES = 31  # frames 10, 20, 30 are t_valid/3, 2 t_valid/3, t_valid
TIMES = (10, 20, 30)
OUTPUTS = ("exact.csv", "exact_orders.csv", "exact.json", "exact.png")
COLUMNS = ("case", "L", "h", "N", "h_over_L", "frame", "t", "t_over_valid", "rho_L1", "rho_L2",
           "rho_Linf", "u_L1", "rho_smooth_L1", "R_error", "lj_residual")
#: the kernel ranges of the slab at fixed N (L = 128, width 17 > 2 h for all of them)
H_SWEEP, QUICK_H_SWEEP, H_SWEEP_SIDE, H_SWEEP_WIDTH = (3.0, 4.0, 6.0, 8.0), (4.0, 6.0), 128, 17


def _order(x, y) -> float:
    x, y = np.asarray(x, float), np.asarray(y, float)
    ok = (x > 0) & (y > 0) & np.isfinite(y)
    if np.count_nonzero(ok) < 2:
        return math.nan
    return float(np.polyfit(np.log(x[ok]), np.log(y[ok]), 1)[0])


def _row(case: str, scene, series, k: int, t: float | None = None, **extra) -> dict:
    """One row of ``exact.csv``: the run's errors at frame ``k`` (time ``t``, default the
    series'), NaN where the case has none, and the case's own figures in ``extra``."""
    t = float(series["time"][k]) if t is None else t
    smooth = series.get("rho_smooth_error")
    return {"case": case, "L": scene.side, "h": scene.h, "N": scene.n,
            "h_over_L": scene.h / scene.side, "frame": k, "t": t,
            "t_over_valid": t / scene.exact_valid_until, "rho_L1": float(series["rho_error"][k]),
            "rho_L2": float(series["rho_error_rms"][k]),
            "rho_Linf": float(series["rho_error_max"][k]), "u_L1": float(series["u_error"][k]),
            "rho_smooth_L1": math.nan if smooth is None else float(smooth[k]),
            "R_error": math.nan, "lj_residual": math.nan, **extra}


def _positions(run_dir: Path, dt: float):
    """(time, positions about the box centre, velocities) of every dumped frame, float64."""
    from .analysis import open_dump

    u = open_dump(run_dir / "trajectory.lammpstrj", dt=dt)
    out = []
    for ts in u.trajectory:
        half = np.asarray(ts.dimensions[:2], float) / 2.0
        out.append((float(ts.time), u.atoms.positions.astype(float)[:, :2] - half,
                    u.atoms.velocities.astype(float)[:, :2]))
    return out


def run_exact_study(out, quick: bool = False, progress=print, *, force: bool = False) -> dict:
    """Run the study into ``out`` (run directories in ``out/runs``); return its rows, orders and
    the collapse data. Refuses a directory that holds a study unless ``force``."""
    from .exact import ball_radius, slab_profile
    from .fields import particle_fields
    from .plots import save_figure
    from .runs import expand
    from .scenes import FreeExpansion

    t0 = time.perf_counter()
    out = Path(out)
    found = [f for f in OUTPUTS if (out / f).exists()]
    if found and not force:
        raise OutputExistsError(f"out: {str(out)!r} already holds a study ({', '.join(found)}); "
                                "use --force to overwrite it or choose another --out")
    out.mkdir(parents=True, exist_ok=True)
    rows, collapse = [], {}
    slab_sides = QUICK_SLAB_SIDES if quick else SLAB_SIDES
    ball_sides = QUICK_BALL_SIDES if quick else BALL_SIDES
    for side in slab_sides:
        scene = FreeExpansion(shape="slab", side=side, h=H, frames=FRAMES)
        progress(f"slab L = {side} (N = {scene.n}) ...")
        rep = expand(scene, out / "runs" / f"slab-L{side}", force=True)
        s = rep.series
        for k in TIMES:
            rows.append(_row("slab", scene, s, k))
        if side == slab_sides[-1]:  # the collapse onto one curve of xi
            frames = _positions(rep.run_dir, scene.dt)
            box = scene.box_extent
            for k in TIMES:
                t, x, v = frames[k]
                rho = particle_fields(x + box / 2.0, v, box, scene.kernel)["rho"]
                xi = (np.abs(x[:, 0]) - side / 2.0) / (scene.c0 * t)
                exact, _ = slab_profile(x[:, 0], t, side, 2.0)
                collapse[f"{t:g}"] = {"xi": xi.tolist(), "rho": rho.tolist(),
                                      "rho_exact": exact.tolist()}
    for side in ball_sides:
        scene = FreeExpansion(shape="ball", side=side, h=H, frames=FRAMES)
        progress(f"ball L = {side} (N = {scene.n}) ...")
        rep = expand(scene, out / "runs" / f"ball-L{side}", force=True)
        s = rep.series
        frames = _positions(rep.run_dir, scene.dt)
        _, x0, v0 = frames[0]
        i0, i1 = 0.5 * float(np.sum(x0 * x0)), float(np.sum(x0 * v0))
        energy = float(s["E_total"][0])
        for k in TIMES:
            t, x, _ = frames[k]
            r2 = float(np.mean(np.sum(x * x, axis=1)))
            big_r = math.sqrt(r2 * (2 * 2 + 2) / 2)
            inertia = 0.5 * float(np.sum(x * x))
            big_r_exact = float(ball_radius(t, scene.ball_r0, 2, scene.c0))
            rows.append(_row("ball", scene, s, k, t, R_error=big_r / big_r_exact - 1,
                             lj_residual=(inertia - i0 - i1 * t - energy * t * t) / inertia))
    for h in (QUICK_H_SWEEP if quick else H_SWEEP):  # the slab at fixed N, h changing
        scene = FreeExpansion(shape="slab", side=H_SWEEP_SIDE, h=h, width=H_SWEEP_WIDTH,
                              frames=FRAMES)
        progress(f"slab L = {H_SWEEP_SIDE}, h = {h:g} (N = {scene.n}) ...")
        s = expand(scene, out / "runs" / f"slab-h{h:g}", force=True).series
        k = TIMES[-1]
        rows.append(_row("slab-h", scene, s, k))
    orders = []
    for case in ("slab", "ball", "slab-h"):
        last = [r for r in rows if r["case"] == case and r["frame"] == TIMES[-1]]
        hl = [r["h_over_L"] for r in last]
        for key in ("rho_L1", "rho_L2", "rho_Linf", "u_L1", "rho_smooth_L1", "R_error",
                    "lj_residual"):
            errs = [abs(r[key]) for r in last]
            if all(math.isnan(e) for e in errs):
                continue
            orders.append({"case": case, "error": key, "order_in_h_over_L": _order(hl, errs),
                           "h_over_L_min": min(hl), "h_over_L_max": max(hl),
                           "error_at_finest": errs[-1]})
    with open(out / "exact.csv", "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=COLUMNS)
        w.writeheader()
        w.writerows(rows)
    with open(out / "exact_orders.csv", "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=list(orders[0]))
        w.writeheader()
        w.writerows(orders)
    wall = time.perf_counter() - t0
    (out / "exact.json").write_text(json.dumps({"quick": quick, "h": H, "rows": rows,
                                                "orders": orders, "wall_s": wall}, indent=1))

    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 3, figsize=(13, 4), dpi=80)
    ax = axes[0]
    xi_line = np.linspace(-1.5, 2.5, 400)
    ax.plot(xi_line, slab_profile(xi_line + slab_sides[-1] / 2.0, 1.0, slab_sides[-1], 2.0)[0],
            "k-", lw=1.2, label="Ritter (exact)")
    for t_key, d in collapse.items():
        ax.plot(d["xi"], d["rho"], ".", ms=1.5, label=f"particles, t = {float(t_key):.3g}")
    ax.set_xlim(-1.5, 2.5)
    ax.set_xlabel(r"$\xi = s / (c_0 t)$")
    ax.set_ylabel(r"$\rho / \rho_0$")
    ax.set_title(f"slab L = {slab_sides[-1]}, h = {H:g}: collapse", fontsize=9)
    ax.legend(fontsize=7, frameon=False, markerscale=5)
    for ax, case, keys in ((axes[1], "slab", ("rho_L1", "rho_L2", "rho_Linf", "u_L1",
                                              "rho_smooth_L1")),
                           (axes[2], "ball", ("rho_L1", "u_L1", "R_error", "lj_residual"))):
        last = [r for r in rows if r["case"] == case and r["frame"] == TIMES[-1]]
        for key in keys:
            ax.loglog([r["h_over_L"] for r in last], [abs(r[key]) for r in last], "o-",
                      ms=3, label=key)
        ax.set_xlabel("h / L")
        ax.set_ylabel("error at t_valid")
        ax.set_title(f"{case}: error against resolution (h = {H:g})", fontsize=9)
        ax.legend(fontsize=7, frameon=False)
    fig.tight_layout()
    save_figure(fig, out / "exact.png")
    return {"rows": rows, "orders": orders, "wall_s": wall, "out": out}


def format_orders(orders) -> str:
    lines = [f"{'case':<5} {'error':<12} {'order':>6} {'h/L range':>15} {'at finest':>10}"]
    for o in orders:
        lines.append(f"{o['case']:<5} {o['error']:<12} {o['order_in_h_over_L']:6.2f} "
                     f"{o['h_over_L_min']:7.4f}-{o['h_over_L_max']:<7.4f} "
                     f"{o['error_at_finest']:10.3g}")
    return "\n".join(lines)


def add_exact_parser(subparsers):
    """``pyspam bench exact``: add its parser to ``pyspam bench``'s subparsers."""
    p = subparsers.add_parser(
        "exact", help="SPAM against exact solutions (Ritter's slab, the expanding ball)",
        description="The slab and ball scenes at several resolutions against their exact "
        "solutions: L1/L2/Linf density errors, velocity, R(t), the Lagrange-Jacobi residual, "
        "fitted orders in h/L, the collapse of Ritter's profile; exact.csv, exact_orders.csv, "
        "exact.json, exact.png.")
    p.add_argument("--quick", action="store_true", help="two resolutions per case (seconds)")
    p.add_argument("--out", required=True, metavar="DIR", help="output directory")
    p.add_argument("--force", action="store_true", help="overwrite a previous study in DIR")
    p.add_argument("--quiet", action="store_true", help="no progress lines on stderr")
    return p
