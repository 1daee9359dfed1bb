"""Pipeline layer: the analysis of a run's dump, frame by frame, in a second process while the MD
computes the next frames.

A serial run keeps one core busy with LAMMPS; the analysis, its imports (MDAnalysis, numba's
kernels, h5py, matplotlib) and the results file and figure used to follow the MD on the same
core. :class:`ConcurrentAnalysis` starts ``python -m pyspam.analysis_worker`` before the MD; the
worker pays those imports at once, then reads each frame from the dump as soon as the engine says
it is complete (``frames_ready``), with MDAnalysis's own LAMMPS dump reader
(:class:`pyspam.dump_reader.FastDumpReader`, kept open on the growing file), and computes it with
:func:`pyspam.analysis.timestep_row`, the very function :class:`~pyspam.analysis.SPAMAnalysis`
computes a frame with: the series are bit for bit those of ``pyspam analyze`` of the same dump.
At the end it hands the series back, then writes ``results.h5`` and the figure with the
attributes the pipeline adds. When LAMMPS dumps binary frames (:mod:`pyspam.dump_frames`), the
worker appends each to the text dump (compiled, :mod:`pyspam.text_frame`: LAMMPS's bytes), so
that the text dump is formatted on the core the MD leaves free, and analyses it from the frame's
doubles (:func:`pyspam.dump_reader.set_frame`, the function the text reader fills its Timesteps
with: the same float32 numbers as the text read back, tested). It also checks the run's pair
table (:meth:`pyspam.pair_spec.TableSpec.check`) and builds the run's figure while the MD runs.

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
import signal
import subprocess
import sys
import tempfile
import threading
from pathlib import Path

from .errors import PyspamError


class AnalysisFailed(PyspamError):
    """The concurrent analysis failed; ``frames_done`` frames had been analysed."""

    def __init__(self, message: str, frames_done: int):
        super().__init__(message)
        self.frames_done = frames_done


def _worker_env() -> dict:
    import pyspam

    env = dict(os.environ)
    root = str(Path(pyspam.__file__).resolve().parent.parent)  # this very pyspam, importable
    env["PYTHONPATH"] = os.pathsep.join([root] + ([env["PYTHONPATH"]] if env.get("PYTHONPATH")
                                                  else []))
    env[PARENT_ENV] = str(os.getpid())
    return env


PARENT_ENV = "PYSPAM_ANALYSIS_PARENT"


def _die_with_parent() -> None:
    """Have the kernel end this process the moment the pipeline's process ends (Linux's
    PR_SET_PDEATHSIG), however it ends. A worker outliving a killed pipeline went on formatting
    the frames it had been told of while ``pyspam expand --resume`` formatted the same ones (seen
    in CI: the resume failed on a frame file the orphan had just converted and deleted). Killed
    mid-frame, it leaves a half-written text frame and that frame's binary file, which the
    resume's :func:`pyspam.dump_frames.complete_text_dump` cuts and formats again."""
    parent = os.environ.get(PARENT_ENV)
    try:
        import ctypes

        ctypes.CDLL(None, use_errno=True).prctl(1, signal.SIGKILL)  # PR_SET_PDEATHSIG = 1
    except (OSError, AttributeError):
        pass
    if parent is not None and os.getppid() != int(parent):  # it ended before the prctl
        os._exit(0)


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
        self._proc = subprocess.Popen(
            [sys.executable, "-m", "pyspam.analysis_worker"], stdin=subprocess.PIPE,
            stdout=subprocess.PIPE, stderr=self._err, env=_worker_env(), process_group=0)

    def request_state(self, scene) -> None:
        """Ask for ``scene.initial_state()``, computed here while the pipeline loads LAMMPS (the
        block's needs numba's density sums: importing numba and loading its compiled kernels
        is most of a second, which the pipeline's own process then never pays)."""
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
              convert: dict | None = None, table=None) -> None:
        """What to analyse (the worker has been importing meanwhile). ``convert``: the frames
        come as binary files for the worker to append to the text dump first
        (:mod:`pyspam.dump_frames`), ``{"run_dir": ..., "dim": ..., "text_frames": frames
        already in the text dump}``. ``table``: ``{"spec": a TableSpec, "run_dir": where its
        file is written already}``, to check there while the MD runs
        (:meth:`~pyspam.pair_spec.TableSpec.check`; :meth:`table_error` gives the result)."""
        if convert is not None:
            convert = {**convert, "run_dir": str(Path(convert["run_dir"]).resolve())}
        if table is not None:
            table = {**table, "run_dir": str(Path(table["run_dir"]).resolve())}
        self._between_runs = False
        self.ready = 0
        self._send(("start", {"dump": str(Path(dump).resolve()),
                              "final": str(Path(final).resolve()), "dt": dt, "kernel": kernel,
                              "m": m, "eos": eos, "grid": grid, "tau": tau,
                              "convert": convert, "table": table}))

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
        """The series of the dump's first ``frames`` frames (:data:`pyspam.series.SERIES`)."""
        self.frames_ready(frames)
        self._send(("finish", int(frames)))
        reply = self._reply()
        self._table_error = reply["table_error"]
        return reply["series"]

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
    this before it builds its parser). The worker loads numba's compiled sums at once
    (:func:`_prewarm`), so its 0.4-0.5 s of start-up overlaps the pipeline's instead of following
    the first request (issue 17). Unused, it exits when this process does (end of its input)."""
    with _IDLE_LOCK:
        if any(w.alive() for w in _IDLE):
            return
    worker = ConcurrentAnalysis()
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


# ------------------------------------------------------------------------------------------------
# the worker

def _prewarm() -> None:
    """Import numba and load the compiled density sums a block's initial state needs (its
    first call loads the cached machine code: 0.25-0.3 s here), before any request comes."""
    try:
        import numpy as np

        from .fields import particle_fields
        from .kernels import Lucy

        x = np.stack(np.meshgrid(np.arange(4.0), np.arange(4.0)), axis=-1).reshape(-1, 2)
        particle_fields(x, np.zeros_like(x), (13.0, 13.0), Lucy(6.0))
    except Exception:  # only a warm-up: the real call reports its own errors
        pass

class _Follower:
    """Analyses the dump's frames as they become complete: binary frames (formatted into the text
    dump first) from their doubles, text frames (a resumed run's earlier ones, or a text dump)
    read through :class:`~pyspam.dump_reader.FastDumpReader`."""

    def __init__(self, p: dict):
        import numpy as np

        from .analysis import default_eos, timestep_row

        self.p = p
        self.eos = default_eos(p["m"], p["eos"])
        self.row = timestep_row
        self.rows: list[dict] = []
        self.reader = None
        self.error = None
        self.np = np
        self.text = None  # the converter of binary frames, if the frames come so
        if p.get("convert"):
            from .text_frame import format_rows

            self.in_text = self.text_start = int(p["convert"]["text_frames"])
            self.ts = None  # the Timestep the binary frames are analysed in
            try:  # the formatter's machine code loads now, while the MD starts
                format_rows(np.arange(1, 3), np.ones((2, 6)))
            except Exception as exc:
                self.error = f"the dump's converter: {type(exc).__name__}: {exc}"

    def _convert(self, ready: int) -> None:
        """Append the binary frames up to frame ``ready`` to the text dump and analyse each one
        from its doubles (:func:`pyspam.dump_reader.set_frame`: the float32 numbers reading
        the text back would give, without parsing it: 19 ms of the worker's 50 ms a frame at
        the default N, on the core beside LAMMPS's)."""
        from .dump_frames import TextDump, frame_path, frame_steps
        from .dump_reader import set_frame

        run_dir = self.p["convert"]["run_dir"]
        if self.text is None:  # once frame 0 is dumped, the run's data file is whole
            self.text = TextDump(run_dir, self.p["convert"]["dim"]).__enter__()
        while self.in_text < ready:
            steps = frame_steps(run_dir)
            if not steps:
                raise FileNotFoundError(f"no binary frame for frame {self.in_text}")
            frame = self.text.append(frame_path(run_dir, steps[0]))
            if self.ts is None:
                from MDAnalysis.coordinates.timestep import Timestep

                self.ts = Timestep(len(frame.data), velocities=True, dt=self.p["dt"])
            ts = self.ts
            ts.frame = self.in_text
            set_frame(ts, frame.step, frame.bounds, frame.tilt if frame.triclinic else None,
                      frame.data[:, 1:4], frame.data[:, 4:7])
            self.in_text += 1
            self.rows.append(self.row(ts, ts.positions, ts.velocities, self.p["kernel"],
                                      self.p["m"], self.eos, self.p["grid"]))

    def _open(self, ready: int):
        from .dump_reader import FastDumpReader

        class Following(FastDumpReader):  # n_frames: the frames known complete, not a scan
            _ready = ready

            @property
            def n_frames(self):
                return self._ready

        for name in (self.p["dump"], self.p["final"]):
            try:  # the open file stays valid when the pipeline renames it to its final name
                return Following(name, dt=self.p["dt"])
            except FileNotFoundError:
                continue
        raise FileNotFoundError(f"no dump at {self.p['dump']} or {self.p['final']}")

    def advance(self, ready: int) -> None:
        if self.error is not None:
            return
        try:
            if self.p.get("convert"):  # a resumed run's frames before it, from the text
                self._read_text(min(ready, self.text_start))
                self._convert(ready)
            else:
                self._read_text(ready)
        except Exception as exc:  # reported at the end, with the frames done
            self.error = (f"frame {len(self.rows)}: {type(exc).__name__}: "
                          f"{' '.join(str(exc).split())}")

    def _read_text(self, ready: int) -> None:
        """Read and analyse the text dump's frames up to frame ``ready``."""
        while len(self.rows) < ready:
            if self.reader is None:
                self.reader = self._open(ready)  # reads frame 0 itself
                ts = self.reader.ts
            else:
                self.reader._ready = ready
                ts = self.reader._read_next_timestep()
            self.rows.append(self.row(ts, ts.positions, ts.velocities, self.p["kernel"],
                                      self.p["m"], self.eos, self.p["grid"]))

    def close(self) -> None:
        """Close the dump files this run's analysis holds open (the worker may serve another)."""
        if self.text is not None:
            self.text.__exit__(None, None, None)
            self.text = None
        if self.reader is not None:
            self.reader.close()
            self.reader = None

    def series(self) -> dict:
        from .series import PER_FRAME, SERIES, conclude_series

        np = self.np
        r = {k: np.full(len(self.rows), np.nan) for k in PER_FRAME}
        for i, row in enumerate(self.rows):
            for k, val in row.items():
                r[k][i] = val
        conclude_series(r, self.p["tau"])
        return {k: r[k] for k in SERIES}


#: the worker's nice value: on a machine whose cores are all taken, LAMMPS (the pipeline's
#: process) keeps its core and the analysis waits for idle time, so a run is never slower than
#: with the analysis after the MD by more than the analysis itself
NICE = 10


def idle() -> None:
    """Run this process only on a core nothing else wants: Linux's SCHED_IDLE policy (a task
    that runs only when a core would otherwise idle, preempted as soon as another wants it), else
    nice :data:`NICE`. At nice 10 the analysis still took about a tenth of a core the MD's
    threads or ranks wanted; measured at N = 16384 to 1 tau with ``--threads 2``, the two gave
    the same wall time within this machine's noise (18.98 s against 18.3-19.7 s), and a serial
    run's analysis keeps its free core either way. The process's own MD ends before it, so the
    analysis never waits longer than the MD."""
    try:
        os.sched_setscheduler(0, os.SCHED_IDLE, os.sched_param(0))
        return
    except (AttributeError, OSError):
        pass
    try:
        os.nice(NICE)
    except OSError:
        pass


def _prepared_figure(follower, figures: dict):
    """The run's figure (:class:`pyspam.plots.EntropyFigure`), built and drawn once on stand-in
    data while the MD runs: the draw after the MD, which the run waits for, then finds the
    renderer's caches (fonts, the labels' mathtext, text sizes) warm: 0.11 s against
    0.21-0.29 s fresh here (``benchmarks/figure_cost.py``). ``figures`` keeps those of earlier
    runs by kind: one already drawn is warm, and is taken again. None if it cannot be built (the
    real figure is then drawn fresh, and reports its own errors)."""
    import numpy as np

    from .plots import EntropyFigure
    from .series import entropies_defined

    p = follower.p
    try:
        dim = int(p["kernel"].dim)
        entropies = entropies_defined(follower.eos, dim)
        key = (entropies, p["grid"] is not None, dim)
        if key in figures:
            return figures[key]
        figure = EntropyFigure(*key)
        t = np.linspace(0.0, 2.0, 41)  # the default run's range, so that tick labels repeat
        s = np.linspace(-0.5, 0.6, 41) if entropies else np.full(41, np.nan)
        stand_in = {"t_over_tau": t, "S_lab": s, "S_lag": s, "S_grid": s if p["grid"] is not None
                    else np.full(41, np.nan), "E_internal": t, "K_lab": t, "K_comoving": t}
        with tempfile.TemporaryDirectory(prefix="pyspam-figure-") as tmp:
            figure.draw(stand_in, Path(tmp) / "warm-up.png", "warm-up")
        figures[key] = figure
        return figure
    except Exception:  # only a preparation
        return None


def _draw(figure, series, path, title, n, dim):
    """The run's figure: ``figure`` (:func:`_prepared_figure`) if it draws this kind of series,
    else a fresh one."""
    from .plots import EntropyFigure, plot_entropy

    if figure is not None and EntropyFigure.kind_of(series, dim) == figure.kind:
        return figure.draw(series, path, title, n=n)
    return plot_entropy(series, path, title, n=n, dim=dim)


def main() -> int:
    """The worker: its runs one after another (the pipeline may hand it back between runs,
    :func:`release`), until the end of its input or an ``exit``."""
    _die_with_parent()
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # the pipeline decides when this ends
    inp, out = sys.stdin.buffer, sys.stdout.buffer
    sys.stdout = sys.stderr  # nothing but replies on the pipe

    def reply(msg):
        pickle.dump(msg, out, protocol=pickle.HIGHEST_PROTOCOL)
        out.flush()

    _prewarm()
    figures: dict = {}  # the figures prepared so far, by kind: a later run's draw finds them warm
    while True:
        try:
            kind, params = pickle.load(inp)
            if kind == "state":  # first of all: the pipeline waits for it
                try:
                    reply(("state", params.initial_state()))
                except Exception as exc:  # the pipeline computes it again and reports the error
                    reply(("error", f"{type(exc).__name__}: {exc}", 0))
                kind, params = pickle.load(inp)
        except EOFError:
            return 0
        if kind != "start":
            return 0
        idle()  # from here on nothing waits for this process: let LAMMPS have the cores it wants
        if not _serve(params, inp, reply, figures):
            return 0


def _serve(params: dict, inp, reply, figures: dict) -> bool:
    """One run's analysis (``params`` from :meth:`ConcurrentAnalysis.start`), up to its
    results file and figure; False if the input ended or said ``exit`` before."""
    # the imports, paid while LAMMPS runs (once: a later run finds them loaded)
    from . import analysis  # noqa: F401  (MDAnalysis, the compiled sums)
    from .results import write_results

    follower = _Follower(params)
    table_error = None
    if params.get("table") is not None:  # the run's table check, beside its MD
        try:
            table_error = params["table"]["spec"].check(params["table"]["run_dir"])
        except Exception:  # the pipeline checks it itself, and meets the error there
            table_error = None
    figure = _prepared_figure(follower, figures)
    try:
        while True:
            try:
                kind, arg = pickle.load(inp)
            except EOFError:
                return False
            if kind == "ready":
                follower.advance(arg)
            elif kind == "finish":
                follower.advance(arg)
                follower.close()  # the pipeline formats any frames left, in its own process
                if follower.error is not None:
                    reply(("error", follower.error, len(follower.rows)))
                else:
                    reply(("series", {"series": follower.series(), "table_error": table_error}))
            elif kind == "write":
                try:
                    path = write_results(arg["path"], arg["attrs"], arg["series"], force=True,
                                         units=arg["units"])
                    _draw(figure, arg["series"], arg["plot_path"], arg["title"], arg["n"],
                          arg["dim"])
                    reply(("written", str(path)))
                except Exception as exc:
                    reply(("error", f"writing the results: {type(exc).__name__}: "
                                    f"{' '.join(str(exc).split())}", len(follower.rows)))
                return True
            else:
                return False
    finally:
        follower.close()


if __name__ == "__main__":
    code = main()
    sys.stderr.flush()
    # no interpreter teardown (MDAnalysis, matplotlib, numba: 0.3-0.5 s): the pipeline waits for
    # this process to end, and everything it wrote is closed and renamed into place already
    os._exit(code)
