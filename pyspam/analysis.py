"""Analysis layer: SPAM fields, energies and entropies of a frame, and the MDAnalysis driver.

Per frame, with Lucy's weight ``w`` (paper Secs. II and IV; sums include the self term ``j = i``)::

    rho_i   = m sum_j w_ij                          smooth-particle density
    e_i     = e(rho_i)                              internal energy per mass from the equation of
                                                    state; (D^2/2m) rho_i for the paper's P = (D^2/2m) rho^2
    <v>_i   = sum_j m w_ij v_j / rho_i              local mean velocity
    <v^2>_i = sum_j m w_ij v_j.v_j / rho_i
    S_lab   = mean_i ln[(e_i + v_i^2/2) / rho_i]                       (per particle, units of k)
    S_lag   = mean_i ln[(e_i + (<v^2>_i - |<v>_i|^2)/2) / rho_i]
    S_grid  = 1/(N m) sum_g rho_g ln{[e_g + (<v^2>_g - |<v>_g|^2)/2] / rho_g} dA
    S_gibbs = ln[(V/N)(K/N)]

with the grid fields rho_g = m sum_i w_ig, (rho v)_g = m sum_i v_i w_ig, (rho v.v)_g likewise, on a
regular periodic grid of points ``(k + 1/2) * spacing`` from the box's lower corner. The seed's printed
S_grid has a leading minus sign and misplaced parentheses; the reading above is the one that makes
S_grid equal S_lag on a uniform state (tested).

Positions are taken relative to the box's lower corner (MDAnalysis shifts a LAMMPS dump's box to the
origin; callers with LAMMPS's own arrays subtract ``box_lo``). All sums are in float64 whatever the
input precision. The kernel sums run in compiled loops over a periodic cell list
(:mod:`pyspam.fastsum`, numba); the numpy references (:func:`particle_fields_pairs`, pairs from
:class:`scipy.spatial.cKDTree`, itself about 8x faster than MDAnalysis's FastNS on a dense
65536-particle frame, and :func:`grid_fields_numpy`) agree with them to round-off. The minimum
image is unique only for boxes wider than ``2h``, which is checked.
"""

from __future__ import annotations

import math
import os
import warnings

import numpy as np
from MDAnalysis.analysis.base import AnalysisBase, Results
from MDAnalysis.analysis.results import ResultsGroup

from .dump_reader import FastDumpReader
from .eos import EquationOfState, default_eos
from .errors import DumpError, ParameterError, PyspamError
from .fields import (check_box, check_tilt, grid_fields, grid_fields_numpy, grid_shape,
                     hex_as_rectangle, particle_fields, particle_fields_pairs, particle_pairs, wrap)
from .kernels import Lucy
from .series import PER_FRAME, SERIES, conclude_series, entropies_defined

#: the analysis (SERIES and PER_FRAME: :mod:`pyspam.series`), and the field sums of :mod:`pyspam.fields` that callers import from here
__all__ = ["SERIES", "PER_FRAME", "BACKENDS", "SPAMAnalysis", "analyze_universe", "open_dump",
           "frame_quantities", "timestep_row", "conclude_series", "grid_entropy",
           "entropies_defined", "default_eos", "check_box",
           "check_tilt",
           "grid_fields", "grid_fields_numpy", "grid_shape", "hex_as_rectangle", "particle_fields",
           "particle_fields_pairs", "particle_pairs", "wrap"]


def grid_entropy(fields: dict, n: int, m: float = 1.0, eos: EquationOfState | None = None) -> float:
    """S_grid per particle (units of k) from :func:`grid_fields`, with ``e_g = e(rho_g)`` of ``eos``
    (default the paper's gas, :func:`default_eos`); empty grid points add nothing."""
    rho = fields["rho"]
    full = rho > 0.0
    rg = rho[full]
    v_mean = fields["rho_v"][full] / rg[:, None]
    var = fields["rho_v2"][full] / rg - np.einsum("ij,ij->i", v_mean, v_mean)
    np.maximum(var, 0.0, out=var)  # a variance; round-off makes it -1e-16 at nearly empty points
    e = default_eos(m, eos).energy_per_mass(rg)
    return float(np.sum(rg * np.log((e + 0.5 * var) / rg)) * fields["dA"] / (n * m))


def frame_quantities(x, v, box, kernel: Lucy, m: float = 1.0, eos: EquationOfState | None = None,
                     grid_spacing: float | None = 1.0, tilt: float = 0.0,
                     fields: dict | None = None) -> dict:
    """Energies and entropies of one frame (the per-frame part of :data:`SERIES`).

    Parameters
    ----------
    x, v : ndarray, shape (N, 2) or (N, 3)
        Positions relative to the box's lower corner, and velocities (extra z columns ignored).
    box : array_like, shape (>= 2,)
        Periodic box sides.
    kernel : Lucy
        A 2D kernel.
    m : float
        Particle mass.
    eos : EquationOfState, optional
        Gives ``e_i = e(rho_i)`` (``energy_per_mass``); default the paper's gas
        P = (D^2/2m) rho^2 with D = 1 (:func:`default_eos`). The entropies are those of the 2D
        monatomic ideal gas, whose isentrope is gamma = 2: for any other equation of state
        (:func:`entropies_defined` false) they are NaN, and the energies (internal, comoving,
        lab) are what the frame gives.
    grid_spacing : float or None
        Spacing of the grid for S_grid; ``None`` leaves S_grid as NaN.
    tilt : float
        xy tilt of a 60-degree hexagonal cell (then ``box`` is its ``(lx, ly)``), 0 otherwise.
    fields : dict, optional
        Receives the frame's per-particle fields (:func:`particle_fields`'s), for a caller that
        needs them too (the concurrent analysis's comparison with an exact solution).
    """
    dim = getattr(kernel, "dim", 2)
    x = np.asarray(x, dtype=np.float64)[:, :dim]
    v = np.asarray(v, dtype=np.float64)[:, :dim]
    box = np.asarray(box, dtype=np.float64)[:dim]
    n = len(x)
    eos = default_eos(m, eos)
    tilt = check_tilt(box, tilt) if dim == 2 else 0.0
    f = particle_fields(x, v, box, kernel, m, tilt)
    if fields is not None:
        fields.update(f)
    rho = f["rho"]
    e = eos.energy_per_mass(rho)
    var = np.maximum(f["v2_mean"] - np.einsum("ij,ij->i", f["v_mean"], f["v_mean"]), 0.0)
    K_lab = 0.5 * m * float(np.sum(f["v2"]))
    if dim == 2:  # ln[(e + kinetic)^(d/2) / rho], d = 2
        s_lab = float(np.mean(np.log((e + 0.5 * f["v2"]) / rho)))
        s_lag = float(np.mean(np.log((e + 0.5 * var) / rho)))
    else:
        s_lab = float(np.mean(0.5 * dim * np.log(e + 0.5 * f["v2"]) - np.log(rho)))
        s_lag = float(np.mean(0.5 * dim * np.log(e + 0.5 * var) - np.log(rho)))
    out = {
        "S_lab": s_lab,
        "S_lag": s_lag,
        "E_internal": float(m * np.sum(e)),
        "K_lab": K_lab,
        "K_comoving": 0.5 * m * float(np.sum(var)),
        "pairs_per_particle": f["n_pairs"] / n,
    }
    out["E_total"] = out["E_internal"] + K_lab
    with np.errstate(divide="ignore"):
        if dim == 2:
            out["S_gibbs"] = float(np.log(box[0] * box[1] / n * K_lab / n))
        else:  # ln[(V/N) (K/N)^(d/2)]
            out["S_gibbs"] = float(np.log(np.prod(box) / n) + 0.5 * dim * np.log(K_lab / n))
    if not entropies_defined(eos, dim):  # not the ideal gas: no entropy formula holds
        for key in ("S_lab", "S_lag", "S_gibbs", "S_grid"):
            out[key] = math.nan
        return out
    if grid_spacing is None or dim != 2:  # the grid sums are 2D
        out["S_grid"] = math.nan
    elif grid_spacing is None:
        out["S_grid"] = math.nan
    elif tilt:  # the grid of the rectangle holding the cell twice: the same entropy per particle
        x2, rect = hex_as_rectangle(x, box, tilt)
        g = grid_fields(x2, np.concatenate([v, v]), rect, kernel, grid_spacing, m)
        out["S_grid"] = grid_entropy(g, 2 * n, m, eos)
    else:
        out["S_grid"] = grid_entropy(grid_fields(x, v, box, kernel, grid_spacing, m), n, m, eos)
    return out


class SPAMAnalysis(AnalysisBase):
    """SPAM densities, energies and entropies of every frame of a trajectory with velocities.

    Works on any MDAnalysis Universe whose trajectory has velocities and an orthorhombic or
    60-degree hexagonal periodic box (z ignored: a 2D system in the xy plane). The per-frame formulas are those of
    :func:`frame_quantities` (module docstring). ``run(verbose=True)`` shows MDAnalysis's progress
    bar; frames are independent, so ``run(backend="multiprocessing", n_workers=2)`` (or ``"dask"``)
    splits them over processes with results identical to the serial run.

    Parameters
    ----------
    atomgroup : MDAnalysis.AtomGroup
        The particles (usually ``universe.atoms``).
    kernel : Lucy
        The weight function (2D).
    m : float
        Particle mass.
    eos : EquationOfState, optional
        The equation of state that gives e_i = e(rho_i) (default the paper's gas,
        P = (D^2/2m) rho^2 with D = 1).
    grid_spacing : float or None
        Grid spacing for S_grid, or None for no grid.
    tau : float, optional
        Sound-traversal time used for ``t_over_tau`` (NaN if not given).

    Attributes
    ----------
    results.<name> : ndarray, shape (n_frames,)
        One array per name in :data:`SERIES`.

    Raises
    ------
    ParameterError
        ``m``, ``grid_spacing`` or ``tau`` not a finite number > 0 (None is allowed for the last
        two), or a kernel of another dimension.

    Examples
    --------
    Any Universe with velocities, for instance a LAMMPS dump pyspam did not write (the kernel, its
    range and the gas given explicitly; ``examples/foreign_dump.py`` runs this):

    >>> import MDAnalysis as mda                                            # doctest: +SKIP
    >>> from pyspam import Lucy, SPAMAnalysis, make_eos
    >>> u = mda.Universe("gas.lammpstrj", format="LAMMPSDUMP", dt=0.05)     # doctest: +SKIP
    >>> ana = SPAMAnalysis(u.atoms, Lucy(h=6.0), m=1.0, eos=make_eos("ideal"),
    ...                    grid_spacing=1.0, tau=64.0).run()                # doctest: +SKIP
    >>> ana.results.S_lag                           # one value per frame  # doctest: +SKIP
    """

    _analysis_algorithm_is_parallelizable = True

    @classmethod
    def get_supported_backends(cls):
        return ("serial", "multiprocessing", "dask")

    def _get_aggregator(self):
        return ResultsGroup(lookup={k: ResultsGroup.ndarray_hstack for k in PER_FRAME})

    def __init__(self, atomgroup, kernel: Lucy, m: float = 1.0, eos: EquationOfState | None = None,
                 grid_spacing: float | None = 1.0, tau: float | None = None, **kwargs):
        from .kernels import check_positive

        super().__init__(atomgroup.universe.trajectory, **kwargs)
        if getattr(kernel, "dim", 2) not in (1, 2, 3):
            raise ParameterError("kernel", "a 1D, 2D or 3D kernel", getattr(kernel, "dim", None))
        m = check_positive("m", m)
        grid_spacing = None if grid_spacing is None else check_positive("grid", grid_spacing)
        tau = None if tau is None else check_positive("tau", tau)
        self._ag = atomgroup
        self.kernel, self.m, self.eos = kernel, m, default_eos(m, eos)
        self.grid_spacing, self.tau = grid_spacing, tau

    def _prepare(self):
        for k in PER_FRAME:
            self.results[k] = np.full(self.n_frames, np.nan)

    def _single_frame(self):
        row = timestep_row(self._ts, self._ag.positions, self._ag.velocities, self.kernel,
                           self.m, self.eos, self.grid_spacing)
        for k, val in row.items():
            self.results[k][self._frame_index] = val

    def _conclude(self):
        conclude_series(self.results, self.tau)


def timestep_row(ts, x, v, kernel: Lucy, m: float, eos: EquationOfState,
                 grid_spacing: float | None, fields: dict | None = None) -> dict:
    """The :data:`PER_FRAME` values of one MDAnalysis Timestep ``ts`` whose particles have
    positions ``x`` and velocities ``v``: :func:`frame_quantities` with the box read from
    ``ts.dimensions`` (``fields`` passed on), and the frame's step and time.
    :class:`SPAMAnalysis` and the concurrent analysis (:mod:`pyspam.analysis_worker`) both
    compute a frame through this."""
    if not ts.has_velocities:
        raise DumpError(f"dump: frame {ts.frame} has no velocities (the analysis needs vx, vy)")
    if not (np.all(np.isfinite(x)) and np.all(np.isfinite(v))):
        raise DumpError(f"dump: frame {ts.frame} (step {ts.data.get('step', '?')}) has "
                        "non-finite positions or velocities")
    a, b, c, _, _, gamma = (float(d) for d in ts.dimensions)
    g = math.radians(gamma)
    box = (a, b) if gamma == 90.0 else (a, b * math.sin(g))
    tilt = 0.0 if gamma == 90.0 else b * math.cos(g)
    if kernel.dim == 3:
        box = (a, b, c)
    elif kernel.dim == 1:
        box = (a,)
    q = frame_quantities(x, v, box, kernel, m, eos, grid_spacing, tilt, fields)
    q["step"] = ts.data.get("step", ts.frame)
    q["time"] = ts.time
    return q


def open_dump(path, dt: float = 1.0):
    """Open a LAMMPS text dump as an MDAnalysis Universe, checking it is complete and usable.

    The dump needs columns ``id``, ``x y z`` and ``vx vy vz`` (MDAnalysis's reader needs z and vz
    even in 2D), in any order, other columns ignored, atoms in any order (the reader sorts by id).

    Parameters
    ----------
    path : path
    dt : float
        MD time step, so that frame times are ``step * dt``.

    Raises
    ------
    DumpError
        Missing or empty file, a truncated last frame, missing columns, or unreadable values.
    """
    import MDAnalysis as mda

    from .kernels import check_positive

    dt = check_positive("dt", dt)
    path = os.fspath(path)
    if not os.path.isfile(path):
        raise DumpError(f"dump: no such file {path!r}")
    with open(path, "rb") as fh:
        head = [fh.readline() for _ in range(9)]
        fh.seek(0)
        n_lines = sum(chunk.count(b"\n") for chunk in iter(lambda: fh.read(1 << 20), b""))
    if not head[0].startswith(b"ITEM: TIMESTEP"):
        raise DumpError(f"dump: {path!r} is not a LAMMPS text dump (no 'ITEM: TIMESTEP' header)")
    try:
        n_atoms = int(head[3])
    except ValueError:
        raise DumpError(f"dump: {path!r} has no atom count in its header") from None
    cols = head[8].decode(errors="replace").split()[2:]
    missing = [c for c in ("id", "x", "y", "z", "vx", "vy", "vz") if c not in cols]
    if missing:
        raise DumpError(f"dump: {path!r} lacks column(s) {' '.join(missing)}; the analysis needs "
                        "id, x, y, vx, vy, and MDAnalysis's reader also z and vz, even in 2D")
    per_frame = n_atoms + 9
    if n_atoms < 1 or n_lines % per_frame:
        raise DumpError(f"dump: {path!r} is truncated: {n_lines} lines is not a whole number of "
                        f"frames of {per_frame} lines ({n_lines // per_frame} complete)")
    try:
        with warnings.catch_warnings():  # a dump has no masses or types: the guesses are not used
            warnings.filterwarnings("ignore", "Guessed all Masses", UserWarning)
            warnings.filterwarnings("ignore", "Set all atom types", UserWarning)
            u = mda.Universe(path, format=FastDumpReader, topology_format="LAMMPSDUMP", dt=dt)
    except Exception as exc:
        raise DumpError(f"dump: cannot read {path!r}: {' '.join(str(exc).split())}") from None
    return u


BACKENDS = ("serial", "multiprocessing", "dask")


def analyze_universe(universe, kernel: Lucy, m: float = 1.0, eos: EquationOfState | None = None,
                     grid_spacing: float | None = 1.0, tau: float | None = None,
                     verbose: bool = False, backend: str = "serial",
                     n_workers: int = 1) -> Results:
    """Run :class:`SPAMAnalysis` over a whole Universe and return its ``results``.

    ``backend`` is one of MDAnalysis's: ``"serial"`` (with a progress bar if ``verbose``),
    ``"multiprocessing"`` or ``"dask"`` (``n_workers`` processes; no progress bar).
    """
    if backend not in BACKENDS:
        raise ParameterError("backend", f"one of {', '.join(BACKENDS)}", backend)
    if isinstance(n_workers, bool) or not isinstance(n_workers, int) or n_workers < 1:
        raise ParameterError("workers", "an integer >= 1", n_workers)
    if backend == "dask":
        try:
            import dask  # noqa: F401
        except ImportError:
            raise ParameterError("backend", "installed to be used (pip install dask)", backend)
    ana = SPAMAnalysis(universe.atoms, kernel, m, eos, grid_spacing, tau)
    try:
        if backend == "serial":
            ana.run(verbose=verbose)
        else:
            ana.run(backend=backend, n_workers=n_workers)
    except PyspamError:
        raise
    except (ValueError, IndexError, EOFError) as exc:
        raise DumpError(f"dump: unreadable frame: {' '.join(str(exc).split())}") from None
    return ana.results
