"""Shared helpers of the figure and claim scripts in ``analysis/`` (not a library module).

Each script builds a :class:`pyspam.scenes.FreeExpansion`, runs it through
:func:`pyspam.runs.expand` (LAMMPS, velocity Verlet, the embedded Lucy table) into a run directory
named by its parameters under ``--runs`` (default ``runs/analysis/``, git-ignored), or, with
``--reuse``, reads the run directory a previous script left there. Scripts share run directories:
``fig3_entropy.py`` makes the N = 16384 run that ``fig1_snapshots.py`` and ``claims.py`` reuse.

Outputs (PNG, CSV, markdown, JSON with the key numbers) go to ``--out`` (default
``analysis/figures/``). Entropies are per particle in units of k; ``LN4`` is the thermodynamic rise
of a fourfold free expansion of an ideal gas (paper Sec. III).
"""

from __future__ import annotations

import argparse
import csv
import json
import math
import os
import shlex
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
DEFAULT_OUT = REPO / "analysis" / "figures"
DEFAULT_RUNS = REPO / "runs" / "analysis"
QUICK_OUT = DEFAULT_RUNS / "quick-figures"
LN4 = math.log(4.0)
#: "final" values are means over the last quarter of a run (t >= 1.5 tau for a 2 tau run)
FINAL_FRACTION = 0.25
#: parameters a reused run must match
MATCH = ("side", "h", "dt", "t_end_tau", "frames", "seed", "grid_spacing", "energy_per_particle")


def parser(description: str) -> argparse.ArgumentParser:
    """The options every script takes: --quick, --out, --runs, --reuse, --verbose."""
    p = argparse.ArgumentParser(description=description,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--quick", action="store_true",
                   help="small N: seconds to a minute (what the test suite runs)")
    p.add_argument("--out", type=Path, default=None,
                   help=f"directory for figures and tables (default {DEFAULT_OUT.relative_to(REPO)}; "
                        f"with --quick {QUICK_OUT.relative_to(REPO)}, so that a quick run never "
                        "replaces the committed figures)")
    p.add_argument("--runs", type=Path, default=DEFAULT_RUNS,
                   help=f"directory of run directories (default {DEFAULT_RUNS.relative_to(REPO)})")
    p.add_argument("--reuse", action="store_true",
                   help="reuse a run directory with the same parameters if it holds a complete run")
    p.add_argument("--verbose", action="store_true", help="progress bars")
    return p


def parse_args(p: argparse.ArgumentParser, argv=None) -> argparse.Namespace:
    """Parse, and fill in the default --out (which depends on --quick)."""
    args = p.parse_args(argv)
    if args.out is None:
        args.out = QUICK_OUT if args.quick else DEFAULT_OUT
    return args


def command_line() -> str:
    return " ".join(shlex.quote(a) for a in ["python", os.path.relpath(sys.argv[0], REPO),
                                             *sys.argv[1:]])


def cell_of(scene_or_attrs) -> str:
    """The periodic cell of a scene or a results file: "square" unless it says otherwise (the
    ``cell`` parameter is pending in the library; see ``hex_vs_square.py``)."""
    if isinstance(scene_or_attrs, dict):
        return str(scene_or_attrs.get("cell", "square"))
    return str(getattr(scene_or_attrs, "cell", "square"))


def run_name(scene) -> str:
    grid = "off" if scene.grid is None else f"{scene.grid:g}"
    cell = cell_of(scene)
    return (f"expand-L{scene.side}-h{scene.h:g}-t{scene.t_end:g}-f{scene.frames}-s{scene.seed}"
            f"-g{grid}-dt{scene.dt:g}" + ("" if cell == "square" else f"-{cell}"))


@dataclass
class Run:
    """One free-expansion run: its scene, directory, results attributes and series."""

    scene: object
    run_dir: Path
    attrs: dict
    series: dict
    reused: bool

    @property
    def dump(self) -> Path:
        from pyspam.lammps_engine import DUMP_FILE

        return self.run_dir / DUMP_FILE


def _matches(attrs: dict, scene) -> bool:
    want = scene.parameters()
    for k in MATCH:
        a, b = attrs.get(k), want.get(k)
        if isinstance(b, float) or isinstance(a, float):
            try:
                if not math.isclose(float(a), float(b), rel_tol=1e-12):
                    return False
            except (TypeError, ValueError):
                return False
        elif str(a) != str(b):
            return False
    if cell_of(attrs) != cell_of(scene):
        return False
    return bool(attrs.get("complete", False))


def get_run(scene, runs_dir: Path, reuse: bool, verbose: bool = False, log=print) -> Run:
    """Run ``scene`` (LAMMPS) into ``runs_dir/<name>``, or read it back if ``reuse`` and it is there.

    A run directory is reused only if its ``results.h5`` says the run completed with the same
    parameters (:data:`MATCH`) and its dump is still there; otherwise the run is made (again),
    overwriting the directory.
    """
    from pyspam.results import read_results
    from pyspam.runs import RESULTS_FILE, expand

    run_dir = Path(runs_dir) / run_name(scene)
    res = run_dir / RESULTS_FILE
    if reuse and res.is_file():
        attrs, series = read_results(res)
        run = Run(scene, run_dir, attrs, series, True)
        if _matches(attrs, scene) and run.dump.is_file():
            log(f"  reused {run_dir} (N = {scene.n}, h = {scene.h:g}; made in "
                f"{attrs['wall_total']:.0f} s)")
            return run
    t0 = time.perf_counter()
    log(f"  running N = {scene.n}, h = {scene.h:g}, t = {scene.t_end:g} tau, {scene.steps} steps "
        f"-> {run_dir}")
    rep = expand(scene, run_dir, force=True, verbose=verbose, command_line=command_line())
    log(f"    done in {time.perf_counter() - t0:.1f} s (MD {rep.attrs['wall_md']:.1f} s, analysis "
        f"{rep.attrs['wall_analysis']:.1f} s)")
    return Run(scene, run_dir, rep.attrs, rep.series, False)


def crossing_time(t, s, level: float) -> float:
    """First time at which ``s`` reaches ``level`` (linear interpolation between frames)."""
    t, s = np.asarray(t, float), np.asarray(s, float)
    above = np.flatnonzero(s >= level)
    if above.size == 0:
        return math.nan
    k = int(above[0])
    if k == 0:
        return float(t[0])
    return float(t[k - 1] + (level - s[k - 1]) * (t[k] - t[k - 1]) / (s[k] - s[k - 1]))


def rise(series: dict, key: str = "S_lag") -> dict:
    """Initial value, final value (mean over the last quarter of the run), the rise in k and in
    units of k ln 4, and the times (in tau) of 50% and 90% of the rise (first crossing)."""
    t, s = series["t_over_tau"], series[key]
    final = t >= t[-1] * (1.0 - FINAL_FRACTION) - 1e-12
    s0, sf = float(s[0]), float(np.mean(s[final]))
    d = sf - s0
    return {"initial": s0, "final": sf, "last": float(s[-1]), "rise": d, "rise_ln4": d / LN4,
            "t50": crossing_time(t, s, s0 + 0.5 * d), "t90": crossing_time(t, s, s0 + 0.9 * d),
            "final_std": float(np.std(s[final]))}


def value_at(series: dict, key: str, t_over_tau: float) -> float:
    """``series[key]`` at ``t_over_tau``, linearly interpolated between frames."""
    return float(np.interp(t_over_tau, series["t_over_tau"], series[key]))


def write_table(rows: list[dict], columns: list[tuple[str, str, str]], stem: Path,
                title: str, notes: str = "") -> tuple[Path, Path]:
    """Write ``rows`` as ``stem.csv`` (full precision) and ``stem.md`` (formatted).

    ``columns`` is a list of (key, header, format); format "" prints the value as it is.
    """
    stem = Path(stem)
    stem.parent.mkdir(parents=True, exist_ok=True)
    csv_path, md_path = stem.with_suffix(".csv"), stem.with_suffix(".md")
    with open(csv_path, "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow([k for k, _, _ in columns])
        for r in rows:
            w.writerow([r[k] for k, _, _ in columns])
    fmt = lambda v, f: (format(v, f) if f and isinstance(v, (int, float)) else str(v))  # noqa: E731
    lines = [f"# {title}", ""]
    if notes:
        lines += [notes, ""]
    lines.append("| " + " | ".join(h for _, h, _ in columns) + " |")
    lines.append("|" + "---|" * len(columns))
    for r in rows:
        lines.append("| " + " | ".join(fmt(r[k], f) for k, _, f in columns) + " |")
    md_path.write_text("\n".join(lines) + "\n")
    return csv_path, md_path


def save_figure(fig, path: Path, max_kb: int = 300) -> Path:
    """Save ``fig`` as a PNG (atomically) and warn if it is larger than ``max_kb``."""
    import matplotlib.pyplot as plt

    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp.png")
    fig.savefig(tmp)
    plt.close(fig)
    os.replace(tmp, path)
    kb = path.stat().st_size / 1024
    if kb > max_kb:
        print(f"warning: {path} is {kb:.0f} KB (> {max_kb} KB)", file=sys.stderr)
    return path


def rel(path) -> str:
    """``path`` relative to the repository if it lies inside it, else as it is."""
    path = Path(path).resolve()
    try:
        return str(path.relative_to(REPO))
    except ValueError:
        return str(path)


def _plain(x):
    if isinstance(x, dict):
        return {k: _plain(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_plain(v) for v in x]
    if isinstance(x, np.ndarray):
        return _plain(x.tolist())
    if isinstance(x, (np.integer,)):
        return int(x)
    if isinstance(x, (np.floating, float)):
        return None if not math.isfinite(float(x)) else float(x)
    if isinstance(x, Path):
        return str(x)
    return x


def write_json(path: Path, data: dict) -> Path:
    """The script's key numbers, for the tests and for REPRODUCTION.md (NaN written as null)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(_plain(data), indent=1) + "\n")
    return path
