"""Study layer: SPAM against exact continuum solutions, and the error against resolution
(``pyspam bench exact [--quick] --out DIR``, issue 15).

Five exact cases (:mod:`pyspam.exact`), each run at several resolutions L at a fixed h (h/L falls):

* ``slab`` (the paper's gas, gamma = 2, h = 6): Ritter's rarefaction into vacuum. At t = t_valid/3,
  2 t_valid/3 and t_valid the particles' SPAM densities against the exact profile, as L1 (mean),
  L2 (rms) and Linf (largest) of |rho_i - rho_exact(x_i)| / rho0 and the L1 of the velocity; and
  the collapse: the particle densities of the largest L at the three times against
  xi = s / (c0 t) fall on the one exact curve.
* ``double`` (gamma = 2, h = 6): the slab's halves moving apart at -+u0 = c0/2, the double
  rarefaction from its middle (middle state c* = 3 c0/4, rho* = 9 rho0/16) besides the two fans
  into vacuum; its own errors over the particles of its region, |x| < L/4 + u0 t
  (``rho_centre_L1``, ``rho_centre_Linf``, ``u_centre_L1``), away from the vacuum fronts, and
  its middle state: the mean particle density inside |x| < c* t / 2 over rho*, minus 1
  (``rho_middle_error``).
* ``slab-1d`` (the numpy engine, d = 1: the 1D ideal gas, gamma = 3, h = 6): the true 1D slab.
* ``ball`` (the 2D ideal gas, gamma = 2, h = 6) and ``ball-3d`` (P ~ rho^(5/3), LAMMPS EAM,
  h = 4: at h = 6 a 3D ball's window opens only from L = 25 on, t_valid = 1.6 there and 2.2 at
  L = 26, N = 9328, since the ball's edge R0 = 0.75 L leaves 0.25 L - h to the box's, while
  each step costs N times the (4/3) pi h^3 neighbours; at h = 3 the lattice sums are too coarse
  to converge, docs/exact.md): the density error, the radius R(t) measured from the positions alone,
  R = sqrt(<r^2> (2d + 2)/d), against sqrt(R0^2 + d c0^2 t^2), and the Lagrange-Jacobi residual
  (I(t) - I(0) - I'(0) t - E t^2) / I with I = sum m r^2 / 2 and E the run's total SPAM energy
  (an identity of the continuum for gamma = 1 + 2/d in free space).

A sixth, ``slab-h``, holds N fixed (L = 128, width 17) and changes h: the order in h at
fixed N. The slabs' densities are also compared with the exact profile smoothed by the kernel
(``rho_smooth_L1``: what a perfect particle representation of the exact flow would have).
Orders are least-squares slopes of log(error) against log(h/L) at t_valid. Writes ``exact.csv``
(one row per run and time), ``exact_orders.csv``, ``exact.json`` and ``exact.png``.
"""

from __future__ import annotations

import csv
import json
import math
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .errors import OutputExistsError

H = 6.0
U0 = 0.5  # the double rarefaction's half speed, in c0: c* = 3/4 c0, no vacuum


@dataclass(frozen=True)
class Case:
    """One exact case of the study: the scene's arguments beside ``side``, its resolutions (the
    full study's and ``--quick``'s) and the engine that runs it."""

    name: str
    scene: dict
    sides: tuple
    quick_sides: tuple
    engine: str = "lammps"

    @property
    def ball(self) -> bool:
        return self.scene["shape"] == "ball"


CASES = (
    Case("slab", {"shape": "slab", "h": H}, (32, 64, 128, 256), (32, 64)),
    Case("double", {"shape": "slab", "h": H, "u0": U0}, (32, 64, 128, 256), (32, 64)),
    Case("slab-1d", {"shape": "slab", "h": H, "dim": 1}, (64, 128, 256, 512), (64, 128), "numpy"),
    Case("ball", {"shape": "ball", "h": H}, (24, 48, 96), (24, 48)),
    Case("ball-3d", {"shape": "ball", "h": 4.0, "dim": 3}, (20, 24, 32, 40), (20, 24)),
)
FRAMES = 31  # frames 10, 20, 30 are t_valid/3, 2 t_valid/3, t_valid
TIMES = (10, 20, 30)
OUTPUTS = ("exact.csv", "exact_orders.csv", "exact.json", "exact.png")
COLUMNS = ("case", "dim", "engine", "L", "h", "N", "u0", "h_over_L", "frame", "t",
           "t_over_valid", "rho_L1", "rho_L2", "rho_Linf", "u_L1", "rho_smooth_L1",
           "rho_centre_L1", "rho_centre_Linf", "u_centre_L1", "rho_middle_error", "R_error",
           "lj_residual")
ERRORS = COLUMNS[COLUMNS.index("rho_L1"):]
#: the kernel ranges of the slab at fixed N (L = 128, width 17 > 2 h for all of them)
H_SWEEP, QUICK_H_SWEEP, H_SWEEP_SIDE, H_SWEEP_WIDTH = (3.0, 4.0, 6.0, 8.0), (4.0, 6.0), 128, 17


def _order(x, y) -> float:
    x, y = np.asarray(x, float), np.asarray(y, float)
    ok = (x > 0) & (y > 0) & np.isfinite(y)
    if np.count_nonzero(ok) < 2:
        return math.nan
    return float(np.polyfit(np.log(x[ok]), np.log(y[ok]), 1)[0])


def _row(case: str, scene, series, k: int, engine: str = "lammps", t: float | None = None,
         **extra) -> dict:
    """One row of ``exact.csv``: the run's errors at frame ``k`` (time ``t``, default the
    series'), NaN where the case has none, and the case's own figures in ``extra``."""
    t = float(series["time"][k]) if t is None else t

    def at(key):
        return float(series[key][k]) if key in series else math.nan

    return {"case": case, "dim": scene.dim, "engine": engine, "L": scene.side, "h": scene.h,
            "N": scene.n, "u0": scene.u0 if scene.shape == "slab" else math.nan,
            "h_over_L": scene.h / scene.side, "frame": k, "t": t,
            "t_over_valid": t / scene.exact_valid_until, "rho_L1": at("rho_error"),
            "rho_L2": at("rho_error_rms"), "rho_Linf": at("rho_error_max"),
            "u_L1": at("u_error"), "rho_smooth_L1": at("rho_smooth_error"),
            "rho_centre_L1": at("rho_centre_error"),
            "rho_centre_Linf": at("rho_centre_error_max"), "u_centre_L1": at("u_centre_error"),
            "rho_middle_error": math.nan, "R_error": math.nan, "lj_residual": math.nan, **extra}


def _positions(run_dir: Path, dt: float, dim: int):
    """(time, positions about the box centre, velocities) of every dumped frame, float64."""
    from .analysis import open_dump

    u = open_dump(run_dir / "trajectory.lammpstrj", dt=dt)
    out = []
    for ts in u.trajectory:
        half = np.asarray(ts.dimensions[:dim], float) / 2.0
        out.append((float(ts.time), u.atoms.positions.astype(float)[:, :dim] - half,
                    u.atoms.velocities.astype(float)[:, :dim]))
    return out


def _ball_rows(case: Case, scene, rep) -> list:
    """The ball's rows: besides the density and velocity errors, R(t) from <r^2> alone and the
    Lagrange-Jacobi residual, from the dumped positions (any d)."""
    from .exact import ball_radius

    d = scene.dim
    s = rep.series
    frames = _positions(rep.run_dir, scene.dt, d)
    _, x0, v0 = frames[0]
    i0, i1 = 0.5 * float(np.sum(x0 * x0)), float(np.sum(x0 * v0))
    energy = float(s["E_total"][0])
    rows = []
    for k in TIMES:
        t, x, _ = frames[k]
        r2 = float(np.mean(np.sum(x * x, axis=1)))
        big_r = math.sqrt(r2 * (2 * d + 2) / d)
        inertia = 0.5 * float(np.sum(x * x))
        big_r_exact = float(ball_radius(t, scene.ball_r0, d, scene.c0))
        rows.append(_row(case.name, scene, s, k, case.engine, t, R_error=big_r / big_r_exact - 1,
                         lj_residual=(inertia - i0 - i1 * t - energy * t * t) / inertia))
    return rows


def _double_rows(case: Case, scene, rep) -> list:
    """The double rarefaction's rows: besides the errors per particle, its middle state measured,
    the mean SPAM density of the particles inside |x| < c* t / 2 over rho* (minus 1)."""
    from .exact import middle_state
    from .fields import particle_fields

    rho_star, c_star = middle_state(scene.u0, float(scene.eos.gamma), scene.c0, scene.rho0)
    frames = _positions(rep.run_dir, scene.dt, scene.dim)
    box = scene.box_extent
    rows = []
    for k in TIMES:
        t, x, v = frames[k]
        middle = np.abs(x[:, 0]) < 0.5 * c_star * t
        rho = particle_fields(x + box / 2.0, v, box, scene.kernel)["rho"]
        measured = float(np.mean(rho[middle])) / rho_star - 1.0 if middle.any() else math.nan
        rows.append(_row(case.name, scene, rep.series, k, case.engine, t,
                         rho_middle_error=measured))  # NaN: no particle there yet
    return rows


def _profile(scene, rep, times=TIMES) -> dict:
    """The particles' SPAM densities and x velocities at ``times`` (frame numbers) beside the
    exact slab profile there: the collapse onto one curve of xi and the double's profile."""
    from .exact import slab_profile
    from .fields import particle_fields

    frames = _positions(rep.run_dir, scene.dt, scene.dim)
    box = scene.box_extent
    out = {}
    for k in times:
        t, x, v = frames[k]
        rho = particle_fields(x + box / 2.0, v, box, scene.kernel)["rho"]
        exact, u_exact = slab_profile(x[:, 0], t, scene.side, float(scene.eos.gamma), scene.c0,
                                      scene.rho0, scene.u0)
        out[f"{t:g}"] = {"x": x[:, 0].tolist(), "rho": rho.tolist(), "u": v[:, 0].tolist(),
                         "rho_exact": exact.tolist(), "u_exact": u_exact.tolist()}
    return out


def run_exact_study(out, quick: bool = False, progress=print, *, force: bool = False) -> dict:
    """Run the study into ``out`` (run directories in ``out/runs``); return its rows, orders and
    the collapse data. Refuses a directory that holds a study unless ``force``."""
    from .runs import expand
    from .scenes import FreeExpansion

    t0 = time.perf_counter()
    out = Path(out)
    found = [f for f in OUTPUTS if (out / f).exists()]
    if found and not force:
        raise OutputExistsError(f"out: {str(out)!r} already holds a study ({', '.join(found)}); "
                                "use --force to overwrite it or choose another --out")
    out.mkdir(parents=True, exist_ok=True)
    rows, profiles, walls = [], {}, {}
    for case in CASES:
        sides = case.quick_sides if quick else case.sides
        tic = time.perf_counter()
        for side in sides:
            scene = FreeExpansion(side=side, frames=FRAMES, **case.scene)
            progress(f"{case.name} L = {side} (N = {scene.n}) ...")
            rep = expand(scene, out / "runs" / f"{case.name}-L{side}", engine=case.engine,
                         force=True)
            if case.ball:
                rows += _ball_rows(case, scene, rep)
            elif scene.u0 > 0.0:
                rows += _double_rows(case, scene, rep)
            else:
                rows += [_row(case.name, scene, rep.series, k, case.engine) for k in TIMES]
            if case.name in ("slab", "double") and side == sides[-1]:
                profiles[case.name] = {"L": side, "frames": _profile(scene, rep)}
        walls[case.name] = time.perf_counter() - tic
    tic = time.perf_counter()
    for h in (QUICK_H_SWEEP if quick else H_SWEEP):  # the slab at fixed N, h changing
        scene = FreeExpansion(shape="slab", side=H_SWEEP_SIDE, h=h, width=H_SWEEP_WIDTH,
                              frames=FRAMES)
        progress(f"slab L = {H_SWEEP_SIDE}, h = {h:g} (N = {scene.n}) ...")
        s = expand(scene, out / "runs" / f"slab-h{h:g}", force=True).series
        rows.append(_row("slab-h", scene, s, TIMES[-1]))
    walls["slab-h"] = time.perf_counter() - tic
    orders = []
    for case in [c.name for c in CASES] + ["slab-h"]:
        last = [r for r in rows if r["case"] == case and r["frame"] == TIMES[-1]]
        hl = [r["h_over_L"] for r in last]
        for key in ERRORS:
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
    (out / "exact.json").write_text(json.dumps({"quick": quick, "h": H, "u0": U0, "rows": rows,
                                                "orders": orders, "wall_s": wall,
                                                "wall_s_by_case": walls}, indent=1))
    _figure(out / "exact.png", rows, profiles)
    return {"rows": rows, "orders": orders, "wall_s": wall, "out": out, "profiles": profiles}


def _figure(path: Path, rows, profiles) -> None:
    import matplotlib.pyplot as plt

    from .exact import slab_profile
    from .plots import save_figure

    fig, axes = plt.subplots(2, 3, figsize=(13, 8), dpi=80)
    ax = axes[0, 0]
    side = profiles["slab"]["L"]
    xi_line = np.linspace(-1.5, 2.5, 400)
    ax.plot(xi_line, slab_profile(xi_line + side / 2.0, 1.0, side, 2.0)[0], "k-", lw=1.2,
            label="Ritter (exact)")
    for t_key, d in profiles["slab"]["frames"].items():
        xi = (np.abs(np.asarray(d["x"])) - side / 2.0) / float(t_key)
        ax.plot(xi, d["rho"], ".", ms=1.5, label=f"particles, t = {float(t_key):.3g}")
    ax.set_xlim(-1.5, 2.5)
    ax.set_xlabel(r"$\xi = s / (c_0 t)$")
    ax.set_ylabel(r"$\rho / \rho_0$")
    ax.set_title(f"slab L = {side}, h = {H:g}: collapse", fontsize=9)
    ax.legend(fontsize=7, frameon=False, markerscale=5)
    ax = axes[1, 0]
    side = profiles["double"]["L"]
    t_key, d = list(profiles["double"]["frames"].items())[-1]
    t = float(t_key)
    o = np.argsort(d["x"])
    x = np.asarray(d["x"])[o]
    ax.plot(x / t, np.asarray(d["rho"])[o], ".", ms=1.5, color="C0", label="particles rho")
    ax.plot(x / t, np.asarray(d["u"])[o], ".", ms=1.5, color="C1", label="particles u")
    ax.plot(x / t, np.asarray(d["rho_exact"])[o], "k-", lw=1.0, label="exact")
    ax.plot(x / t, np.asarray(d["u_exact"])[o], "k-", lw=1.0)
    ax.set_xlabel("x / t")
    ax.set_ylabel(r"$\rho / \rho_0$, $u / c_0$")
    ax.set_title(f"double rarefaction, u0 = {U0:g} c0: slab L = {side}, t = {t:.3g}",
                 fontsize=9)
    ax.legend(fontsize=7, frameon=False, markerscale=5)
    panels = ((axes[0, 1], ("slab",), ("rho_L1", "rho_L2", "rho_Linf", "u_L1", "rho_smooth_L1")),
              (axes[0, 2], ("ball", "ball-3d"), ("rho_L1", "u_L1", "R_error", "lj_residual")),
              (axes[1, 1], ("double",), ("rho_centre_L1", "rho_centre_Linf", "u_centre_L1",
                                         "rho_L1")),
              (axes[1, 2], ("slab-1d",), ("rho_L1", "rho_L2", "rho_Linf", "u_L1")))
    for ax, cases, keys in panels:
        for j, case in enumerate(cases):
            last = [r for r in rows if r["case"] == case and r["frame"] == TIMES[-1]]
            for n, key in enumerate(keys):
                ax.loglog([r["h_over_L"] for r in last], [abs(r[key]) for r in last],
                          "o-" if j == 0 else "s--", ms=3, color=f"C{n}",
                          label=f"{case} {key}")
        ax.set_xlabel("h / L")
        ax.set_ylabel("error at t_valid")
        ax.set_title(f"{', '.join(cases)}: error against resolution", fontsize=9)
        ax.legend(fontsize=6, frameon=False)
    fig.tight_layout()
    save_figure(fig, path)


def format_orders(orders) -> str:
    lines = [f"{'case':<7} {'error':<15} {'order':>6} {'h/L range':>15} {'at finest':>10}"]
    for o in orders:
        lines.append(f"{o['case']:<7} {o['error']:<15} {o['order_in_h_over_L']:6.2f} "
                     f"{o['h_over_L_min']:7.4f}-{o['h_over_L_max']:<7.4f} "
                     f"{o['error_at_finest']:10.3g}")
    return "\n".join(lines)


def add_exact_parser(subparsers):
    """``pyspam bench exact``: add its parser to ``pyspam bench``'s subparsers."""
    p = subparsers.add_parser(
        "exact", help="SPAM against exact solutions (Ritter's slab, the double rarefaction, the "
        "1D slab, the expanding ball in 2D and 3D)",
        description="The slab (2D and 1D), double rarefaction and ball (2D and 3D) scenes at "
        "several resolutions against their exact solutions: L1/L2/Linf density errors, "
        "velocity, R(t), the Lagrange-Jacobi residual, fitted orders in h/L, the collapse of "
        "Ritter's profile; exact.csv, exact_orders.csv, exact.json, exact.png.")
    p.add_argument("--quick", action="store_true", help="two resolutions per case (seconds)")
    p.add_argument("--out", required=True, metavar="DIR", help="output directory")
    p.add_argument("--force", action="store_true", help="overwrite a previous study in DIR")
    p.add_argument("--quiet", action="store_true", help="no progress lines on stderr")
    return p
