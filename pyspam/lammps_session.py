"""Engine layer, LAMMPS session: start LAMMPS in-process, fill templates, write its inputs, keep
its dump's life cycle.

The input is a template from ``lammps_inputs/`` filled with validated numbers only
(:func:`fill_template`), and every command LAMMPS runs is also written, in order, to ``in.lammps``
in the run directory, so that file is exactly what ran. LAMMPS writes ``log.lammps`` and the
trajectory dump there; file names are fixed constants and LAMMPS runs with the run directory as its
working directory, so no user-given string ever reaches LAMMPS's command parser.

The PyPI ``lammps`` wheel links to ``libmpi.so.12`` from the ``mpich`` wheel but cannot find it on
its own; :func:`load_lammps` loads it first (see NOTES). The runs themselves are in
:mod:`pyspam.lammps_engine`.
"""

from __future__ import annotations

import contextlib
import ctypes
import functools
import importlib.metadata
import importlib.resources
import math
import numbers
import os
import re
import string
from pathlib import Path

import numpy as np

from .errors import LammpsError, ParameterError, SetupError

INPUT_FILE = "in.lammps"
LOG_FILE = "log.lammps"
DATA_FILE = "initial.data"
DUMP_FILE = "trajectory.lammpstrj"
DUMP_PART = DUMP_FILE + ".part"

#: strings allowed into a template: one word of letters, digits and ``_ . -`` (file names we chose,
#: style names from fixed lists). Anything else (spaces, quotes, ``$``, ``&``, ``#``) is refused.
_WORD = re.compile(r"[A-Za-z][A-Za-z0-9_.\-]*\Z")

_lammps_class = None
_world = (0, 1)
_version = None

#: how LAMMPS divides the box among MPI ranks: its default brick grid ("none"), recursive coordinate
#: bisection once at the start ("static"), or at the start and every BALANCE_EVERY steps ("dynamic")
BALANCE = ("none", "static", "dynamic")
BALANCE_EVERY = 100
#: dynamic rebalancing happens when max/mean atoms per rank exceeds this
BALANCE_THRESHOLD = 1.05
#: under MPI, rank 0 writes the commands only it can build here; every rank then ``include``s it
SHARED_INPUT = "shared_commands.in"


#: how many times a waiting OpenMP thread (``--threads``) polls before it sleeps: libgomp's
#: ``GOMP_SPINCOUNT``, with ``OMP_WAIT_POLICY=passive`` (:func:`omp_wait_environment`)
OMP_SPIN_COUNT = "10000"


def omp_wait_environment(env) -> dict:
    """The OpenMP wait settings pyspam adds to the environment ``env`` before LAMMPS's libgomp
    loads (they matter to ``--threads`` runs only: the /omp styles).

    ``OMP_WAIT_POLICY=passive`` unless ``env`` sets it, and with it, unless ``env`` sets either
    variable, ``GOMP_SPINCOUNT=`` :data:`OMP_SPIN_COUNT`: a thread waiting at a barrier polls a
    short while, then sleeps. Measured with ``--threads 2`` at N = 16384 on two cores of these
    VMs (``benchmarks/omp_wait.py``; benchmarks/RESULTS.md, session 23):

    - Sleeping at once (passive alone) made the whole run 1.23x bare LAMMPS's with libgomp's own
      default (the median of 14 rounds): a wait at a barrier became a sleep and a wake-up
      through the hypervisor. The analysis process, which runs only on a core nobody else wants,
      fills the moments the sleeping threads leave.
    - Polling long (libgomp's default, 300,000 polls) leaves it no such moment: its 5-6 s of CPU
      follow the MD, and the whole run was no faster than passive's (the median of ten pairs
      1.01). With a busy process on the other core it took 1.37-1.60x passive's time (spinning
      threads hold a core their partner waits for).
    - 10,000 polls: 0.93x passive's time by the median of six pairs (0.68-1.04), 1.17x bare
      LAMMPS; with the busy process 1.04-1.08x passive's (30,000 polls: as fast when idle, but
      1.15-1.27x with the busy process).

    A poll's length is the processor's (its ``pause`` instruction), so the best count differs
    between machines; the environment's own settings always win (``OMP_WAIT_POLICY=passive``
    alone gives passive waiting again). LLVM's libomp reads neither ``GOMP_SPINCOUNT`` nor this
    default; the PyPI wheel ships libgomp.
    """
    if "OMP_WAIT_POLICY" in env:
        return {}
    if "GOMP_SPINCOUNT" in env:
        return {"OMP_WAIT_POLICY": "passive"}
    return {"OMP_WAIT_POLICY": "passive", "GOMP_SPINCOUNT": OMP_SPIN_COUNT}


def load_lammps():
    """Return the ``lammps.lammps`` class, with the MPI library it links to loaded first.

    Raises
    ------
    SetupError
        If the ``lammps`` module or ``libmpi.so.12`` cannot be found or loaded; the message says
        what is missing and how to install it.
    """
    global _lammps_class, _world
    if _lammps_class is not None:
        return _lammps_class
    libmpi = None
    try:
        for f in importlib.metadata.files("mpich") or ():
            if str(f).endswith("libmpi.so.12"):
                libmpi = Path(f.locate()).resolve()
                break
    except importlib.metadata.PackageNotFoundError:
        pass
    # libgomp reads these once, when the LAMMPS library loads it below (omp_wait_environment)
    os.environ.update(omp_wait_environment(os.environ))
    if libmpi is not None:
        try:
            ctypes.CDLL(str(libmpi), mode=ctypes.RTLD_GLOBAL)
        except OSError as exc:
            raise SetupError(f"cannot load the MPI library {libmpi}: {exc}") from None
    try:
        from lammps import lammps
    except ImportError as exc:
        raise SetupError(
            f"the LAMMPS Python module is missing ({exc}); install it with pip install 'lammps[mpi]'"
        ) from None
    try:  # a throw-away instance proves the shared library loads
        probe = lammps(cmdargs=["-log", "none", "-screen", "none", "-nocite"])
        _world = (int(probe.extract_setting("world_rank")),
                  int(probe.extract_setting("world_size")))
        global _version
        _version = str(probe.version())  # asked here: another instance costs time (issue 17)
        probe.close()
    except OSError as exc:
        hint = "" if libmpi else " (the mpich wheel is not installed: pip install 'lammps[mpi]')"
        raise SetupError(f"LAMMPS cannot start: {exc}{hint}") from None
    _lammps_class = lammps
    return lammps


def mpi_world() -> tuple[int, int]:
    """``(rank, size)`` of this process in LAMMPS's MPI world: ``(0, 1)`` unless Python itself runs
    under ``mpiexec``, where the ranks together run one decomposed simulation."""
    load_lammps()
    return _world


def omp_commands(threads: int) -> list[str]:
    """The commands that give LAMMPS ``threads`` OpenMP threads per rank (none for 1 thread)."""
    return fill_template("omp", {"threads": int(threads)}) if int(threads) > 1 else []


def balance_commands(balance: str) -> list[str]:
    """The load-balancing commands of ``balance`` (one of :data:`BALANCE`; none for ``"none"``)."""
    if balance not in BALANCE:
        raise ParameterError("balance", f"one of {', '.join(BALANCE)}", balance)
    if balance == "none":
        return []
    lines = fill_template("balance", {"threshold": 1.0})
    if balance == "dynamic":
        lines += fill_template("balance_dynamic", {"every": BALANCE_EVERY,
                                                   "threshold": BALANCE_THRESHOLD})
    return lines


@functools.lru_cache(maxsize=1)
def lammps_version() -> str:
    """LAMMPS version as ``YYYYMMDD`` (of the loaded library; asked once per process, of the
    instance :func:`load_lammps` starts to prove the library loads)."""
    load_lammps()
    if _version is not None:
        return _version
    lmp = load_lammps()(cmdargs=["-log", "none", "-screen", "none", "-nocite"])
    try:
        return str(lmp.version())
    finally:
        lmp.close()


def _format_value(name: str, value) -> str:
    if isinstance(value, bool):
        raise TypeError(f"template value {name} is a bool")
    if isinstance(value, numbers.Integral):
        return str(int(value))
    if isinstance(value, numbers.Real):
        if not math.isfinite(value):
            raise ParameterError(name, "a finite number", value)
        return f"{float(value):.17g}"
    if isinstance(value, str) and _WORD.match(value):
        return value
    raise TypeError(f"template value {name}={value!r} is neither a number nor a plain word")


def fill_template(name: str, values: dict) -> list[str]:
    """Fill the template ``lammps_inputs/<name>.in`` with typed values; return its command lines.

    Only ints, finite floats (written at full precision) and single plain words (pyspam's own file
    and style names) are accepted, and every ``{slot}`` must be given.
    """
    text = importlib.resources.files("pyspam.lammps_inputs").joinpath(f"{name}.in").read_text()
    slots = {f for _, f, _, _ in string.Formatter().parse(text) if f}
    missing, extra = slots - values.keys(), values.keys() - slots
    if missing or extra:
        raise KeyError(f"template {name}: missing {sorted(missing)}, unknown {sorted(extra)}")
    filled = text.format(**{k: _format_value(k, v) for k, v in values.items()})
    return filled.splitlines()


@contextlib.contextmanager
def _working_directory(path: Path):
    old = Path.cwd()
    os.chdir(path)
    try:
        yield
    finally:
        os.chdir(old)


class LammpsSession:
    """One in-process LAMMPS instance working in a run directory.

    Every command sent with :meth:`command` is appended to ``in.lammps`` before LAMMPS runs it. A
    LAMMPS error becomes a one-line :class:`~pyspam.errors.LammpsError` with LAMMPS's message.
    Use as a context manager; LAMMPS's working directory is the run directory while it is open.
    """

    def __init__(self, run_dir, *, append: bool = False):
        self.run_dir = Path(run_dir).resolve()
        self._stack = contextlib.ExitStack()
        self.lmp = None
        self.append = append

    def __enter__(self):
        lammps = load_lammps()
        self.run_dir.mkdir(parents=True, exist_ok=True)
        self._stack.enter_context(_working_directory(self.run_dir))
        self.rank, self.nprocs = mpi_world()
        # in.lammps is Python's record of the commands: under MPI rank 0 alone writes it
        self._input = self._stack.enter_context(
            open(INPUT_FILE if self.rank == 0 else os.devnull, "a" if self.append else "w"))
        if self.append:  # a resumed run continues the log rather than replacing it
            self.lmp = lammps(cmdargs=["-log", "none", "-screen", "none", "-nocite"])
            self.lmp.command(f"log {LOG_FILE} append")
        else:
            self.lmp = lammps(cmdargs=["-log", LOG_FILE, "-screen", "none", "-nocite"])
        self._stack.callback(self.lmp.close)
        return self

    def close_dumps(self) -> None:
        """Flush and close LAMMPS's dump files (so they can be finalised while LAMMPS lives)."""
        try:
            self.command("undump trajectory")
        except LammpsError:
            pass  # no dump defined yet

    def __exit__(self, *exc):
        self._stack.close()
        return False

    def command(self, line: str) -> None:
        """Run one LAMMPS command (also recorded in ``in.lammps``)."""
        self._input.write(line + "\n")
        self._input.flush()
        if not line.strip() or line.lstrip().startswith("#"):
            return
        self._run(line)

    def _run(self, line: str) -> None:
        try:
            self.lmp.command(line)
        except Exception as exc:  # LAMMPS raises a plain Exception("ERROR ...")
            msg = " ".join(str(getattr(exc, "message", exc)).split())
            err = LammpsError(f"LAMMPS error: {msg}")
            # an error on one rank only (LAMMPS's error->one): the other ranks cannot go on
            err.mpi_abort = type(exc).__name__ == "MPIAbortException"
            raise err from None

    def commands(self, lines) -> None:
        for line in lines:
            self.command(line)

    def shared_commands(self, lines) -> None:
        """Run commands that only rank 0 could build (from files it alone wrote); serially the
        same as :meth:`commands`. Under MPI, rank 0 records them in ``in.lammps`` and writes them
        to :data:`SHARED_INPUT`, and every rank ``include``s that file: LAMMPS reads it on rank 0
        and broadcasts each line, so the other ranks' ``lines`` are ignored."""
        if self.nprocs == 1:
            return self.commands(lines)
        shared = Path(SHARED_INPUT)
        if self.rank == 0:
            self._input.write("".join(line + "\n" for line in lines))
            self._input.flush()
            shared.write_text("".join(line + "\n" for line in lines))
        try:
            self._run(f"include {SHARED_INPUT}")
        finally:
            if self.rank == 0:
                shared.unlink(missing_ok=True)

    def atoms_per_rank(self) -> list[int]:
        """Atoms each MPI rank owns now (a collective; uses the ``owner`` compute of ``mpi.in``)."""
        owner = np.ctypeslib.as_array(self.lmp.gather("c_owner", 1, 1))
        return np.bincount(owner.astype(np.int64), minlength=self.nprocs).tolist()

    def thermo(self, keyword: str) -> float:
        return float(self.lmp.get_thermo(keyword))

    def atoms_by_id(self, name: str, ncols: int | None = None) -> np.ndarray:
        """Per-atom array ``name`` (``"x"``, ``"v"``), local atoms ordered by id, float64 copy,
        ``ncols`` columns (default the system's dimension).

        Under MPI every atom, gathered from all ranks in id order (a collective: all ranks call it).
        """
        if ncols is None:
            ncols = int(self.lmp.extract_setting("dimension"))
        if self.nprocs > 1:
            n = self.lmp.get_natoms()
            data = np.ctypeslib.as_array(self.lmp.gather_atoms(name, 1, 3)).reshape(n, 3)
            return np.array(data[:, :ncols], dtype=np.float64)
        n = self.lmp.extract_setting("nlocal")
        ids = np.array(self.lmp.numpy.extract_atom("id")[:n], dtype=np.int64)
        data = np.array(self.lmp.numpy.extract_atom(name)[:n, :ncols], dtype=np.float64)
        return data[np.argsort(ids)]

    def per_atom_compute(self, compute_id: str) -> np.ndarray:
        """A per-atom vector compute (``compute ID all pe/atom``, ...) after a run, ordered by
        id, float64 copy (serial runs)."""
        n = self.lmp.extract_setting("nlocal")
        ids = np.array(self.lmp.numpy.extract_atom("id")[:n], dtype=np.int64)
        data = np.array(self.lmp.numpy.extract_compute(compute_id, 1, 1)[:n], dtype=np.float64)
        return data[np.argsort(ids)]

    def set_positions(self, x_by_id: np.ndarray) -> None:
        """Overwrite the atoms' x and y with ``x_by_id`` (N, 2), rows in id order (a collective
        under MPI). A resumed triclinic run needs it: ``read_restart`` maps positions to box
        units and back, which changes their last bits."""
        n = int(self.lmp.get_natoms())
        data = self.lmp.gather_atoms("x", 1, 3)
        view = np.ctypeslib.as_array(data).reshape(n, 3)
        view[:, :2] = np.asarray(x_by_id, dtype=np.float64)
        self.lmp.scatter_atoms("x", 1, 3, data)


def write_data_file(path, x, v, box_lo, box_hi, tilt: float = 0.0) -> None:
    """Write a LAMMPS ``atomic`` data file with positions and velocities at full precision.

    Parameters
    ----------
    x, v : ndarray, shape (N, 2) or (N, 3)
        Positions (inside the box) and velocities; atom ids are ``1..N`` in row order.
    box_lo, box_hi : array_like, shape (2,) or (3,)
        Box bounds (of the untilted box, LAMMPS's convention); a 2D box gets z in [-0.5, 0.5].
    tilt : float
        xy tilt of a triclinic cell (0: orthorhombic).
    """
    n, dim = np.shape(x)
    with open(path, "w") as fh:
        fh.write(f"pyspam initial state\n\n{n} atoms\n1 atom types\n\n")
        for lo, hi, ax in zip(box_lo, box_hi, "xyz"):
            fh.write(f"{float(lo):.17g} {float(hi):.17g} {ax}lo {ax}hi\n")
        if dim == 2:
            fh.write("-0.5 0.5 zlo zhi\n")
        if tilt:
            fh.write(f"{float(tilt):.17g} 0 0 xy xz yz\n")
        # the bytes np.savetxt wrote with fmt "%d %d %.17g %.17g %.17g" and "%d %.17g %.17g
        # %.17g", in 40% of its time (one format per row of Python floats, one write: 0.025 s
        # against 0.06 s at N = 4096 here, before LAMMPS can start; issue 17)
        z = [] if dim == 3 else [np.zeros(n)]
        x3, v3 = (np.column_stack([a, *z]).tolist() for a in (x, v))
        fh.write("\nAtoms # atomic\n\n")
        fh.write("".join(["%d 1 %.17g %.17g %.17g\n" % (i, *r) for i, r in enumerate(x3, 1)]))
        fh.write("\nVelocities\n\n")
        fh.write("".join(["%d %.17g %.17g %.17g\n" % (i, *r) for i, r in enumerate(v3, 1)]))


def check_close_pairs(x, box_lo, box_hi, pair, tilt: float = 0.0) -> None:
    """Refuse, before LAMMPS starts, a state LAMMPS cannot evaluate: a pair closer than the table's
    first point (LAMMPS would abort), or exactly coincident particles for Lepton (NaN force)."""
    from .errors import PyspamError
    # numpy's cell list (it wraps the positions itself): scipy's cKDTree and pyspam.fields
    # (numba) cost 0.2 s and 0.15 s of imports before LAMMPS could start (issue 17)
    from .neighbours import neighbour_pairs

    r_min = getattr(pair, "r_inner", 0.0)
    box = np.asarray(box_hi, float) - np.asarray(box_lo, float)
    xw = np.asarray(x, float) - box_lo
    if tilt:
        from .fields import hex_as_rectangle

        xw, box = hex_as_rectangle(xw, box, tilt)  # pairs appear twice there: only counts change
    close_i, close_j = neighbour_pairs(xw, box, max(r_min, 1e-12))
    if len(close_i):
        i, j = close_i[0], close_j[0]
        raise PyspamError(
            f"particles {i + 1} and {j + 1} (and {len(close_i) - 1} more pairs) are closer than "
            f"{max(r_min, 1e-12):g} at the start: LAMMPS's {pair.pair_style} cannot evaluate them "
            "(the table's first point / Lepton's (dE/dr)/r); the numpy engine (--engine numpy) "
            "is exact for coincident particles")


def setup_commands(run_dir, x, v, box_lo, box_hi, pair,
                   tilt: float = 0.0, prepared: bool = False, check: bool = True) -> list[str]:
    """Write the data file (and the pair table, unless ``prepared``: ``pair.prepare(run_dir)``
    was called already) into ``run_dir``; return the commands that define the system and its
    pair potential (``system.in`` then the pair's commands, with a pair table's check unless
    ``check`` is false). A state with pairs LAMMPS cannot evaluate is refused first
    (:func:`check_close_pairs`)."""
    check_close_pairs(x, box_lo, box_hi, pair, tilt)
    Path(run_dir).mkdir(parents=True, exist_ok=True)
    write_data_file(Path(run_dir) / DATA_FILE, x, v, box_lo, box_hi, tilt)
    if not prepared:
        pair.prepare(run_dir)
    return (fill_template("system", {"data_file": DATA_FILE, "m": pair.m, "dim": np.shape(x)[1]})
            + pair.commands(check))


def finalize_dump(run_dir, n_atoms: int, keep_frames: int | None = None) -> int:
    """Move the dump being written (``.part``) to its final name, cut to whole frames (at most
    ``keep_frames``); returns the number of frames kept. A reader never sees a half-written
    frame under the final name."""
    run_dir = Path(run_dir)
    part, final = run_dir / DUMP_PART, run_dir / DUMP_FILE
    if not part.exists():
        return 0
    per_frame = n_atoms + 9
    with open(part, "rb+") as fh:
        offset, lines = 0, 0
        kept = 0
        for line in fh if keep_frames != 0 else ():  # (the loop would keep one frame of 0)
            lines += 1
            offset += len(line)
            if lines % per_frame == 0:
                kept += 1
                good = offset
                if keep_frames is not None and kept >= keep_frames:
                    break
        if kept == 0:
            good = 0
        fh.truncate(good)
    os.replace(part, final)
    return kept


def reopen_dump(run_dir, n_atoms: int, keep_frames: int) -> int:
    """Before a resumed run: cut the dump to its first ``keep_frames`` whole frames (those up to
    the checkpoint) and move it back to ``.part`` for appending; returns the frames kept."""
    run_dir = Path(run_dir)
    if (run_dir / DUMP_FILE).exists():
        os.replace(run_dir / DUMP_FILE, run_dir / DUMP_PART)
    kept = finalize_dump(run_dir, n_atoms, keep_frames=keep_frames)
    if (run_dir / DUMP_FILE).exists():
        os.replace(run_dir / DUMP_FILE, run_dir / DUMP_PART)
    return kept
