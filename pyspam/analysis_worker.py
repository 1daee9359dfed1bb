"""Pipeline layer: the analysis of a run's dump, frame by frame, in a second process while the MD
computes the next frames.

A serial run keeps one core busy with LAMMPS; the analysis, its imports (MDAnalysis, numba's
kernels, h5py, matplotlib) and the results file and figure used to follow the MD on the same
core. :class:`ConcurrentAnalysis` starts ``python -P -m pyspam.analysis_serve`` (the worker's own
module) before the MD; the worker computes the run's initial state if asked (while the pipeline
loads LAMMPS), pays those imports, then reads each frame from the
dump as soon as the engine says it is complete (``frames_ready``), with MDAnalysis's own LAMMPS
dump reader (:class:`pyspam.dump_reader.FastDumpReader`, kept open on the growing file), and
computes it with :func:`pyspam.analysis.timestep_row`, the very function
:class:`~pyspam.analysis.SPAMAnalysis` computes a frame with: the series are bit for bit those of
``pyspam analyze`` of the same dump.
At the end it hands the series back, then writes ``results.h5`` and the figure with the
attributes the pipeline adds. When LAMMPS dumps binary frames (:mod:`pyspam.dump_frames`), the
worker appends each to the text dump (compiled, :mod:`pyspam.text_frame`: LAMMPS's bytes), so
that the text dump is formatted on the core the MD leaves free, and analyses it from the frame's
doubles (:func:`pyspam.dump_reader.set_frame`, the function the text reader fills its Timesteps
with: the same float32 numbers as the text read back, tested). Its helper, a child it forks with
numpy alone imported (:class:`pyspam.analysis_serve._Helper`), checks the run's pair table
(:meth:`pyspam.pair_spec.TableSpec.check`) and prepares the run's figure while the MD runs, and
draws it while the worker writes ``results.h5``: two streams of work rather than one, for the
moments both cores are free of the MD (a short run's end, a ``--threads`` run's).

The two processes talk through the worker's stdin and stdout (pickled tuples); the worker's
stderr goes to a temporary file whose last line a failure quotes. The worker runs in its own
process group (out of the terminal's Ctrl-C) and ignores SIGINT: a signal stops the MD, and the
pipeline ends the worker. If the pipeline dies, the worker reads end-of-file and exits. Once it
has handed over the initial state (:meth:`ConcurrentAnalysis.request_state`) it runs under
Linux's SCHED_IDLE policy (:func:`idle`), so that it takes a core only when LAMMPS leaves one
idle. It stays in the pipeline's session: Linux's autogroups (``kernel.sched_autogroup_enabled``,
on here) schedule each session as one group, and a worker in a session of its own got, as its
group's share, half the machine against LAMMPS's threads whatever its policy (measured: 45-55%
of a core beside ``--threads 2``).

A run that ends well hands its worker back (:func:`release`): the next run of the same process
takes it (:func:`take`) with its imports paid, as a reusable executor keeps its workers (joblib's
loky); one kept worker at most, ended after :data:`IDLE_SECONDS` without a run or when the
process exits. A run that fails ends its worker.
"""

from __future__ import annotations

import atexit
import os
import pickle
import subprocess
import tempfile
import threading
from pathlib import Path

from .child import child_env, module_command
from .errors import PyspamError


class AnalysisFailed(PyspamError):
    """The concurrent analysis failed; ``frames_done`` frames had been analysed."""

    def __init__(self, message: str, frames_done: int):
        super().__init__(message)
        self.frames_done = frames_done


PARENT_ENV = "PYSPAM_ANALYSIS_PARENT"


class ConcurrentAnalysis:
    """The pipeline's side of the analysis process (see the module docstring).

    Started as early as possible, so that its imports overlap the pipeline's set-up; then
    :meth:`start` names the dump: ``dump`` the file being written (``trajectory.lammpstrj.part``;
    once renamed to ``final``, its final name, the worker reads that), ``dt``, ``kernel``, ``m``,
    ``eos``, ``grid``, ``tau`` as for :class:`pyspam.analysis.SPAMAnalysis` (``dt`` the MD time
    step).
    """

    def __init__(self):
        self._err = tempfile.TemporaryFile()
        self._timer = None
        self.ready = 0
        self._between_runs = True  # waiting for a run's first message: it may serve one
        # its start-up (a fresh Python importing numpy: 0.3-0.4 s) still ahead of it; false for
        # one started early (start_early) or kept from an earlier run (take)
        self.starting = True
        self._proc = subprocess.Popen(  # this very pyspam's module (pyspam.child)
            module_command("pyspam.analysis_serve"), stdin=subprocess.PIPE,
            stdout=subprocess.PIPE, stderr=self._err,
            env=child_env(**{PARENT_ENV: str(os.getpid())}), process_group=0)

    def request_state(self, scene) -> None:
        """Ask for ``scene.initial_state()``, computed here while the pipeline loads LAMMPS and
        writes its pair table: a large block's needs numba's density sums (importing numba and
        loading its compiled kernels is most of a second, which the pipeline's own process then
        never pays), the default block's 0.08-0.13 s of numpy (issue 17)."""
        self._between_runs = False
        self._send(("state", scene))

    def state(self):
        """The state :meth:`request_state` asked for, or None if the worker could not give it
        (the pipeline then computes it itself, and meets any error there)."""
        try:
            return self._reply()
        except AnalysisFailed:
            return None

    def alive(self) -> bool:
        """Whether the worker is still running (a dead one means: analyse after the MD)."""
        return self._proc.poll() is None

    def start(self, dump, final, *, dt: float, kernel, m: float, eos, grid, tau,
              convert: dict | None = None, table=None, exact=None) -> None:
        """What to analyse (the worker has been importing meanwhile). ``convert``: the frames
        come as binary files for the worker to append to the text dump first
        (:mod:`pyspam.dump_frames`), ``{"run_dir": ..., "dim": ..., "text_frames": frames
        already in the text dump}``. ``table``: ``{"spec": a TableSpec, "run_dir": where its
        file is written already}``, to check there while the MD runs
        (:meth:`~pyspam.pair_spec.TableSpec.check`; :meth:`table_error` gives the result).
        ``exact``: a slab or ball scene, whose frames are also compared with its exact solution
        (:class:`pyspam.exact_analysis.ExactComparison`; its series join the others)."""
        if convert is not None:
            convert = {**convert, "run_dir": str(Path(convert["run_dir"]).resolve())}
        if table is not None:
            table = {**table, "run_dir": str(Path(table["run_dir"]).resolve())}
        self._between_runs = False
        self.ready = 0
        self._send(("start", {"dump": str(Path(dump).resolve()),
                              "final": str(Path(final).resolve()), "dt": dt, "kernel": kernel,
                              "m": m, "eos": eos, "grid": grid, "tau": tau,
                              "convert": convert, "table": table, "exact": exact}))

    # --- messages ----------------------------------------------------------------------------
    def _send(self, msg) -> None:
        try:
            pickle.dump(msg, self._proc.stdin, protocol=pickle.HIGHEST_PROTOCOL)
            self._proc.stdin.flush()
        except (BrokenPipeError, OSError):
            pass  # the worker is gone: the next reply says why

    def _reply(self):
        try:
            msg = pickle.load(self._proc.stdout)
        except (EOFError, pickle.UnpicklingError, OSError):
            rc = self._proc.wait()
            self._err.seek(0)
            lines = self._err.read().decode(errors="replace").strip().splitlines()
            last = f": {lines[-1].strip()}" if lines else ""
            raise AnalysisFailed(f"the analysis process ended (exit status {rc}){last}",
                                 -1) from None
        if msg[0] == "error":
            raise AnalysisFailed(msg[1], msg[2])
        return msg[1]

    # --- the pipeline's calls ------------------------------------------------------------------
    def frames_ready(self, frames: int) -> None:
        """The dump holds its first ``frames`` frames whole (and flushed)."""
        if frames > self.ready:
            self.ready = int(frames)
            self._send(("ready", self.ready))

    def series(self, frames: int) -> dict:
        """The series of the dump's first ``frames`` frames (:data:`pyspam.series.SERIES`, and
        an exact scene's comparison with its solution)."""
        self.frames_ready(frames)
        self._send(("finish", int(frames)))
        reply = self._reply()
        self._table_error = reply["table_error"]
        self._versions = reply["versions"]
        return reply["series"]

    def versions(self) -> dict:
        """After :meth:`series`: the versions of the packages the worker analysed the frames
        with and writes the results with (:func:`pyspam.runs.package_versions`, of its own
        imported modules)."""
        return self._versions

    def table_error(self) -> dict | None:
        """After :meth:`series`: the table's error measured by the worker (the
        :meth:`~pyspam.pair_spec.TableSpec.measured_error` dict), or None if it was not asked
        to check one or could not (the pipeline then checks it itself)."""
        return getattr(self, "_table_error", None)

    def write(self, path, attrs: dict, series: dict, units, plot_path, title: str, n: int,
              dim: int) -> Path:
        """Write ``results.h5`` (:func:`pyspam.results.write_results`) and the figure
        (:func:`pyspam.plots.plot_entropy`) in the worker, whose imports are paid already."""
        # absolute paths: the worker may have been started in another working directory
        # (start_early, then a library caller's chdir)
        self._send(("write", {"path": str(Path(path).resolve()), "attrs": attrs,
                              "series": series, "units": units,
                              "plot_path": str(Path(plot_path).resolve()), "title": title,
                              "n": n, "dim": dim}))
        self._reply()
        self._between_runs = True  # the run is done: the worker waits for another
        return Path(path)

    def close(self) -> None:
        """End the worker (at once if it is still working)."""
        if self._proc.poll() is None:
            self._send(("exit", None))
            try:
                self._proc.stdin.close()
            except OSError:
                pass
            try:
                self._proc.wait(timeout=5)
            except subprocess.TimeoutExpired:
                self._proc.kill()
                self._proc.wait()
        for f in (self._proc.stdout, self._err):
            f.close()

    def kill(self) -> None:
        """End the worker now (the MD failed or was interrupted)."""
        if self._proc.poll() is None:
            self._proc.kill()
            self._proc.wait()
        self.close()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        """A run that ended well hands its worker back (:func:`release`), imports paid, for
        the next run of this process; after a failure the worker is ended."""
        if exc[0] is not None:
            self.kill()
        else:
            release(self)
        return False


#: workers not serving a run: one started before the command line was parsed
#: (:func:`start_early`), or one whose run has ended well (:func:`release`); :func:`take` takes
#: them, and :data:`IDLE_SECONDS` after its release, or at this process's exit, one is ended
_IDLE: list[ConcurrentAnalysis] = []
_IDLE_LOCK = threading.Lock()
#: how long a worker waits for another run before it is ended (joblib's loky executor, the
#: ecosystem's reusable pool, waits 300 s as well): its memory is not held for good
IDLE_SECONDS = 300.0


def start_early() -> None:
    """Start the analysis process now, before the caller's own imports (``pyspam expand`` calls
    this before it builds its parser), so that its 0.3-0.5 s of start-up overlaps the pipeline's
    and it is ready for the first request, the initial state, when that comes (issue 17).
    Unused, it exits when this process does (end of its input)."""
    with _IDLE_LOCK:
        if any(w.alive() for w in _IDLE):
            return
    worker = ConcurrentAnalysis()
    worker.starting = False  # by the time the caller asks, its start-up is behind it
    with _IDLE_LOCK:
        _IDLE.append(worker)


def take() -> ConcurrentAnalysis:
    """An idle worker (:data:`_IDLE`) if one is still running, or a new one."""
    while True:
        with _IDLE_LOCK:
            worker = _IDLE.pop() if _IDLE else None
        if worker is None:
            return ConcurrentAnalysis()
        if worker._timer is not None:
            worker._timer.cancel()
            worker._timer = None
        if worker.alive():  # kept ones are between runs (release)
            worker.starting = False
            return worker
        worker.close()


def release(worker: ConcurrentAnalysis) -> None:
    """Keep ``worker`` for the next run of this process if it is between runs and running (a
    library caller's second run, ``pyspam bench exact``'s dozen, a test suite's hundreds: each
    would otherwise pay a fresh worker's imports, 1.5-3 s of a core, and a short run waits for
    them at its end); else, or if another is kept already, end it."""
    if not (worker.alive() and worker._between_runs):
        worker.close()
        return
    with _IDLE_LOCK:
        keep = not any(w.alive() for w in _IDLE)
        if keep:
            worker._timer = threading.Timer(IDLE_SECONDS, _expire, (worker,))
            worker._timer.daemon = True
            worker._timer.start()
            _IDLE.append(worker)
    if not keep:
        worker.close()


def _expire(worker: ConcurrentAnalysis) -> None:
    """End ``worker`` if it is still idle (its :data:`IDLE_SECONDS` are up)."""
    with _IDLE_LOCK:
        if worker not in _IDLE:
            return
        _IDLE.remove(worker)
    worker.close()


def _close_idle(owner: int = os.getpid()) -> None:
    """At exit: end the idle workers (in the process that started them, not in a fork)."""
    if os.getpid() != owner:
        return
    with _IDLE_LOCK:
        workers = list(_IDLE)
        _IDLE.clear()
    for worker in workers:
        worker.close()


atexit.register(_close_idle)
