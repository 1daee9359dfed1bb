"""Engine layer, LAMMPS: run the Lucy-potential MD in-process through the LAMMPS Python module.

The runs live here (:func:`run_free_expansion`, :func:`lammps_forces`, :func:`sample_trajectory`);
starting LAMMPS, templates, input files and the dump's life cycle are :mod:`pyspam.lammps_session`,
whose names this module re-exports.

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
(``in.lammps``, ``checkpoint.json`` and the thermo record, the data and table files, the dump's
final name), the commands it alone can build reach the other ranks through LAMMPS's own
``include`` (read on rank 0 and broadcast), and every collective call (thermo, gathers,
variables) is made by all ranks in the same order.
"""

from __future__ import annotations

import json
import math
import os
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .errors import LammpsError
from .lammps_loop import ChunkActions, ChunkLoop
from .lammps_session import (BALANCE, BALANCE_EVERY, BALANCE_THRESHOLD, DATA_FILE, DUMP_FILE,
                             DUMP_PART, INPUT_FILE, LOG_FILE, SHARED_INPUT, LammpsSession,
                             balance_commands, check_close_pairs, fill_template, finalize_dump,
                             lammps_version, load_lammps, mpi_world, omp_commands, reopen_dump,
                             setup_commands, write_data_file)
from .dump_frames import FRAMES_DIR, clear_frames, complete_text_dump
from .results import write_json_atomic, write_npz_atomic
from .pair_spec import EamSpec, LeptonSpec, TableSpec

#: the runs here, and the session layer's names that callers have always imported from here
__all__ = ["LammpsRecord", "run_free_expansion", "lammps_forces", "sample_trajectory",
           "CHECKPOINT_FILE", "CHECKPOINT_RESTARTS", "CHECKPOINT_STEPS", "THERMO_FILE",
           "checkpoint_frame", "read_thermo",
           "checkpoint_interval", "SORT_EVERY", "sort_interval", "BALANCE",
           "BALANCE_EVERY", "BALANCE_THRESHOLD", "DATA_FILE", "DUMP_FILE", "DUMP_PART", "INPUT_FILE", "LOG_FILE",
           "SHARED_INPUT", "LammpsSession", "balance_commands", "check_close_pairs",
           "fill_template", "finalize_dump", "lammps_version", "load_lammps", "mpi_world",
           "omp_commands", "reopen_dump", "setup_commands", "write_data_file"]

CHECKPOINT_FILE = "checkpoint.json"
#: the thermo of every frame so far, one JSON line ``[step, pe, ke, press]`` a frame, appended as
#: each frame ends: ``checkpoint.json`` holding the whole record grew with the frames, and
#: rewriting it at every frame cost 3.8 s of a 23 s run of 1001 frames (issue 17)
THERMO_FILE = "checkpoint-thermo.jsonl"
#: the thermo quantities a LAMMPS run records at every frame, in THERMO_FILE's order
THERMO_KEYS = ("step", "pe", "ke", "press")
#: checkpoint c's restart file (frame c * checkpoint_every's) is ``CHECKPOINT_RESTARTS[c % 2]``
CHECKPOINT_RESTARTS = ("checkpoint-a.restart", "checkpoint-b.restart")
#: a LAMMPS run's checkpoints come about this many steps apart by default
#: (:func:`checkpoint_interval`)
CHECKPOINT_STEPS = 1000
#: LAMMPS sorts the atoms in memory about this often (steps): unsorted, a mixed gas cost up to
#: 6x a step at N = 262144 (docs/scaling.md); 50 to 200 are alike (the settings sweep,
#: benchmarks/RESULTS.md)
SORT_EVERY = 100


def checkpoint_interval(dump_every: int) -> int:
    """Frames between a LAMMPS run's checkpoints by default: the whole number nearest
    :data:`CHECKPOINT_STEPS` steps, at least one frame (128 steps a frame -> 8; 1024 -> 1).

    A checkpoint is a restart file LAMMPS writes in its run, and a restart step rebuilds the
    neighbour lists: at the default run's 128 steps a frame, LAMMPS's loop with the pipeline's
    commands took 1.012x bare LAMMPS's with a checkpoint at every frame, 0.997x at every eighth
    (``benchmarks/inrun_ab.py``, issue 17).
    An interrupted run resumes from its last checkpoint and repeats the frames after it, at most
    about this many steps (4 s of the default run here).
    """
    return max(1, round(CHECKPOINT_STEPS / int(dump_every)))


def checkpoint_frame(ckpt: dict) -> int:
    """The frame of the checkpoint ``checkpoint.json`` (read as ``ckpt``) names: a resume keeps
    the frames up to it and runs the later ones again (a checkpoint written before
    ``checkpoint_every`` existed was its own frame's)."""
    return int(ckpt.get("checkpoint_frame", ckpt["frame"]))


def read_thermo(run_dir, ckpt: dict, frames: int) -> dict:
    """The thermo record (:data:`THERMO_KEYS`, lists) of a run's first ``frames`` frames, from
    :data:`THERMO_FILE` (or, for a run checkpointed before that file existed, from the lists in
    ``checkpoint.json``, read as ``ckpt``).

    Raises
    ------
    LammpsError
        If the record holds fewer frames, or a line of it is not a frame's.
    """
    if "step" in ckpt:  # written before THERMO_FILE: the record in checkpoint.json
        rows = list(zip(*(ckpt[k] for k in THERMO_KEYS)))
    else:
        path = Path(run_dir) / THERMO_FILE
        rows = []
        try:
            with open(path) as f:
                for line in f:
                    if len(rows) == frames:
                        break
                    rows.append(json.loads(line))
        except FileNotFoundError:
            raise LammpsError(f"the checkpoint cannot be resumed: {path} is missing") from None
        except ValueError:
            raise LammpsError(f"the checkpoint cannot be resumed: line {len(rows) + 1} of {path} "
                              "is not a frame's thermo") from None
    if len(rows) < frames or any(len(r) != len(THERMO_KEYS) for r in rows[:frames]):
        raise LammpsError(f"the checkpoint cannot be resumed: its thermo record holds "
                          f"{len(rows)} frames, not the {frames} up to the checkpoint")
    return {k: [r[i] for r in rows[:frames]] for i, k in enumerate(THERMO_KEYS)}


def _open_thermo(run_dir: Path, rec: dict):
    """:data:`THERMO_FILE` holding ``rec``'s frames (none for a new run, a resumed run's up to
    its checkpoint), open for appending the next ones."""
    path = run_dir / THERMO_FILE
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    with open(tmp, "w") as f:
        f.writelines(json.dumps(list(row)) + "\n" for row in zip(*(rec[k] for k in THERMO_KEYS)))
    os.replace(tmp, path)  # other ranks may be reading the old one's first lines
    return open(path, "a")


def sort_interval(dump_every: int) -> int:
    """The divisor of ``dump_every`` nearest :data:`SORT_EVERY` by ratio, not below 50 steps
    (a frame interval below 50 is its own): 128 -> 128, 62 -> 62, 300 -> 100, a prime 1009 -> 1009.

    The frames' steps must be sort steps: a run resumed from a frame's restart file sorts in its
    set-up, and the uninterrupted run must have sorted there too to stay bit for bit the same.
    """
    divisors = [d for d in range(min(dump_every, 50), dump_every + 1) if dump_every % d == 0]
    return min(divisors, key=lambda d: (abs(math.log(d / SORT_EVERY)), -d))


@dataclass
class LammpsRecord:
    """What a LAMMPS run returns: per-frame thermo (float64), final state, timings, table error.

    ``ke`` is summed here in id order, so a resumed run's is the uninterrupted run's bit for bit;
    ``press`` is LAMMPS's own, whose sums can differ in the last bit after a resume (4 of the 156
    frames after a resume at frame 100 of 256, N = 4096, at 6934403 as at 460cc61). ``press`` is
    not in ``results.h5``, whose series (``E_total_md``, from ``pe`` and ``ke``, among them) a
    resume reproduces bit for bit."""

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


class _FrameActions(ChunkActions):
    """The free expansion's actions: one chunk per dumped frame, then its thermo, appended to
    :data:`THERMO_FILE`, then ``checkpoint.json`` (the frames done and the last checkpoint: the
    restart file LAMMPS wrote on every ``every``-th frame's step) and progress; the energy guard
    (``lammps_inputs/guard.in``) from the first frame on, its reference the energy there, checked on
    every frame's last step. There LAMMPS tallies the potential energy for the thermo output anyway;
    any ``fix halt`` on a variable makes it tally the energy on the fix's own steps too, and
    checking every 10 steps cost 0.26-0.3 s of the default run's 5.7 s (issue 17,
    benchmarks/RESULTS.md). A blow-up between frames that the guard would catch late stops LAMMPS
    itself first (lost atoms, a pair inside the table's first point), in one line with a hint."""

    def __init__(self, s, run_dir, rec, *, pair, e0, e_self, m, threshold, dump_every, frames,
                 tilt, rank0, first, extra, progress, explain, unstable, stopped, every=1,
                 last=None, thermo=None):
        self.s, self.run_dir, self.rec, self.pair = s, run_dir, rec, pair
        self.e0, self.e_self, self.m, self.threshold = e0, e_self, m, threshold
        self.dump_every, self.frames, self.tilt = dump_every, frames, tilt
        self.rank0, self.first, self.extra, self.progress = rank0, first, extra, progress
        self.explain, self.unstable, self.stopped = explain, unstable, stopped
        self.guarded = False
        self.continues = False  # whether LAMMPS's state is its last run's, untouched since
        self.every = int(every)  # frames between checkpoints
        self.last = last  # the last checkpoint (frame, step, restart and positions files)
        self.thermo = thermo  # THERMO_FILE open for appending (rank 0)

    def before_run(self, loop, k, end):
        if self.e0 is not None and not self.guarded and math.isfinite(self.threshold):
            self.s.commands(fill_template("guard", {
                "e_self": self.e_self, "e0": self.e0, "threshold": self.threshold,
                "check_every": int(self.dump_every)}))
            self.guarded = True
            self.continues = False  # a new fix: LAMMPS must set up again

    def run_keywords(self, loop, k):
        # nothing touched LAMMPS's state since its last run (whose checkpoints' steps rebuilt
        # the neighbour lists and sorted as a resumed run's set-up does, free_expansion.in):
        # set-ups at the frames would only evaluate the forces again (1.4 steps each, issue 17)
        return " pre no" if self.continues else ""

    def failure(self, loop, step, end):
        if step != end and loop.stop_requested():
            return None  # the signal's stop: the loop raises Interrupted
        if step > 0:  # the pair's own guard (an EAM table's density range), checked every step
            tripped = self.pair.tripped(self.s.lmp)
            if tripped is not None:
                return self.stopped(step, tripped)
        if self.guarded and (step != end or self.s.lmp.extract_variable("unstable") > 0.5):
            # fix halt stopped the run, or the chunk ended on the step it would have
            drift = self.s.lmp.extract_variable("e_drift")
            what = (f"energy error {drift:.2e} > {self.threshold:g}" if math.isfinite(drift)
                    else "the energy is not finite")
            return self.unstable(step, what)
        return None

    def after_chunk(self, loop, frame, step):
        s, rec = self.s, self.rec
        if loop.collective and frame == self.first:
            self.extra["atoms_per_rank_start"] = s.atoms_per_rank()
        if frame == 0:
            self.e0 = s.thermo("pe") + s.thermo("ke") + self.e_self
        rec["step"].append(step)
        rec["pe"].append(s.thermo("pe"))
        rec["press"].append(s.thermo("press"))
        # KE summed here in id order: LAMMPS's own reduction (in memory order) can differ in the
        # last bit after a restart, and resumed runs must be bit-identical
        vel = s.atoms_by_id("v")
        rec["ke"].append(0.5 * self.m * float(np.sum(vel * vel)))
        # a triclinic cell's positions go through box units at every set-up and rebuild, which
        # is not idempotent in the last bit: a resumed run's set-up does it once more than the
        # uninterrupted run did, unless that run sets up at every frame as well
        self.continues = step > 0 and not self.tilt
        if frame % self.every == 0:  # a checkpoint: LAMMPS wrote its restart file on this step
            restart = CHECKPOINT_RESTARTS[(frame // self.every) % 2]
            if step == 0:  # run 0: LAMMPS writes restart files in runs only
                s.command(f"write_restart {restart}")  # (which sets up again: pbc, exchange)
            positions = None
            if self.tilt:  # the positions read_restart would round-trip (set_positions)
                positions = restart.replace(".restart", ".x.npz")
                x_now = s.atoms_by_id("x")
                if self.rank0:
                    write_npz_atomic(self.run_dir / positions, x=x_now)
            self.last = {"checkpoint_frame": frame, "checkpoint_step": step,
                         "restart_file": restart, "positions_file": positions}
        if self.rank0:  # every frame: progress (under MPI) and the analysis read "frame"
            # the frame's thermo first: checkpoint.json never counts a frame the record lacks
            self.thermo.write(json.dumps([rec[k][-1] for k in THERMO_KEYS]) + "\n")
            self.thermo.flush()
            write_json_atomic(self.run_dir / CHECKPOINT_FILE, {
                "frame": frame, **self.last, "checkpoint_every": self.every, "e0": self.e0,
                "wall_md": loop.wall})
        if self.progress is not None:
            self.progress(frame + 1, self.frames)


def run_free_expansion(run_dir, x, v, box_lo, box_hi, *, pair: TableSpec | LeptonSpec | EamSpec, dt: float,
                       dump_every: int, frames: int, skin: float = 1.0, progress=None,
                       energy_threshold: float | None = None, rho_max: float = 1.0,
                       v_max: float | None = None, resume: bool = False,
                       stop=None, tilt: float = 0.0, threads: int = 1,
                       balance: str = "none", pair_prepared: bool = False,
                       binary_frames: bool = False, check_table: bool = True,
                       checkpoint_every: int = 1) -> LammpsRecord:
    """Run the Lucy MD with velocity Verlet and dump ``frames`` frames, ``dump_every`` steps apart.

    Each frame interval is one LAMMPS ``run``, the first with its set-up and the others going on
    without one (``pre no``) as one long run would; every ``checkpoint_every``-th frame is a
    checkpoint: LAMMPS writes its restart file in the run, with the neighbour lists rebuilt and the
    atoms sorted on that step, and ``checkpoint.json`` (written at every frame, after its thermo is
    appended to :data:`THERMO_FILE`) names it, so an interrupted run resumes from its last
    checkpoint, repeats the frames after it, and, its set-up doing what the uninterrupted run did on
    that step, reproduces that run bit for bit (``lammps_inputs/free_expansion.in``). A triclinic
    cell (``tilt``) sets up at every frame: its set-ups change positions in the last bit, so a
    resumed run's must have a twin.

    Parameters
    ----------
    run_dir : path
        Directory (created if needed); receives ``in.lammps``, ``log.lammps``, the data, table,
        checkpoint and dump files (the dump is ``trajectory.lammpstrj.part`` until the run ends).
    x, v : ndarray, shape (N, 2)
        Initial positions and velocities (lattice spacings, per time unit m/(D rho0)).
    box_lo, box_hi : array_like, shape (2,)
        Periodic box bounds.
    pair : TableSpec, LeptonSpec or EamSpec
        The pair specification: how LAMMPS evaluates the SPAM forces (a pair table or Lepton for
        the paper's gas, an embedded-atom table for any equation of state).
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
        Stop (LAMMPS ``fix halt``, checked on every frame's last step) and raise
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
    pair_prepared : bool
        The pair's files are in ``run_dir`` already (``pair.prepare``; the pipeline writes them
        while it waits for the initial state).
    binary_frames : bool
        Dump each frame as a binary file (``frames/``, :mod:`pyspam.dump_frames`) for the
        analysis process to make into the text dump, which then keeps its ``.part`` name here
        (the caller finishes it); otherwise LAMMPS writes the text dump itself and this function
        gives it its final name.
    checkpoint_every : int
        Frames between checkpoints (:func:`checkpoint_interval` gives the pipeline's default); a
        resumed run keeps its checkpoint's.
    check_table : bool
        Check a pair table (``pair_write``, :meth:`~pyspam.pair_spec.TableSpec.measured_error`)
        in this run's set-up; false: it is checked elsewhere (the concurrent analysis,
        :meth:`~pyspam.pair_spec.TableSpec.check`) and the record's ``table_error`` is empty.

    Serially (one rank, one thread) the commands are exactly those of a run without these options.
    """
    from .errors import InstabilityError
    from .stability import ENERGY_THRESHOLD, instability_message

    run_dir = Path(run_dir).resolve()  # LAMMPS works inside it; relative paths would break
    n = len(x)
    h = pair.kernel.h
    threshold = ENERGY_THRESHOLD if energy_threshold is None else energy_threshold
    if v_max is None:
        v_max = max(float(np.max(np.sqrt(np.sum(np.square(v), axis=1)))),
                    math.sqrt(2.0) * pair.c0)
    e_self = pair.self_energy(n)
    t0 = time.perf_counter()
    ckpt_file = run_dir / CHECKPOINT_FILE
    rank0 = mpi_world()[0] == 0  # under MPI, rank 0 alone touches the files
    every = int(checkpoint_every)
    if every < 1:
        raise ValueError(f"checkpoint_every must be at least 1, not {checkpoint_every}")
    last = None
    if resume:
        ckpt = json.loads(ckpt_file.read_text())
        # a checkpoint written before checkpoint_every existed: one at every frame
        every = int(ckpt.get("checkpoint_every", 1))
        last = {"checkpoint_frame": checkpoint_frame(ckpt),
                **{k: ckpt.get(k) for k in ("checkpoint_step", "restart_file", "positions_file")}}
        first = last["checkpoint_frame"] + 1  # the frames after the checkpoint are run again
        rec = read_thermo(run_dir, ckpt, first)
        wall_md = float(ckpt["wall_md"])  # the MD time of the sessions before (all of them)
        if rank0:
            # frames up to the checkpoint still binary (the analysis process was killed with
            # the run) go to the text first; then the dump keeps the frames up to the
            # checkpoint's, and the resumed dump starts after it (delay)
            complete_text_dump(run_dir, n, np.shape(x)[1], dump_every,
                               up_to=ckpt["checkpoint_step"])
            reopen_dump(run_dir, n, first)
            pair.prepare(run_dir)
        lines = (["# --- resumed from the checkpoint at step %d ---" % ckpt["checkpoint_step"]]
                 + fill_template("resume", {"restart_file": ckpt["restart_file"]})
                 + pair.commands(check_table))
    else:
        first, ckpt = 0, None
        rec = {k: [] for k in THERMO_KEYS}
        wall_md = 0.0
        lines = (setup_commands(run_dir, x, v, box_lo, box_hi, pair, tilt,
                                prepared=pair_prepared, check=check_table) if rank0 else [])
        if rank0:
            clear_frames(run_dir)  # an old run's (--force)
    if rank0 and binary_frames:
        (run_dir / FRAMES_DIR).mkdir(exist_ok=True)
    at = 1 if resume else 0  # OpenMP first (after the resume note): suffix before the styles
    lines[at:at] = omp_commands(threads)
    # the first checkpoint whose restart file LAMMPS writes in this session's runs
    inrun = -(-max(first, 1) // every)
    lines += fill_template("free_expansion", {
        "skin": skin, "dt": dt, "dump_every": dump_every, "sort_every": sort_interval(dump_every),
        "restart_every": every * int(dump_every),
        "restart_first": CHECKPOINT_RESTARTS[inrun % 2],
        "restart_second": CHECKPOINT_RESTARTS[(inrun + 1) % 2]})
    delay = ckpt["checkpoint_step"] + 1 if resume else 0
    lines += (fill_template("dump_frames", {"dump_every": dump_every, "dump_delay": delay})
              if binary_frames else
              fill_template("dump_text", {"dump_every": dump_every, "dump_file": DUMP_PART,
                                          "append": "yes" if resume else "no",
                                          "dump_delay": delay}))
    lines += balance_commands(balance)
    extra = {"np": 1, "threads": int(threads), "balance": balance}
    with LammpsSession(run_dir, append=resume) as s:
        version = str(s.lmp.version())
        collective = s.nprocs > 1  # under MPI: stop every rank at the same step (mpi.in)
        extra["np"] = s.nprocs
        if collective:
            lines += fill_template("mpi", {"check_every": max(1, min(int(dump_every), 10))})
        thermo = None
        try:
            s.shared_commands(lines)
            held = s.lmp.extract_global("ntimestep")
            if ckpt is not None and held != ckpt["checkpoint_step"]:
                raise LammpsError(f"{ckpt['restart_file']} holds step {held}, not the "
                                  f"checkpoint's {ckpt['checkpoint_step']}: the checkpoint "
                                  "cannot be resumed")
            if ckpt is not None and ckpt.get("positions_file"):
                with np.load(run_dir / ckpt["positions_file"]) as z:
                    s.set_positions(z["x"])
            terr = pair.measured_error(run_dir) if rank0 and check_table else {}
            thermo = _open_thermo(run_dir, rec) if rank0 else None
            frame_actions = _FrameActions(
                s, run_dir, rec, pair=pair, e0=ckpt["e0"] if ckpt else None, e_self=e_self,
                m=pair.m,
                threshold=threshold, dump_every=dump_every, frames=frames, tilt=tilt,
                rank0=rank0, first=first, extra=extra, progress=progress,
                explain=lambda exc: _explain(exc, dt, h, rho_max, v_max),
                unstable=lambda step, what: InstabilityError(instability_message(
                    step, step * dt, what, dt, h, rho_max, v_max), step),
                stopped=lambda step, what: InstabilityError(
                    f"the run stopped at step {step} (t = {step * dt:g}): {what}", step),
                every=every, last=last, thermo=thermo)
            with ChunkLoop(s, done=ckpt["checkpoint_step"] if ckpt else 0, wall=wall_md,
                           stop=stop, collective=collective) as loop:
                loop.run([(frame, frame * dump_every) for frame in range(first, frames)],
                         frame_actions)
            wall_md = loop.wall
            xf, vf = s.atoms_by_id("x"), s.atoms_by_id("v")
            if collective:
                extra["atoms_per_rank_end"] = s.atoms_per_rank()
        finally:
            s.close_dumps()
            if thermo is not None:
                thermo.close()
            if rank0 and not binary_frames:
                finalize_dump(run_dir, n)
    # this session's times (a resumed run's checkpoint carries the MD time of all before it)
    extra["wall_md_all_sessions"] = wall_md
    wall_md -= float(ckpt["wall_md"]) if ckpt else 0.0
    wall_setup = time.perf_counter() - t0 - wall_md
    arrays = {k: np.array(val) for k, val in rec.items()}
    return LammpsRecord(step=arrays["step"], pe=arrays["pe"], ke=arrays["ke"], press=arrays["press"],
                    e_self=e_self, x_final=xf, v_final=vf, table_error=terr, wall_md=wall_md,
                    wall_setup=wall_setup, lammps_version=version, extra=extra)


def lammps_forces(run_dir, x, box_lo, box_hi, pair: TableSpec | LeptonSpec, tilt: float = 0.0):
    """LAMMPS's forces (N, 2), potential energy and virial pressure on one configuration.

    Positions ``x`` (N, 2) inside ``[box_lo, box_hi)`` (a triclinic cell with xy ``tilt``: inside
    the cell of base and height ``box_hi - box_lo``); forces are returned in row (id) order.
    """
    x = np.asarray(x, dtype=np.float64)
    run_dir = Path(run_dir).resolve()
    with LammpsSession(run_dir) as s:
        s.commands(setup_commands(run_dir, x, np.zeros_like(x), box_lo, box_hi, pair, tilt))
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
