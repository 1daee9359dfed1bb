"""Pipeline layer: the analysis process itself, ``python -P -m pyspam.analysis_serve``, which
:class:`pyspam.analysis_worker.ConcurrentAnalysis` starts and talks to (the design, the messages
and the kept worker are described there).

:func:`main` serves run after run: a run's ``start`` message names its dump, :func:`_serve`
follows the frames as the pipeline reports them whole (:class:`_Follower`), hands back the
series, then writes ``results.h5``; its helper (:class:`_Helper`, a child forked from it) checks
the run's pair table and draws the figure meanwhile. The process lowers its own priority
(:func:`idle`) once nothing waits for it, and dies with the pipeline's process
(:func:`_die_with_parent`), the helper with it.
"""

from __future__ import annotations

import os
import pickle
import signal
import sys
import tempfile
from pathlib import Path

from .analysis_worker import PARENT_ENV


def _die_with_parent() -> None:
    """Have the kernel end this process the moment the pipeline's process ends (Linux's
    PR_SET_PDEATHSIG), however it ends. A worker outliving a killed pipeline went on formatting
    the frames it had been told of while ``pyspam expand --resume`` formatted the same ones (seen
    in CI: the resume failed on a frame file the orphan had just converted and deleted). Killed
    mid-frame, it leaves a half-written text frame and that frame's binary file, which the
    resume's :func:`pyspam.dump_frames.complete_text_dump` cuts and formats again."""
    parent = os.environ.get(PARENT_ENV)
    if not _die_with(None if parent is None else int(parent)):
        os._exit(0)


def _die_with(parent: int | None) -> bool:
    """PR_SET_PDEATHSIG: SIGKILL for this process when its parent ends; False if ``parent``
    (its pid, if known) has ended already, before the call."""
    try:
        import ctypes

        ctypes.CDLL(None, use_errno=True).prctl(1, signal.SIGKILL)  # PR_SET_PDEATHSIG = 1
    except (OSError, AttributeError):
        pass
    return parent is None or os.getppid() == parent


def _replier(out):
    """The function that sends one reply, pickled, on the binary stream ``out``."""
    def reply(msg):
        pickle.dump(msg, out, protocol=pickle.HIGHEST_PROTOCOL)
        out.flush()

    return reply


class _Follower:
    """Analyses the dump's frames as they become complete: binary frames (formatted into the text
    dump first) from their doubles, text frames (a resumed run's earlier ones, or a text dump)
    read through :class:`~pyspam.dump_reader.FastDumpReader`."""

    def __init__(self, p: dict):
        import numpy as np

        from .analysis import timestep_row
        from .eos import default_eos

        self.p = p
        self.eos = default_eos(p["m"], p["eos"])
        self.row = timestep_row
        self.rows: list[dict] = []
        self.reader = None
        self.error = None
        self.np = np
        self.text = None  # the converter of binary frames, if the frames come so
        self.exact = None  # an exact scene's comparison with its solution, and its rows
        self.exact_rows: list[dict] = []
        if p.get("exact") is not None:
            try:
                from .exact_analysis import ExactComparison

                self.exact = ExactComparison(p["exact"])
            except Exception:  # the pipeline compares after the MD, and meets the error there
                self.exact = None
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
            self._analyse(ts)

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
            self._analyse(ts)

    def _analyse(self, ts) -> None:
        """One frame: its row of the SPAM analysis and, for an exact scene, of the comparison
        with the solution."""
        fields = None if self.exact is None else {}  # its densities, for the comparison
        self.rows.append(self.row(ts, ts.positions, ts.velocities, self.p["kernel"],
                                  self.p["m"], self.eos, self.p["grid"], fields))
        if self.exact is not None:
            self.exact_rows.append(self.exact.row(ts.time, ts.dimensions, ts.positions,
                                                  ts.velocities, rho=fields["rho"]))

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
        out = {k: r[k] for k in SERIES}
        if self.exact is not None:
            out.update(self.exact.series(self.exact_rows))
        return out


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


def figure_kind(p: dict) -> tuple:
    """The ``(entropies, grid, dim)`` of the figure a run's series will be drawn with
    (:class:`pyspam.plots.EntropyFigure`), from its ``start`` parameters."""
    from .eos import default_eos
    from .series import entropies_defined

    dim = int(p["kernel"].dim)
    return (entropies_defined(default_eos(p["m"], p["eos"]), dim), p["grid"] is not None, dim)


def _prepared_figure(kind: tuple, figures: dict):
    """The figure of ``kind`` (:func:`figure_kind`; :class:`pyspam.plots.EntropyFigure`), built
    and drawn once on stand-in data while the MD runs: the draw after the MD, which the run waits
    for, then finds the renderer's caches (fonts, the labels' mathtext, text sizes) warm: 0.11 s
    against 0.21-0.29 s fresh here (``benchmarks/figure_cost.py``). ``figures`` keeps those of
    earlier runs by kind: one already drawn is warm, and is taken again. None if it cannot be
    built (the real figure is then drawn fresh, and reports its own errors)."""
    import numpy as np

    try:
        from .plots import EntropyFigure

        if kind in figures:
            return figures[kind]
        figure = EntropyFigure(*kind)
        t = np.linspace(0.0, 2.0, 41)  # the default run's range, so that tick labels repeat
        s = np.linspace(-0.5, 0.6, 41) if kind[0] else np.full(41, np.nan)
        stand_in = {"t_over_tau": t, "S_lab": s, "S_lag": s, "S_grid": s if kind[1]
                    else np.full(41, np.nan), "E_internal": t, "K_lab": t, "K_comoving": t}
        with tempfile.TemporaryDirectory(prefix="pyspam-figure-") as tmp:
            figure.draw(stand_in, Path(tmp) / "warm-up.png", "warm-up")
        figures[kind] = figure
        return figure
    except Exception:  # only a preparation
        return None


def _check_table(table: dict | None):
    """The run's pair table checked (:meth:`pyspam.pair_spec.TableSpec.check`), or None if there
    is none to check or the check failed (the pipeline then checks it itself, and meets the error
    there)."""
    if table is None:
        return None
    try:
        return table["spec"].check(table["run_dir"])
    except Exception:
        return None


def _draw(figure, series, path, title, n, dim):
    """The run's figure: ``figure`` (:func:`_prepared_figure`) if it draws this kind of series,
    else a fresh one."""
    from .plots import EntropyFigure, plot_entropy

    if figure is not None and EntropyFigure.kind_of(series, dim) == figure.kind:
        return figure.draw(series, path, title, n=n)
    return plot_entropy(series, path, title, n=n, dim=dim)


class _HelperFailed(Exception):
    """The helper's own error drawing the figure (its type and message, on one line)."""


class _Helper:
    """The worker's helper: a child forked from the worker once numpy alone is imported, which
    does a run's two jobs that need no frame, the pair table's check and the figure (prepared on
    stand-in data while the MD runs, drawn with the series after it), while the worker imports
    MDAnalysis and numba and analyses the frames. When both cores are free of the MD (a short
    run's end; a ``--threads`` run's, whose analysis waits for the MD's cores), the two go side
    by side rather than one after the other: matplotlib's import and the figure's warm-up draw
    were 0.9-1.0 s of a short run's wait, and the table check 0.25 s (issue 17). Forked, it
    starts with the worker's numpy and SCHED_IDLE, and dies with the worker (PR_SET_PDEATHSIG).
    Dead, it leaves both jobs to the worker, as before it existed; the pipeline itself checks a
    table the worker reports unchecked.

    Messages, pickled over a pipe each way: ``("prepare", {"table", "kind"})`` at a run's start,
    answered by ``("table", error dict or None)`` once checked; ``("draw", {...})`` after the
    MD, answered by ``("drawn", None)`` or ``("error", text)``."""

    def __init__(self):
        down_r, down_w = os.pipe()
        up_r, up_w = os.pipe()
        worker = os.getpid()
        pid = os.fork()
        if pid == 0:  # the helper: never returns into the worker's code
            code = 1
            try:
                os.close(down_w)
                os.close(up_r)
                code = _helper_main(worker, down_r, up_w)
            finally:
                os._exit(code)
        os.close(down_r)
        os.close(up_w)
        self._to = _replier(os.fdopen(down_w, "wb"))
        self._from = os.fdopen(up_r, "rb")
        self._owed: list[str] = []  # the replies not read yet, in order
        self.alive = True

    def _send(self, msg) -> bool:
        if not self.alive:
            return False
        try:
            self._to(msg)
            return True
        except OSError:
            self.alive = False
            return False

    def _receive(self, kind: str | None):
        """The owed reply of ``kind`` (those before it read and dropped), or None if there is
        none or the helper has died."""
        while self._owed:
            owed = self._owed.pop(0)
            try:
                msg = pickle.load(self._from)
            except (EOFError, pickle.UnpicklingError, OSError):
                self.alive = False
                self._owed.clear()
                return None
            if owed == kind:
                return msg
        return None

    def prepare(self, params: dict) -> bool:
        """Give it a run's jobs (``params``: the run's ``start`` message); False if it is dead."""
        self._receive(None)  # what a failed run left unread
        if self._send(("prepare", {"table": params.get("table"), "kind": figure_kind(params)})):
            self._owed.append("table")
            return True
        return False

    def table_error(self):
        """The run's table check (:func:`_check_table`), or None."""
        msg = self._receive("table")
        return None if msg is None else msg[1]

    def draw(self, arg: dict) -> bool:
        """Have it draw the figure now (:func:`_draw`'s arguments, by name); False if dead."""
        if self._send(("draw", arg)):
            self._owed.append("drawn")
            return True
        return False

    def drawn(self) -> bool:
        """Wait for the figure :meth:`draw` asked for: True once it is written, False if the
        helper died first (the worker draws it then); :class:`_HelperFailed` if drawing failed."""
        msg = self._receive("drawn")
        if msg is None:
            return False
        if msg[0] == "error":
            raise _HelperFailed(msg[1])
        return True


def _helper_main(worker: int, fd_in: int, fd_out: int) -> int:
    """The helper's loop (:class:`_Helper`), in the child forked from the worker ``worker``."""
    if not _die_with(worker):
        return 0
    null = os.open(os.devnull, os.O_RDWR)  # the pipeline's pipes are the worker's alone: its
    os.dup2(null, 0)                        # end of input, its death, must not wait for this
    os.dup2(null, 1)
    os.close(null)
    inp, reply = os.fdopen(fd_in, "rb"), _replier(os.fdopen(fd_out, "wb"))
    try:  # matplotlib, while the worker imports MDAnalysis and numba
        from . import plots  # noqa: F401
    except Exception:  # the figure reports its own error when it is drawn
        pass
    figures: dict = {}
    figure = None
    while True:
        try:
            kind, arg = pickle.load(inp)
        except EOFError:
            return 0
        if kind == "prepare":
            reply(("table", _check_table(arg["table"])))
            figure = _prepared_figure(arg["kind"], figures)
        elif kind == "draw":
            try:
                _draw(figure, **arg)
                reply(("drawn", None))
            except Exception as exc:
                reply(("error", f"{type(exc).__name__}: {' '.join(str(exc).split())}"))
        else:
            return 0


class _Resources:
    """What the worker keeps from run to run: its helper (:class:`_Helper`, forked at the first
    run) and the figures it prepared itself (those its helper did not)."""

    def __init__(self):
        self.helper: _Helper | None = None
        self.figures: dict = {}
        self._ready = False

    def ready(self) -> None:
        """Once nothing waits for this process (the initial state handed over, or a run's start
        read): SCHED_IDLE, the helper forked, then the analysis's imports, at once rather than
        after the pipeline's ``start`` (0.1-0.2 s later; issue 17)."""
        idle()
        if self._ready:
            return
        self._ready = True
        try:
            self.helper = _Helper()
        except OSError:  # no fork (memory, limits): the worker does the helper's jobs
            self.helper = None
        from . import analysis  # noqa: F401  (MDAnalysis, the compiled sums)

    def live_helper(self) -> _Helper | None:
        return self.helper if self.helper is not None and self.helper.alive else None


def main() -> int:
    """The worker: its runs one after another (the pipeline may hand it back between runs,
    :func:`release`), until the end of its input or an ``exit``."""
    _die_with_parent()
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # the pipeline decides when this ends
    inp, reply = sys.stdin.buffer, _replier(sys.stdout.buffer)
    sys.stdout = sys.stderr  # nothing but replies on the pipe

    # nothing loaded ahead of the first message: the pipeline waits for the initial state it
    # asks for first, while the imports the analysis needs can follow it (the MD takes longer)
    import numpy  # noqa: F401  (what the initial state and every run need)

    resources = _Resources()
    while True:
        try:
            kind, params = pickle.load(inp)
            if kind == "state":  # first of all: the pipeline waits for it
                try:
                    reply(("state", params.initial_state()))
                except Exception as exc:  # the pipeline computes it again and reports the error
                    reply(("error", f"{type(exc).__name__}: {exc}", 0))
                resources.ready()
                kind, params = pickle.load(inp)
        except EOFError:
            return 0
        if kind != "start":
            return 0
        resources.ready()  # from here on nothing waits for this process: LAMMPS has the cores
        if not _serve(params, inp, reply, resources):
            return 0


def _serve(params: dict, inp, reply, resources: _Resources) -> bool:
    """One run's analysis (``params`` from :meth:`ConcurrentAnalysis.start`), up to its
    results file and figure; False if the input ended or said ``exit`` before."""
    from .results import write_results
    from .runs import package_versions

    helper = resources.live_helper()  # its jobs first: they need no frame
    if helper is not None and not helper.prepare(params):
        helper = None
    follower = _Follower(params)
    figure = table_error = None
    if helper is None:  # its jobs here: the run's table check beside its MD, the figure
        table_error = _check_table(params.get("table"))
        figure = _prepared_figure(figure_kind(params), resources.figures)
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
                    if helper is not None:
                        table_error = helper.table_error()
                    reply(("series", {"series": follower.series(), "table_error": table_error,
                                      "versions": package_versions()}))
            elif kind == "write":
                draw = {"series": arg["series"], "path": arg["plot_path"],
                        "title": arg["title"], "n": arg["n"], "dim": arg["dim"]}
                try:
                    drawing = helper is not None and helper.draw(draw)  # beside the file
                    path = write_results(arg["path"], arg["attrs"], arg["series"], force=True,
                                         units=arg["units"])
                    if not (drawing and helper.drawn()):
                        _draw(figure, **draw)
                    reply(("written", str(path)))
                except Exception as exc:
                    what = (str(exc) if isinstance(exc, _HelperFailed) else
                            f"{type(exc).__name__}: {' '.join(str(exc).split())}")
                    reply(("error", f"writing the results: {what}", len(follower.rows)))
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
