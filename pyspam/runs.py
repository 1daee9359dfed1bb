"""Run pipeline: scene -> engine -> dump -> analysis -> results file -> report.

:func:`expand` is what ``pyspam expand`` runs; :func:`analyze` what ``pyspam analyze`` runs.
"""

from __future__ import annotations

import platform
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from . import __version__
from .analysis import SERIES, analyze_universe, open_dump
from .errors import LammpsError, OutputExistsError
from .kernels import Lucy
from .lammps_engine import DUMP_FILE, INPUT_FILE, LOG_FILE, run_free_expansion
from .plots import plot_entropy
from .results import write_results
from .scenes import FreeExpansion
from .table import TableSpec

RESULTS_FILE = "results.h5"
PLOT_FILE = "entropy.png"
#: files a run writes; an existing run directory holding any of them is refused without ``force``
RUN_OUTPUTS = (RESULTS_FILE, DUMP_FILE, LOG_FILE, INPUT_FILE, PLOT_FILE)


def versions() -> dict:
    import h5py
    import MDAnalysis
    import scipy

    from .lammps_engine import lammps_version

    return {"version_pyspam": __version__, "version_lammps": lammps_version(),
            "version_mdanalysis": MDAnalysis.__version__, "version_numpy": np.__version__,
            "version_scipy": scipy.__version__, "version_h5py": h5py.__version__,
            "version_python": platform.python_version()}


def new_run_dir(out, force: bool, stem: str) -> Path:
    """The run directory: ``out`` (refused if it holds a run's outputs, unless ``force``) or a new
    ``runs/<stem>-NNN`` under the working directory."""
    if out is None:
        base = Path("runs")
        k = 1
        while (base / f"{stem}-{k:03d}").exists():
            k += 1
        out = base / f"{stem}-{k:03d}"
    out = Path(out)
    if out.exists() and not out.is_dir():
        raise OutputExistsError(f"out: {str(out)!r} exists and is not a directory")
    if out.is_dir() and not force:
        found = [f for f in RUN_OUTPUTS if (out / f).exists()]
        if found:
            raise OutputExistsError(f"out: {str(out)!r} already holds a run ({', '.join(found)}); "
                                    "use --force to overwrite it or choose another --out")
    out.mkdir(parents=True, exist_ok=True)
    return out


@dataclass
class RunReport:
    run_dir: Path | None
    results_file: Path
    attrs: dict
    series: dict


def expand(scene: FreeExpansion, out=None, *, force: bool = False, verbose: bool = False,
           command_line: str = "") -> RunReport:
    """Run the free expansion with LAMMPS, analyse its dump, write ``results.h5`` and ``entropy.png``.

    Raises :class:`~pyspam.errors.OutputExistsError` before anything runs if ``out`` holds a run.
    """
    t0 = time.perf_counter()
    run_dir = new_run_dir(out, force, f"expand-L{scene.side}")
    state = scene.initial_state()
    table = TableSpec(scene.kernel, m=scene.m, D=scene.D)
    bar = None
    if verbose:
        from MDAnalysis.lib.log import ProgressBar

        bar = ProgressBar(total=scene.frames, desc="LAMMPS MD (frames)", unit="frame")
    try:
        md = run_free_expansion(run_dir, state.x, state.v, state.box_lo, state.box_hi, table=table,
                                dt=scene.dt, dump_every=scene.dump_every, frames=scene.frames,
                                progress=(lambda k, n: bar.update(1)) if bar else None)
    except LammpsError as exc:
        exc.run_dir = run_dir
        raise
    finally:
        if bar is not None:
            bar.close()
    t1 = time.perf_counter()
    universe = open_dump(run_dir / DUMP_FILE, dt=scene.dt)
    res = analyze_universe(universe, scene.kernel, scene.m, scene.D, scene.grid, scene.tau, verbose)
    t2 = time.perf_counter()
    series = {k: res[k] for k in SERIES}
    series["E_total_md"] = md.E_total
    attrs = {
        **scene.parameters(),
        "engine": "lammps", "integrator": "verlet", "pair_style": f"table {table.style} {table.n}",
        "table_style": table.style, "table_n": table.n, "table_r_inner": table.r_inner,
        "neighbour_skin": 1.0, **md.table_error,
        "E_total_initial_exact": 0.5 * scene.n * scene.rho0 * scene.D**2,
        "energy_error_max": float(np.max(np.abs(series["energy_error"]))),
        "md_energy_error_max": float(np.max(np.abs(md.energy_error))),
        "wall_md": md.wall_md, "wall_md_setup": md.wall_setup, "wall_analysis": t2 - t1,
        "command_line": command_line, **versions(), "complete": True,
    }
    attrs["wall_total"] = time.perf_counter() - t0
    path = write_results(run_dir / RESULTS_FILE, attrs, series, force=force)
    plot_entropy(series, run_dir / PLOT_FILE, f"free expansion, N = {scene.n}, h = {scene.h:g}")
    return RunReport(run_dir, path, attrs, series)


def analyze(dump, out, *, h: float = 6.0, dt: float = 0.05, grid: float | None = 1.0,
            tau: float | None = None, force: bool = False, verbose: bool = False,
            command_line: str = "") -> RunReport:
    """Analyse any LAMMPS text dump with id, x, y, z, vx, vy, vz; write ``out`` (an HDF5 file).

    ``tau`` defaults to the box side over c0 (2L/c0 for a free-expansion box of side 2L).
    """
    out = Path(out)
    if out.exists() and not force:
        raise OutputExistsError(f"out: {str(out)!r} exists; use --force to overwrite it")
    kernel = Lucy(h)
    t0 = time.perf_counter()
    universe = open_dump(dump, dt=dt)
    if tau is None:
        tau = float(universe.trajectory.ts.dimensions[0])  # box side / c0, c0 = 1
    res = analyze_universe(universe, kernel, 1.0, 1.0, grid, tau, verbose)
    series = {k: res[k] for k in SERIES}
    attrs = {"scene": "analysis of a dump", "dump": str(Path(dump).resolve()), "N": universe.atoms.n_atoms,
             "h": kernel.h, "dt": dt, "tau": tau, "grid_spacing": "off" if grid is None else grid,
             "m": 1.0, "D": 1.0, "energy_error_max": float(np.max(np.abs(series["energy_error"]))),
             "wall_analysis": time.perf_counter() - t0, "command_line": command_line, **versions()}
    out.parent.mkdir(parents=True, exist_ok=True)
    path = write_results(out, attrs, series, force=force)
    return RunReport(None, path, attrs, series)


def summary_table(series: dict, rows: int = 11) -> str:
    """A short text table of t/tau, S_lab, S_lag, S_grid and energy_error (about ``rows`` rows)."""
    n = len(series["t_over_tau"])
    idx = sorted(set(np.linspace(0, n - 1, min(rows, n)).round().astype(int).tolist()))
    lines = [f"{'t/tau':>8} {'S_lab':>10} {'S_lag':>10} {'S_grid':>10} {'energy_error':>13}"]
    for k in idx:
        lines.append(f"{series['t_over_tau'][k]:8.3f} {series['S_lab'][k]:10.5f} "
                     f"{series['S_lag'][k]:10.5f} {series['S_grid'][k]:10.5f} "
                     f"{series['energy_error'][k]:13.3e}")
    return "\n".join(lines)


def error_report(attrs: dict) -> str:
    """One line: the run's errors next to its run times."""
    parts = [f"energy error {attrs['energy_error_max']:.1e} (analysis of the float32 dump)"]
    if "md_energy_error_max" in attrs:
        parts.append(f"{attrs['md_energy_error_max']:.1e} (LAMMPS float64)")
    if "table_force_error" in attrs:
        parts.append(f"table error {attrs['table_force_error']:.1e} force, "
                     f"{attrs['table_energy_error']:.1e} energy")
    times = []
    if "wall_md" in attrs:
        times.append(f"MD {attrs['wall_md']:.1f} s")
    times.append(f"analysis {attrs['wall_analysis']:.1f} s")
    if "wall_total" in attrs:
        times.append(f"total {attrs['wall_total']:.1f} s")
    return "error: " + "; ".join(parts) + " | run time: " + ", ".join(times)
