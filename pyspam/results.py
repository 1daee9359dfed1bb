"""Storage layer, results: the ``results.h5`` layout, written atomically.

Layout (an interface: outside scripts read these names):

* root attributes: every parameter, N, tau, the table error, wall times, versions, the command line,
  and ``units`` (one reduced system, never converted);
* group ``series``: one 1-D dataset per quantity, one value per frame, each with a ``units``
  attribute (:data:`SERIES_UNITS`).

The file is written under a temporary name in the same directory and renamed into place, so no
reader ever sees a half-written file, and an existing file is never replaced unless asked.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from .errors import OutputExistsError

UNITS = ("reduced (LAMMPS units lj; dimension 2, or the dim attribute's): mass m = 1, length "
         "sqrt(m/rho0) = 1 (the initial lattice spacing), time m/(D rho0), D = 1; energy "
         "m D^2 rho0; entropy per particle in units of k")

SERIES_UNITS = {
    "step": "1", "time": "m/(D rho0)", "t_over_tau": "1", "S_lab": "k per particle",
    "S_lag": "k per particle", "S_grid": "k per particle", "S_gibbs": "k per particle",
    "E_total": "m D^2 rho0", "E_internal": "m D^2 rho0", "K_lab": "m D^2 rho0",
    "K_comoving": "m D^2 rho0", "E_total_md": "m D^2 rho0", "pairs_per_particle": "1",
    "energy_error": "1",
}


def _attr(value):
    if value is None:
        return "none"
    if isinstance(value, (bool, np.bool_)):
        return int(value)
    if isinstance(value, (list, tuple)):
        return np.asarray(value)
    return value


def write_results(path, attrs: dict, series: dict, *, force: bool = False,
                  units: dict | None = None, groups: dict | None = None) -> Path:
    """Write ``results.h5`` atomically.

    Parameters
    ----------
    path : path
    attrs : dict
        Root attributes (str, numbers, arrays; None is stored as ``"none"``; nested dicts are
        flattened with ``_``).
    series : dict of str -> array_like, shape (n_frames,)
    force : bool
        Replace an existing file.
    units : dict of str -> str, optional
        The units of the scene's own series (each a ``units`` attribute), beside
        :data:`SERIES_UNITS`; every series has a units attribute, ``""`` if neither names it.
    groups : dict of str -> (dict of str -> array_like, dict of str -> str), optional
        Further groups a scene writes beside ``series`` (e.g. ``lyapunov``): each a dict of
        datasets of any shape and the units of each.
    """
    import h5py  # here, not at the top: the pipeline's process writes JSON only (issue 17)

    path = Path(path)
    if path.exists() and not force:
        raise OutputExistsError(f"out: {str(path)!r} exists; use --force to overwrite it")
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    try:
        with h5py.File(tmp, "w") as f:
            f.attrs["units"] = UNITS
            for k, val in attrs.items():
                if isinstance(val, dict):
                    for k2, v2 in val.items():
                        f.attrs[f"{k}_{k2}" if not k2.startswith(k) else k2] = _attr(v2)
                else:
                    f.attrs[k] = _attr(val)
            g = f.create_group("series")
            for k, val in series.items():
                d = g.create_dataset(k, data=np.asarray(val))
                d.attrs["units"] = (units or {}).get(k, SERIES_UNITS.get(k, ""))
            for name, (data, group_units) in (groups or {}).items():
                g = f.create_group(name)
                for k, val in data.items():
                    g.create_dataset(k, data=np.asarray(val)).attrs["units"] = \
                        group_units.get(k, "")
        os.replace(tmp, path)
    finally:
        if tmp.exists():
            tmp.unlink()
    return path


def write_json_atomic(path, data: dict) -> Path:
    """Write ``data`` as JSON under a temporary name and rename it into place."""
    import json

    path = Path(path)
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    tmp.write_text(json.dumps(data, indent=1, sort_keys=True))
    os.replace(tmp, path)
    return path


def write_npz_atomic(path, **arrays) -> Path:
    """Write ``arrays`` with :func:`numpy.savez` under a temporary name and rename it into place."""
    path = Path(path)
    tmp = path.with_name(f".{path.stem}.{os.getpid()}.tmp.npz")
    np.savez(tmp, **arrays)
    os.replace(tmp, path)
    return path


def read_results(path) -> tuple[dict, dict]:
    """Return ``(attrs, series)`` of a results file as plain dicts of Python values and arrays."""
    import h5py

    with h5py.File(path, "r") as f:
        attrs = {k: (v.decode() if isinstance(v, bytes) else v) for k, v in f.attrs.items()}
        series = {k: d[()] for k, d in f["series"].items()}
    return attrs, series
