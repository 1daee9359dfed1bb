"""Pictures of a run: ``pyspam movie``, an animation of a free expansion from its dump.

One movie frame per dumped frame. On the left, the panels of the paper's Fig. 1 for that frame:
the particles, or a grid field drawn as the paper draws it (white where the field is above its box
average, black below); on the right, the run's entropy curves (Fig. 3, from its ``results.h5``)
drawn up to that frame's time, so that they grow while the gas expands. The grid fields are those
of paper Sec. IV, from :func:`pyspam.fields.grid_fields` on a periodic grid of ``grid`` spacing::

    density           rho_g = m sum_i w_ig
    comoving-energy   k_g = [(rho v.v)_g - |(rho v)_g|^2 / rho_g] / 2     (0 where rho_g = 0)

``all`` draws the three panels side by side. For a gas that is not the ideal gas (its entropies
NaN in ``results.h5``) the right panel shows the internal, comoving and directed kinetic energies
per particle instead, as ``entropy.png`` does. A hexagonal cell is drawn as the rectangle that
holds it twice (:func:`pyspam.fields.hex_as_rectangle`). Reduced units throughout.

A GIF is written through matplotlib's ``PillowWriter``, an MP4 (H.264) through matplotlib's
``FFMpegWriter`` driving the ffmpeg binary that ``imageio-ffmpeg`` ships, under a temporary name
renamed into place when complete. This module imports matplotlib only when a movie is made.

Examples
--------
>>> from pyspam.movie import make_movie                                    # doctest: +SKIP
>>> movie = make_movie("runs/expand-L64-001", "expansion.gif", field="density")  # doctest: +SKIP
>>> movie.frames                                                            # doctest: +SKIP
41
"""

from __future__ import annotations

import argparse
import math
import os
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .cli_args import integer, number
from .errors import DumpError, OutputExistsError, ParameterError

#: what the left-hand panels can show (``all``: the three of them side by side, as in Fig. 1)
FIELDS = ("particles", "density", "comoving-energy", "all")
#: movie formats, by the output's suffix
FORMATS = (".gif", ".mp4")
DUMP_FILE = "trajectory.lammpstrj"
RESULTS_FILE = "results.h5"

_LABELS = {"particles": "particles", "density": r"density $\rho_g$",
           "comoving-energy": r"comoving kinetic energy $k_g$"}


@dataclass
class Movie:
    """What :func:`make_movie` wrote: the file, its frame count, the field and the wall time."""

    path: Path
    frames: int
    field: str
    wall: float


def check_movie_options(out, field: str = "particles", fps: float = 10.0, grid: float = 1.0,
                        dpi: int = 80, force: bool = False) -> tuple[Path, str]:
    """Refuse a bad option before anything is read or written; return ``(out, format)``.

    ``field`` one of :data:`FIELDS`; ``fps`` in (0, 100] (a GIF counts time in hundredths of a
    second); ``grid`` > 0; ``dpi`` an integer in [20, 300]; ``out`` a name ending in ``.gif`` or
    ``.mp4``, refused if it exists unless ``force``.
    """
    from .kernels import check_positive

    if field not in FIELDS:
        raise ParameterError("field", f"one of {', '.join(FIELDS)}", field)
    fps = check_positive("fps", fps)
    if fps > 100:
        raise ParameterError("fps", "a number in (0, 100] (a GIF's frames last whole hundredths "
                             "of a second)", fps)
    check_positive("grid", grid)
    if isinstance(dpi, bool) or not isinstance(dpi, (int, np.integer)) or not 20 <= dpi <= 300:
        raise ParameterError("dpi", "an integer in [20, 300]", dpi)
    out = Path(out)
    fmt = out.suffix.lower()
    if fmt not in FORMATS:
        raise ParameterError("out", "a file name ending in .gif or .mp4", str(out))
    if out.is_dir():
        raise OutputExistsError(f"out: {str(out)!r} is a directory; give a file name")
    if out.exists() and not force:
        raise OutputExistsError(f"out: {str(out)!r} exists; use --force to overwrite it")
    return out, fmt


def locate_run(run, results=None) -> tuple[Path, Path]:
    """The dump and the results file of ``run``: a run directory (its ``trajectory.lammpstrj`` and
    ``results.h5``) or a dump file with a ``results.h5`` beside it (``pyspam analyze DUMP --out
    results.h5`` makes one for any dump), or the ``results`` file given."""
    run = Path(run)
    if run.is_dir():
        dump = run / DUMP_FILE
        if not dump.is_file():
            raise DumpError(f"run: {str(run)!r} holds no {DUMP_FILE} (a shear run dumps only with "
                            "--dump, and has no entropies to show)")
    elif run.is_file():
        dump = run
    else:
        raise ParameterError("run", "a run directory (with trajectory.lammpstrj and results.h5) "
                             "or a dump file", str(run))
    results = dump.parent / RESULTS_FILE if results is None else Path(results)
    if not results.is_file():
        raise DumpError(f"run: no {RESULTS_FILE} beside {str(dump)!r}; make it with: pyspam analyze "
                        f"{dump} --out {results}")
    return dump, results


def _read_run(dump: Path, results: Path):
    """The run's attributes and series and its dump as a Universe, checked against each other."""
    from .analysis import open_dump
    from .results import read_results

    try:
        attrs, series = read_results(results)
    except (OSError, KeyError) as exc:
        raise DumpError(f"run: cannot read {str(results)!r} as a pyspam results file "
                        f"({' '.join(str(exc).split())})") from None
    if "S_lag" not in series or "t_over_tau" not in series:
        raise DumpError(f"run: {str(results)!r} is not a free expansion's results (no S_lag "
                        "series); the movie draws expansions")
    dim = int(attrs.get("dim", 2))
    if dim != 2:
        raise ParameterError("run", "a 2D run (the movie draws the xy plane)", f"a {dim}D run")
    universe = open_dump(dump, dt=float(attrs.get("dt", 1.0)))
    if not universe.trajectory.ts.has_velocities:
        raise DumpError(f"dump: {str(dump)!r} has no velocities (the movie needs vx, vy)")
    n_frames, n_series = universe.trajectory.n_frames, len(series["S_lag"])
    if n_frames != n_series or universe.atoms.n_atoms != int(attrs.get("N", -1)):
        raise DumpError(f"run: {str(dump)!r} ({n_frames} frames of {universe.atoms.n_atoms} "
                        f"atoms) does not match {str(results)!r} ({n_series} frames of "
                        f"{attrs.get('N')} atoms); re-run pyspam analyze on the dump")
    return attrs, series, universe


def frame_fields(x, v, box, tilt: float, kernel, grid: float, m: float = 1.0) -> dict:
    """The Fig. 1 fields of one frame, in the box's own coordinates.

    Parameters
    ----------
    x, v : ndarray, shape (N, 2)
        Positions relative to the box's lower corner and velocities.
    box : array_like, shape (2,)
        Periodic sides ``(lx, ly)``; a 60-degree hexagonal cell with ``tilt`` = lx/2 is drawn as
        the rectangle ``(lx, 2 ly)`` that holds it twice (every particle twice).
    kernel : Lucy
        The 2D kernel the run used.
    grid : float
        Grid spacing of the fields.

    Returns
    -------
    dict
        ``x`` (N or 2N, 2) wrapped positions, ``extent`` (lx, ly) of the drawn rectangle,
        ``density`` rho_g and ``comoving-energy`` k_g, each (nx, ny), per unit area.
    """
    from .fields import grid_fields, hex_as_rectangle, wrap

    x = np.asarray(x, dtype=np.float64)[:, :2]
    v = np.asarray(v, dtype=np.float64)[:, :2]
    box = np.asarray(box, dtype=np.float64)[:2]
    if tilt:
        x, box = hex_as_rectangle(x, box, tilt)
        v = np.concatenate([v, v])
    else:
        x = wrap(x, box)
    g = grid_fields(x, v, box, kernel, grid, m)
    rho = g["rho"]
    with np.errstate(invalid="ignore", divide="ignore"):
        flow2 = np.where(rho > 0, np.einsum("ijk,ijk->ij", g["rho_v"], g["rho_v"]) / rho, 0.0)
    k = 0.5 * np.maximum(g["rho_v2"] - flow2, 0.0)
    return {"x": x, "extent": box, "density": rho, "comoving-energy": k}


def _curves(series: dict, n: int):
    """The right-hand panel's curves: ``(label, y, style)`` and the y-axis label; the entropies of
    the ideal gas, or the energies per particle of any other gas (NaN entropies)."""
    t = np.asarray(series["t_over_tau"], dtype=np.float64)
    if np.all(np.isnan(series["S_lag"])):
        e_int, k_lab, k_com = (np.asarray(series[k], dtype=np.float64) / n
                               for k in ("E_internal", "K_lab", "K_comoving"))
        return t, [("internal", e_int, "-"), ("comoving kinetic", k_com, "-"),
                   ("directed kinetic", k_lab - k_com, "-")], "energy per particle / m c0^2"
    curves = [(r"$S_{\rm lab}$", np.asarray(series["S_lab"], dtype=np.float64), "-"),
              (r"$S_{\rm Lag}$", np.asarray(series["S_lag"], dtype=np.float64), "-")]
    if not np.all(np.isnan(series["S_grid"])):
        curves.append((r"$S_{\rm grid}$", np.asarray(series["S_grid"], dtype=np.float64), "o"))
    return t, curves, "entropy per particle / k"


def make_movie(run, out, *, field: str = "particles", fps: float = 10.0, grid: float = 1.0,
               dpi: int = 80, force: bool = False, verbose: bool = False,
               results=None) -> Movie:
    """Animate a run: one movie frame per dumped frame, Fig. 1 panels beside growing entropy curves.

    Parameters
    ----------
    run : path
        A run directory of ``pyspam expand`` (``trajectory.lammpstrj`` and ``results.h5``), or a
        dump file with the ``results.h5`` of its analysis beside it. 2D runs only.
    out : path
        The movie, ``.gif`` (Pillow) or ``.mp4`` (H.264, the ffmpeg of imageio-ffmpeg).
    field : str
        One of :data:`FIELDS`: ``particles`` (default), ``density`` (rho_g),
        ``comoving-energy`` (k_g), or ``all`` three.
    fps : float
        Movie frames per second, in (0, 100].
    grid : float
        Grid spacing of the fields, in lattice spacings (default 1).
    dpi : int
        Pixels per inch of the figure (the movie's size; default 80).
    force : bool
        Overwrite an existing ``out``.
    verbose : bool
        Show a progress bar (MDAnalysis's, over the frames) on stderr.
    results : path, optional
        The dump's results file, if not the ``results.h5`` beside it.

    Returns
    -------
    Movie
        ``path``, ``frames`` (the number of dumped frames), ``field``, ``wall`` (seconds).

    Raises
    ------
    ParameterError
        A bad option (checked before anything is read or written).
    OutputExistsError
        ``out`` exists and ``force`` is not given.
    DumpError
        No dump or results file, a dump without the columns it needs, or a dump and results file
        that do not match.

    Examples
    --------
    >>> make_movie("runs/expand-L64-001", "density.mp4", field="density")  # doctest: +SKIP
    """
    t0 = time.perf_counter()
    out, fmt = check_movie_options(out, field, fps, grid, dpi, force)
    dump, results = locate_run(run, results)
    attrs, series, universe = _read_run(dump, results)

    import matplotlib

    from . import plots  # noqa: F401  (selects the Agg backend)
    from .kernels import Lucy
    from matplotlib.animation import FFMpegWriter, PillowWriter
    from matplotlib.colors import BoundaryNorm, ListedColormap
    from matplotlib.figure import Figure
    from MDAnalysis.lib.log import ProgressBar

    kernel = Lucy(float(attrs["h"]), 2)
    m = float(attrs.get("m", 1.0))
    n = universe.atoms.n_atoms
    panels = list(FIELDS[:3]) if field == "all" else [field]

    width = 3.0 * len(panels) + 3.8  # inches
    fig = Figure(figsize=(width, 3.4), dpi=dpi)
    axes = fig.subplots(1, len(panels) + 1,
                        gridspec_kw={"width_ratios": [1.0] * len(panels) + [1.25]})
    # fixed margins in inches: 0.65 on the right for the entropy axis's ticks and label
    fig.subplots_adjust(left=0.15 / width, right=1 - 0.65 / width, bottom=0.16, top=0.84,
                        wspace=0.12)
    ax_s = axes[-1]
    t, curves, ylabel = _curves(series, n)
    lines = [ax_s.plot([], [], style, ms=3, label=label)[0] for label, _, style in curves]
    finite = np.concatenate([y[np.isfinite(y)] for _, y, _ in curves] or [np.zeros(1)])
    lo, hi = (float(finite.min()), float(finite.max())) if finite.size else (0.0, 1.0)
    if not np.all(np.isnan(series["S_lag"])):  # the ln 4 of a gas expanding into 4 times its area
        top = float(series["S_lag"][0]) + math.log(4.0)
        ax_s.axhline(top, color="0.6", lw=0.8, ls="--", label=r"$S_{\rm Lag}(0) + \ln 4$")
        lo, hi = min(lo, top), max(hi, top)
    pad = 0.06 * (hi - lo or 1.0)
    ax_s.set_xlim(float(np.nanmin(t)), float(np.nanmax(t)) or 1.0)
    ax_s.set_ylim(lo - pad, hi + pad)
    ax_s.set_xlabel(r"$t/\tau$")
    ax_s.set_ylabel(ylabel, fontsize=8)
    ax_s.yaxis.set_label_position("right")
    ax_s.yaxis.tick_right()
    ax_s.tick_params(labelsize=7)
    ax_s.legend(frameon=False, fontsize=7, loc="lower right")
    cell = "hexagonal cell drawn twice, " if float(attrs.get("box_tilt", 0.0) or 0.0) else ""
    fig.suptitle(f"free expansion, N = {n}, h = {kernel.h:g}: {cell}white above the box average",
                 fontsize=9)
    time_text = ax_s.set_title("", fontsize=8)  # the frame's time, above the curves

    two_tone = ListedColormap(["black", "white"])
    norm = BoundaryNorm([-np.inf, 0.0, np.inf], 2)
    artists = {}
    ms = min(8.0, max(0.2, 2.0e3 / n))  # marker area in points^2: readable at any N

    def draw(k: int) -> None:
        ts = universe.trajectory[k]
        a, b, _, _, _, gamma = (float(d) for d in ts.dimensions)
        g = math.radians(gamma)
        box = (a, b) if gamma == 90.0 else (a, b * math.sin(g))
        tilt = 0.0 if gamma == 90.0 else b * math.cos(g)
        f = frame_fields(universe.atoms.positions, universe.atoms.velocities, box, tilt, kernel,
                         grid, m)
        ex, ey = f["extent"]
        for ax, name in zip(axes, panels):
            if name == "particles":
                xy = f["x"] - f["extent"] / 2
                if name not in artists:
                    ax.set_facecolor("white")
                    artists[name] = ax.scatter(xy[:, 0], xy[:, 1], s=ms, c="k", marker="o",
                                               lw=0)
                else:
                    artists[name].set_offsets(xy)
            else:
                data = (f[name] - float(np.mean(f[name]))).T
                if name not in artists:
                    artists[name] = ax.imshow(data, origin="lower", cmap=two_tone, norm=norm,
                                              extent=(-ex / 2, ex / 2, -ey / 2, ey / 2),
                                              interpolation="bilinear",
                                              interpolation_stage="data")
                else:
                    artists[name].set_data(data)
            if k == 0:
                ax.set_xlim(-ex / 2, ex / 2)
                ax.set_ylim(-ey / 2, ey / 2)
                ax.set_aspect("equal")
                ax.set_xticks([])
                ax.set_yticks([])
                ax.set_title(_LABELS[name], fontsize=8)
        for line, (_, y, _) in zip(lines, curves):
            line.set_data(t[:k + 1], y[:k + 1])
        time_text.set_text(rf"$t/\tau$ = {t[k]:.3f}   (frame {k + 1} of {len(t)})")

    tmp = out.with_name(f".{out.stem}.{os.getpid()}.tmp{fmt}")
    out.parent.mkdir(parents=True, exist_ok=True)
    if fmt == ".gif":
        writer = PillowWriter(fps=fps)
        context = matplotlib.rc_context()
    else:
        import imageio_ffmpeg

        writer = FFMpegWriter(fps=fps, codec="libx264", extra_args=["-pix_fmt", "yuv420p"])
        context = matplotlib.rc_context({"animation.ffmpeg_path": imageio_ffmpeg.get_ffmpeg_exe()})
    frames = len(t)
    bar = ProgressBar(total=frames, desc=f"movie {field} ({fmt[1:]})", unit="frame",
                      disable=not verbose)
    try:
        with context, writer.saving(fig, str(tmp), dpi):
            for k in range(frames):
                draw(k)
                writer.grab_frame()
                bar.update(1)
        os.replace(tmp, out)
    finally:
        bar.close()
        if tmp.exists():
            tmp.unlink()
    return Movie(out, frames, field, time.perf_counter() - t0)


def add_movie_parser(subparsers) -> argparse.ArgumentParser:
    """``pyspam movie``: add its parser to ``pyspam``'s subparsers; return the new parser."""
    p = subparsers.add_parser(
        "movie", help="animate a run: Fig. 1 panels beside the entropy curves, GIF or MP4",
        description="An animation of a free expansion from its dump, one movie frame per dumped "
        "frame: the particles or a grid field of paper Fig. 1 (white above the box average, "
        "black below) beside the entropy curves of results.h5 growing with time. GIF through "
        "Pillow, MP4 through the ffmpeg that imageio-ffmpeg ships.")
    p.add_argument("run_path", metavar="RUN",  # not "run": that names the command's runner
                   help="a run directory (trajectory.lammpstrj and results.h5), or a dump file "
                   "with its results.h5 beside it")
    p.add_argument("--field", default="particles", metavar="|".join(FIELDS),
                   help="what the left panel shows: particles (default), density rho_g, "
                   "comoving-energy k_g (the comoving kinetic-energy density), or all three")
    p.add_argument("--fps", type=number, default=10.0, help="frames per second (default 10)")
    p.add_argument("--grid", type=number, default=1.0, metavar="SPACING",
                   help="grid spacing of the fields (default 1)")
    p.add_argument("--dpi", type=integer, default=80,
                   help="pixels per inch, the movie's size (default 80)")
    p.add_argument("--out", required=True, metavar="FILE.gif|FILE.mp4",
                   help="the movie to write (.gif or .mp4)")
    p.add_argument("--force", action="store_true", help="overwrite an existing movie")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    return p
