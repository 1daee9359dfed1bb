"""Pair-specification layer: how LAMMPS evaluates the SPAM forces.

For the paper's gas the forces are the pair potential phi = m D^2 w: :class:`TableSpec` is a
``pair_style table`` (the default), :class:`LeptonSpec` the exact formula through ``pair_style
lepton``. Any other barotropic P(rho) is an embedded-atom system, :class:`EamSpec` (``pair_style
eam/alloy`` with a table pyspam writes). Each fills a pair template in ``lammps_inputs/`` and
reports its measured error.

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
    def c0(self) -> float:
        """Sound speed at rho0 = 1: D sqrt(rho0/m) (rho0 and m are 1 in pyspam's units)."""
        return self.D

    def self_energy(self, n: int) -> float:
        """The SPAM self terms N m D^2 w(0)/2, which a pair potential leaves out of LAMMPS's pe."""
        return 0.5 * n * self.m * self.D**2 * self.kernel.w0

    def tripped(self, lmp) -> str | None:
        """A pair table has no guard of its own (its range is all r < h)."""
        return None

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
        return {"table_style": self.style, "table_n": self.n, "table_file": TABLE_FILE,
                "h": self.kernel.h}

    def check_values(self) -> dict:
        """Values for ``lammps_inputs/table_check.in``: ``pair_write`` at twice the table's
        points, from its inner point to just inside h."""
        return {"check_n": 2 * self.n, "check_lo": self.r_inner,
                "check_hi": self.kernel.h * (1.0 - 1e-9), "check_file": TABLE_CHECK_FILE}

    def commands(self, check: bool = True) -> list[str]:
        """The pair's LAMMPS commands, with the table's check (``pair_write``, read by
        :meth:`measured_error`) unless ``check`` is false (:meth:`check` then measures it)."""
        from .lammps_session import fill_template

        lines = fill_template(self.template, self.template_values())
        return lines + fill_template("table_check", self.check_values()) if check else lines

    def prepare(self, run_dir) -> None:
        """Write the table file into ``run_dir`` (and clear an old check: pair_write appends)."""
        self.write(Path(run_dir) / TABLE_FILE)
        (Path(run_dir) / TABLE_CHECK_FILE).unlink(missing_ok=True)

    def measured_error(self, run_dir) -> dict:
        """The table's error, from the ``pair_write`` output LAMMPS wrote in ``run_dir``."""
        return table_error(self, Path(run_dir) / TABLE_CHECK_FILE)

    def check(self, run_dir) -> dict:
        """The table's check on ``run_dir``'s table file in a LAMMPS instance of its own, in an
        empty box (``table_check_box.in``): the numbers of the run's own ``pair_write``, which
        the concurrent analysis measures so while the MD runs (0.11 s of the default run's
        set-up here, ``pair_write`` alone); returns :meth:`measured_error`."""
        from .lammps_session import _working_directory, fill_template, load_lammps

        run_dir = Path(run_dir).resolve()
        dim = self.kernel.dim
        side = 2.0 * self.kernel.h + 1.0
        box = fill_template("table_check_box", {
            "dim": dim, "side": side, "zlo": 0.0 if dim == 3 else -0.5,
            "zhi": side if dim == 3 else 0.5, "m": self.m})
        (run_dir / TABLE_CHECK_FILE).unlink(missing_ok=True)  # pair_write appends
        lmp = load_lammps()(cmdargs=["-log", "none", "-screen", "none", "-nocite"])
        try:
            with _working_directory(run_dir):  # LAMMPS sees pyspam's constant file names only
                for line in box + self.commands(check=True):
                    if line.strip() and not line.lstrip().startswith("#"):
                        lmp.command(line)
        finally:
            lmp.close()
        return self.measured_error(run_dir)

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
            # the bytes of np.savetxt(fmt="%d %.17g %.17g %.17g"), in a third of its time (one
            # format per row of Python floats, one write: 0.065 s against 0.155 s here)
            rows = zip(range(1, self.n + 1), r.tolist(), e.tolist(), f.tolist())
            fh.write("".join(["%d %.17g %.17g %.17g\n" % row for row in rows]))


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

    c0 = TableSpec.c0
    self_energy = TableSpec.self_energy
    tripped = TableSpec.tripped

    def template_values(self) -> dict:
        return {"h": self.kernel.h, "amplitude": self.m * self.D**2 * self.kernel.w0}

    def commands(self, check: bool = True) -> list[str]:
        """The pair's LAMMPS commands (exact: nothing to check)."""
        from .lammps_session import fill_template

        return fill_template(self.template, self.template_values())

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


EAM_FILE = "spam.eam.alloy"
EAM_CHECK_DIR = "eam_check"
EAM_CHECK_FILE = "eam_check.json"
EAM_ELEMENT = "SP"  # the setfl element name (any word)
#: total SPAM density covered by the embedding table, in rho0: the run stops before leaving it
EAM_RHO_MAX = 4.0
EAM_POINTS = 2001


@dataclass(frozen=True)
class EamSpec:
    """SPAM with a barotropic equation of state as LAMMPS's embedded-atom method (issue 14).

    Smooth particles with any P(rho) are exactly an embedded-atom system: density function
    f(r) = m w(r), no pair term, and embedding energy F(rho_bar) = m u(rho_bar + m w(0)), with
    u(rho) = int P/rho^2 d rho the specific internal energy (:meth:`EquationOfState.energy_per_mass
    <pyspam.eos.EquationOfState.energy_per_mass>`) and rho_bar = sum_{j != i} m w(r_ij) LAMMPS's
    host density, which leaves out the self term. Then F'(rho_bar_i) = m P_i / rho_i^2 and the EAM
    force on i, -sum_j [F'(rho_bar_i) + F'(rho_bar_j)] f'(r_ij) r_ij / r_ij, is the SPAM force of
    paper Sec. II term by term; LAMMPS's pe is sum_i m u(rho_i), the whole SPAM internal energy
    (self terms included). For the paper's gas F is linear and this is the pair potential again.

    The table (``setfl``, ``pair_style eam/alloy``) has ``n_r`` points of f on [0, h] and ``n_rho``
    of F on rho_bar in [0, rho_max - m w(0)]. Above its last density LAMMPS would hold F' fixed and
    extrapolate F linearly (a different equation of state, with one warning on energy steps only),
    so the template's guard stops the run at the first step any particle's density passes
    ``rho_max``: it watches the largest per-atom energy, m u(rho), which grows with rho.

    The error is measured from LAMMPS itself (:meth:`check`): forces and per-atom energies of
    random gases at densities across the table, against the numpy engine's exact SPAM sums.
    """

    kernel: Lucy
    eos: object
    m: float = 1.0
    n_r: int = EAM_POINTS
    n_rho: int = EAM_POINTS
    rho_max: float = EAM_RHO_MAX

    name_prefix = "eam"
    pair_style = "eam/alloy"
    template = "pair_eam"

    def __post_init__(self):
        from .kernels import check_positive

        for field_name in ("n_r", "n_rho"):
            value = getattr(self, field_name)
            if not isinstance(value, (int, np.integer)) or not 5 <= value <= 1_000_000:
                raise ParameterError(f"EAM table size {field_name}", "an integer in [5, 1000000]",
                                     value)
        rho_max = check_positive("rho_max", self.rho_max)
        if not rho_max > self.m * self.kernel.w0:
            raise ParameterError("rho_max", f"above the self density m w(0) = "
                                 f"{self.m * self.kernel.w0:.4g}", self.rho_max)

    @property
    def name(self) -> str:
        """Method name, e.g. ``eam-2001``."""
        return f"eam-{self.n_r}"

    @property
    def c0(self) -> float:
        """Sound speed at rho0 = 1."""
        return float(self.eos.sound_speed(1.0))

    def self_energy(self, n: int) -> float:
        """Zero: the embedding energy already holds the self terms."""
        return 0.0

    @property
    def w_self(self) -> float:
        return self.m * self.kernel.w0

    def embedding(self, rho_bar):
        """F(rho_bar) = m u(rho_bar + m w(0))."""
        return self.m * self.eos.energy_per_mass(np.asarray(rho_bar, float) + self.w_self)

    @property
    def pe_limit(self) -> float:
        """The largest per-atom energy inside the table, m u(rho_max)."""
        return float(self.m * self.eos.energy_per_mass(self.rho_max))

    def template_values(self) -> dict:
        return {"eam_file": EAM_FILE, "element": EAM_ELEMENT, "pe_limit": self.pe_limit}

    def commands(self, check: bool = True) -> list[str]:
        """The pair's LAMMPS commands and its density guard (its table is checked before the
        run, :meth:`check`)."""
        from .lammps_session import fill_template

        return fill_template(self.template, self.template_values())

    def tripped(self, lmp) -> str | None:
        """The density guard's verdict after a run that stopped early (or None)."""
        if lmp.extract_variable("eam_dense") > 0.5:
            return (f"a particle's density passed the EAM table's largest, rho = {self.rho_max:g} "
                    "(beyond it LAMMPS would silently change the equation of state)")
        return None

    def prepare(self, run_dir) -> None:
        """Write the setfl table into ``run_dir``."""
        self.write(Path(run_dir) / EAM_FILE)

    def write(self, path) -> None:
        """The ``setfl`` file: 3 comment lines, elements, grid line, element line (the mass), F on
        the rho_bar grid, f on the r grid, then r phi = 0 for the one pair, at full precision."""
        h = self.kernel.h
        dr = h / (self.n_r - 1)
        rho_bar_max = self.rho_max - self.w_self
        drho = rho_bar_max / (self.n_rho - 1)
        f = self.m * self.kernel.w(np.arange(self.n_r) * dr)
        emb = self.embedding(np.arange(self.n_rho) * drho)
        law = self.eos.describe() if hasattr(self.eos, "describe") else repr(self.eos)
        with open(path, "w") as fh:
            fh.write(f"pyspam SPAM as EAM: f = m w(r), F = m u(rho_bar + m w(0)), no pair term\n"
                     f"Lucy h = {h!r}, m = {self.m!r}; {law}\n"
                     f"rho_bar from 0 to {rho_bar_max!r} (total density {self.rho_max!r})\n")
            fh.write(f"1 {EAM_ELEMENT}\n")
            fh.write(f"{self.n_rho} {drho:.17g} {self.n_r} {dr:.17g} {h:.17g}\n")
            fh.write(f"1 {self.m:.17g} 0 none\n")
            for values in (emb, f, np.zeros(self.n_r)):
                np.savetxt(fh, values.reshape(-1, 1), fmt="%.17g")

    def check(self, run_dir, seed: int = 7) -> dict:
        """Measure the table's error from LAMMPS: random uniform gases at five densities from
        0.2 rho0 to 0.75 rho_max (a gas with a particle denser than rho_max is left out: it
        measures the extrapolation, not the table) in a periodic box 2.2 h wide (2D or 3D, the kernel's dimension), LAMMPS's EAM forces and per-atom
        energies against the numpy engine's exact SPAM forces and m u(rho_i); written to
        ``run_dir/eam_check.json`` and returned.

        ``table_force_error`` is max |F_lammps - F| over the largest |F| of the same gas,
        ``table_energy_error`` max |e_lammps - m u(rho_i)| over m c0^2; the densities probed and
        the number of atoms are kept with them."""
        import json

        from .lammps_session import LammpsSession, setup_commands
        from .spam import spam_accelerations

        dim = self.kernel.dim
        work = Path(run_dir) / EAM_CHECK_DIR
        work.mkdir(parents=True, exist_ok=True)
        side = 2.2 * self.kernel.h
        rng = np.random.default_rng(seed)
        f_err, e_err, probes = 0.0, 0.0, []
        for rho in np.linspace(0.2, 0.75 * self.rho_max, 5):
            n = max(2, int(round(rho * side**dim / self.m)))
            x = rng.uniform(0.0, side, (n, dim))
            with LammpsSession(work) as s:
                s.commands(setup_commands(work, x, np.zeros_like(x), np.zeros(dim),
                                          np.full(dim, side), self))
                s.commands(["compute check_pe all pe/atom", "thermo_style custom step pe",
                            "run 0"])
                f_lmp = s.atoms_by_id("f")
                e_lmp = s.per_atom_compute("check_pe")
            a, rho_i = spam_accelerations(x, np.full(dim, side), self.kernel, self.eos, self.m)
            if not rho_i.max() < self.rho_max:  # beyond the table: not a measure of the table
                continue
            f_exact = self.m * a
            f_err = max(f_err, float(np.max(np.abs(f_lmp - f_exact)) / np.max(np.abs(f_exact))))
            e_exact = self.m * self.eos.energy_per_mass(rho_i)
            scale = self.m * self.c0**2
            e_err = max(e_err, float(np.max(np.abs(e_lmp - e_exact))) / scale)
            probes.append({"rho": float(rho), "n": n, "rho_i_max": float(rho_i.max())})
        if len(probes) < 2:
            raise ParameterError("rho_max", "large enough for two probe gases of the table's "
                                 "check to stay inside it (about 1.5 rho0 or more)", self.rho_max)
        out = {"table_force_error": f_err, "table_energy_error": e_err,
               "eam_check_densities": [p["rho"] for p in probes],
               "eam_check_atoms": [p["n"] for p in probes],
               "eam_check_rho_i_max": max(p["rho_i_max"] for p in probes)}
        (Path(run_dir) / EAM_CHECK_FILE).write_text(json.dumps(out))
        return out

    def measured_error(self, run_dir) -> dict:
        """The error :meth:`check` measured for this run (run then, if it has not been yet)."""
        import json

        path = Path(run_dir) / EAM_CHECK_FILE
        if path.is_file():
            return json.loads(path.read_text())
        return self.check(run_dir)
