"""Run pipeline: scene -> engine -> dump -> analysis -> results file -> report.

:func:`expand` is what ``pyspam expand`` runs (:func:`resume` continues one); ``pyspam analyze``
runs :func:`pyspam.analyze_dump.analyze`.
"""

from __future__ import annotations

import contextlib
import json
import os
import platform
import shlex
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from . import __version__
from .errors import LammpsError, OutputExistsError, ParameterError
from .lammps_engine import (CHECKPOINT_FILE, DUMP_FILE, DUMP_PART, INPUT_FILE, LOG_FILE,
                            checkpoint_frame, checkpoint_interval, run_free_expansion)
from .results import write_json_atomic, write_npz_atomic, write_results
from .scenes import FreeExpansion, check_int
from .series import SERIES, entropies_defined
from .stability import ENERGY_THRESHOLD
from .pair_spec import EAM_CHECK_FILE, EAM_POINTS, TableSpec
from .run_options import (MAX_TABLE_ERROR, NEIGHBOUR_SKIN, check_eam_table,
                          check_engine, check_numpy_hex, check_parallel, pair_spec)
from .space import Box

RESULTS_FILE = "results.h5"
PLOT_FILE = "entropy.png"
#: files a run writes; an existing run directory holding any of them is refused without ``force``
RUN_FILE = "run.json"
RUN_OUTPUTS = (RESULTS_FILE, DUMP_FILE, DUMP_FILE + ".part", LOG_FILE, INPUT_FILE, PLOT_FILE,
               RUN_FILE)


def versions() -> dict:
    """The versions of pyspam, the LAMMPS library and the Python packages a run uses
    (:func:`core_versions` and :func:`package_versions`)."""
    return {**core_versions(), **package_versions()}


def core_versions() -> dict:
    """The versions of pyspam, the LAMMPS library (loaded here, once per process), numpy and
    Python: what this process runs with."""
    from .lammps_engine import lammps_version

    return {"version_pyspam": __version__, "version_lammps": lammps_version(),
            "version_numpy": np.__version__, "version_python": platform.python_version()}


#: the analysis's packages, by the attribute that records each one's version
PACKAGES = {"version_mdanalysis": "MDAnalysis", "version_scipy": "scipy", "version_h5py": "h5py"}


def package_versions() -> dict:
    """The versions of MDAnalysis, scipy and h5py: each module's ``__version__`` where this
    process has imported it (the process that analysed the frames and writes the results file
    has), else from the installed package's metadata. A run's own process imports none of
    them, and leaves them to its analysis process (:mod:`pyspam.analysis_worker`): its six
    lookups of the metadata, before LAMMPS could start, took 0.06 s here (issue 17; importing
    the packages just for these had cost 0.5 s)."""
    out = {}
    for key, name in PACKAGES.items():
        module = sys.modules.get(name)
        if module is None:
            from importlib.metadata import version

            out[key] = version(name)
        else:
            out[key] = str(module.__version__)
    return out


@contextlib.contextmanager
def progress_bar(verbose: bool, total: int, desc: str, unit: str):
    """MDAnalysis's progress bar for an engine's loop (closed on leaving the block); yields the
    ``progress(done, total)`` callback the engines take, or None when not ``verbose``."""
    if not verbose:
        yield None
        return
    from MDAnalysis.lib.log import ProgressBar

    bar = ProgressBar(total=total, desc=desc, unit=unit)
    try:
        yield lambda k, n: bar.update(k - bar.n)
    finally:
        bar.close()


def new_run_dir(out, force: bool, stem: str, create: bool = True) -> Path:
    """The run directory: ``out`` (refused if it holds a run's outputs, unless ``force``) or a new
    ``runs/<stem>-NNN`` under the working directory; ``create=False`` only checks."""
    if out is None:
        base = Path("runs")
        k = 1
        while (base / f"{stem}-{k:03d}").exists():
            k += 1
        out = base / f"{stem}-{k:03d}"
    out = Path(out)
    if out.exists() and not out.is_dir():
        raise OutputExistsError(f"out: {str(out)!r} exists and is not a directory")
    if out.is_dir() and not force:
        found = [f for f in RUN_OUTPUTS if (out / f).exists()]
        if found:
            raise OutputExistsError(f"out: {str(out)!r} already holds a run ({', '.join(found)}); "
                                    "use --force to overwrite it or choose another --out")
    if create:
        out.mkdir(parents=True, exist_ok=True)
    return out


@dataclass
class ExpandReport:
    run_dir: Path | None
    results_file: Path
    attrs: dict
    series: dict


@dataclass
class EngineRecord:
    """What any engine hands the pipeline: per-frame steps and float64 total energies, the final
    state (ordered by id), wall times, and how the forces were evaluated with their error."""

    step: np.ndarray
    E_total: np.ndarray
    x_final: np.ndarray
    v_final: np.ndarray
    wall_md: float
    wall_setup: float
    info: dict

    @property
    def energy_error(self) -> np.ndarray:
        return (self.E_total - self.E_total[0]) / self.E_total[0]


def run_lammps(scene: FreeExpansion, run_dir: Path, state, pair: str, progress, *,
               resume: bool = False, stop=None, nprocs: int = 1, threads: int = 1,
               balance: str = "none", eam_points: int = EAM_POINTS,
               pair_prepared: bool = False, binary_frames: bool = False,
               check_table: bool = True, checkpoint_every: int = 1) -> EngineRecord:
    """The LAMMPS engine, in-process (``nprocs`` 1, ``threads`` OpenMP threads) or over
    ``nprocs`` MPI ranks (:func:`pyspam.mpi_worker.run_mpi`, the same call on every rank);
    ``pair_prepared``: the pair's files are in ``run_dir`` already; ``binary_frames``: the frames
    are dumped as binary files for the analysis process to make into the text dump
    (:mod:`pyspam.dump_frames`; the caller then finishes the dump, :func:`finish_text_dump`);
    ``check_table``: false if a pair table is checked elsewhere (the concurrent analysis), and
    its error is then added to the record's ``info`` by the caller."""
    spec = pair_spec(scene, pair, eam_points)
    if pair == "table":
        extra = {"table_style": spec.style, "table_n": spec.n, "table_r_inner": spec.r_inner}
    elif pair == "eam":  # its error was measured before the run (check_eam_table, expand)
        extra = {"eam_n_r": spec.n_r, "eam_n_rho": spec.n_rho, "eam_rho_max": spec.rho_max}
    else:
        extra = {}
    kwargs = dict(dt=scene.dt, dump_every=scene.dump_every, frames=scene.frames,
                  skin=NEIGHBOUR_SKIN, resume=resume, tilt=float(state.tilt), threads=threads,
                  balance=balance, pair_prepared=bool(pair_prepared),
                  binary_frames=bool(binary_frames), check_table=bool(check_table),
                  checkpoint_every=int(checkpoint_every))
    if nprocs > 1:
        from .mpi_worker import run_mpi

        md = run_mpi(run_dir, state.x, state.v, state.box_lo, state.box_hi, pair=spec,
                     nprocs=nprocs, progress=progress, stop=stop, **kwargs)
    else:
        md = run_free_expansion(run_dir, state.x, state.v, state.box_lo, state.box_hi,
                                pair=spec, progress=progress, stop=stop, **kwargs)
    info = {"engine": "lammps", "integrator": "verlet", "pair_style": spec.pair_style,
            "method": f"lammps-verlet-{spec.name}", **extra, **md.table_error,
            **{k: val for k, val in md.extra.items()
               if k.startswith(("atoms_per_rank", "peak_rss", "wall_md_all"))}}
    return EngineRecord(md.step, md.E_total, md.x_final, md.v_final, md.wall_md, md.wall_setup, info)


NUMPY_CHECKPOINT = "checkpoint.npz"


def run_numpy(scene: FreeExpansion, run_dir: Path, state, integrator: str, progress, *,
              resume: bool = False, stop=None, checkpoint_every: int = 1) -> EngineRecord:
    """The numpy engine with a checkpoint (``checkpoint.npz``, written atomically) at every
    ``checkpoint_every``-th frame."""
    from . import numpy_engine
    from .lammps_engine import DUMP_PART, finalize_dump, reopen_dump

    ckpt_path = run_dir / NUMPY_CHECKPOINT
    start = None
    if resume:
        with np.load(ckpt_path) as z:
            start = {k: z[k] for k in z.files}
        reopen_dump(run_dir, scene.n, len(start["frames"]))

    def checkpoint(st, records):
        if (len(records["frames"]) - 1) % checkpoint_every == 0:
            write_npz_atomic(ckpt_path, x=st.x, v=st.v, t=st.t, step=st.step, **records)

    cell = Box(state.box, state.tilt)
    t0 = time.perf_counter()
    try:
        with open(run_dir / DUMP_PART, "a" if resume else "w") as dump:
            final, rec = numpy_engine.run(
                state.x - state.box_lo, state.v, cell, scene.kernel,
                scene.eos, scene.dt, scene.steps, scene.dump_every,
                integrator=integrator, m=scene.m, dump=dump, skin=NEIGHBOUR_SKIN,
                energy_threshold=ENERGY_THRESHOLD, start=start, on_frame=checkpoint, stop=stop,
                progress=(lambda k, n: (dump.flush(),  # whole frames for a reader
                                        progress(k // scene.dump_every + 1, scene.frames)))
                if progress else None)
    finally:
        finalize_dump(run_dir, scene.n)
    wall = time.perf_counter() - t0
    info = {"engine": "numpy", "integrator": integrator, "pair_style": "spam-form (exact Lucy)",
            "method": f"numpy-{integrator}", "table_force_error": 0.0, "table_energy_error": 0.0,
            "neighbour_builds": rec.neighbour_builds, "force_evaluations": rec.force_evaluations,
            "wall_md_all_sessions": rec.wall_time_all}
    x_final = cell.wrap(final.x) + state.box_lo
    return EngineRecord(np.asarray(rec.dump_steps), rec.total, x_final, final.v, rec.wall_time,
                     wall - rec.wall_time, info)


def finish_text_dump(run_dir: Path, scene: FreeExpansion) -> None:
    """Give a run's text dump its final name once every frame is in it: the binary frames the
    analysis process did not format (it failed, or was stopped with the run) are formatted here
    first (:func:`pyspam.dump_frames.complete_text_dump`, which cuts a half-written frame)."""
    from .dump_frames import clear_frames, complete_text_dump

    complete_text_dump(run_dir, scene.n, scene.dim, scene.dump_every)
    if (run_dir / DUMP_PART).exists():  # whole frames only (cut above)
        os.replace(run_dir / DUMP_PART, run_dir / DUMP_FILE)
    clear_frames(run_dir)


def reversal_error(scene: FreeExpansion, state, engine: str, integrator: str, pair: str,
                   steps: int, workdir: Path) -> float:
    """The paper's accuracy check (Sec. IV): ``steps`` steps from the initial state, velocities
    reversed, ``steps`` back; the largest distance from the start. Velocity Verlet returns to
    round-off (amplified by chaos); RK4's error is its truncation error."""
    from . import numpy_engine
    from .lammps_engine import sample_trajectory

    if engine == "lammps":
        spec = pair_spec(scene, pair)
        X, _ = sample_trajectory(workdir, state.x, state.v, state.box_lo, state.box_hi, spec,
                                 dt=scene.dt, every=steps, samples=3, reverse_at=1,
                                 skin=NEIGHBOUR_SKIN)
        d = X[2] - state.x
    else:
        X, _ = numpy_engine.sample_trajectory(state.x - state.box_lo, state.v,
                                              Box(state.box, state.tilt),
                                              scene.kernel, dt=scene.dt, every=steps, samples=3,
                                              reverse_at=1, integrator=integrator, m=scene.m,
                                              skin=NEIGHBOUR_SKIN)
        d = X[2] - (state.x - state.box_lo)
    d = Box(state.box, state.tilt).minimum_image(d)
    return float(np.max(np.sqrt(np.sum(d * d, axis=1))))


def _resume_hint(run_dir: Path) -> str:
    return f"resume with: pyspam expand --resume {shlex.quote(str(run_dir))}"


def _partial_results(run_dir: Path, scene: FreeExpansion, base_attrs: dict, reason: str,
                     step: int | None) -> Path | None:
    """Analyse the frames dumped so far and write results.h5 marked incomplete (or nothing, if
    not even one frame was written)."""
    from .analysis import analyze_universe, open_dump

    dump = run_dir / DUMP_FILE
    if not dump.exists() or dump.stat().st_size == 0:
        return None
    res = analyze_universe(open_dump(dump, dt=scene.dt), scene.kernel, scene.m, scene.eos,
                           scene.grid, scene.tau)
    series = {k: res[k] for k in SERIES}
    attrs = {**base_attrs, **package_versions(), "complete": False, "incomplete_reason": reason,
             "last_step": -1 if step is None else int(step),
             "frames_analysed": len(series["step"]),
             "energy_error_max": float(np.max(np.abs(series["energy_error"])))}
    return write_results(run_dir / RESULTS_FILE, attrs, series, force=True)


def expand(scene: FreeExpansion, out=None, *, engine: str = "lammps", integrator: str = "verlet",
           pair: str | None = None, reversal: int = 0, force: bool = False, verbose: bool = False,
           command_line: str = "", resume: bool = False, nprocs: int = 1, threads: int = 1,
           balance: str | None = None, oversubscribe: bool = False,
           eam_points: int = EAM_POINTS, max_table_error: float = MAX_TABLE_ERROR,
           concurrent_analysis: bool | None = None,
           checkpoint_every: int | None = None) -> ExpandReport:
    """Run the free expansion, analyse its dump, write ``results.h5`` and ``entropy.png``.

    ``engine`` is ``"lammps"`` (the Lucy pair potential, velocity Verlet) or ``"numpy"`` (the SPAM
    form, ``integrator`` ``"verlet"`` or ``"rk4"``); both write the same dump and results layout.
    ``pair`` is how LAMMPS evaluates the forces (:func:`check_engine`): ``"table"`` (the default
    for the paper's gas), ``"lepton"`` (exact) or ``"eam"`` (the default for any other equation of
    state).
    ``reversal = K > 0`` adds the time-reversal check over K steps (:func:`reversal_error`).
    Bad parameters and an ``out`` that holds a run are refused before anything is written.

    SIGINT and SIGTERM stop the run at its next safe point: the frames dumped so far are analysed
    into a ``results.h5`` marked incomplete, and :class:`~pyspam.errors.Interrupted` is raised
    (LAMMPS errors and instabilities keep their frames the same way). ``resume=True`` (see
    :func:`resume`) continues ``out`` from its last checkpoint and gives the same results as an
    uninterrupted run, bit for bit (serial, same machine). ``checkpoint_every``: frames between
    checkpoints (default: LAMMPS about every thousand steps,
    :func:`pyspam.lammps_engine.checkpoint_interval`, since each checkpoint rebuilds LAMMPS's
    neighbour lists; the numpy engine every frame); a resumed run repeats the frames after its
    last one. It is an option of the run, not of its physics, though a LAMMPS run's last bits
    depend on it (the rebuilds), as on ``nprocs``; recorded as the attribute ``checkpoint_every``.

    ``nprocs``, ``threads``, ``balance``, ``oversubscribe``: LAMMPS over MPI ranks and OpenMP
    threads (:func:`check_parallel`); recorded as the attributes ``np``, ``threads``, ``balance``.
    With several ranks a signal stops every rank at the same step (within 10 steps) and a resumed
    run continues from the checkpoint, agreeing with an uninterrupted one to round-off amplified
    by chaos, not bit for bit (the ranks' summation order changes at a restart).

    ``concurrent_analysis``: analyse each frame in a second process as soon as it is dumped
    (:mod:`pyspam.analysis_worker`; the same series bit for bit, and the results file and figure
    written there too) rather than after the MD; default (None) on. Even when LAMMPS's ranks or
    threads take every core the worker (on idle cycles only) helps: ``--np 2`` and ``--threads 2`` runs
    of N = 16384 to 1 tau took 17.9-19.7 s and 19.4-20.4 s with it against 19.9-20.1 s and
    21.2-21.4 s without (benchmarks/RESULTS.md). A run that ends well leaves its worker, imports
    paid, to the process's next run (:func:`pyspam.analysis_worker.release`).

    Examples
    --------
    >>> import pyspam
    >>> report = pyspam.expand(pyspam.FreeExpansion(side=16), "runs/L16")  # doctest: +SKIP
    >>> report.series["S_lag"][-1] - report.series["S_lag"][0]            # doctest: +SKIP
    1.006...
    """
    pair = check_engine(engine, integrator, pair, scene)
    nprocs, threads, balance = check_parallel(engine, nprocs, threads, balance, oversubscribe)
    parallel = {"nprocs": nprocs, "threads": threads, "balance": balance,
                "oversubscribe": bool(oversubscribe)}
    if engine == "numpy" and scene.cell == "hex":
        check_numpy_hex(scene)
    if engine == "lammps" and scene.dim == 1:
        raise ParameterError("engine", "numpy in 1D (LAMMPS runs 2D and 3D systems)", engine)
    reversal = check_int("reversal", reversal, 0)
    if checkpoint_every is None:
        checkpoint_every = checkpoint_interval(scene.dump_every) if engine == "lammps" else 1
    checkpoint_every = check_int("checkpoint-every", checkpoint_every, 1)
    t0 = time.perf_counter()
    if pair == "eam" and engine == "lammps" and not resume:  # a table too coarse: refused first
        new_run_dir(out, force, f"expand-L{scene.side}", create=False)
        eam_measured = check_eam_table(scene, eam_points, max_table_error)
    if not resume:
        new_run_dir(out, force, f"expand-L{scene.side}", create=False)  # refuse early
    if concurrent_analysis is None:  # always: it only takes the cycles LAMMPS leaves
        concurrent_analysis = True
    with contextlib.ExitStack() as stack:
        analysis = None
        if concurrent_analysis:  # started first: its imports overlap the set-up and the MD
            from .analysis_worker import take

            analysis = stack.enter_context(take())
        return _expand(scene, out, engine, integrator, pair, reversal, force, verbose,
                       command_line, resume, nprocs, threads, balance, parallel, eam_points,
                       max_table_error, eam_measured if pair == "eam" and engine == "lammps"
                       and not resume else None, t0, analysis, checkpoint_every)


def _expand(scene, out, engine, integrator, pair, reversal, force, verbose, command_line, resume,
            nprocs, threads, balance, parallel, eam_points, max_table_error, eam_measured, t0,
            analysis, checkpoint_every) -> ExpandReport:
    """:func:`expand` once its arguments are checked (``analysis``: the concurrent analysis, or
    None to analyse the dump after the MD)."""
    from .errors import InstabilityError, Interrupted, PyspamError
    from .interrupt import StopRequest

    prepared = False
    table = None  # a pair table the analysis process checks beside the MD
    # the initial state: from the analysis process while LAMMPS loads here and the pair table
    # is written (numba's or scipy's sums, 0.4-0.6 s to load, or numpy's, 0.08-0.13 s at the
    # default N), unless that process is only starting and numpy is enough: then here
    here = analysis is None or (scene.state_in_numpy and analysis.starting)
    if not here:
        analysis.request_state(scene)
    if analysis is not None:
        core_versions()  # loads the LAMMPS library (once per process) and asks its version
    if here:  # a refused scene raises before anything is written
        state = scene.initial_state()
    existed = Path(out).is_dir() if out is not None else Path("runs").is_dir()
    run_dir = Path(out) if resume else new_run_dir(out, force, f"expand-L{scene.side}")
    if analysis is not None and engine == "lammps" and not resume:  # the pair table (0.07 s)
        spec = pair_spec(scene, pair, eam_points)
        spec.prepare(run_dir)
        prepared = True
        if isinstance(spec, TableSpec):  # and its check (pair_write, 0.11 s) beside the MD
            table = spec
    if not here:
        state = analysis.state()
        if state is None:  # the worker could not: here, and so with the error, if any
            try:
                state = scene.initial_state()
            except BaseException:
                if prepared and not existed:  # a refused scene leaves nothing behind
                    import shutil

                    shutil.rmtree(run_dir if out is not None else Path("runs"),
                                  ignore_errors=True)
                raise
    if analysis is not None and not analysis.alive():  # it could not even start: the
        analysis = None                                   # analysis follows the MD
    options = {"engine": engine, "integrator": integrator, "pair": pair, "reversal": reversal,
               "checkpoint_every": checkpoint_every}
    if pair == "eam" and engine == "lammps":
        options.update(eam_points=int(eam_points), max_table_error=float(max_table_error))
        if not resume:
            (run_dir / EAM_CHECK_FILE).write_text(json.dumps(eam_measured))
    if not resume:
        write_json_atomic(run_dir / RUN_FILE, {"scene": scene.arguments(), "options": options,
                                               "parallel": parallel,
                                               "command_line": command_line})
        (run_dir / RESULTS_FILE).unlink(missing_ok=True)  # --force: no stale results remain
    base_attrs = {**scene.parameters(), **options, "np": nprocs, "threads": threads,
                  "balance": balance, "command_line": command_line, **core_versions()}
    # LAMMPS dumps binary frames, which the analysis process formats as the text dump beside
    # the MD (pyspam.dump_frames: 0.25 s of the default run's MD)
    binary = engine == "lammps" and analysis is not None
    table = table if binary else None  # a worker that could not start checks nothing
    if analysis is not None:
        convert = None
        if binary:
            text_frames = 0
            if resume:  # the frames up to the checkpoint: the text dump keeps them
                ckpt = json.loads((run_dir / CHECKPOINT_FILE).read_text())
                text_frames = checkpoint_frame(ckpt) + 1
            convert = {"run_dir": run_dir, "dim": scene.dim, "text_frames": text_frames}
        analysis.start(run_dir / DUMP_PART, run_dir / DUMP_FILE, dt=scene.dt,
                       kernel=scene.kernel, m=scene.m, eos=scene.eos, grid=scene.grid,
                       tau=scene.tau, convert=convert,
                       table=None if table is None else {"spec": table, "run_dir": run_dir},
                       exact=None if scene.shape == "block" else scene)
    try:
        with (progress_bar(verbose, scene.frames, f"{engine} MD (frames)", "frame") as bar,
              StopRequest() as stop):
            progress = bar
            if analysis is not None:  # each whole frame to the analysis, as it is dumped
                def progress(done, total):
                    analysis.frames_ready(done)
                    if bar is not None:
                        bar(done, total)
            if engine == "lammps":
                md = run_lammps(scene, run_dir, state, pair, progress, resume=resume, stop=stop,
                                nprocs=nprocs, threads=threads, balance=balance,
                                eam_points=eam_points, pair_prepared=prepared,
                                binary_frames=binary, check_table=table is None,
                                checkpoint_every=checkpoint_every)
            else:
                md = run_numpy(scene, run_dir, state, integrator, progress, resume=resume,
                               stop=stop, checkpoint_every=checkpoint_every)
    except (Interrupted, LammpsError, InstabilityError) as exc:
        exc.run_dir = run_dir
        if analysis is not None:  # the frames so far are analysed below, as after any run
            analysis.kill()
        if binary:  # the frames it had not formatted yet
            try:
                finish_text_dump(run_dir, scene)
            except PyspamError:  # a damaged frame: the whole frames before it are kept
                from .lammps_engine import finalize_dump

                finalize_dump(run_dir, scene.n)
        reason = f"{type(exc).__name__}: {exc}"
        try:
            kept = _partial_results(run_dir, scene, base_attrs, reason, getattr(exc, "step", None))
        except PyspamError:
            kept = None
        what = f"{RESULTS_FILE} (incomplete) holds the frames so far" if kept else "no frame kept"
        if isinstance(exc, Interrupted):
            raise Interrupted(f"{exc}; {what}; {_resume_hint(run_dir)}", exc.signum,
                              exc.step) from None
        raise
    t1 = time.perf_counter()
    extra = {}
    if reversal:
        tic = time.perf_counter()
        extra["reversal_steps"] = int(reversal)
        extra["reversal_error"] = reversal_error(scene, state, engine, integrator, pair,
                                                 int(reversal), run_dir / "reversal")
        extra["wall_reversal"] = time.perf_counter() - tic
        t1 = time.perf_counter()
    grid = "off" if scene.grid is None else f"{scene.grid:g}"
    redo = (f"re-run the analysis alone with: pyspam analyze "
            f"{shlex.quote(str(run_dir / DUMP_FILE))} --h {scene.h:g} --dt {scene.dt:g} --tau "
            f"{scene.tau:g} --grid {grid} --out {shlex.quote(str(run_dir / RESULTS_FILE))}")
    if analysis is not None:
        from .analysis_worker import AnalysisFailed

        try:
            series = analysis.series(len(md.step))
        except AnalysisFailed as exc:  # the MD is done and its dump whole: say how to redo
            if binary:  # the frames it had not formatted, formatted here
                finish_text_dump(run_dir, scene)
            done = f" after {exc.frames_done} frames" if exc.frames_done >= 0 else ""
            raise PyspamError(
                f"the analysis running beside the MD failed{done} ({exc}); the MD is complete "
                f"and its dump keeps all {len(md.step)} frames, with the log, in {run_dir}; "
                f"{redo}") from None
        if binary:
            finish_text_dump(run_dir, scene)
        if table is not None:  # checked beside the MD, or here if the worker could not
            md.info.update(analysis.table_error() or table.check(run_dir))
    else:
        from .analysis import analyze_universe, open_dump

        try:
            universe = open_dump(run_dir / DUMP_FILE, dt=scene.dt)
            res = analyze_universe(universe, scene.kernel, scene.m, scene.eos, scene.grid,
                                   scene.tau, verbose)
        except Exception as exc:  # the MD is done: say how to redo only the analysis
            raise PyspamError(
                f"the analysis failed ({type(exc).__name__}: {' '.join(str(exc).split())}); the "
                f"dump and log are in {run_dir}; {redo}") from None
        series = {k: res[k] for k in SERIES}
    units = None
    if scene.shape != "block":  # the slab's and the ball's own: against their exact solution
        from .exact import exact_series

        keys, units = exact_series(scene)
        if not all(k in series for k in keys):  # not compared beside the MD: here
            from .analysis import open_dump
            from .exact_analysis import analyze_exact

            series.update(analyze_exact(open_dump(run_dir / DUMP_FILE, dt=scene.dt), scene)[0])
    t2 = time.perf_counter()
    series["E_total_md"] = md.E_total
    attrs = {
        **base_attrs, **(package_versions() if analysis is None else analysis.versions()),
        **md.info, "neighbour_skin": NEIGHBOUR_SKIN,
        "E_total_initial_exact": scene.n * scene.energy,
        "energy_error_max": float(np.max(np.abs(series["energy_error"]))),
        "md_energy_error_max": float(np.max(np.abs(md.energy_error))),
        "wall_md": md.wall_md, "wall_md_setup": md.wall_setup, "wall_analysis": t2 - t1,
        "analysis_beside_md": analysis is not None,  # then wall_analysis is the wait after it
        **extra, "complete": True, "resumed": bool(resume),
        "entropies": f"the {scene.dim}D ideal gas's" if entropies_defined(scene.eos, scene.dim)
        else f"none (NaN): {scene.eos.describe()} is not the {scene.dim}D ideal gas; the energies "
        "are the result",
    }
    if scene.shape != "block":
        beyond = series["time"] > scene.exact_compared_until
        attrs["exact_frames_compared"] = int(np.count_nonzero(np.isfinite(series["rho_error"])))
        attrs["exact_frames_beyond_window"] = int(np.count_nonzero(beyond))
        attrs["exact_rho_error_max"] = float(np.nanmax(series["rho_error"]))
        attrs["exact_u_error_max"] = float(np.nanmax(series["u_error"]))
        if "r2_error" in series:
            attrs["exact_r2_error_max"] = float(np.nanmax(np.abs(series["r2_error"])))
        if "rho_centre_error" in series:  # the double rarefaction's own region
            attrs["exact_rho_centre_error_max"] = float(np.nanmax(series["rho_centre_error"]))
    attrs["wall_total"] = time.perf_counter() - t0
    # the method on a line of its own: on one line the title ran past the figure's edge
    title = f"free expansion, N = {scene.n}, h = {scene.h:g}\n{md.info['method']}"
    if analysis is not None:  # where h5py and matplotlib are imported already
        from .analysis_worker import AnalysisFailed

        try:
            path = analysis.write(run_dir / RESULTS_FILE, attrs, series, units,
                                  run_dir / PLOT_FILE, title, scene.n, scene.dim)
        except AnalysisFailed as exc:
            raise PyspamError(f"{exc}; the MD is complete and its dump keeps all "
                              f"{len(md.step)} frames in {run_dir}; {redo}") from None
    else:
        from .plots import plot_entropy

        path = write_results(run_dir / RESULTS_FILE, attrs, series, force=True, units=units)
        plot_entropy(series, run_dir / PLOT_FILE, title, n=scene.n, dim=scene.dim)
    return ExpandReport(run_dir, path, attrs, series)


def resume(run_dir, *, verbose: bool = False, command_line: str = "") -> ExpandReport:
    """Continue an interrupted ``pyspam expand`` run from its last checkpoint."""
    run_dir = Path(run_dir)
    spec = run_dir / RUN_FILE
    if not spec.is_file():
        raise OutputExistsError(f"resume: {str(run_dir)!r} holds no pyspam run ({RUN_FILE} missing)")
    data = json.loads(spec.read_text())
    opts = {"checkpoint_every": 1, **data["options"]}  # older runs: a checkpoint every frame
    ckpt = run_dir / ("checkpoint.json" if opts["engine"] == "lammps" else NUMPY_CHECKPOINT)
    if not ckpt.is_file():
        raise OutputExistsError(f"resume: {str(run_dir)!r} has no checkpoint yet; start it again "
                                "with pyspam expand --force")
    if (run_dir / RESULTS_FILE).is_file():
        from .results import read_results

        if read_results(run_dir / RESULTS_FILE)[0].get("complete"):
            raise OutputExistsError(f"resume: the run in {str(run_dir)!r} is already complete")
    scene = FreeExpansion.from_arguments(data["scene"])
    return expand(scene, run_dir, **opts, **data.get("parallel", {}), verbose=verbose,
                  resume=True,
                  command_line=data.get("command_line", "") + (f" (resumed: {command_line})"
                                                              if command_line else ""))
