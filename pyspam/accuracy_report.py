"""Benchmark layer: the accuracy study's outputs and its pipeline (:func:`run_accuracy`) and
command-line wiring (``pyspam bench accuracy``); the measurements are :mod:`pyspam.accuracy`.

Outputs: ``accuracy.csv``, ``orders.csv``, ``recommendations.csv`` (atomic CSV writes),
``machine.txt`` (machine, versions, the study's configuration and reference) and ``accuracy.png``
(work-precision panels).
"""

from __future__ import annotations

import csv
import dataclasses
import datetime
import math
import os
import platform
import sys
import tempfile
import time
from pathlib import Path

from .accuracy import (COLUMNS, CSV_FILE, DEFAULT_DT, DEFAULT_METHOD, MACHINE_FILE, ORDER_COLUMNS,
                       ORDERS_FILE, OUTPUTS, PLOT_FILE, RECOMMENDATIONS_FILE, AccuracyConfig,
                       Reference, fit_orders, full_config, make_reference, measure, method_spec,
                       quick_config, recommendations)
from .errors import OutputExistsError


def _fmt(value) -> str:
    if isinstance(value, float):
        return "nan" if math.isnan(value) else f"{value:.6g}"
    return str(value)


def _write_csv(path: Path, columns, rows) -> None:
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    with open(tmp, "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(columns)
        for r in rows:
            w.writerow([_fmt(r[c]) for c in columns])
    os.replace(tmp, path)


def read_csv(path) -> list[dict]:
    """Rows of an ``accuracy.csv`` (or ``orders.csv``) with numbers as floats or ints."""
    def conv(v):
        for f in (int, float):
            try:
                return f(v)
            except ValueError:
                pass
        return v

    with open(path, newline="") as fh:
        return [{k: conv(v) for k, v in r.items()} for r in csv.DictReader(fh)]


def machine_info() -> dict:
    """Machine and versions: :func:`pyspam.runs.versions` plus platform facts."""
    from .runs import versions

    info = {"hostname": platform.node(), "machine": platform.machine(),
            "processor": platform.processor() or "unknown", "cpu_count": os.cpu_count(),
            "platform": platform.platform(), "python": sys.version.split()[0],
            "OMP_NUM_THREADS": os.environ.get("OMP_NUM_THREADS", "unset")}
    try:
        with open("/proc/cpuinfo") as fh:
            names = [ln.split(":", 1)[1].strip() for ln in fh if ln.startswith("model name")]
        if names:
            info["cpu_model"] = names[0]
    except OSError:
        pass
    if hasattr(os, "getloadavg"):
        info["load_average_at_start"] = " ".join(f"{x:.2f}" for x in os.getloadavg())
    info.update(versions())
    return info


def _write_machine(path: Path, info: dict, config: AccuracyConfig, ref: Reference,
                   command: str, wall_total: float) -> None:
    lines = [f"# pyspam accuracy study, {datetime.datetime.now().isoformat(timespec='seconds')}",
             f"command: {command}", ""]
    lines += ["[machine and versions]"] + [f"{k}: {v}" for k, v in info.items()] + [""]
    lines += ["[study]"]
    for f in dataclasses.fields(config):
        v = getattr(config, f.name)
        if f.name == "dts":
            v = " ".join(f"{d:g}" for d in v)
        elif f.name == "methods":
            v = " ".join(v)
        lines.append(f"{f.name}: {v}")
    scene = config.scene()
    lines += [f"N: {scene.n}", f"tau: {scene.tau:g}", f"t_end: {config.t_end:g}",
              f"lyapunov_exponent_times_position_time: {0.08 * config.position_time:.2g} "
              "(exponent about 0.08 measured by pyspam validate)", ""]
    lines += ["[reference]", f"method: numpy-rk4 at dt = {ref.dt:g}, checked against "
              f"dt = {2 * ref.dt:g}"]
    lines += [f"estimate_{k}: {v:.3g}" for k, v in ref.estimate.items()]
    lines += [f"wall_s_dt_{dt:g}: {w:.3g}" for dt, w in ref.wall_s.items()]
    lines += ["", f"wall_total_s: {wall_total:.1f}", ""]
    path.write_text("\n".join(lines))


def plot_work_precision(rows, path, title: str = "", position_time: float | None = None) -> Path:
    """Three panels (entropy, position, energy error) of log error against log wall time, one line
    per method over its ok rows (ordered by dt; failed rows are not drawn)."""
    from .plots import save_figure  # selects the Agg backend first

    import matplotlib.pyplot as plt

    path = Path(path)
    keys = (("entropy_error", r"max $|S_{\rm Lag} - S_{\rm Lag}^{\rm ref}|$"),
            ("position_error", r"max$_i |x_i - x_i^{\rm ref}|$ at $t = $"
             + ("$t_p$" if position_time is None else f"{position_time:g}")),
            ("energy_error", r"max $|E(t)/E(0) - 1|$"))
    methods = list(dict.fromkeys(r["method"] for r in rows))
    markers = "osD^vx*+"
    fig, axes = plt.subplots(1, 3, figsize=(12, 4.2), dpi=80)
    for ax, (key, label) in zip(axes, keys):
        for n, m in enumerate(methods):
            pts = sorted((r["dt"], r["wall_s"], r[key]) for r in rows if r["method"] == m
                         and r["status"] == "ok" and math.isfinite(r["wall_s"])
                         and math.isfinite(r[key]) and r[key] > 0)
            if not pts:
                continue
            _, w, e = zip(*pts)
            ax.loglog(w, e, marker=markers[n % len(markers)], ms=4, lw=1, label=m)
            if m == DEFAULT_METHOD and key == "entropy_error":
                for d, wi, ei in pts:
                    ax.annotate(f"{d:g}", (wi, ei), fontsize=6, xytext=(3, 3),
                                textcoords="offset points")
        ax.set_xlabel("wall time (s, minimum of repeats)")
        ax.set_ylabel(label)
        ax.grid(True, which="major", lw=0.3)
    axes[0].legend(fontsize=7, frameon=False)
    axes[0].set_title("labels: dt of " + DEFAULT_METHOD, fontsize=7)
    fig.suptitle(title, fontsize=9)
    fig.tight_layout()
    return save_figure(fig, path)


def format_rows(rows) -> str:
    lines = [f"{'method':<34} {'dt':>8} {'wall_s':>8} {'setup_s':>7} {'position':>9} "
             f"{'energy':>9} {'S_lag':>9}  status"]
    for r in rows:
        lines.append(f"{r['method']:<34} {r['dt']:8.5g} {r['wall_s']:8.3g} {r['setup_s']:7.2g} "
                     f"{r['position_error']:9.2e} {r['energy_error']:9.2e} "
                     f"{r['entropy_error']:9.2e}  {r['status']}")
    return "\n".join(lines)


def format_summary(result: dict) -> str:
    """The orders, the reference's error estimate and the recommendations as text."""
    ref = result["reference"]
    lines = [f"reference: numpy-rk4 dt = {ref['dt']:g}; error estimate from halving: position "
             f"{ref['estimate']['position_error']:.2g}, S_lag {ref['estimate']['entropy_error']:.2g}"
             f"; own energy error {ref['estimate']['energy_error']:.2g}", "",
             f"{'method':<34} {'order':>6} {'fit dt range':>17} {'energy':>7} {'S_lag':>7}"]
    for o in result["orders"]:
        lines.append(f"{o['method']:<34} {o['order']:6.2f} {o['fit_dt_min']:8.4g}-"
                     f"{o['fit_dt_max']:<8.4g} {o['order_energy']:7.2f} {o['order_entropy']:7.2f}")
    lines += ["", f"cheapest way to a target S_lag error (ratio: wall time / "
              f"{DEFAULT_METHOD} at dt {DEFAULT_DT:g}):"]
    for p in result["recommendations"]:
        if p["best"]:
            lines.append(f"  {p['target']:g}: {p['method']} dt {p['dt']:g} (error {p['error']:.2g},"
                         f" {p['wall_s']:.3g} s, ratio {p['ratio_to_default']:.2g})")
    return "\n".join(lines)


# --------------------------------------------------------------------------------------------------
# the study


def run_accuracy(out, quick: bool = False, progress=print, *, config: AccuracyConfig | None = None,
                 force: bool = False, command: str = "") -> dict:
    """Run the work-precision study and write its outputs into ``out``.

    Parameters
    ----------
    out : path
        Output directory (created); refused if it already holds a study, unless ``force``.
    quick : bool
        Use :func:`quick_config` instead of :func:`full_config` (ignored if ``config`` is given).
    progress : callable
        Called with one line of text per run.
    config : AccuracyConfig, optional
        An explicit configuration (tests use a tiny one).
    force : bool
        Overwrite the outputs of a previous study.
    command : str
        The command line, recorded in ``machine.txt``.

    Returns
    -------
    dict
        ``rows`` (one dict per (method, dt), the columns of :data:`COLUMNS`), ``orders``
        (:func:`fit_orders`), ``reference`` (``dt``, ``estimate``, ``wall_s``),
        ``recommendations`` (:func:`recommendations`), ``config``, ``machine``, ``files`` (name ->
        path) and ``wall_total`` (seconds).
    """
    t0 = time.perf_counter()
    config = config or (quick_config() if quick else full_config())
    progress = progress or (lambda msg: None)
    out = Path(out)
    if out.exists() and not out.is_dir():
        raise OutputExistsError(f"out: {str(out)!r} exists and is not a directory")
    found = [f for f in OUTPUTS if (out / f).exists()]
    if found and not force:
        raise OutputExistsError(f"out: {str(out)!r} already holds a study ({', '.join(found)}); "
                                "use --force to overwrite it or choose another --out")
    out.mkdir(parents=True, exist_ok=True)
    info = machine_info()
    scene = config.scene()
    kernel, state = scene.kernel, scene.initial_state()
    progress(f"accuracy study: N = {scene.n}, h = {scene.h:g}, t_end = {config.t_end:g} "
             f"({config.t_end_tau:g} tau), {len(config.methods)} methods x {len(config.dts)} dts, "
             f"{config.repeats} repeat(s)")
    ref = make_reference(config, state, kernel, progress)
    progress(f"reference error estimate: position {ref.estimate['position_error']:.2g}, "
             f"S_lag {ref.estimate['entropy_error']:.2g}")
    rows = []
    total = len(config.methods) * len(config.dts)
    with tempfile.TemporaryDirectory(prefix="pyspam-accuracy-") as tmp:
        for mname in config.methods:
            spec = method_spec(mname, kernel)
            for dt in config.dts:
                work = Path(tmp) / f"{mname}-{dt:g}"
                row = measure(spec, dt, config, state, kernel, ref, work)
                rows.append(row)
                progress(f"[{len(rows):3d}/{total}] {mname} dt = {dt:g}: {row['status']}, wall "
                         f"{row['wall_s']:.3g} s, position {row['position_error']:.2g}, energy "
                         f"{row['energy_error']:.2g}, S_lag {row['entropy_error']:.2g}")
    orders = fit_orders(rows, config.methods, ref, config.asymptotic_dt_max)
    recs = recommendations(rows)
    files = {"csv": out / CSV_FILE, "orders": out / ORDERS_FILE, "png": out / PLOT_FILE,
             "machine": out / MACHINE_FILE, "recommendations": out / RECOMMENDATIONS_FILE}
    _write_csv(files["csv"], COLUMNS, rows)
    _write_csv(files["orders"], ORDER_COLUMNS, orders)
    _write_csv(files["recommendations"], ("target", "method", "dt", "error", "wall_s",
                                          "ratio_to_default", "best"), recs)
    plot_work_precision(rows, files["png"], f"free expansion, N = {scene.n}, h = {scene.h:g}, "
                        f"to t = {config.t_end:g} ({config.t_end_tau:g} tau); reference numpy-rk4 "
                        f"dt = {ref.dt:g}", config.position_time)
    wall_total = time.perf_counter() - t0
    _write_machine(files["machine"], info, config, ref, command or "pyspam.accuracy.run_accuracy",
                   wall_total)
    return {"rows": rows, "orders": orders, "recommendations": recs,
            "reference": {"dt": ref.dt, "estimate": ref.estimate, "wall_s": ref.wall_s},
            "config": config, "machine": info, "files": files, "wall_total": wall_total}


# --------------------------------------------------------------------------------------------------
# command line wiring (``pyspam bench accuracy``; the parser lives in cli.py)


def add_accuracy_parser(subparsers):
    """Add the ``accuracy`` command to an argparse ``subparsers`` object (e.g. of ``pyspam
    bench``); returns the new parser. Its arguments are ``--quick``, ``--out DIR``, ``--force``."""
    p = subparsers.add_parser(
        "accuracy", help="error against run time of every method, over a dt sweep",
        description="Work-precision study of the free expansion: every method (LAMMPS tables and "
        "lepton, numpy Verlet and RK4) over a geometric dt sweep against a tight RK4 reference; "
        "writes accuracy.csv, orders.csv, recommendations.csv, machine.txt and accuracy.png.")
    p.add_argument("--quick", action="store_true",
                   help="small system, few time steps, one repeat (under two minutes)")
    p.add_argument("--out", required=True, metavar="DIR", help="output directory")
    p.add_argument("--force", action="store_true", help="overwrite a previous study in DIR")
    p.add_argument("--quiet", action="store_true", help="no progress lines on stderr")
    return p


def accuracy_main(args, command_line: str | None = None) -> int:
    """Run the study for parsed ``args`` (``quick``, ``out``, ``force``); progress on stderr, the
    table and summary on stdout. ``command_line`` is recorded in ``machine.txt`` (default: built
    from ``sys.argv``). Returns 0, or 1 if the reference's error estimate is not below every
    method's error (the study could not resolve them). PyspamErrors propagate (the command line
    turns them into one line and an exit status)."""
    import shlex

    if command_line is None:
        command_line = shlex.join(["pyspam", *sys.argv[1:]])
    result = run_accuracy(args.out, quick=bool(getattr(args, "quick", False)),
                          progress=(lambda msg: None) if getattr(args, "quiet", False)
                          else (lambda msg: print(msg, file=sys.stderr, flush=True)),
                          force=bool(getattr(args, "force", False)), command=command_line)
    print(format_rows(result["rows"]))
    print()
    print(format_summary(result))
    print(f"\nwrote {', '.join(str(p) for p in result['files'].values())} "
          f"({result['wall_total']:.0f} s)")
    return 0 if reference_resolves(result) else 1


def reference_resolves(result: dict) -> bool:
    """Is the reference's error estimate below the smallest measured error of every method, for
    position and S_Lag?"""
    est = result["reference"]["estimate"]
    for key in ("position_error", "entropy_error"):
        errs = [r[key] for r in result["rows"] if r["status"] == "ok" and math.isfinite(r[key])]
        if errs and not est[key] < min(errs):
            return False
    return True
