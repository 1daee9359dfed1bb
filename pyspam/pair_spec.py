"""Pair-specification layer: how LAMMPS evaluates the isomorphic pair potential phi = m D^2 w.

:class:`TableSpec` is a ``pair_style table`` (the default), :class:`LeptonSpec` the exact formula
through ``pair_style lepton``. Both fill a pair template in ``lammps_inputs/`` and report their
measured error.

Paper Sec. II: SPAM with P = (D^2/2m) rho^2 is molecular dynamics with the pair potential
:math:`\\phi(r) = m D^2 w(r)` (Lucy's w, :mod:`pyspam.kernels`). LAMMPS tabulates it.

How the table is chosen (measured, see ``benchmarks/table_error.py`` and NOTES):

* LAMMPS interpolates in r^2 on a grid uniform in r^2 whatever the file's spacing, so the file is
  written with ``RSQ`` spacing and the same number of points as the style: no second interpolation.
* The first point must be > 0, and a pair closer than it stops the run. Lucy's potential is bounded
  and particles do pass through each other, so the inner point is tiny (:data:`R_INNER`): in r^2 it
  costs nothing, and only pairs closer than it (exactly coincident particles, in practice) remain
  out of reach.
* ``linear`` style with :data:`N_POINTS` points (``spline`` is worse near r = 0, where the force
  goes like sqrt(r^2)); its maximum error is measured on every run by
  :func:`table_error` from LAMMPS's own ``pair_write`` and stored with the results.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .errors import ParameterError
from .kernels import Lucy

KEYWORD = "LUCY"
TABLE_FILE = "lucy.table"
TABLE_CHECK_FILE = "table_check.txt"
STYLES = ("linear", "spline")
N_POINTS = 20000
R_INNER = 1.0e-6
STYLE = "linear"


@dataclass(frozen=True)
class TableSpec:
    """What a Lucy pair table is: kernel, constants, interpolation style, size and inner point."""

    kernel: Lucy
    m: float = 1.0
    D: float = 1.0
    style: str = STYLE
    n: int = N_POINTS
    r_inner: float = R_INNER

    def __post_init__(self):
        if self.style not in STYLES:
            raise ParameterError("table style", f"one of {', '.join(STYLES)}", self.style)
        if not isinstance(self.n, (int, np.integer)) or not 2 <= self.n <= 1_000_000:
            raise ParameterError("table size", "an integer in [2, 1000000]", self.n)
        if not 0.0 < self.r_inner < self.kernel.h:
            raise ParameterError("table inner point", f"in (0, h = {self.kernel.h})", self.r_inner)

    @property
    def r(self) -> np.ndarray:
        """Distances of the table points, uniform in r^2 from ``r_inner`` to ``h``, shape (n,)."""
        h = self.kernel.h
        return np.sqrt(np.linspace(self.r_inner**2, h * h, self.n))

    def energy(self, r):
        """Exact pair energy ``phi(r) = m D^2 w(r)``."""
        return self.m * self.D**2 * self.kernel.w(r)

    def force(self, r):
        """Exact pair force ``F(r) = -phi'(r)`` (positive: repulsive)."""
        return -self.m * self.D**2 * self.kernel.dwdr(r)

    @property
    def force_max(self) -> float:
        """Largest force, at r = h/3: ``m D^2 (60/(pi h^4)) (h/3)(2/3)^2``."""
        return float(self.force(self.kernel.h / 3.0))

    @property
    def energy_max(self) -> float:
        """Largest energy, ``phi(0) = m D^2 w(0)``."""
        return float(self.energy(0.0))

    @property
    def name(self) -> str:
        """Method name: force form, style and size, e.g. ``table-linear-20000``."""
        return f"table-{self.style}-{self.n}"

    @property
    def pair_style(self) -> str:
        return f"table {self.style} {self.n}"

    template = "pair_table"

    def template_values(self) -> dict:
        """Values for ``lammps_inputs/pair_table.in``."""
        h = self.kernel.h
        return {"table_style": self.style, "table_n": self.n, "table_file": TABLE_FILE, "h": h,
                "check_n": 2 * self.n, "check_lo": self.r_inner, "check_hi": h * (1.0 - 1e-9),
                "check_file": TABLE_CHECK_FILE}

    def prepare(self, run_dir) -> None:
        """Write the table file into ``run_dir`` (and clear an old check: pair_write appends)."""
        self.write(Path(run_dir) / TABLE_FILE)
        (Path(run_dir) / TABLE_CHECK_FILE).unlink(missing_ok=True)

    def measured_error(self, run_dir) -> dict:
        """The table's error, from the ``pair_write`` output LAMMPS wrote in ``run_dir``."""
        return table_error(self, Path(run_dir) / TABLE_CHECK_FILE)

    def write(self, path) -> None:
        """Write the table file (section :data:`KEYWORD`) at full precision."""
        r = self.r
        e, f = self.energy(r), self.force(r)
        with open(path, "w") as fh:
            fh.write(
                f"# pyspam: Lucy pair potential phi = m D^2 w(r), h = {self.kernel.h!r}, "
                f"m = {self.m!r}, D = {self.D!r}\n\n{KEYWORD}\n"
                f"N {self.n} RSQ {self.r_inner:.17g} {self.kernel.h:.17g}\n\n"
            )
            idx = np.arange(1, self.n + 1)
            np.savetxt(fh, np.column_stack([idx, r, e, f]), fmt=["%d", "%.17g", "%.17g", "%.17g"])


@dataclass(frozen=True)
class LeptonSpec:
    """The Lucy potential evaluated exactly by LAMMPS's ``pair_style lepton`` (no table, no inner
    cutoff; about twice the cost of the table; NaN force for exactly coincident particles)."""

    kernel: Lucy
    m: float = 1.0
    D: float = 1.0
    name = "lepton"
    pair_style = "lepton (exact Lucy)"
    template = "pair_lepton"

    def template_values(self) -> dict:
        return {"h": self.kernel.h, "amplitude": self.m * self.D**2 * self.kernel.w0}

    def prepare(self, run_dir) -> None:
        pass

    def measured_error(self, run_dir) -> dict:
        """Exact up to round-off: reported as zero table error."""
        return {"table_force_error": 0.0, "table_energy_error": 0.0}


def table_error(spec: TableSpec, pair_write_file) -> dict:
    """Compare a LAMMPS ``pair_write`` output against the exact Lucy potential.

    Parameters
    ----------
    spec : TableSpec
        The table LAMMPS used.
    pair_write_file : path
        Output of ``pair_write 1 1 N r r_lo r_hi ...`` (columns index, r, energy, force).

    Returns
    -------
    dict
        ``table_force_error`` (max |F_lammps - F| / F_max), ``table_energy_error``
        (max |E_lammps - phi| / phi(0)), and the range of r checked.
    """
    with open(pair_write_file) as fh:  # rows "index r energy force" after a short header
        rows = [line for line in fh if (p := line.split()) and len(p) == 4 and p[0].isdigit()]
    if not rows:
        raise ValueError(f"no table rows in {pair_write_file}")
    r, e, f = np.loadtxt(rows, usecols=(1, 2, 3), ndmin=2).T
    return {
        "table_force_error": float(np.max(np.abs(f - spec.force(r))) / spec.force_max),
        "table_energy_error": float(np.max(np.abs(e - spec.energy(r))) / spec.energy_max),
        "table_error_r_min": float(r.min()),
        "table_error_r_max": float(r.max()),
        "table_error_points": int(r.size),
    }
