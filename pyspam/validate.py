"""Cross-validation of the two engines: LAMMPS (pair potential phi = m D^2 w) against the numpy
engine (the SPAM form with P = (D^2/2m) rho^2), paper Sec. II.

Their agreement is a numerical proof of the isomorphism: the numpy engine never evaluates the pair
potential, it sums densities and applies m dv_i/dt = -m^2 sum_j [(P/rho^2)_i + (P/rho^2)_j] grad_i w_ij.
:func:`validate` runs one initial state through both and returns a table of checks, each with its
measured figure, the bound it must meet and why.

For any other equation of state, or in 3D (``pyspam validate --eos ... --dim 3``), LAMMPS runs the
embedded-atom form (:class:`pyspam.pair_spec.EamSpec`) and :func:`validate` checks it against the
numpy SPAM sums the same way: forces (to the EAM table's measured error), trajectories, a whole
expansion, time reversal; the convergence orders (a 2D cluster) belong to the 2D paper's gas.
"""

from __future__ import annotations

import csv
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from . import numpy_engine as ne
from .eos import IsomorphicIdealGas
from .lammps_engine import lammps_forces, sample_trajectory
from .analysis import entropies_defined
from .run_options import pair_spec
from .runs import expand, new_run_dir
from .scenes import FreeExpansion
from .pair_spec import LeptonSpec, TableSpec
from .space import Box

#: relative force agreement numpy vs exact Lepton that counts as round-off: ~100 pair terms of
#: size F_max summed in a different order give ~1e-14; Lepton's (dE/dr)/r form loses a little more
ROUND_OFF_FORCE = 1e-11
#: bound on Verlet time reversal over 100 steps (round-off amplified by chaos: ~1e-14 measured)
ROUND_OFF_REVERSAL = 1e-10


@dataclass
class Check:
    """One row of the validation table; ``passed`` is None for rows that only inform."""

    name: str
    figure: float
    bound: float | None
    passed: bool | None
    note: str = ""

    @property
    def status(self) -> str:
        return {True: "PASS", False: "FAIL", None: "info"}[self.passed]


def _min_image(dx, box):
    return Box(box).minimum_image(dx)


def _numpy_forces(x, lo, box, kernel, m=1.0, D=1.0, eos=None):
    eos = IsomorphicIdealGas(D=D, m=m) if eos is None else eos
    a, _ = ne.spam_accelerations(np.asarray(x) - lo, box, kernel, eos, m)
    return m * a


def _max_neighbours(x, box, h) -> int:
    i, j = ne.neighbour_pairs(np.mod(x, box), box, h)
    return int(np.max(np.bincount(np.concatenate([i, j]), minlength=len(x))))


def force_checks(workdir: Path, label: str, x, lo, hi, kernel) -> list[Check]:
    """numpy SPAM forces against LAMMPS's table (within the table's measured error times the
    largest neighbour count) and against LAMMPS's exact Lepton formula (round-off)."""
    box = np.asarray(hi) - np.asarray(lo)
    f_np = _numpy_forces(x, lo, box, kernel)
    table, lepton = TableSpec(kernel), LeptonSpec(kernel)
    f_tab, _, _ = lammps_forces(workdir / f"forces-{label}-table", x, lo, hi, table)
    f_lep, _, _ = lammps_forces(workdir / f"forces-{label}-lepton", x, lo, hi, lepton)
    eps = table.measured_error(workdir / f"forces-{label}-table")["table_force_error"]
    nmax = _max_neighbours(np.asarray(x) - lo, box, kernel.h)
    d_tab = float(np.max(np.abs(f_np - f_tab)) / table.force_max)
    d_lep = float(np.max(np.abs(f_np - f_lep)) / np.max(np.abs(f_lep)))
    return [
        Check(f"forces, {label}: numpy vs LAMMPS table", d_tab, nmax * eps, d_tab <= nmax * eps,
              f"max|dF|/F_max; bound = {nmax} neighbours x table error {eps:.1e}"),
        Check(f"forces, {label}: numpy vs LAMMPS lepton", d_lep, ROUND_OFF_FORCE,
              d_lep <= ROUND_OFF_FORCE, "max|dF|/max|F|; round-off"),
    ]


def eam_force_checks(workdir: Path, label: str, x, lo, hi, scene: FreeExpansion,
                     eps: float) -> list[Check]:
    """numpy SPAM forces against LAMMPS's EAM table, within 10 times ``eps``, the table's error
    measured on random gases (:meth:`EamSpec.check <pyspam.pair_spec.EamSpec.check>`)."""
    box = np.asarray(hi) - np.asarray(lo)
    f_np = _numpy_forces(x, lo, box, scene.kernel, eos=scene.eos)
    spec = pair_spec(scene, "eam")
    f_eam, _, _ = lammps_forces(workdir / f"forces-{label}-eam", x, lo, hi, spec)
    d = float(np.max(np.abs(f_np - f_eam)) / np.max(np.abs(f_np)))
    return [Check(f"forces, {label}: numpy vs LAMMPS eam", d, 10 * eps, d <= 10 * eps,
                  f"max|dF|/max|F|; bound = 10 x the EAM table's measured error {eps:.1e}")]


def lyapunov_fit(t, sep, lo=1e-13, hi=1e-4):
    """Exponential rate of ``sep(t)`` fitted where ``lo < sep < hi``; ``(rate, r, n_points)``."""
    t, sep = np.asarray(t), np.asarray(sep)
    use = (sep > lo) & (sep < hi)
    if np.count_nonzero(use) < 4:
        return math.nan, math.nan, int(np.count_nonzero(use))
    rate, _ = np.polyfit(t[use], np.log(sep[use]), 1)
    r = float(np.corrcoef(t[use], np.log(sep[use]))[0, 1])
    return float(rate), r, int(np.count_nonzero(use))


def _exact_pair(scene: FreeExpansion):
    """LAMMPS's most exact form of the scene's forces: Lepton for the paper's gas, else EAM."""
    return LeptonSpec(scene.kernel) if scene.pair_potential else pair_spec(scene, "eam")


def trajectory_check(workdir: Path, scene: FreeExpansion, st, t_total=80.0, every=10):
    """Both engines by velocity Verlet (LAMMPS with the exact Lepton form, or EAM) from one state.
    With EAM the first separation is the table's (bound 1e-6), not round-off."""
    samples = int(round(t_total / (every * scene.dt))) + 1
    pair = _exact_pair(scene)
    X_l, _ = sample_trajectory(workdir / "trajectory-lammps", st.x, st.v, st.box_lo, st.box_hi,
                               pair, dt=scene.dt, every=every, samples=samples)
    X_n, _ = ne.sample_trajectory(st.x - st.box_lo, st.v, st.box, scene.kernel, scene.eos,
                                  dt=scene.dt, every=every, samples=samples)
    d = _min_image((X_l - st.box_lo) - X_n, st.box)
    sep = np.max(np.sqrt(np.sum(d * d, axis=-1)), axis=1)
    t = np.arange(samples) * every * scene.dt
    exact = scene.pair_potential
    rate, r, npts = lyapunov_fit(t, sep, *((1e-13, 1e-4) if exact else (1e-6, 1e-2)))
    first = float(sep[1])
    bound = 1e-12 if exact else 1e-6
    checks = [
        Check("trajectories: separation after the first sample", first, bound, first < bound,
              f"max_i |x_lammps - x_numpy| at t = {t[1]:g}; "
              + ("round-off" if exact else "the EAM table's error")),
        Check("trajectories: exponential growth (chaos) fit, r", r, 0.95 if exact else None,
              bool(npts >= 4 and r > 0.95 and rate > 0) if exact else None,
              f"log separation linear in t over {npts} samples in "
              + ("(1e-13, 1e-4)" if exact else "(1e-6, 1e-2); only informs with EAM: the table "
                 "error keeps seeding the separation, which grows in steps early on")),
        Check("largest Lyapunov exponent estimate", rate, None, None,
              "fitted rate of the separation, per unit time m/(D rho0)"),
    ]
    return checks, t, sep


def expansion_check(workdir: Path, scene: FreeExpansion):
    """Energy and entropy series of a full expansion, LAMMPS (table) against numpy (Verlet).

    Tolerance for the entropies: once the trajectories have separated by chaos the two runs are
    different microstates of the same flow, so their N-averaged entropies differ by fluctuations;
    the bound is 4x the standard deviation of S_lag about its mean in the LAMMPS run after one
    sound-traversal time (at least 1e-3), a scale measured from the run itself.
    """
    a = expand(scene, workdir / "expansion-lammps", engine="lammps", force=True)
    b = expand(scene, workdir / "expansion-numpy", engine="numpy", force=True)
    sa, sb = a.series, b.series
    late = sa["t_over_tau"] >= 1.0
    if not entropies_defined(scene.eos, scene.dim):  # no entropies: the energies per particle
        checks = []
        de = float(np.max(np.abs(sa["E_total_md"] - sb["E_total_md"]) / abs(sa["E_total_md"][0])))
        checks.append(Check("expansion: total energy, LAMMPS vs numpy", de, 2e-5, de < 2e-5,
                            "max relative difference"))
        for key in ("E_internal", "K_comoving"):
            tol = max(4.0 * float(np.std(sa[key][late])), 1e-3 * abs(sa[key][0])) / scene.n
            d = float(np.max(np.abs(sa[key] - sb[key]))) / scene.n
            checks.append(Check(f"expansion: {key}/N, LAMMPS vs numpy", d, tol, d <= tol,
                                "max over frames; bound from its fluctuations after tau"))
        return checks, a, b
    tol = max(4.0 * float(np.std(sa["S_lag"][late])), 1e-3)
    checks = []
    de = float(np.max(np.abs(sa["E_total_md"] - sb["E_total_md"]) / sa["E_total_md"][0]))
    checks.append(Check("expansion: total energy, LAMMPS vs numpy", de, 2e-5, de < 2e-5,
                        "max relative difference; each conserves to 1e-5 and the table's energy "
                        "error adds ~1e-6"))
    for key in ("S_lab", "S_lag", "S_grid", "S_gibbs"):
        if np.all(np.isnan(sa[key])):  # S_grid in 3D: not computed
            continue
        d = float(np.max(np.abs(sa[key] - sb[key])))
        checks.append(Check(f"expansion: {key}, LAMMPS vs numpy", d, tol, d <= tol,
                            "max over frames; bound from S_lag fluctuations after tau"))
    return checks, a, b


def _order(dts, errs):
    return float(np.polyfit(np.log(dts), np.log(errs), 1)[0])


def convergence_checks(scene: FreeExpansion, st, workdir: Path) -> list[Check]:
    """Convergence orders from dt sweeps at a short fixed time.

    RK4 reaches order 4 only where the force is smooth along the path: Lucy's F(r) is C^1 at r = h
    (its second derivative jumps), so pairs crossing the cutoff cost RK4 an order. The order test
    therefore uses a compact cluster whose pairs all stay inside h; the expansion's RK4 order is
    reported beside it.
    """
    kernel = scene.kernel
    rng = np.random.default_rng(11)
    phi = rng.uniform(0, 2 * np.pi, 40)
    rad = 2.4 * np.sqrt(rng.uniform(0, 1, 40))
    xc = 8.0 + np.column_stack([rad * np.cos(phi), rad * np.sin(phi)])
    vc = rng.normal(0, 0.05, xc.shape)
    box = np.array([16.0, 16.0])
    dts = np.array([0.1, 0.05, 0.025, 0.0125])
    T = 1.0

    def final_numpy(x, v, b, integ, dt):
        n = int(round(T / dt))
        X, _ = ne.sample_trajectory(x, v, b, kernel, dt=dt, every=n, samples=2, integrator=integ)
        return X[-1]

    checks = []
    ref = final_numpy(xc, vc, box, "rk4", dts[-1] / 16)
    for integ, band in (("rk4", (3.5, 4.5)), ("verlet", (1.8, 2.2))):
        errs = [np.max(np.abs(final_numpy(xc, vc, box, integ, dt) - ref)) for dt in dts]
        p = _order(dts, errs)
        checks.append(Check(f"convergence order, numpy {integ} (cluster, pairs inside h)", p,
                            band[0], band[0] <= p <= band[1], f"expected in {band}"))
    x0 = st.x - st.box_lo
    ref = final_numpy(x0, st.v, st.box, "rk4", dts[-1] / 16)
    errs = [np.max(np.abs(final_numpy(x0, st.v, st.box, "rk4", dt) - ref)) for dt in dts]
    checks.append(Check("convergence order, numpy rk4 (free expansion)", _order(dts, errs), None,
                        None, "below 4: pairs cross r = h, where Lucy's force is only C^1"))
    errs = []
    for dt in dts:
        n = int(round(T / dt))
        X, _ = sample_trajectory(workdir / f"order-lammps-{dt:g}", st.x, st.v, st.box_lo, st.box_hi,
                                 LeptonSpec(kernel), dt=float(dt), every=n, samples=2)
        errs.append(np.max(np.abs(_min_image(X[-1] - st.box_lo - ref, st.box))))
    p = _order(dts, errs)
    checks.append(Check("convergence order, LAMMPS verlet (lepton, free expansion)", p, 1.8,
                        1.8 <= p <= 2.2, "expected in (1.8, 2.2)"))
    return checks


def reversal_checks(workdir: Path, scene: FreeExpansion, st, k=100) -> list[Check]:
    """Verlet: k steps, reverse velocities, k steps, back to the start within round-off."""
    X, _ = sample_trajectory(workdir / "reversal-lammps", st.x, st.v, st.box_lo, st.box_hi,
                             _exact_pair(scene), dt=scene.dt,
                             every=k, samples=3, reverse_at=1)
    d_l = float(np.max(np.abs(_min_image(X[2] - st.x, st.box))))
    X, _ = ne.sample_trajectory(st.x - st.box_lo, st.v, st.box, scene.kernel, scene.eos,
                                dt=scene.dt, every=k, samples=3, reverse_at=1)
    d_n = float(np.max(np.abs(X[2] - (st.x - st.box_lo))))
    note = f"max|x - x0| after {k} steps there and back"
    return [Check(f"time reversal, LAMMPS verlet ({k} steps)", d_l, ROUND_OFF_REVERSAL,
                  d_l < ROUND_OFF_REVERSAL, note),
            Check(f"time reversal, numpy verlet ({k} steps)", d_n, ROUND_OFF_REVERSAL,
                  d_n < ROUND_OFF_REVERSAL, note)]


def validate(side: int | None = None, out=None, *, force: bool = False, progress=print,
             dim: int = 2, eos_name: str = "ideal", gamma: float | None = None,
             h: float | None = None):
    """Run every check on the free-expansion scene of lattice side ``side`` (default 16 in 2D,
    10 in 3D), dimension ``dim``, equation of state ``eos_name`` (and ``gamma``), kernel range
    ``h`` (default 6 in 2D, 4 in 3D); write ``validation.csv``, ``separation.csv`` and
    ``separation.png`` into the run directory.

    Returns ``(checks, run_dir)``.
    """
    side = (16 if dim == 2 else 10) if side is None else side
    h = (6.0 if dim == 2 else 4.0) if h is None else h
    scene = FreeExpansion(side=side, frames=21, dim=dim, eos_name=eos_name, gamma=gamma, h=h)
    workdir = new_run_dir(out, force, f"validate-L{scene.side}")
    st = scene.initial_state()
    checks = []
    exact = _exact_pair(scene)
    if scene.pair_potential:
        def forces(label, x):
            return force_checks(workdir, label, x, st.box_lo, st.box_hi, scene.kernel)
    else:  # the EAM table's error, measured once from LAMMPS, bounds both force checks
        eps = exact.check(workdir / "eam-table")["table_force_error"]

        def forces(label, x):
            return eam_force_checks(workdir, label, x, st.box_lo, st.box_hi, scene, eps)
    progress("forces on the initial lattice ...")
    checks += forces("lattice", st.x)
    progress("forces on an expanded, disordered frame (t = tau/2) ...")
    n_half = int(round(0.5 * scene.tau / scene.dt))
    X, _ = sample_trajectory(workdir / "disordered", st.x, st.v, st.box_lo, st.box_hi,
                             exact, dt=scene.dt, every=n_half, samples=2)
    checks += forces("disordered", X[-1])
    progress("trajectories, both engines by velocity Verlet ...")
    traj, t, sep = trajectory_check(workdir, scene, st)
    checks += traj
    progress("full expansion in both engines ...")
    checks += expansion_check(workdir, scene)[0]
    if scene.pair_potential and dim == 2:
        progress("convergence orders ...")
        checks += convergence_checks(scene, st, workdir)
    progress("time reversal ...")
    checks += reversal_checks(workdir, scene, st)
    _write(workdir, checks, t, sep)
    return checks, workdir


def _write(workdir: Path, checks, t, sep) -> None:
    with open(workdir / "validation.csv", "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(["check", "figure", "bound", "status", "note"])
        for c in checks:
            w.writerow([c.name, f"{c.figure:.6g}", "" if c.bound is None else f"{c.bound:.3g}",
                        c.status, c.note])
    np.savetxt(workdir / "separation.csv", np.column_stack([t, sep]), delimiter=",",
               header="t,max_separation", comments="")
    import matplotlib.pyplot as plt

    from .plots import save_figure  # (also selects the Agg backend)

    fig, ax = plt.subplots(figsize=(5, 3.5), dpi=100)
    ax.semilogy(t[1:], sep[1:], ".-")
    ax.set_xlabel("t")
    ax.set_ylabel("max |x_LAMMPS - x_numpy|")
    ax.set_title("LAMMPS (lepton) vs numpy, velocity Verlet")
    fig.tight_layout()
    save_figure(fig, workdir / "separation.png")


def format_table(checks) -> str:
    lines = [f"{'check':<62} {'figure':>11} {'bound':>9}  status"]
    for c in checks:
        bound = "" if c.bound is None else f"{c.bound:.2g}"
        lines.append(f"{c.name:<62} {c.figure:11.4g} {bound:>9}  {c.status}")
    return "\n".join(lines)
