"""The dump analysis pipeline: any LAMMPS text dump -> SPAM densities, energies and entropies
-> ``results.h5``. :func:`analyze` is what ``pyspam analyze`` runs (and what redoes the analysis
of a ``pyspam expand`` run whose concurrent analysis failed)."""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np

from .errors import OutputExistsError, ParameterError
from .kernels import Lucy
from .results import write_results
from .runs import ExpandReport, versions
from .series import SERIES


def analyze(dump, out, *, h: float = 6.0, dt: float = 0.05, grid: float | None = 1.0,
            tau: float | None = None, force: bool = False, verbose: bool = False,
            command_line: str = "", backend: str = "serial", workers: int = 1,
            dim: int | None = None, eos_name: str = "ideal",
            gamma: float | None = None) -> ExpandReport:
    """Analyse any LAMMPS text dump with id, x, y, z, vx, vy, vz; write ``out`` (an HDF5 file).

    ``tau`` defaults to the box side over c0 (2L/c0 for a free-expansion box of side 2L).
    ``dim`` defaults to the dump's: 3 if its z coordinates vary, else 2 (a 3D dump is never
    analysed as 2D: ``dim=2`` is refused for it). ``eos_name`` and ``gamma`` name the gas
    (:func:`pyspam.eos.make_eos`, sound speed 1 at rho0 = 1).

    Examples
    --------
    >>> import pyspam
    >>> report = pyspam.analyze("runs/L16/trajectory.lammpstrj", "again.h5",
    ...                         h=6.0, dt=0.05)                              # doctest: +SKIP
    >>> report.attrs["N"]                                                    # doctest: +SKIP
    256
    """
    from .analysis import analyze_universe, open_dump
    from .eos import make_eos

    out = Path(out)
    if out.exists() and not force:
        raise OutputExistsError(f"out: {str(out)!r} exists; use --force to overwrite it")
    t0 = time.perf_counter()
    universe = open_dump(dump, dt=dt)
    z = universe.atoms.positions[:, 2]
    looks_3d = bool(len(z) and np.ptp(z) > 0)
    if dim is None:
        dim = 3 if looks_3d else 2
    elif dim not in (2, 3) or isinstance(dim, bool):
        raise ParameterError("dim", "2 or 3", dim)
    elif dim == 2 and looks_3d:
        raise ParameterError("dim", "3 for this dump (its z coordinates vary)", dim)
    kernel = Lucy(h, dim)
    eos = make_eos(eos_name, dim=dim, gamma=gamma)
    if tau is None:
        tau = float(universe.trajectory.ts.dimensions[0])  # box side / c0, c0 = 1
    res = analyze_universe(universe, kernel, 1.0, eos, grid, tau, verbose, backend, workers)
    series = {k: res[k] for k in SERIES}
    attrs = {"scene": "analysis of a dump", "analysis_backend": backend,
             "analysis_workers": workers, "dump": str(Path(dump).resolve()),
             "N": universe.atoms.n_atoms, "h": kernel.h, "dim": dim, "eos": eos_name,
             "eos_law": eos.describe(), "dt": dt, "tau": tau,
             "grid_spacing": "off" if grid is None else grid, "m": 1.0, "D": 1.0,
             "energy_error_max": float(np.max(np.abs(series["energy_error"]))),
             "wall_analysis": time.perf_counter() - t0, "command_line": command_line,
             **versions()}
    out.parent.mkdir(parents=True, exist_ok=True)
    path = write_results(out, attrs, series, force=force)
    return ExpandReport(None, path, attrs, series)
