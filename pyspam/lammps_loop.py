"""Engine layer, LAMMPS: the one run loop that every LAMMPS scene drives.

A LAMMPS run in pyspam is a sequence of ``run`` commands ("chunks"), each ending at a given step,
with periodic actions between them: read thermo, dump bookkeeping, checkpoint, guard, progress,
stop on a signal. The free expansion (one chunk per dumped frame,
:func:`pyspam.lammps_engine.run_free_expansion`) and the shear (a few chunks, each followed by a
checkpoint, :mod:`pyspam.shear_engine`) are both :class:`ChunkLoop` with their own
:class:`ChunkActions`; the loop owns what they share: the order of the checks, the MD wall time,
and the path of a signal to LAMMPS.

Signals (:class:`pyspam.interrupt.StopRequest`): serially, the signal watcher calls LAMMPS's
``force_timeout``, so the running ``run`` stops within a step. Under MPI (``collective``) every
rank's watcher raises its own ``stop_request`` variable and a ``fix halt`` on the maximum over the
ranks (``lammps_inputs/mpi.in``) stops all ranks at the same step; the watcher may touch LAMMPS only
while a run is going (defining a variable while the main thread broadcasts input corrupts it: seen),
so between runs the main thread passes the signal on. Every collective call is made by every rank
in the same order: the loop's decisions depend only on values that are the same on all ranks.
"""

from __future__ import annotations

import threading
import time

from .errors import Interrupted, LammpsError


class ChunkActions:
    """What a scene does around the loop's chunks; every method may be left as it is here.

    The loop calls, for each chunk ``k`` ending at step ``end``: :meth:`before_run`, the LAMMPS
    ``run`` (with :meth:`run_keywords`), :meth:`failure` (an exception if an invariant failed),
    then, if LAMMPS stopped early without a failure, :meth:`interrupted`; otherwise
    :meth:`after_chunk`, and a last check for a signal that arrived meanwhile.
    """

    def before_run(self, loop: "ChunkLoop", k: int, end: int) -> None:
        """Commands to give before chunk ``k`` (a guard once its reference is known, ...)."""

    def run_keywords(self, loop: "ChunkLoop", k: int) -> str:
        """Keywords of chunk ``k``'s ``run`` command after its length: ``""`` (LAMMPS's set-up:
        sort, neighbour lists, forces) or ``" pre no"`` where nothing changed since the last
        chunk, which then goes on as one run would (LAMMPS's first run sets up regardless)."""
        return ""

    def explain(self, exc: LammpsError) -> LammpsError:
        """A LAMMPS error of a chunk, with what to change added."""
        return exc

    def failure(self, loop: "ChunkLoop", step: int, end: int) -> Exception | None:
        """The exception to raise if the scene's guard stopped the run or failed by ``step``."""
        return None

    def after_chunk(self, loop: "ChunkLoop", k: int, step: int) -> None:
        """Record, checkpoint and report progress after chunk ``k`` ended at ``step``."""

    def interrupted(self, loop: "ChunkLoop", step: int) -> Exception:
        """The exception for a run stopped by a signal at ``step``."""
        stop = loop.stop
        if stop is None:  # only a signal should stop a chunk early: say so rather than go on
            return LammpsError(f"LAMMPS error: the run stopped at step {step}, before the end of "
                               "its chunk, with no signal and no guard to say why")
        return Interrupted(f"interrupted by {stop.describe()} at step {step}",
                           stop.signum or 2, step)


class ChunkLoop:
    """Run a :class:`~pyspam.lammps_session.LammpsSession` chunk by chunk.

    Parameters
    ----------
    session : LammpsSession
        Set up and ready to ``run``.
    done : int
        The current step (0, or a resumed run's checkpoint step).
    wall : float
        MD wall time already spent (a resumed run's sessions before this one).
    stop : pyspam.interrupt.StopRequest, optional
        Signals to stop on; the watcher is connected for the loop's lifetime (``with``).
    collective : bool
        Under MPI: stop through ``lammps_inputs/mpi.in`` (which must have been given) on all ranks.

    Use as a context manager around :meth:`run`; ``done`` and ``wall`` (seconds inside LAMMPS
    ``run`` commands) are kept up to date, so a checkpoint written by an action can store them.
    """

    def __init__(self, session, *, done: int = 0, wall: float = 0.0, stop=None,
                 collective: bool = False):
        self.session = session
        self.done = int(done)
        self.wall = float(wall)
        self.stop = stop
        self.collective = collective
        self._running = False
        self._lock = threading.Lock()
        self._on_signal = None

    # --- signals ------------------------------------------------------------------------------
    def _sync_stop(self) -> None:
        if self.collective and self.stop is not None and self.stop.requested:
            self.session.lmp.set_internal_variable("stop_request", 1.0)

    def _watcher(self) -> None:
        with self._lock:  # never while the main thread defines variables between runs
            if self._running:
                self._sync_stop()

    def _set_running(self, flag: bool) -> None:
        with self._lock:
            self._running = flag

    def stop_requested(self) -> bool:
        """Whether a signal asks the run to stop (under MPI: on any rank; the same on all)."""
        if self.collective:
            self._sync_stop()
            return self.session.lmp.extract_compute("stop_max", 0, 0) > 0.5
        return self.stop is not None and self.stop.requested

    def __enter__(self):
        if self.stop is not None:
            self._on_signal = self._watcher if self.collective else self.session.lmp.force_timeout
            self.stop.on_signal(self._on_signal)
        return self

    def __exit__(self, *exc):
        if self._on_signal is not None:
            self.stop.remove(self._on_signal)
            self._on_signal = None
        return False

    # --- the loop -----------------------------------------------------------------------------
    def run(self, chunks, actions: ChunkActions) -> None:
        """Run ``chunks``, pairs ``(k, end)``: chunk ``k`` runs from the current step to ``end``
        (``run 0`` when ``end`` is the current step: the set-up and forces of the start)."""
        s = self.session
        for k, end in chunks:
            if not self.collective and self.stop is not None and self.stop.requested:
                raise actions.interrupted(self, self.done)  # a signal before LAMMPS was told
            actions.before_run(self, k, end)
            line = f"run {int(end - self.done)}{actions.run_keywords(self, k)}"
            tic = time.perf_counter()
            try:
                self._set_running(True)
                self._sync_stop()
                s.command(line)
            except LammpsError as exc:
                raise actions.explain(exc) from None
            finally:
                self._set_running(False)
                self.wall += time.perf_counter() - tic
            step = int(s.lmp.get_thermo("step"))
            failure = actions.failure(self, step, end)
            if failure is not None:
                raise failure
            if step != end:  # a signal's soft timeout (or fix halt) stopped the run early
                raise actions.interrupted(self, step)
            self.done = step
            actions.after_chunk(self, k, step)
            if self.stop_requested():
                raise actions.interrupted(self, step)
