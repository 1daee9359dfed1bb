"""Storage layer, run directories: :func:`open_run` opens what a command wrote, for reading.

A run directory (``pyspam expand``, ``pyspam shear``) holds ``run.json`` (the parameters it was
started with), ``results.h5`` (attributes and series, :mod:`pyspam.results`), usually a dump
(``trajectory.lammpstrj``) and figures (``*.png``). A results file of ``pyspam analyze`` opens the
same way. Nothing is written: a :class:`Run` only reads.

Examples
--------
>>> import pyspam                                                      # doctest: +SKIP
>>> run = pyspam.open_run("runs/expand-L64-001")                       # doctest: +SKIP
>>> run.kind, run.complete, len(run["S_lag"])                          # doctest: +SKIP
('expand', True, 41)
>>> u = run.universe                   # the trajectory, an MDAnalysis Universe  # doctest: +SKIP
"""

from __future__ import annotations

import functools
import json
from pathlib import Path

import numpy as np

from .errors import DumpError, ParameterError

RESULTS_FILE = "results.h5"
RUN_FILE = "run.json"
DUMP_FILE = "trajectory.lammpstrj"


class Run:
    """A run directory (or a results file), opened for reading.

    Use :func:`open_run` to make one.

    Attributes
    ----------
    path : Path
        The run directory (for a bare results file, the directory holding it).
    results_file : Path
        Its ``results.h5``.
    attrs : dict
        The results file's root attributes (parameters, errors, wall times, versions, units).
    series : dict of str -> ndarray, shape (n_frames,) or (n_samples,)
        Every dataset of the ``series`` group as a numpy array (``run["S_lag"]`` is
        ``run.series["S_lag"]``); their units are in :attr:`units`.
    units : dict of str -> str
        The ``units`` attribute of each series (reduced units, never converted).
    lyapunov : dict of str -> ndarray
        The ``lyapunov`` group of a ``pyspam lyapunov`` run (``exponents``, ``local``, ``h_ks``,
        ...; :mod:`pyspam.lyapunov_run`), empty for any other run.
    parameters : dict
        ``run.json``: the scene's arguments, the options and the command line it was started
        with; empty for a results file of ``pyspam analyze``.
    """

    def __init__(self, path, results_file: Path):
        import h5py

        self.path = Path(path)
        self.results_file = Path(results_file)
        try:
            with h5py.File(self.results_file, "r") as f:
                self.attrs = {k: (v.decode() if isinstance(v, bytes) else v)
                              for k, v in f.attrs.items()}
                group = f["series"]
                self.series = {k: d[()] for k, d in group.items()}
                self.units = {k: str(d.attrs.get("units", "")) for k, d in group.items()}
                # a scene's further groups (``pyspam lyapunov``: the spectrum, local exponents)
                self.lyapunov = ({k: d[()] for k, d in f["lyapunov"].items()}
                                 if "lyapunov" in f else {})
        except (OSError, KeyError) as exc:
            raise DumpError(f"run: cannot read {str(self.results_file)!r} as a pyspam results "
                            f"file ({' '.join(str(exc).split())})") from None
        spec = self.path / RUN_FILE
        self.parameters = json.loads(spec.read_text()) if spec.is_file() and \
            self.results_file.name == RESULTS_FILE else {}

    @property
    def kind(self) -> str:
        """``"expand"`` (a free expansion), ``"shear"``, ``"lyapunov"`` or ``"analysis"``
        (``pyspam analyze``)."""
        scene = self.attrs.get("scene", "")
        if scene in ("shear", "lyapunov"):
            return scene
        if scene == "free_expansion":
            return "expand"
        return "analysis"

    @property
    def complete(self) -> bool:
        """Whether the run finished (an interrupted run's ``results.h5`` holds the frames so far)."""
        return bool(self.attrs.get("complete", True))

    @property
    def n(self) -> int:
        """Number of particles N."""
        return int(self.attrs["N"])

    @property
    def dump(self) -> Path | None:
        """The trajectory dump, or None if the run wrote none (a shear run without ``--dump``)."""
        candidates = [self.path / DUMP_FILE]
        if self.kind == "analysis" and isinstance(self.attrs.get("dump"), str):
            candidates.insert(0, Path(self.attrs["dump"]))
        return next((p for p in candidates if p.is_file()), None)

    @functools.cached_property
    def universe(self):
        """The trajectory as an MDAnalysis Universe (pyspam's fast reader of the LAMMPS text dump,
        frame times ``step * dt``); :class:`~pyspam.errors.DumpError` if there is no dump."""
        from .analysis import open_dump

        if self.dump is None:
            raise DumpError(f"run: {str(self.path)!r} has no trajectory dump (a shear run dumps "
                            "only with --dump)")
        return open_dump(self.dump, dt=float(self.attrs.get("dt", 1.0)))

    @property
    def figures(self) -> dict:
        """The run's figures, name (file stem) -> path, e.g. ``{"entropy": .../entropy.png}``."""
        if self.kind == "analysis":  # a results file among other files: no figures of its own
            return {}
        return {p.stem: p for p in sorted(self.path.glob("*.png")) if not p.name.startswith(".")}

    def scene(self):
        """The scene the run was started with (:class:`~pyspam.scenes.FreeExpansion`,
        :class:`~pyspam.shear.Shear` or :class:`~pyspam.lyapunov_run.LyapunovScene`), rebuilt and
        validated from ``run.json``."""
        scene = self.parameters.get("scene")
        if not isinstance(scene, dict):
            raise ParameterError("run", "a run directory with its run.json (pyspam analyze "
                                 "writes none)", str(self.path))
        if self.kind == "shear":
            from .shear import Shear

            return Shear.from_arguments(scene)
        if self.kind == "lyapunov":
            from .lyapunov_run import LyapunovScene

            return LyapunovScene(**scene)
        from .scenes import FreeExpansion

        return FreeExpansion.from_arguments(scene)

    def summary(self) -> str:
        """The short table ``pyspam expand`` prints (t/tau, S_lab, S_lag, S_grid, energy_error)."""
        from .report import summary_table

        if "S_lag" not in self.series:
            raise ParameterError("run", "a free expansion or an analysis (this is a "
                                 f"{self.kind} run)", str(self.path))
        return summary_table(self.series, n=self.n)

    def movie(self, out, **options):
        """Animate the run (:func:`pyspam.movie.make_movie`; same options); returns the Movie."""
        from .movie import make_movie

        if self.dump is None:
            raise DumpError(f"run: {str(self.path)!r} has no trajectory dump to animate")
        return make_movie(self.dump, out, results=self.results_file, **options)

    def __getitem__(self, name: str) -> np.ndarray:
        try:
            return self.series[name]
        except KeyError:
            raise ParameterError("series", f"one of {', '.join(sorted(self.series))}",
                                 name) from None

    def __repr__(self) -> str:
        frames = len(next(iter(self.series.values()))) if self.series else 0
        state = "complete" if self.complete else "incomplete"
        return f"<pyspam Run {self.kind} {str(self.path)!r}: N = {self.attrs.get('N')}, " \
               f"{frames} rows, {state}>"


def open_run(path) -> Run:
    """Open a run directory (or a ``results.h5`` written by ``pyspam analyze``) for reading.

    Parameters
    ----------
    path : path
        A directory written by ``pyspam expand`` or ``pyspam shear`` (holding ``results.h5``), or
        a results file.

    Returns
    -------
    Run
        Parameters (``run.parameters``, ``run.attrs``), series as numpy arrays (``run.series``,
        ``run["S_lag"]``), the trajectory as an MDAnalysis Universe (``run.universe``), the
        figures (``run.figures``).

    Raises
    ------
    ParameterError
        ``path`` is neither a run directory nor a results file.
    DumpError
        The results file is not a pyspam results file.

    Examples
    --------
    >>> run = open_run("runs/expand-L64-001")                          # doctest: +SKIP
    >>> float(run["S_lag"][-1] - run["S_lag"][0])                      # doctest: +SKIP
    1.0...
    """
    p = Path(path)
    if p.is_dir():
        results = p / RESULTS_FILE
        if not results.is_file():
            what = " (it has run.json: the run stopped before its first frame was analysed)" \
                if (p / RUN_FILE).is_file() else ""
            raise ParameterError("run", f"a pyspam run directory holding {RESULTS_FILE}{what}",
                                 str(path))
        return Run(p, results)
    if p.is_file() and p.suffix in (".h5", ".hdf5"):
        return Run(p.parent, p)
    raise ParameterError("run", "a pyspam run directory or a results file (.h5)", str(path))
