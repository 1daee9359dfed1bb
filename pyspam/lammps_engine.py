"""Engine layer, LAMMPS: run the Lucy-potential MD in-process through the LAMMPS Python module.

Data flow: a scene's initial state goes to LAMMPS as a ``read_data`` file, the input is a template
from ``lammps_inputs/`` filled with validated numbers only (:func:`fill_template`), and every
command LAMMPS runs is also written, in order, to ``in.lammps`` in the run directory, so that file is
exactly what ran. LAMMPS writes ``log.lammps`` and the trajectory dump there; file names are fixed
constants and LAMMPS runs with the run directory as its working directory, so no user-given string
ever reaches LAMMPS's command parser.

The PyPI ``lammps`` wheel links to ``libmpi.so.12`` from the ``mpich`` wheel but cannot find it on
its own; :func:`load_lammps` loads it first (see NOTES).

Parallel runs: ``threads`` > 1 switches on LAMMPS's OpenMP styles (``package omp``, ``suffix omp``)
in-process. When Python itself runs under ``mpiexec`` (``pyspam expand --np K`` starts
:mod:`pyspam.mpi_worker` that way), every rank runs :func:`run_free_expansion` with the same
arguments and LAMMPS decomposes the box among them; rank 0 alone writes the Python-side files
(``in.lammps``, ``checkpoint.json``, the data and table files, the dump's final name), the commands
it alone can build reach the other ranks through LAMMPS's own ``include`` (read on rank 0 and
broadcast), and every collective call (thermo, gathers, variables) is made by all ranks in the same
order.
"""

from __future__ import annotations

import contextlib
import ctypes
import functools
import importlib.metadata
import importlib.resources
import json
import math
import numbers
import os
import re
import string
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .errors import LammpsError, ParameterError, SetupError
from .results import write_json_atomic, write_npz_atomic
from .table import LeptonSpec, TableSpec

INPUT_FILE = "in.lammps"
LOG_FILE = "log.lammps"
DATA_FILE = "initial.data"
DUMP_FILE = "trajectory.lammpstrj"
DUMP_PART = DUMP_FILE + ".part"
CHECKPOINT_FILE = "checkpoint.json"
CHECKPOINT_RESTARTS = ("checkpoint-a.restart", "checkpoint-b.restart")

#: strings allowed into a template: one word of letters, digits and ``_ . -`` (file names we chose,
#: style names from fixed lists). Anything else (spaces, quotes, ``$``, ``&``, ``#``) is refused.
_WORD = re.compile(r"[A-Za-z][A-Za-z0-9_.\-]*\Z")

_lammps_class = None
_world = (0, 1)

#: how LAMMPS divides the box among MPI ranks: its default brick grid ("none"), recursive coordinate
#: bisection once at the start ("static"), or at the start and every BALANCE_EVERY steps ("dynamic")
BALANCE = ("none", "static", "dynamic")
BALANCE_EVERY = 100
#: dynamic rebalancing happens when max/mean atoms per rank exceeds this
BALANCE_THRESHOLD = 1.05
#: under MPI, rank 0 writes the commands only it can build here; every rank then ``include``s it
SHARED_INPUT = "shared_commands.in"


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
    # OpenMP threads (--threads) that sleep rather than spin while waiting: on a machine whose
    # cores are shared, spinning threads lose their core and every step waits (measured in
    # benchmarks/RESULTS.md); libgomp reads this once, when the LAMMPS library loads it below.
    # No effect on runs without the /omp styles; OMP_WAIT_POLICY=active in the environment wins.
    os.environ.setdefault("OMP_WAIT_POLICY", "passive")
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
    """LAMMPS version as ``YYYYMMDD`` (of the loaded library; asked once per process)."""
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

    def atoms_by_id(self, name: str, ncols: int = 2) -> np.ndarray:
        """Per-atom array ``name`` (``"x"``, ``"v"``), local atoms ordered by id, float64 copy.

        Under MPI every atom, gathered from all ranks in id order (a collective: all ranks call it).
        """
        if self.nprocs > 1:
            n = self.lmp.get_natoms()
            data = np.ctypeslib.as_array(self.lmp.gather_atoms(name, 1, 3)).reshape(n, 3)
            return np.array(data[:, :ncols], dtype=np.float64)
        n = self.lmp.extract_setting("nlocal")
        ids = np.array(self.lmp.numpy.extract_atom("id")[:n], dtype=np.int64)
        data = np.array(self.lmp.numpy.extract_atom(name)[:n, :ncols], dtype=np.float64)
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
    x, v : ndarray, shape (N, 2)
        Positions (inside the box) and velocities; atom ids are ``1..N`` in row order.
    box_lo, box_hi : array_like, shape (2,)
        Box bounds in x and y (of the untilted box, LAMMPS's convention).
    tilt : float
        xy tilt of a triclinic cell (0: orthorhombic).
    """
    n = len(x)
    ids = np.arange(1, n + 1)
    with open(path, "w") as fh:
        fh.write(f"pyspam initial state\n\n{n} atoms\n1 atom types\n\n")
        for lo, hi, ax in zip(box_lo, box_hi, "xy"):
            fh.write(f"{float(lo):.17g} {float(hi):.17g} {ax}lo {ax}hi\n")
        fh.write("-0.5 0.5 zlo zhi\n")
        if tilt:
            fh.write(f"{float(tilt):.17g} 0 0 xy xz yz\n")
        fh.write("\nAtoms # atomic\n\n")
        np.savetxt(fh, np.column_stack([ids, np.ones(n), x, np.zeros(n)]),
                   fmt=["%d", "%d", "%.17g", "%.17g", "%.17g"])
        fh.write("\nVelocities\n\n")
        np.savetxt(fh, np.column_stack([ids, v, np.zeros(n)]),
                   fmt=["%d", "%.17g", "%.17g", "%.17g"])


@dataclass
class MDResult:
    """What a LAMMPS run returns: per-frame thermo (float64), final state, timings, table error."""

    step: np.ndarray
    pe: np.ndarray
    ke: np.ndarray
    press: np.ndarray
    e_self: float
    x_final: np.ndarray
    v_final: np.ndarray
    table_error: dict
    wall_md: float
    wall_setup: float
    lammps_version: str
    completed: bool = True
    extra: dict = field(default_factory=dict)

    @property
    def E_total(self) -> np.ndarray:
        """Total SPAM energy per frame: PE + KE + the self terms N m D^2 w(0)/2 (LAMMPS omits them)."""
        return self.pe + self.ke + self.e_self

    @property
    def energy_error(self) -> np.ndarray:
        return (self.E_total - self.E_total[0]) / self.E_total[0]


def check_close_pairs(x, box_lo, box_hi, pair: TableSpec | LeptonSpec, tilt: float = 0.0) -> None:
    """Refuse, before LAMMPS starts, a state LAMMPS cannot evaluate: a pair closer than the table's
    first point (LAMMPS would abort), or exactly coincident particles for Lepton (NaN force)."""
    from scipy.spatial import cKDTree

    from .analysis import hex_as_rectangle, wrap
    from .errors import PyspamError

    r_min = getattr(pair, "r_inner", 0.0)
    box = np.asarray(box_hi, float) - np.asarray(box_lo, float)
    xw = np.asarray(x, float) - box_lo
    if tilt:
        xw, box = hex_as_rectangle(xw, box, tilt)  # pairs appear twice there: only counts change
    xw = wrap(xw, box)
    close = cKDTree(xw, boxsize=box).query_pairs(max(r_min, 1e-12), output_type="ndarray")
    if len(close):
        i, j = close[0]
        raise PyspamError(
            f"particles {i + 1} and {j + 1} (and {len(close) - 1} more pairs) are closer than "
            f"{max(r_min, 1e-12):g} at the start: LAMMPS's {pair.pair_style} cannot evaluate them "
            "(the table's first point / Lepton's (dE/dr)/r); the numpy engine (--engine numpy) "
            "is exact for coincident particles")


def setup_commands(run_dir, x, v, box_lo, box_hi, pair: TableSpec | LeptonSpec,
                   tilt: float = 0.0) -> list[str]:
    """Write the data file (and the pair table) into ``run_dir``; return the commands that define
    the system and its pair potential (``system.in`` then the pair's template). A state with
    pairs LAMMPS cannot evaluate is refused first (:func:`check_close_pairs`)."""
    check_close_pairs(x, box_lo, box_hi, pair, tilt)
    Path(run_dir).mkdir(parents=True, exist_ok=True)
    write_data_file(Path(run_dir) / DATA_FILE, x, v, box_lo, box_hi, tilt)
    pair.prepare(run_dir)
    return (fill_template("system", {"data_file": DATA_FILE, "m": pair.m})
            + fill_template(pair.template, pair.template_values()))


def _explain(exc: LammpsError, dt: float, h: float, rho_max: float, v_max: float) -> LammpsError:
    """Add what to change to the LAMMPS errors a free expansion can meet."""
    from .stability import stable_dt, suggested_dt

    msg = str(exc)
    if "table inner cutoff" in msg:
        hint = ("two particles came closer than the table's first point (exactly coincident "
                "particles?); the numpy engine (--engine numpy) is exact at r = 0")
    elif "Lost atoms" in msg or "Out of range atoms" in msg or "Non-numeric" in msg:
        hint = (f"particles flew off: dt = {dt:g} against the stability estimate "
                f"{stable_dt(h, rho_max, v_max):.3g}; try --dt {suggested_dt(h, rho_max, v_max):g}")
    else:
        return exc
    out = LammpsError(f"{msg}; {hint}")
    out.mpi_abort = getattr(exc, "mpi_abort", False)
    return out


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
        for line in fh:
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


def run_free_expansion(run_dir, x, v, box_lo, box_hi, *, table: TableSpec | LeptonSpec, dt: float,
                       dump_every: int, frames: int, skin: float = 1.0, progress=None,
                       energy_threshold: float | None = None, rho_max: float = 1.0,
                       v_max: float | None = None, resume: bool = False,
                       stop=None, tilt: float = 0.0, threads: int = 1,
                       balance: str = "none") -> MDResult:
    """Run the Lucy MD with velocity Verlet and dump ``frames`` frames, ``dump_every`` steps apart.

    Each frame interval is one LAMMPS ``run`` (with its set-up), followed by a checkpoint (a
    restart file and ``checkpoint.json`` with the thermo so far), so an interrupted run resumes
    from its last frame and, being the same sequence of runs, reproduces the uninterrupted one
    bit for bit.

    Parameters
    ----------
    run_dir : path
        Directory (created if needed); receives ``in.lammps``, ``log.lammps``, the data, table,
        checkpoint and dump files (the dump is ``trajectory.lammpstrj.part`` until the run ends).
    x, v : ndarray, shape (N, 2)
        Initial positions and velocities (lattice spacings, per time unit m/(D rho0)).
    box_lo, box_hi : array_like, shape (2,)
        Periodic box bounds.
    table : TableSpec or LeptonSpec
        How LAMMPS evaluates the pair potential (kernel, m, D; table style and size).
    dt : float
        Time step.
    dump_every, frames : int
        Steps between frames and number of frames (t = 0 included); the run is
        ``dump_every * (frames - 1)`` steps.
    skin : float
        Neighbour-list skin.
    progress : callable, optional
        Called as ``progress(frames_done, frames)`` after each frame.
    energy_threshold : float, optional
        Stop (LAMMPS ``fix halt``, checked every few steps) and raise
        :class:`~pyspam.errors.InstabilityError` once the relative total-energy error passes it or
        is not finite. Default :data:`pyspam.stability.ENERGY_THRESHOLD`; ``math.inf`` switches
        the guard off.
    rho_max, v_max : float
        Densest state and fastest speed expected, for the stability estimate in messages
        (``v_max`` defaults to the initial fastest speed, at least sqrt(2) c0).
    resume : bool
        Continue from ``run_dir``'s last checkpoint (``x`` and ``v`` then only give N).
    tilt : float
        xy tilt of a triclinic (hexagonal) cell; 0 for the orthorhombic box.
    stop : pyspam.interrupt.StopRequest, optional
        If a signal arrives, LAMMPS is told to stop (its soft timeout) and
        :class:`~pyspam.errors.Interrupted` is raised at the end of that chunk; the dump keeps
        the frames completed and the checkpoint the last of them. Under MPI every rank's signal
        handler raises its own ``stop_request`` and a ``fix halt`` on the maximum over the ranks
        (``mpi.in``, checked every few steps) stops all ranks at the same step.
    threads : int
        OpenMP threads per rank (LAMMPS's ``/omp`` styles); 1 runs the plain styles.
    balance : str
        Load balancing under MPI, one of :data:`BALANCE` (``balance.in``, ``balance_dynamic.in``).

    Serially (one rank, one thread) the commands are exactly those of a run without these options.
    """
    from .errors import InstabilityError, Interrupted
    from .stability import ENERGY_THRESHOLD, instability_message

    run_dir = Path(run_dir).resolve()  # LAMMPS works inside it; relative paths would break
    n = len(x)
    h = table.kernel.h
    threshold = ENERGY_THRESHOLD if energy_threshold is None else energy_threshold
    if v_max is None:
        v_max = max(float(np.max(np.hypot(v[:, 0], v[:, 1]))), math.sqrt(2.0) * table.D)
    e_self = 0.5 * n * table.m * table.D**2 * table.kernel.w0
    t0 = time.perf_counter()
    ckpt_file = run_dir / CHECKPOINT_FILE
    rank0 = mpi_world()[0] == 0  # under MPI, rank 0 alone touches the files
    if resume:
        ckpt = json.loads(ckpt_file.read_text())
        first = ckpt["frame"] + 1
        rec = {k: list(ckpt[k]) for k in ("step", "pe", "ke", "press")}
        wall_md = float(ckpt["wall_md"])  # the MD time of the sessions before (all of them)
        if rank0:
            # keep the frames up to the checkpoint's; the resumed dump starts after it (delay)
            reopen_dump(run_dir, n, ckpt["frame"] + 1)
            table.prepare(run_dir)
        lines = (["# --- resumed from the checkpoint at step %d ---" % ckpt["checkpoint_step"]]
                 + fill_template("resume", {"restart_file": ckpt["restart_file"]})
                 + fill_template(table.template, table.template_values()))
    else:
        first, ckpt = 0, None
        rec = {k: [] for k in ("step", "pe", "ke", "press")}
        wall_md = 0.0
        lines = setup_commands(run_dir, x, v, box_lo, box_hi, table, tilt) if rank0 else []
    at = 1 if resume else 0  # OpenMP first (after the resume note): suffix before the styles
    lines[at:at] = omp_commands(threads)
    lines += fill_template("free_expansion", {"skin": skin, "dt": dt, "dump_every": dump_every,
                                              "dump_file": DUMP_PART,
                                              "append": "yes" if resume else "no",
                                              "dump_delay": ckpt["checkpoint_step"] + 1
                                              if resume else 0})
    lines += balance_commands(balance)
    on_signal = None
    extra = {"np": 1, "threads": int(threads), "balance": balance}
    with LammpsSession(run_dir, append=resume) as s:
        version = str(s.lmp.version())
        collective = s.nprocs > 1  # under MPI: stop every rank at the same step (mpi.in)
        extra["np"] = s.nprocs
        if collective:
            lines += fill_template("mpi", {"check_every": max(1, min(int(dump_every), 10))})
        # Under MPI the signal watcher may touch LAMMPS only while a run is going (defining
        # variables at the same time corrupts the input being broadcast: seen); between runs the
        # main thread passes the signal on (sync_stop)
        running, lock = [False], threading.Lock()

        def sync_stop() -> None:
            if collective and stop is not None and stop.requested:
                s.lmp.set_internal_variable("stop_request", 1.0)

        def set_running(flag: bool) -> None:
            with lock:  # never while the watcher is inside LAMMPS
                running[0] = flag

        def watcher_stop() -> None:
            with lock:
                if running[0]:
                    sync_stop()

        if stop is not None:
            on_signal = watcher_stop if collective else s.lmp.force_timeout
            stop.on_signal(on_signal)

        def stop_requested() -> bool:
            if collective:  # the largest stop_request over the ranks: the same on every rank
                sync_stop()
                return s.lmp.extract_compute("stop_max", 0, 0) > 0.5
            return stop is not None and stop.requested

        def interrupted(step: int):
            return Interrupted(f"interrupted by {stop.describe()} at step {step}",
                               stop.signum or 2, step)

        try:
            s.shared_commands(lines)
            if ckpt is not None and ckpt.get("positions_file"):
                with np.load(run_dir / ckpt["positions_file"]) as z:
                    s.set_positions(z["x"])
            terr = table.measured_error(run_dir) if rank0 else {}
            e0 = ckpt["e0"] if ckpt else None
            guarded = False
            for frame in range(first, frames):
                if e0 is not None and not guarded and math.isfinite(threshold):
                    s.commands(fill_template("guard", {
                        "e_self": e_self, "e0": e0, "threshold": threshold,
                        "check_every": max(1, min(int(dump_every), 10))}))
                    guarded = True
                tic = time.perf_counter()
                try:
                    set_running(True)
                    sync_stop()
                    s.command("run 0" if frame == 0 else f"run {int(dump_every)}")
                except LammpsError as exc:
                    raise _explain(exc, dt, h, rho_max, v_max) from None
                finally:
                    set_running(False)
                wall_md += time.perf_counter() - tic
                step = int(s.lmp.get_thermo("step"))
                if step != frame * dump_every and stop_requested():
                    raise interrupted(step)
                if collective and frame == first:
                    extra["atoms_per_rank_start"] = s.atoms_per_rank()
                if frame == 0:
                    e0 = s.thermo("pe") + s.thermo("ke") + e_self
                elif guarded and (step != frame * dump_every
                                  or s.lmp.extract_variable("unstable") > 0.5):
                    # fix halt stopped the run, or the chunk ended on the step it would have
                    drift = s.lmp.extract_variable("e_drift")
                    what = (f"energy error {drift:.2e} > {threshold:g}" if math.isfinite(drift)
                            else "the energy is not finite")
                    raise InstabilityError(instability_message(step, step * dt, what, dt, h,
                                                               rho_max, v_max), step)
                rec["step"].append(step)
                rec["pe"].append(s.thermo("pe"))
                rec["press"].append(s.thermo("press"))
                # KE summed here in id order: LAMMPS's own reduction (in memory order) can differ
                # in the last bit after a restart, and resumed runs must be bit-identical
                vel = s.atoms_by_id("v")
                rec["ke"].append(0.5 * table.m * float(np.sum(vel * vel)))
                restart = CHECKPOINT_RESTARTS[frame % 2]
                s.command(f"write_restart {restart}")
                positions = None
                if tilt:  # the positions read_restart would round-trip (set_positions)
                    positions = restart.replace(".restart", ".x.npz")
                    x_now = s.atoms_by_id("x")
                    if rank0:
                        write_npz_atomic(run_dir / positions, x=x_now)
                if rank0:
                    write_json_atomic(ckpt_file, {"frame": frame, "checkpoint_step": step,
                                                  "restart_file": restart, "e0": e0,
                                                  "positions_file": positions,
                                                  "wall_md": wall_md, **rec})
                if progress is not None:
                    progress(frame + 1, frames)
                if stop_requested():
                    raise interrupted(step)
            xf, vf = s.atoms_by_id("x"), s.atoms_by_id("v")
            if collective:
                extra["atoms_per_rank_end"] = s.atoms_per_rank()
        finally:
            if on_signal is not None:
                stop.remove(on_signal)
            s.close_dumps()
            if rank0:
                finalize_dump(run_dir, n)
    # this session's times (a resumed run's checkpoint carries the MD time of all before it)
    extra["wall_md_all_sessions"] = wall_md
    wall_md -= float(ckpt["wall_md"]) if ckpt else 0.0
    wall_setup = time.perf_counter() - t0 - wall_md
    arrays = {k: np.array(val) for k, val in rec.items()}
    return MDResult(step=arrays["step"], pe=arrays["pe"], ke=arrays["ke"], press=arrays["press"],
                    e_self=e_self, x_final=xf, v_final=vf, table_error=terr, wall_md=wall_md,
                    wall_setup=wall_setup, lammps_version=version, extra=extra)


def lammps_forces(run_dir, x, box_lo, box_hi, pair: TableSpec | LeptonSpec):
    """LAMMPS's forces (N, 2), potential energy and virial pressure on one configuration.

    Positions ``x`` (N, 2) inside ``[box_lo, box_hi)``; forces are returned in row (id) order.
    """
    x = np.asarray(x, dtype=np.float64)
    run_dir = Path(run_dir).resolve()
    with LammpsSession(run_dir) as s:
        s.commands(setup_commands(run_dir, x, np.zeros_like(x), box_lo, box_hi, pair))
        s.commands(["thermo_style custom step pe press", "thermo_modify norm no", "run 0"])
        return s.atoms_by_id("f"), s.thermo("pe"), s.thermo("press")


def sample_trajectory(run_dir, x, v, box_lo, box_hi, pair: TableSpec | LeptonSpec, *, dt: float,
                      every: int, samples: int, reverse_at: int | None = None,
                      skin: float = 1.0, neigh_every: int = 1, neigh_check: bool = True,
                      timing: dict | None = None):
    """Velocity Verlet from ``(x, v)``; float64 positions and velocities after every ``every``
    steps, ``samples`` times (the start included as sample 0).

    With ``reverse_at = k``, all velocities are negated after sample ``k`` (time reversal: the run
    then retraces its path). Returns ``(X, V)``, each of shape (samples, N, 2), rows in id order;
    positions are LAMMPS's (wrapped at re-neighbouring: compare them by minimum image). If
    ``timing`` is a dict it receives ``run`` (seconds inside LAMMPS ``run`` commands after the
    first set-up) and ``setup`` (start-up, input, first neighbour list and forces). The
    neighbour list is checked every ``neigh_every`` steps and rebuilt when some atom moved more
    than half the skin (``neigh_check``) or at every check (``neigh_check=False``).
    """
    run_dir = Path(run_dir).resolve()
    X, V = [], []
    t0 = time.perf_counter()
    wall_run = 0.0
    with LammpsSession(run_dir) as s:
        s.commands(setup_commands(run_dir, x, v, box_lo, box_hi, pair))
        s.commands([f"neighbor {float(skin):.17g} bin",
                    f"neigh_modify every {int(neigh_every)} delay 0 check "
                    f"{'yes' if neigh_check else 'no'}",
                    f"timestep {float(dt):.17g}", "fix integrate all nve", "thermo 0", "run 0"])
        for k in range(samples):
            if k:
                tic = time.perf_counter()
                s.command(f"run {int(every)} pre no post no")
                wall_run += time.perf_counter() - tic
            X.append(s.atoms_by_id("x"))
            V.append(s.atoms_by_id("v"))
            if reverse_at is not None and k == reverse_at:
                nlocal = s.lmp.extract_setting("nlocal")
                s.lmp.numpy.extract_atom("v")[:nlocal] *= -1.0  # a view into LAMMPS's memory
    if timing is not None:
        timing["run"] = wall_run
        timing["setup"] = time.perf_counter() - t0 - wall_run
    return np.array(X), np.array(V)
