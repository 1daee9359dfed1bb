"""Pipeline layer, shear: scene -> fluid start -> LAMMPS run -> statistics -> ``results.h5`` -> report,
for one rate (:func:`shear`, :func:`resume_shear`) or a table of rates in the shape of Table I
(:func:`shear_table`)."""

from __future__ import annotations

import csv
import json
import math
import shlex
import time
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from .errors import LammpsError, OutputExistsError, ParameterError
from .results import write_json_atomic, write_results
from .shear import QUANTITIES, SERIES_UNITS, TABLE_RATES, Shear, table_i_row
from .shear_engine import (CHECKPOINT_FILE, CHECKPOINT_SETS, NEIGHBOUR_SKIN, START_FILE,
                           run_lammps_shear, saved_start)
from .shear_stats import compare_table_i, summarize
from .pair_spec import TableSpec

RESULTS_FILE = "results.h5"
RUN_FILE = "run.json"  # the parameters of a run, for --resume


@dataclass
class ShearReport:
    run_dir: Path
    results_file: Path
    attrs: dict
    series: dict
    summary: dict


def _sample_series(scene: Shear, samples: np.ndarray, sample_steps: np.ndarray) -> dict:
    series = {"sample_time": np.asarray(sample_steps) * scene.dt}
    for k, q in enumerate(QUANTITIES):
        series[q] = samples[:, k]
    for comp in ("xx", "xy", "yy"):
        series[f"P{comp}"] = series[f"P{comp}_kin"] + series[f"P{comp}_pot"]
    return series


def _resume_hint(run_dir: Path) -> str:
    return f"resume with: pyspam shear --resume {shlex.quote(str(run_dir))}"


def _clear_checkpoints(run_dir: Path) -> None:
    """A new run in an old directory (``--force``) must never resume the old run's state."""
    for name in (RESULTS_FILE, CHECKPOINT_FILE, START_FILE, *sum(CHECKPOINT_SETS, ())):
        (run_dir / name).unlink(missing_ok=True)


def shear(scene: Shear, out=None, *, force: bool = False, dump: bool = False,
          verbose: bool = False, command_line: str = "", pair=None,
          checkpoint_every: float | None = None, resume: bool = False) -> ShearReport:
    """Fluid start, LAMMPS shear run, second-half analysis, ``results.h5`` in the run directory.

    Attributes written: every scene parameter, ``eta``, ``eta_error`` and each averaged quantity
    with its ``_error``, the Table I values and z-scores at this rate, the Enskog estimates,
    ``energy_error_max`` (LAMMPS's own PE + temp/deform kinetic energy + self terms against the
    target, at the checkpoints), wall times and versions. Series: per-sample means of the pressure
    parts, kT, K, PE and the multipliers, and the checkpoints.

    Faults: a checkpoint is written every ``checkpoint_every`` time units (default a twentieth of
    the run; :meth:`Shear.chunks`). SIGINT or SIGTERM stops LAMMPS within a step; the samples so
    far go into a ``results.h5`` marked incomplete (``complete = 0``, ``incomplete_reason``,
    ``last_step``; eta from them if they fill the blocks) and
    :class:`~pyspam.errors.Interrupted` is raised with the resume command. ``resume=True`` (see
    :func:`resume_shear`) continues ``out`` from its last checkpoint (or from the melted start, or
    the beginning, if it got no further) and gives the uninterrupted run's results bit for bit.

    Examples
    --------
    ``pyspam.run_shear`` is this function (``pyspam.shear`` is the scene's module):

    >>> import pyspam
    >>> scene = pyspam.Shear(rate=0.1, time=20.0, side=8, dt=0.01, t_melt=5.0)
    >>> report = pyspam.run_shear(scene, "runs/eta")                  # doctest: +SKIP
    >>> report.attrs["eta"], report.attrs["eta_error"]                # doctest: +SKIP
    (0.554..., 0.0051...)
    """
    from .errors import InstabilityError, Interrupted
    from .interrupt import StopRequest
    from .runs import new_run_dir, progress_bar, versions
    from .pair_spec import LeptonSpec

    t0 = time.perf_counter()
    chunks = scene.chunks(checkpoint_every)
    pair = pair or TableSpec(scene.kernel, m=scene.m, D=scene.D)
    if resume:
        run_dir = Path(out)
    else:
        run_dir = new_run_dir(out, force, f"shear-eps{scene.rate:g}")
        _clear_checkpoints(run_dir)
        write_json_atomic(run_dir / RUN_FILE, {
            "scene": scene.arguments(), "command_line": command_line,
            "options": {"dump": bool(dump), "checkpoint_every": checkpoint_every,
                        "pair": "lepton" if isinstance(pair, LeptonSpec) else "table"}})
    base_attrs = {**scene.parameters(), "engine": "lammps",
                  "integrator": "verlet (fix nve) + Gaussian multiplier (fix external)",
                  "pair_style": pair.pair_style, "neighbour_skin": NEIGHBOUR_SKIN,
                  "checkpoints": chunks, "box_one_step_ahead": True,
                  "command_line": command_line, **versions()}
    try:
        with (progress_bar(verbose, scene.steps, f"shear eps={scene.rate:g} (steps)", "step")
              as progress, StopRequest() as stop):
            start = saved_start(scene, run_dir, pair=pair, stop=stop)
            md = run_lammps_shear(scene, run_dir, start, pair=pair, dump=dump, progress=progress,
                                  checkpoints=chunks, stop=stop, save=True,
                                  resume=resume and (run_dir / CHECKPOINT_FILE).is_file())
    except Interrupted as exc:
        samples = getattr(exc, "samples", np.zeros((0, len(QUANTITIES))))
        steps = getattr(exc, "sample_steps", np.zeros(0, dtype=np.int64))
        attrs = {**base_attrs, "complete": False, "incomplete_reason": f"Interrupted: {exc}",
                 "last_step": -1 if exc.step is None else int(exc.step),
                 "samples_done": len(samples)}
        if len(samples) >= 2 * scene.blocks:
            attrs.update(summarize(scene, samples))
        write_results(run_dir / RESULTS_FILE, attrs, _sample_series(scene, samples, steps),
                      force=True, units=SERIES_UNITS)
        raise Interrupted(f"{exc}; {RESULTS_FILE} (incomplete) holds the {len(samples)} samples "
                          f"so far; {_resume_hint(run_dir)}", exc.signum, exc.step) from None
    except InstabilityError as exc:  # a guarded invariant failed: keep the samples, no eta
        samples = getattr(exc, "samples", np.zeros((0, len(QUANTITIES))))
        steps = getattr(exc, "sample_steps", np.zeros(0, dtype=np.int64))
        attrs = {**base_attrs, **getattr(exc, "guard", {}), "complete": False, "valid": False,
                 "invalid_reason": getattr(exc, "reason", str(exc)),
                 "invalid_step": -1 if exc.step is None else int(exc.step),
                 "invalid_time": math.nan if exc.step is None else exc.step * scene.dt,
                 "samples_done": len(samples)}
        write_results(run_dir / RESULTS_FILE, attrs, _sample_series(scene, samples, steps),
                      force=True, units=SERIES_UNITS)
        raise InstabilityError(f"{exc}; {RESULTS_FILE} (marked invalid) keeps the "
                               f"{len(samples)} samples so far", exc.step) from None
    except LammpsError as exc:
        exc.run_dir = run_dir
        raise
    summary = summarize(scene, md.samples)
    cmp = compare_table_i(scene, summary)
    e_err = np.abs(md.checkpoint_E_total - scene.e_total) / scene.e_total
    series = _sample_series(scene, md.samples, md.sample_steps)
    series.update({"checkpoint_step": md.checkpoint_step,
                   "checkpoint_time": md.checkpoint_step * scene.dt,
                   "checkpoint_E_total": md.checkpoint_E_total,
                   "checkpoint_energy_error": (md.checkpoint_E_total - scene.e_total) / scene.e_total,
                   "checkpoint_Pxy_lammps": md.checkpoint_Pxy_lammps})
    attrs = {**base_attrs, **summary, **cmp, **start.info, **md.table_error,
             "energy_error_max": float(e_err.max()) if len(e_err) else math.nan,
             "wall_md": md.wall_md, "wall_md_setup": md.wall_setup,
             "us_per_step": 1e6 * md.wall_md / scene.steps,
             "tilt_final": md.tilt_final, "velocity_remaps": md.extra["velocity_remaps"],
             "wall_md_all_sessions": md.extra["wall_md_all_sessions"],
             "work_balance": summary["zeta"] / summary["zeta_gauss"] - 1.0
             if summary["zeta_gauss"] else math.nan,
             **md.extra["guard"], "complete": True, "valid": True, "resumed": bool(resume)}
    attrs["wall_total"] = time.perf_counter() - t0
    path = write_results(run_dir / RESULTS_FILE, attrs, series, force=True, units=SERIES_UNITS)
    return ShearReport(run_dir, path, attrs, series, summary)


def _read_run(run_dir: Path) -> dict:
    spec = Path(run_dir) / RUN_FILE
    if not spec.is_file():
        raise OutputExistsError(f"resume: {str(run_dir)!r} holds no pyspam shear run "
                                f"({RUN_FILE} missing)")
    data = json.loads(spec.read_text())
    if data.get("scene", {}).get("rate") is None and "table" not in data:
        raise OutputExistsError(f"resume: {str(run_dir)!r} holds no pyspam shear run")
    return data


def _refuse_invalid(run_dir: Path) -> None:
    """A run its guard stopped is not resumed: its last checkpoint leads to the same failure."""
    from .results import read_results

    path = Path(run_dir) / RESULTS_FILE
    if path.is_file():
        attrs = read_results(path)[0]
        if attrs.get("valid") is not None and not attrs["valid"]:
            raise OutputExistsError(
                f"resume: the run in {str(run_dir)!r} was stopped as invalid at t = "
                f"{attrs.get('invalid_time', math.nan):g} ({attrs.get('invalid_reason', '')}); "
                "start a new run instead")


def _complete(run_dir: Path) -> bool:
    from .results import read_results

    path = Path(run_dir) / RESULTS_FILE
    return path.is_file() and bool(read_results(path)[0].get("complete"))


def resume_shear(run_dir, *, verbose: bool = False, command_line: str = "", echo=print):
    """Continue an interrupted ``pyspam shear`` run (or ``--table``) from its last checkpoint.

    Returns the :class:`ShearReport` of a single run, or ``(rows, root)`` of a table, whose
    finished rates are read back and whose interrupted one is resumed."""
    from .pair_spec import LeptonSpec

    run_dir = Path(run_dir)
    data = _read_run(run_dir)
    note = data.get("command_line", "") + (f" (resumed: {command_line})" if command_line else "")
    if "table" in data:
        t = data["table"]
        return shear_table(t["rates"], times=t["times"], out=run_dir, verbose=verbose,
                           base=Shear.from_arguments(data["scene"]), command_line=note,
                           checkpoint_every=t.get("checkpoint_every"), echo=echo, resume=True)
    if _complete(run_dir):
        raise OutputExistsError(f"resume: the run in {str(run_dir)!r} is already complete")
    _refuse_invalid(run_dir)
    scene = Shear.from_arguments(data["scene"])
    opts = data["options"]
    pair = (LeptonSpec if opts["pair"] == "lepton" else TableSpec)(scene.kernel, m=scene.m,
                                                                    D=scene.D)
    return shear(scene, run_dir, dump=opts["dump"], verbose=verbose, command_line=note,
                 pair=pair, checkpoint_every=opts["checkpoint_every"], resume=True)


def report_lines(scene: Shear, attrs: dict) -> list[str]:
    """A short human report of one run (eta with its error beside Table I and Enskog)."""
    def pm(k, fmt=".4f"):
        return f"{attrs[k]:{fmt}} +- {attrs[k + '_error']:{fmt.replace('f', 'f')}}"

    lines = [f"shear: N = {scene.n}, eps = {scene.rate:g}, time {scene.time:g} (averaged "
             f"{attrs['averaged_time']:g}), dt = {scene.dt:g}, {scene.ensemble} {scene.variant}"]
    eta = (f"eta = {attrs['eta']:.4g} +- {attrs['eta_error']:.2g}" if scene.rate > 0
           else "eta: undefined at rate 0")
    paper = f"; Table I {attrs['paper_eta']:g} (z = {attrs['eta_z']:+.2f})" if "paper_eta" in attrs else ""
    lines.append(f"{eta}{paper}; Enskog {attrs['enskog_eta']:.3g} at kT = {attrs['kT']:.4f} "
                 f"({attrs['enskog_eta_paper']:.3g} at kT = 0.375)")
    for comp in ("xx", "xy", "yy"):
        s = f"P{comp} V/N = {pm(f'P{comp}_kin')} + {pm(f'P{comp}_pot')}"
        if f"paper_P{comp}_kin" in attrs:
            s += f"   (Table I {attrs[f'paper_P{comp}_kin']:.4f} + {attrs[f'paper_P{comp}_pot']:.4f})"
        lines.append(s)
    lines.append(f"energy error {attrs['energy_error_max']:.1e} (LAMMPS PE + temp/deform KE + self "
                 f"terms vs target); multiplier vs shear work <zeta>/<zeta_gauss> - 1 = "
                 f"{attrs['work_balance']:.1e} (guarded: largest step energy error "
                 f"{attrs.get('guard_step_error_max', math.nan):.1e}); table error "
                 f"{attrs['table_energy_error']:.1e} energy")
    lines.append(f"run time:"
                 f" MD {attrs['wall_md']:.1f} s ({attrs['us_per_step']:.0f} us/step), total "
                 f"{attrs['wall_total']:.1f} s")
    return lines


# ------------------------------------------------------------------------------------------------
# Table I


def table_rows(scenes_and_attrs) -> list[dict]:
    rows = []
    for scene, a in scenes_and_attrs:
        row = {"eps": scene.rate, "time": scene.time, "averaged_time": a["averaged_time"],
               "wall_md_s": a["wall_md"], "kT": a["kT"], "kT_error": a["kT_error"],
               "eta": a["eta"], "eta_error": a["eta_error"]}
        for key in ("Pxx_kin", "Pxx_pot", "Pxy_kin", "Pxy_pot", "Pyy_kin", "Pyy_pot"):
            row[key], row[f"{key}_error"] = a[key], a[f"{key}_error"]
        p = table_i_row(scene.rate)
        if p is not None:
            row["paper_tau"] = p["tau"]
            for key in ("eta", "Pxx_kin", "Pxx_pot", "Pxy_kin", "Pxy_pot", "Pyy_kin", "Pyy_pot"):
                row[f"paper_{key}"] = p[key]
                row[f"{key}_z"] = a.get(f"{key}_z", math.nan)
        rows.append(row)
    return rows


def format_table(rows: list[dict]) -> str:
    """Markdown table in the shape of Table I: ours (with 1-sigma block errors) beside the paper."""
    def pm(v, e, d=4):
        return f"{v:.{d}f}±{e:.{d}f}"

    head = ("| tau (ours / paper) | eps | eta ours | eta paper | z | PxxV/N ours kin+pot | paper |"
            " PxyV/N ours kin+pot | paper | PyyV/N ours kin+pot | paper | kT | wall MD (s) |")
    lines = [head, "|" + "---|" * 13]
    for r in rows:
        p = "paper_eta" in r

        def paper(k):
            return f"{r[f'paper_{k}_kin']:.4f}+{r[f'paper_{k}_pot']:.4f}" if p else "-"

        eta_d = 3 if r["eta"] < 10 else 1
        lines.append(
            f"| {r['time']:g} / {r.get('paper_tau', '-')} | {r['eps']:g} | "
            f"{pm(r['eta'], r['eta_error'], eta_d)} | {r.get('paper_eta', '-')} | "
            f"{r.get('eta_z', math.nan):+.2f} | "
            f"{pm(r['Pxx_kin'], r['Pxx_kin_error'])}+{pm(r['Pxx_pot'], r['Pxx_pot_error'])} | "
            f"{paper('Pxx')} | "
            f"{pm(r['Pxy_kin'], r['Pxy_kin_error'])}+{pm(r['Pxy_pot'], r['Pxy_pot_error'])} | "
            f"{paper('Pxy')} | "
            f"{pm(r['Pyy_kin'], r['Pyy_kin_error'])}+{pm(r['Pyy_pot'], r['Pyy_pot_error'])} | "
            f"{paper('Pyy')} | {r['kT']:.4f} | {r['wall_md_s']:.0f} |")
    return "\n".join(lines)


def write_table(rows: list[dict], path_stem) -> tuple[Path, Path]:
    """Write ``<stem>.csv`` (every number) and ``<stem>.md`` (:func:`format_table`)."""
    stem = Path(path_stem)
    keys = []
    for r in rows:
        keys += [k for k in r if k not in keys]
    csv_path, md_path = stem.with_suffix(".csv"), stem.with_suffix(".md")
    with open(csv_path, "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=keys)
        w.writeheader()
        for r in rows:
            w.writerow(r)
    md_path.write_text(format_table(rows) + "\n")
    return csv_path, md_path


#: default shear run lengths for the table (time units): those of the validation
#: (analysis/table1_results.md), which give eta to 0.5-1 % (1 sigma) in 1-8 minutes of one core
DEFAULT_TIMES = {0.1: 400.0, 0.05: 800.0, 0.02: 1600.0, 0.01: 3000.0}


def default_time(rate: float) -> float:
    """A run length for ``rate``: :data:`DEFAULT_TIMES`, else 30 / rate (the transient lasts about
    10 strain units), at least 400 and at most 20000; 1000 at rate 0."""
    for r, t in DEFAULT_TIMES.items():
        if math.isclose(r, rate, rel_tol=1e-9):
            return t
    return 1000.0 if rate == 0 else float(min(20000.0, max(400.0, 30.0 / rate)))


def shear_table(rates=TABLE_RATES, *, times=None, out=None, force: bool = False,
                base: Shear | None = None, verbose: bool = False, command_line: str = "",
                echo=print, checkpoint_every: float | None = None,
                resume: bool = False) -> tuple[list[dict], Path]:
    """Run the shear at each rate, print the table in the shape of Table I, store it.

    Parameters
    ----------
    rates : sequence of float
    times : float, sequence of float or None
        Run lengths (one for all, one per rate, or :func:`default_time`).
    out : path, optional
        Directory; each run goes to ``out/eps-<rate>/``, the table to ``out/table1.csv`` and
        ``out/table1.md`` (default a new ``runs/shear-table-NNN``).
    base : Shear, optional
        The other parameters (side, dt, seed, energy, ...).
    checkpoint_every : float, optional
        Checkpoint interval of each run (:func:`shear`).
    resume : bool
        Continue the table in ``out`` (:func:`resume_shear`): finished rates are read back, the
        interrupted one resumed, the rest run.
    """
    from .errors import Interrupted
    from .results import read_results
    from .runs import new_run_dir

    rates = [float(r) for r in rates]
    if not rates:
        raise ParameterError("rates", "at least one rate", rates)
    if times is None:
        times = [default_time(r) for r in rates]
    elif np.ndim(times) == 0:
        times = [float(times)] * len(rates)
    if len(times) != len(rates):
        raise ParameterError("time", f"one run length or one per rate ({len(rates)})", times)
    base = base or Shear()
    scenes = [replace(base, rate=r, time=t) for r, t in zip(rates, times)]  # validates all first
    for sc in scenes:
        sc.chunks(checkpoint_every)
    if resume:
        root = Path(out)
    else:
        root = new_run_dir(out, force, "shear-table")
        write_json_atomic(root / RUN_FILE, {
            "scene": base.arguments(), "command_line": command_line,
            "table": {"rates": rates, "times": [float(t) for t in times],
                      "checkpoint_every": checkpoint_every}})
    done = []
    for sc in scenes:
        sub = root / f"eps-{sc.rate:g}"
        try:
            if resume and _complete(sub):
                attrs = read_results(sub / RESULTS_FILE)[0]
            else:
                again = resume and (sub / RUN_FILE).is_file()
                attrs = shear(sc, sub, force=force or resume, verbose=verbose,
                              command_line=command_line, checkpoint_every=checkpoint_every,
                              resume=again).attrs
        except Interrupted as exc:  # point at the table, which resumes this run and the rest
            raise Interrupted(str(exc).replace(_resume_hint(sub), _resume_hint(root)),
                              exc.signum, exc.step) from None
        for line in report_lines(sc, attrs):
            echo(line)
        done.append((sc, attrs))
    rows = table_rows(done)
    write_table(rows, root / "table1")
    echo(format_table(rows))
    return rows, root
