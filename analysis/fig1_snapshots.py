"""Paper Fig. 1: snapshots of the N = 16384 free expansion at t/tau = 1/8, 1/4, 1/2, 1, 2.

Top row: the particle positions in the periodic 2L x 2L box. Middle row: the grid density rho_g;
bottom row: the grid kinetic-energy density relative to the mean flow,

    k_g = [(rho v.v)_g - |(rho v)_g|^2 / rho_g] / 2         (zero where rho_g = 0),

both from :func:`pyspam.analysis.grid_fields` (paper Sec. IV), drawn as in the paper: white where
the field is above its box average, black below. h = 6, dt = 0.05; the run is the one
``fig3_entropy.py`` makes for N = 16384 (81 frames every tau/40), reused with --reuse.

Outputs in --out: fig1_snapshots.png, fig1.json (per snapshot: t/tau, the largest density, the
area fractions above average, the comoving share of the kinetic energy).

    python analysis/fig1_snapshots.py [--reuse]     # N = 16384, about 2.5 min (MD) if not reused
    python analysis/fig1_snapshots.py --quick        # N = 1024, seconds
"""

from __future__ import annotations

import sys
import time

import numpy as np

import common

TIMES = (0.125, 0.25, 0.5, 1.0, 2.0)


def scene_for(side: int, frames: int):
    from pyspam.scenes import FreeExpansion

    return FreeExpansion(side=side, h=6.0, dt=0.05, t_end=2.0, frames=frames, seed=1, grid=1.0)


def snapshot(u, k: int, kernel, spacing: float, L: float) -> dict:
    """Positions (shifted to [-L, L)), grid density and comoving kinetic-energy density of frame k."""
    from pyspam.analysis import grid_fields, wrap

    ts = u.trajectory[k]
    box = np.asarray(ts.dimensions[:2], dtype=np.float64)
    x = wrap(u.atoms.positions[:, :2], box)
    v = np.asarray(u.atoms.velocities[:, :2], dtype=np.float64)
    g = grid_fields(x, v, box, kernel, spacing)
    rho = g["rho"]
    with np.errstate(invalid="ignore", divide="ignore"):
        flow2 = np.where(rho > 0, np.einsum("ijk,ijk->ij", g["rho_v"], g["rho_v"]) / rho, 0.0)
    kg = 0.5 * np.maximum(g["rho_v2"] - flow2, 0.0)
    k_lab = 0.5 * float(np.sum(v * v))
    return {"x": x - L, "rho": rho, "k": kg, "dA": g["dA"], "shape": g["shape"], "box": box,
            "step": int(ts.data.get("step", k)), "k_lab": k_lab,
            "k_comoving_grid": float(np.sum(kg) * g["dA"])}


def plot(snaps, times, L, n, path):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    ncol = len(snaps)
    fig, axes = plt.subplots(3, ncol, figsize=(2.35 * ncol, 7.3), dpi=90)
    ms = min(1.0, max(0.3, 2.0e3 / n))  # marker area in points^2: readable particles at any N
    for c, (s, t) in enumerate(zip(snaps, times)):
        ax = axes[0, c]
        ax.scatter(s["x"][:, 0], s["x"][:, 1], s=ms, c="k", marker=".", lw=0,
                   rasterized=True)
        ax.set_title(rf"$t/\tau$ = {t:g}", fontsize=10)
        nx, ny = s["shape"]
        gx = (np.arange(nx) + 0.5) * s["box"][0] / nx - L
        gy = (np.arange(ny) + 0.5) * s["box"][1] / ny - L
        for r, key in ((1, "rho"), (2, "k")):
            f = s[key]
            mean = float(np.mean(f))
            ax = axes[r, c]
            ax.set_facecolor("black")
            ax.contourf(gx, gy, f.T, levels=[f.min() - 1.0, mean, f.max() + 1.0],
                        colors=["black", "white"])
        for r in range(3):
            ax = axes[r, c]
            ax.set_xlim(-L, L)
            ax.set_ylim(-L, L)
            ax.set_aspect("equal")
            ax.set_xticks([])
            ax.set_yticks([])
    axes[0, 0].set_ylabel("particles", fontsize=9)
    axes[1, 0].set_ylabel(r"density $\rho_g$", fontsize=9)
    axes[2, 0].set_ylabel("comoving kinetic\nenergy $k_g$", fontsize=9)
    fig.suptitle(f"Free expansion, N = {n}, Lucy h = 6: white above the box average, black below",
                 fontsize=10)
    fig.tight_layout(rect=(0, 0, 1, 0.97))
    return common.save_figure(fig, path)


def main(argv=None):
    p = common.parser(__doc__.split("\n\n")[0])
    args = common.parse_args(p, argv)
    from pyspam.analysis import open_dump

    t0 = time.perf_counter()
    side, frames, spacing = (32, 17, 1.0) if args.quick else (128, 81, 2.0)
    scene = scene_for(side, frames)
    print(f"fig1_snapshots: N = {scene.n}")
    run = common.get_run(scene, args.runs, args.reuse, args.verbose)
    u = open_dump(run.dump, dt=scene.dt)
    t_frames = run.series["t_over_tau"]
    snaps, info = [], []
    L = float(scene.side)
    for t in TIMES:
        k = int(np.argmin(np.abs(t_frames - t)))
        s = snapshot(u, k, scene.kernel, spacing, L)
        snaps.append(s)
        info.append({
            "t_over_tau": float(t_frames[k]), "frame": k,
            "rho_max": float(s["rho"].max()), "rho_mean": float(s["rho"].mean()),
            "area_above_mean_rho": float(np.mean(s["rho"] > s["rho"].mean())),
            "area_above_mean_k": float(np.mean(s["k"] > s["k"].mean())),
            "comoving_share_of_K": s["k_comoving_grid"] / s["k_lab"] if s["k_lab"] else float("nan"),
            "empty_fraction": float(np.mean(s["rho"] < 1e-3 * s["rho"].mean())),
        })
    png = plot(snaps, [i["t_over_tau"] for i in info], L, scene.n, args.out / "fig1_snapshots.png")
    common.write_json(args.out / "fig1.json", {
        "script": "fig1_snapshots.py", "quick": args.quick, "command": common.command_line(),
        "N": scene.n, "grid_spacing": spacing, "snapshots": info, "run_dir": common.rel(run.run_dir),
        "reused": run.reused, "wall_run_s": float(run.attrs["wall_total"]),
        "wall_script_s": time.perf_counter() - t0})
    print(f"{'t/tau':>6} {'rho_max':>8} {'area rho>mean':>14} {'area k>mean':>12} "
          f"{'comoving K/K':>13} {'empty':>6}")
    for i in info:
        print(f"{i['t_over_tau']:6.3f} {i['rho_max']:8.3f} {i['area_above_mean_rho']:14.3f} "
              f"{i['area_above_mean_k']:12.3f} {i['comoving_share_of_K']:13.3f} "
              f"{i['empty_fraction']:6.3f}")
    print(f"wrote {png} ({png.stat().st_size / 1024:.0f} KB, {time.perf_counter() - t0:.0f} s)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
