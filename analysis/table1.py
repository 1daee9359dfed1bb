"""Validation: Table I of Hoover and Posch (Sec. IV), the shear viscosity of the Lucy fluid.

Runs pyspam's isoenergetic SLLOD shear (N = 1024, h = 6, rho0/4, E = N/2, dt = 0.005) at the
Table I rates 0.1, 0.05, 0.02, 0.01 (run lengths below, shorter than the paper's), compares eta and
the kinetic and potential parts of P_xx, P_xy, P_yy (times V/N) with Table I within the combined
statistical uncertainty, and investigates the isothermal discrepancy of issue 5 (LAMMPS's
``fix nvt/sllod`` at kT = 0.359, eps = 0.1 gave eta = 0.262 against the paper's 0.307). Lower rates
run as far as the budget allows, with the cost of a stated error bar. Writes
``analysis/table1_results.md`` and ``analysis/table1_results.csv`` next to this script; the runs go
to ``--out`` (default ``runs/table1``; each run is reused if its results.h5 exists).

Usage::

    python analysis/table1.py [--parts table investigate low] [--out runs/table1]
                              [--low-rates 0.005 0.0005] [--low-times 4000 5000] [--rerun]

Uncertainties: ours are the standard errors of 10 block means over the last half (the paper's
averaging window). The paper gives none; its statistical error is estimated as ours scaled by
sqrt(our averaging time / its tau/2), combined with the rounding of the printed digits (half a unit
of the last digit over sqrt 3). z = (ours - paper) / sqrt(sigma_ours^2 + sigma_paper^2).
"""

from __future__ import annotations

import argparse
import csv
import math
import platform
import sys
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

from pyspam.lammps_engine import LammpsSession, setup_commands
from pyspam.results import read_results, write_results
from pyspam.runs import versions
from pyspam.shear import QUANTITIES, SERIES_UNITS, TABLE_I, Shear, table_i_row
from pyspam.shear_engine import _lammps_run, fluid_start, measure_sllod_coupling
from pyspam.shear_pipeline import shear
from pyspam.shear_stats import compare_table_i, summarize
from pyspam.pair_spec import TableSpec

HERE = Path(__file__).resolve().parent
TABLE_TIMES = {0.1: 400.0, 0.05: 800.0, 0.02: 1600.0, 0.01: 3000.0}
KT_ISSUE = 0.359  # the issue's isothermal check
TDAMP = 1.0       # Nose-Hoover damping time of that check (not stated in the issue; ours)


def log(*a):
    print(*a, flush=True)


# ------------------------------------------------------------------------------------------------
# runs


def run_shear(name: str, scene: Shear, out: Path, rerun: bool) -> dict:
    """pyspam's isoenergetic (or isokinetic / legacy) SLLOD run; attrs of its results.h5."""
    path = out / name / "results.h5"
    if path.exists() and not rerun:
        return read_results(path)[0]
    t0 = time.perf_counter()
    rep = shear(scene, out / name, force=True, command_line=f"analysis/table1.py ({name})")
    log(f"  {name}: eta = {rep.attrs['eta']:.4g} +- {rep.attrs['eta_error']:.2g}, "
        f"kT = {rep.attrs['kT']:.4f}, {time.perf_counter() - t0:.0f} s")
    return rep.attrs


def run_flip_bug(name: str, scene: Shear, out: Path, rerun: bool) -> dict:
    """Our construction but with LAMMPS's ``remap v``: shows what the flip wrap does."""
    path = out / name / "results.h5"
    if path.exists() and not rerun:
        return read_results(path)[0]
    run_dir = out / name
    run_dir.mkdir(parents=True, exist_ok=True)
    pair = TableSpec(scene.kernel)
    start = fluid_start(scene, run_dir, pair=pair)
    r = _lammps_run(scene, run_dir, start.x, start.v, rate=scene.rate, steps=scene.steps,
                    pair=pair, lammps_remap=True)
    return _store(name, scene, r.samples, r.sample_steps, run_dir,
                  {"wall_md": r.wall_md, "note": "velocity remap by LAMMPS remap v"})


def _store(name, scene, samples, sample_steps, run_dir, extra):
    summary = summarize(scene, samples)
    attrs = {**scene.parameters(), **summary, **compare_table_i(scene, summary), **extra,
             "run": name}
    series = {"sample_time": np.asarray(sample_steps) * scene.dt}
    for k, qn in enumerate(QUANTITIES):
        series[qn] = samples[:, k]
    write_results(run_dir / "results.h5", attrs, series, force=True, units=SERIES_UNITS)
    return attrs


def run_nvt_sllod(name: str, scene: Shear, out: Path, rerun: bool, kT: float = KT_ISSUE,
                  tdamp: float = TDAMP) -> dict:
    """The issue's isothermal check: LAMMPS ``fix nvt/sllod`` (Nose-Hoover, legacy integrator of
    this LAMMPS), ``fix deform ... remap v``, the same fluid start, the pressure tensor with
    ``temp/deform``. Also records the total peculiar momentum, which jumps by eps Ly whenever a box
    flip wraps an atom without remapping its velocity."""
    path = out / name / "results.h5"
    if path.exists() and not rerun:
        return read_results(path)[0]
    run_dir = (out / name).resolve()
    run_dir.mkdir(parents=True, exist_ok=True)
    pair = TableSpec(scene.kernel)
    start = fluid_start(scene, run_dir, pair=pair)
    n, se, steps = scene.n, scene.sample_every, scene.steps
    lines = setup_commands(run_dir, start.x, start.v, np.zeros(2), scene.box, pair) + [
        "change_box      all triclinic",
        "neighbor        1.0 bin",
        "neigh_modify    every 1 delay 0 check yes",
        f"timestep        {scene.dt:.17g}",
        f"fix             deform all deform 1 xy erate {scene.rate:.17g} remap v flip yes",
        f"fix             sllod all nvt/sllod temp {kT:.17g} {kT:.17g} {tdamp:.17g}",
        "compute         tdef all temp/deform",
        "compute         pkin all pressure tdef ke",
        "compute         pvir all pressure NULL virial",
        f"fix             pav all ave/time 1 {se} {se} c_pkin[1] c_pkin[2] c_pkin[4] c_pvir[1] "
        "c_pvir[2] c_pvir[4] c_tdef c_thermo_pe",
        "thermo_style    custom step pe c_tdef pxy xy",
        "thermo_modify   norm no format float %.17g",
        f"thermo          {max(1, steps // 20)}",
    ]
    rows, steps_done, momentum = [], [], []
    t0 = time.perf_counter()
    with LammpsSession(run_dir) as s:
        s.commands(lines)
        vol = scene.volume
        for k in range(steps // se):
            s.command(f"run {se} start 0 stop {steps}" + ("" if k == 0 else " pre no post no"))
            vals = [s.lmp.extract_fix("pav", 0, 1, i) for i in range(8)]
            pk = np.array(vals[0:3]) * vol / n
            pv = np.array(vals[3:6]) * vol / n
            t_def = vals[6]
            rows.append([pk[0], pv[0], pk[2], pv[2], pk[1], pv[1], t_def, t_def * (n - 1),
                         vals[7], math.nan, math.nan])
            steps_done.append((k + 1) * se)
            x, v = s.atoms_by_id("x"), s.atoms_by_id("v")
            blo = s.lmp.extract_box()[0]
            momentum.append(float(np.sum(v[:, 0] - scene.rate * (x[:, 1] - blo[1]))))
    wall = time.perf_counter() - t0
    samples = np.array(rows)
    mom = np.array(momentum)
    jumps = int(np.sum(np.abs(np.diff(mom)) > 0.5 * scene.rate * scene.box_side))
    attrs = _store(name, scene, samples, steps_done, run_dir,
                   {"wall_md": wall, "kT_target": kT, "tdamp": tdamp,
                    "note": "LAMMPS fix nvt/sllod (legacy integrator), remap v",
                    "peculiar_momentum_jumps": jumps,
                    "peculiar_momentum_final": float(mom[-1])})
    with h5_append(run_dir / "results.h5") as f:
        f["series"].create_dataset("peculiar_momentum_x", data=mom)
    log(f"  {name}: eta = {attrs['eta']:.4g} +- {attrs['eta_error']:.2g}, kT = {attrs['kT']:.4f},"
        f" momentum jumps {jumps}, {wall:.0f} s")
    return attrs


def h5_append(path):
    import h5py

    return h5py.File(path, "a")


# ------------------------------------------------------------------------------------------------
# report


def pm(a, key, d=4):
    return f"{a[key]:.{d}f} ± {a[key + '_error']:.{d}f}"


def table_md(results: list[tuple[str, dict]]) -> list[str]:
    head = ["| eps | tau ours (paper) | eta ours | eta Table I | z | PxxV/N kin + pot ours | "
            "Table I | z kin, pot | PxyV/N kin + pot ours | Table I | z kin, pot | PyyV/N kin + pot "
            "ours | Table I | z kin, pot | kT | wall MD (s) |",
            "|" + "---|" * 16]
    for _, a in results:
        p = table_i_row(float(a["rate"]))
        if p is None:
            paper = {k: math.nan for k in ("eta", "Pxx_kin", "Pxx_pot", "Pxy_kin", "Pxy_pot",
                                           "Pyy_kin", "Pyy_pot", "tau")}
        else:
            paper = p
        cells = [f"{a['rate']:g}", f"{a['time']:g} ({paper['tau']:g})",
                 f"{a['eta']:.4g} ± {a['eta_error']:.2g}", f"{paper['eta']:g}",
                 f"{a.get('eta_z', math.nan):+.1f}"]
        for c in ("xx", "xy", "yy"):
            cells += [f"{a[f'P{c}_kin']:.4f}±{a[f'P{c}_kin_error']:.4f} + "
                      f"{a[f'P{c}_pot']:.4f}±{a[f'P{c}_pot_error']:.4f}",
                      f"{paper[f'P{c}_kin']:.4f} + {paper[f'P{c}_pot']:.4f}",
                      f"{a.get(f'P{c}_kin_z', math.nan):+.1f}, {a.get(f'P{c}_pot_z', math.nan):+.1f}"]
        cells += [f"{a['kT']:.4f}", f"{a['wall_md']:.0f}"]
        head.append("| " + " | ".join(cells) + " |")
    return head


def write_csv(results, path):
    keys = ["run", "rate", "time", "averaged_time", "wall_md", "eta", "eta_error", "kT",
            "kT_error"]
    for c in ("xx", "xy", "yy"):
        for part in ("kin", "pot"):
            keys += [f"P{c}_{part}", f"P{c}_{part}_error", f"paper_P{c}_{part}", f"P{c}_{part}_z"]
    keys += ["paper_eta", "eta_z", "paper_tau", "zeta", "zeta_gauss", "work_balance",
             "energy_error_max", "box_one_step_ahead", "ensemble", "variant", "note"]
    with open(path, "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(keys)
        for name, a in results:
            w.writerow([name if k == "run" else a.get(k, "") for k in keys])


def cost_line(a: dict, target: float, us: float) -> str:
    """Run time to reach a relative error ``target`` on eta, scaling the error as 1/sqrt(time),
    at ``us`` microseconds per step."""
    rel = a["eta_error"] / abs(a["eta"]) if a["eta"] else math.inf
    t_avg = a["averaged_time"] * (rel / target) ** 2
    total = max(2 * t_avg, t_avg + a["time"] / 2)  # the transient (our first half) is left out
    wall = total / a["dt"] * us * 1e-6
    return (f"eps = {a['rate']:g}: {100 * rel:.1f} % from {a['averaged_time']:g} averaged; "
            f"{100 * target:g} % needs about {t_avg:.3g} averaged, {total:.3g} in all with our "
            f"transient ({wall / 3600:.2g} h of one core)")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default="runs/table1")
    ap.add_argument("--parts", nargs="+", default=["table", "investigate", "low"],
                    choices=["table", "investigate", "low"])
    ap.add_argument("--low-rates", type=float, nargs="*", default=[0.005, 0.0005])
    ap.add_argument("--low-times", type=float, nargs="*", default=[4000.0, 5000.0])
    ap.add_argument("--rerun", action="store_true")
    args = ap.parse_args(argv)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    base = Shear()
    t_all = time.perf_counter()

    def get(part, name, runner, scene):
        """Run (or reuse) when the part is asked for; otherwise only read what is on disk."""
        path = out / name / "results.h5"
        if part in args.parts:
            found = [(name, dict(runner(name, scene)))]
        else:
            found = [(name, dict(read_results(path)[0]))] if path.exists() else []
        for _, a in found:
            a["box_one_step_ahead"] = box_ahead(out, name)
            resummarize(out / name / "results.h5", a)
        return found

    table, inv, low = [], [], []
    log("Table I rates:")
    for rate, t in TABLE_TIMES.items():
        table += get("table", f"eps{rate:g}", lambda n, sc: run_shear(n, sc, out, args.rerun),
                     replace(base, rate=rate, time=t))
    log("isothermal discrepancy at eps = 0.1:")
    sc = replace(base, rate=0.1, time=400.0)
    shear_run = lambda n, s: run_shear(n, s, out, args.rerun)  # noqa: E731
    for label, name, runner, scene in (
            ("isoenergetic SLLOD (pyspam)", "eps0.1", shear_run, sc),
            ("LAMMPS nvt/sllod, kT = 0.359", "nvt-sllod",
             lambda n, s: run_nvt_sllod(n, s, out, args.rerun), sc),
            ("isokinetic Gaussian SLLOD (pyspam)", "isokinetic", shear_run,
             replace(sc, ensemble="isokinetic")),
            ("isoenergetic, legacy LAMMPS coupling (2x kinetic SLLOD term)", "legacy", shear_run,
             replace(sc, variant="lammps-legacy")),
            ("isoenergetic SLLOD at eps = 0.2", "eps0.2", shear_run, replace(sc, rate=0.2)),
            ("isoenergetic SLLOD, LAMMPS remap v (flip bug)", "flip-bug",
             lambda n, s: run_flip_bug(n, s, out, args.rerun), sc)):
        inv += [(label, a) for _, a in get("investigate", name, runner, scene)]
    log("lower rates:")
    for rate, t in zip(args.low_rates, args.low_times):
        low += get("low", f"eps{rate:g}", shear_run, replace(base, rate=rate, time=t))
    alpha = measure_sllod_coupling(out / "coupling")
    log(f"SLLOD coupling alpha: {alpha}")
    write_report(table, inv, low, time.perf_counter() - t_all, alpha, out)
    return 0


def discrepancy_text(by: dict, alpha, out) -> list[str]:
    g = lambda label: by.get(label)  # noqa: E731
    ours, nvt = g("isoenergetic SLLOD (pyspam)"), g("LAMMPS nvt/sllod, kT = 0.359")
    iso, leg = g("isokinetic Gaussian SLLOD (pyspam)"), g(
        "isoenergetic, legacy LAMMPS coupling (2x kinetic SLLOD term)")
    e2 = g("isoenergetic SLLOD at eps = 0.2")
    if not all((ours, nvt, iso, leg, e2)):
        return []
    t = ["### What explains it", ""]
    if alpha:
        t += [f"1. **The SLLOD variant of LAMMPS's fix nvt/sllod.** In this LAMMPS (22 Jul 2025, "
              "legacy integrator) nvt/sllod subtracts eps c_y dt/2 from the *lab-frame* v_x in each "
              "half step, while the positions advance with the lab velocity and the Lees-Edwards "
              "images already carry the streaming. For planar shear SLLOD is exactly Newton's "
              "equations for the lab velocity, so the term is counted twice: "
              f"dc_x/dt = F_x/m - alpha eps c_y with alpha = {alpha['nvt/sllod']:.4f} measured on an "
              f"ideal gas (fix nve with the same box: alpha = {alpha['nve']:.4f}). LAMMPS fixed this "
              "upstream after this release (pull request #4781, 'Reversible integration of SLLOD', "
              "Nov 2025)."]
    t += [f"2. **With the coupling doubled in pyspam's own isoenergetic run** eta = "
          f"{leg['eta']:.4f} ± {leg['eta_error']:.4f}, against {nvt['eta']:.4f} ± "
          f"{nvt['eta_error']:.4f} from nvt/sllod here and 0.262 in the issue: the 15 % deficit "
          f"follows the coupling, not the thermostat.",
          f"3. **The doubled runs are correct runs at 2 eps divided by eps.** Their kinetic tensor "
          f"(Pxy {leg['Pxy_kin']:.4f} / {nvt['Pxy_kin']:.4f}, Pxx {leg['Pxx_kin']:.4f} / "
          f"{nvt['Pxx_kin']:.4f}, Pyy {leg['Pyy_kin']:.4f} / {nvt['Pyy_kin']:.4f}) is that of "
          f"correct SLLOD at eps = 0.2 (Pxy {e2['Pxy_kin']:.4f} ± {e2['Pxy_kin_error']:.4f}, "
          f"Pxx {e2['Pxx_kin']:.4f}, Pyy {e2['Pyy_kin']:.4f}); the potential part, "
          f"{ours['Pxy_pot']:.4f} of the stress, hardly matters. So eta_nvt/sllod(eps) = "
          f"2 eta(2 eps) = {2 * e2['eta']:.3f} ± {2 * e2['eta_error']:.3f}.",
          f"4. **The isoenergetic constraint is not the cause.** Isokinetic Gaussian SLLOD at the "
          f"same kT ({iso['kT']:.4f}) gives eta = {iso['eta']:.4f} ± {iso['eta_error']:.4f}, "
          f"isoenergetic {ours['eta']:.4f} ± {ours['eta_error']:.4f} (Table I 0.307): the total "
          f"energy is constant but the potential energy barely moves, so the isoenergetic runs sit "
          f"at kT = {ours['kT']:.4f}, where the isothermal check was made (0.359). The paper's "
          f"kT = 0.375 (its Enskog estimate, 18.6 here; {ours['enskog_eta']:.1f} at our kT) is "
          f"E/N - (D^2/2) rho: it leaves out the self term (+{ours['e_self'] / ours['N']:.4f} per "
          f"particle) and the correlation hole (the pair energy is "
          f"{ours['PE'] / ours['N']:.4f} per particle, not 0.125); Table I's own rows give "
          f"kT = (Pxx + Pyy)_kin/2 = 0.3596 at eps = 0.1.",
          "5. **Start and averaging are not the cause** either: all these runs share one start "
          "(lattice melted 50 time units at rate 0) and the last-half block average; the transient "
          "at eps = 0.1 is over by t = 100.",
          f"6. **A second LAMMPS problem, smaller here:** a box flip wraps the atoms that crossed "
          f"the y boundary since the last re-neighbouring without remapping their velocities "
          f"(`Domain::remap` at the flip, `remap v` applies only in `Domain::pbc`). In the "
          f"nvt/sllod run the total peculiar momentum jumped {nvt.get('peculiar_momentum_jumps', 0)} "
          f"time(s) by about eps Ly = 6.4 (it should stay 0; the Nose-Hoover scaling then drains "
          f"it, {nvt.get('peculiar_momentum_final', math.nan):.2f} left at the end), a small "
          f"effect on Pxy there. Under the isoenergetic constraint it is fatal: "
          + flip_bug_story(out)
          + " pyspam applies the remap itself from the y image flags (`remap none`).", ""]
    return t


def normal_stress_text(low, out) -> list[str]:
    """The first normal-stress difference N1 = (Pxx - Pyy) V/N against Table I's and a Maxwell
    estimate 2 eta tau eps^2 (tau = eta / (rho kT), the kinetic shear modulus), in V/N units."""
    lines = []
    for name, a in low:
        path = out / name / "results.h5" if out else None
        p = table_i_row(float(a["rate"]))
        if path is None or not path.exists() or p is None:
            continue
        _, s = read_results(path)
        d = s["Pxx_kin"] + s["Pxx_pot"] - s["Pyy_kin"] - s["Pyy_pot"]
        h = d[len(d) // 2:]
        per = len(h) // 10
        blocks = h[len(h) - 10 * per:].reshape(10, per).mean(axis=1)
        n1, n1e = float(blocks.mean()), float(blocks.std(ddof=1) / math.sqrt(10))
        rho, eps = a["N"] / a["box_side"] ** 2, float(a["rate"])
        tau = a["eta"] / (rho * a["kT"])
        maxwell = 2 * a["eta"] * tau * eps**2 / rho
        paper = p["Pxx_kin"] + p["Pxx_pot"] - p["Pyy_kin"] - p["Pyy_pot"]
        lines.append(f"- eps = {eps:g}: N1 = (Pxx - Pyy)V/N = {n1:.4f} ± {n1e:.4f}; Table I "
                     f"{paper:.4f}; Maxwell estimate 2 eta^2 eps^2/(rho^2 kT) = {maxwell:.4f}, "
                     f"relaxation time eta/(rho kT) = {tau:.0f} (the estimate holds only in the "
                     f"linear regime, eps tau << 1: eps tau = {eps * tau:.2f})")
    if lines:
        lines = ["First normal-stress difference (where Table I's normal stresses and ours part "
                 "ways):", ""] + lines + [
            "", "At eps = 0.0005 ours follows the Maxwell estimate of a fluid whose stress relaxes "
            "in eta/(rho kT); Table I's N1 there is also twice the eps^2 scaling of its own 0.0002 "
            "row (0.0067 x 6.25 = 0.042) and would need a relaxation time about five times longer. "
            "We have no explanation from our runs; eta itself agrees. The paper reports "
            "instabilities at 0.001 and 0.002, which we did not run."]
    return lines


def flip_bug_story(out: Path) -> str:
    """When the flip-bug run left the sheared fluid, and what it went to."""
    path = out / "flip-bug" / "results.h5"
    if not path.exists():
        return ""
    a, s = read_results(path)
    t = s["sample_time"]
    dz = s["zeta"] - s["zeta_gauss"]
    pxy = s["Pxy_kin"] + s["Pxy_pot"]
    ev = np.nonzero(dz > 1e-3)[0]
    first = f"{t[ev[0]]:.0f}" if ev.size else "never"
    late = slice(len(t) - 50, len(t))
    steady = slice(len(t) // 4, len(t) // 2)
    gone = np.nonzero(pxy > 0.5 * pxy[steady].mean())[0]
    gone = gone[gone > len(t) // 4]
    when = f"at t = {t[gone[0]]:.0f} " if gone.size else ""
    return (f"with LAMMPS's `remap v` instead of pyspam's image-flag remap, the same run "
            f"(eps = 0.1, same start) shows the first energy injection at a box flip at t = {first} "
            f"(the multiplier exceeds the shear-work value by > 1e-3, against ~1e-6 otherwise); "
            f"the system then leaves the sheared fluid (t = {t[steady][0]:.0f}-{t[steady][-1]:.0f}: "
            f"PxyV/N = {pxy[steady].mean():.4f}, PE = {s['PE'][steady].mean():.1f}, kT = "
            f"{s['kT'][steady].mean():.4f}) {when}for a state without shear stress (last 50 time "
            f"units: "
            f"PxyV/N = {pxy[late].mean():.4f}, PE = {s['PE'][late].mean():.1f}, kT = "
            f"{s['kT'][late].mean():.4f}, Pxx_kin = {s['Pxx_kin'][late].mean():.3f}, Pyy_kin = "
            f"{s['Pyy_kin'][late].mean():.3f}). Its last-half eta, {a['eta']:.3f}, is "
            f"meaningless.")


def resummarize(path: Path, a: dict) -> None:
    """Recompute the averages, errors and z-scores from the stored samples with the current
    :func:`pyspam.shear_stats.summarize` (runs on disk may predate a change of the error estimate)."""
    if not path.exists():
        return
    _, s = read_results(path)
    if not all(q in s for q in QUANTITIES):
        return
    samples = np.column_stack([s[q] for q in QUANTITIES])
    scene = Shear(rate=float(a["rate"]), time=float(a["time"]), dt=float(a["dt"]),
                  side=int(a["side"]), blocks=int(a["blocks"]), t_melt=float(a["t_melt"]),
                  ensemble=str(a["ensemble"]), variant=str(a["variant"]))
    summary = summarize(scene, samples)
    a.update(summary)
    a.update(compare_table_i(scene, summary))
    a["blocking_Pxy"] = blocking(samples, scene)


def blocking(samples, scene) -> str:
    """Standard error of the last-half Pxy for 4, 5, 10, 20, 40 blocks (a blocking analysis)."""
    from pyspam.shear_stats import block_error

    p = samples[:, QUANTITIES.index("Pxy_kin")] + samples[:, QUANTITIES.index("Pxy_pot")]
    h = p[len(p) // 2:]
    return " ".join(f"{b}:{block_error(h, b)[1]:.5f}" for b in (4, 5, 10, 20, 40))


def box_ahead(out, name: str) -> bool:
    """Whether the run's LAMMPS box was started one step ahead (the current construction); runs
    made before that fix had the box one step behind the forces."""
    path = Path(out) / name / "in.lammps" if out else None
    return bool(path and path.exists() and "all xy final" in path.read_text())


def lag_section(table, out) -> list[str]:
    """The Table I rates with the box one step behind (first construction, kept in
    ``<out>-lagged``) against the current runs."""
    old_root = Path(str(out) + "-lagged") if out else None
    rows = []
    for name, a in table:
        p = old_root / name / "results.h5" if old_root else None
        if p is None or not p.exists():
            continue
        b = dict(read_results(p)[0])
        resummarize(p, b)
        rows.append(f"| {a['rate']:g} | {b['eta']:.4g} ± {b['eta_error']:.2g} | "
                    f"{b.get('work_balance', math.nan):.1e} | {a['eta']:.4g} ± {a['eta_error']:.2g} | "
                    f"{a.get('work_balance', math.nan):.1e} |")
    if not rows:
        return []
    return ["## The box one step behind (first construction)", "",
            "fix deform sets the box at the end of each step, after the forces, so the forces of a "
            "step saw the previous step's tilt. In continuous time that is only a shift of the "
            "clock of the images, but the discrete energy balance is off at first order in dt and "
            "the excess grows during a run (numpy engine, N = 81, eps = 0.1: the multiplier "
            "exceeds the shear work by 1.5e-5 at dt = 0.005 and 7.7e-6 at dt = 0.0025 at the "
            "start, growing to ~1e-3 over 300 time units; 1e-9 with the box at the right time). "
            "pyspam now starts the LAMMPS box one step ahead. Same start, same rates:", "",
            "| eps | eta, box behind | <zeta>/<zeta_gauss> - 1 | eta, box at the right time | "
            "<zeta>/<zeta_gauss> - 1 |", "|---|---|---|---|---|"] + rows + [
            "", "The isokinetic, legacy-coupling, eps = 0.2 and flip-bug runs above and the lower "
            "rates below were made with the box one step behind (their work balance is listed in "
            "the CSV); the effect is below their error bars (and ~eps: 5e-6 at eps = 0.005).", ""]


def write_report(table, inv, low, wall_script, alpha=None, out=None):
    md = HERE / "table1_results.md"
    runs = [a for _, a in table + inv + low if a.get("us_per_step")]
    us = min([a["us_per_step"] for a in runs] or [600.0])
    lines = ["# Table I: shear viscosity of the Lucy fluid (recorded output of analysis/table1.py)",
             "",
             f"Machine: {platform.machine()}, {platform.python_version()}; "
             f"LAMMPS {versions()['version_lammps']}; one core; "
             f"this invocation {wall_script:.0f} s (runs already on disk are reused).",
             "",
             "N = 1024, h = 6, rho = rho0/4, E = N/2 (self terms included), dt = 0.005, "
             "isoenergetic Gaussian SLLOD, Lees-Edwards images (pyspam.shear); fluid start: lattice "
             "melted 50 time units at rate 0 and E = N/2. Averages over the last half, errors "
             "= the larger of the standard errors of 10 and of 5 block means; the paper's error is estimated by scaling ours to "
             "its averaging time tau/2 (plus rounding); z uses both.", ""]
    if table:
        lines += ["## Table I rates", ""] + table_md(table) + [""]
        zs = [abs(a[k]) for _, a in table for k in a if k.endswith("_z")
              and isinstance(a[k], float) and math.isfinite(a[k])]
        lines += [f"All {len(zs)} z-scores: max |z| = {max(zs):.1f}, "
                  f"{sum(z < 2 for z in zs)} of {len(zs)} within 2 sigma, "
                  f"{sum(z < 3 for z in zs)} within 3 (eta and Pxy_kin are nearly the same "
                  "number, so their z come in pairs).", ""]
        lines += ["Blocking analysis of the last-half PxyV/N (standard error for 4, 5, 10, 20, "
                  "40 blocks; the reported error is the larger of the 10- and 5-block values, "
                  "since it still grows with the block length):", ""]
        lines += [f"- eps = {a['rate']:g}: {a['blocking_Pxy']}" for _, a in table + low
                  if "blocking_Pxy" in a] + [""]
        ee = [a["energy_error_max"] for _, a in table + low if "energy_error_max" in a]
        wb = [a["work_balance"] for _, a in table + low if "work_balance" in a]
        if ee:
            lines += [f"Energy: |E - N/2|/(N/2) from LAMMPS's own PE + temp/deform kinetic energy + "
                      f"self terms at 20 checkpoints per run, at most {max(ee):.1e} over these runs; "
                      f"the multiplier does the shear work, <zeta>/<zeta_gauss> - 1 between "
                      f"{min(wb):.1e} and {max(wb):.1e} (zeta_gauss = -eps Pxy V/2K).", ""]
        lines += [f"Cost of an error bar (scaling the measured block error as 1/sqrt(time)), at the "
                  f"fastest measured {us:.0f} us/step (one core, N = 1024; the wall times above "
                  f"include contention from another job on this 2-core machine):", ""]
        lines += [f"- {cost_line(a, 0.01, us)}" for _, a in table] + [""]
    if inv:
        lines += ["## The isothermal discrepancy (eps = 0.1)", "",
                  "| run | eta | PxyV/N kin | PxyV/N pot | PxxV/N kin | PyyV/N kin | kT | note |",
                  "|---|---|---|---|---|---|---|---|"]
        for name, a in inv:
            lines.append(f"| {name} | {a['eta']:.4f} ± {a['eta_error']:.4f} | {pm(a, 'Pxy_kin')} | "
                         f"{pm(a, 'Pxy_pot')} | {pm(a, 'Pxx_kin')} | {pm(a, 'Pyy_kin')} | "
                         f"{a['kT']:.4f} | {a.get('note', '')} |")
        lines += [""]
        by = dict(inv)
        lines += discrepancy_text(by, alpha, out)
    lines += lag_section(table, out)
    lines += ["## Long runs", "",
              "Runs to the paper's 30000 time units at eps = 0.1 and 3x the lengths above at the "
              "other rates, and the period-2 mode of the multiplier that broke runs longer than "
              "about 1100 time units before issue 12: "
              "[long_shear_results.md](long_shear_results.md) (analysis/long_shear.py).", ""]
    if low:
        lines += ["## Lower rates", ""] + table_md(low) + [""]
        lines += [f"- {cost_line(a, 0.1, us)}" for _, a in low] + [""]
        lines += [f"- {cost_line(a, 0.03, us)}" for _, a in low] + [""]
        lines += normal_stress_text(low, out) + [""]
        lowest = min((a for _, a in low), key=lambda a: a["rate"])
        s0, t0 = lowest["Pxy_error"], lowest["averaged_time"]
        lines += [f"Rates not run, from the noise of the eps = {lowest['rate']:g} run (sigma of "
                  f"PxyV/N = {s0:.4f} from {t0:g} averaged, independent of the rate in the linear "
                  f"regime), Table I's PxyV/N and a transient of {lowest['time'] / 2:g} (about "
                  f"5 relaxation times eta/(rho kT)):", ""]
        for row in TABLE_I:
            if row[1] < lowest["rate"] or (row[1] < 0.005 and row[1] != lowest["rate"]):
                pxy = abs(row[5] + row[6])
                for target in (0.1, 0.03):
                    t_avg = t0 * (s0 / (target * pxy)) ** 2
                    total = max(2 * t_avg, t_avg + lowest["time"] / 2)
                    wall = total / lowest["dt"] * us * 1e-6
                    lines.append(f"- eps = {row[1]:g} (Table I tau = {row[0]:g}): "
                                 f"{100 * target:g} % on eta needs about {t_avg:.3g} averaged, "
                                 f"{total:.3g} in all ({wall / 3600:.2g} h of one core)")
        lines += [""]
    md.write_text("\n".join(lines) + "\n")
    write_csv(table + inv + low, HERE / "table1_results.csv")
    log("\n".join(lines))


if __name__ == "__main__":
    sys.exit(main())
