"""Pipeline layer: the analysis process itself, ``python -P -m pyspam.analysis_serve``, which
:class:`pyspam.analysis_worker.ConcurrentAnalysis` starts and talks to (the design, the messages
and the kept worker are described there).

:func:`main` serves run after run: a run's ``start`` message names its dump, :func:`_serve`
follows the frames as the pipeline reports them whole (:class:`_Follower`), hands back the
series, then writes ``results.h5`` and the figure. The process lowers its own priority
(:func:`idle`) once nothing waits for it, and dies with the pipeline's process
(:func:`_die_with_parent`).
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
    try:
        import ctypes

        ctypes.CDLL(None, use_errno=True).prctl(1, signal.SIGKILL)  # PR_SET_PDEATHSIG = 1
    except (OSError, AttributeError):
        pass
    if parent is not None and os.getppid() != int(parent):  # it ended before the prctl
        os._exit(0)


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

    # nothing loaded ahead of the first message: the pipeline waits for the initial state it
    # asks for first, while the imports the analysis needs can follow it (the MD takes longer)
    import numpy  # noqa: F401  (what the initial state and every run need)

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
    from .runs import package_versions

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
                    reply(("series", {"series": follower.series(), "table_error": table_error,
                                      "versions": package_versions()}))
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
