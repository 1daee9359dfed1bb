"""Engine layer, MPI: ``pyspam expand --np K`` runs the LAMMPS MD of a free expansion over K ranks.

The LAMMPS Python module runs one decomposed simulation when Python itself runs under ``mpiexec``.
So the pipeline (the parent, serial) hands the engine call to ``mpiexec -n K <python> -P -m
pyspam.mpi_worker RUN_DIR`` (:mod:`pyspam.child`) and waits; everything before and after the MD
(scene, dump analysis, HDF5) stays in the parent, exactly as in a serial run.

Parent side, :func:`run_mpi`
    writes the call, :func:`pyspam.lammps_engine.run_free_expansion`'s arguments, to
    ``mpi_job.json`` (numbers and the pair's specification) and ``mpi_state.npz`` (the initial
    state), starts the launcher in its own process group (so a terminal's Ctrl-C reaches it once,
    through the parent; in the parent's session, so that Linux's autogroup scheduling puts the
    ranks in one group with the SCHED_IDLE analysis process, which then yields to them:
    :mod:`pyspam.analysis_worker`), forwards SIGINT/SIGTERM to it (``mpiexec`` passes them to every rank), reports
    progress from ``checkpoint.json``, and turns the outcome back into an
    :class:`~pyspam.lammps_engine.LammpsRecord` or the same exception a serial run raises. The
    launcher's output goes to ``mpi.log``.
Worker side, :func:`main`
    every rank calls ``run_free_expansion`` with those arguments; rank 0 writes ``mpi_result.npz``.
    An error every rank meets alike (an interruption, an instability, a LAMMPS error on all ranks)
    ends every rank normally, with ``mpi_error.<rank>.json``; an error on one rank only (LAMMPS's
    error->one, a Python error) is written and then aborts the job (``MPI_Abort``), since the
    other ranks would wait for it forever.

The launcher is the ``mpiexec`` next to the Python interpreter (the ``mpich`` wheel puts it in the
venv's ``bin``), else the one on ``PATH``; ``PYSPAM_MPIEXEC`` names another (for example
``"mpiexec -f hosts"`` or ``"srun"`` on a cluster; its words are used as given, followed by
``-n K``).
"""

from __future__ import annotations

import ctypes
import dataclasses
import json
import os
import shlex
import shutil
import signal
import subprocess
import sys
import time
import traceback
from pathlib import Path

import numpy as np

from .child import child_env, module_command
from .errors import InstabilityError, Interrupted, LammpsError, ParameterError, PyspamError
from .results import write_json_atomic

JOB_FILE = "mpi_job.json"
STATE_FILE = "mpi_state.npz"
RESULT_FILE = "mpi_result.npz"
LOG_FILE = "mpi.log"
ERROR_GLOB = "mpi_error.*.json"
#: seconds the ranks get to end after one of them reported an error, before the job is killed
GRACE = 20.0
LAUNCHER_ENV = "PYSPAM_MPIEXEC"
#: MPICH's handle of MPI_COMM_WORLD (the MPICH ABI, which the lammps wheel links to)
_MPICH_COMM_WORLD = 0x44000000


def launcher() -> tuple[list[str] | None, bool]:
    """The MPI launcher command and whether it is this machine's default one.

    Returns ``(words, local)``: ``words`` is None if there is none; ``local`` is False when
    ``PYSPAM_MPIEXEC`` chose it (it may place ranks on other nodes).
    """
    given = os.environ.get(LAUNCHER_ENV, "").strip()
    if given:
        words = shlex.split(given)
        return (words if shutil.which(words[0]) else None), False
    beside = Path(sys.executable).parent / "mpiexec"
    if beside.is_file() and os.access(beside, os.X_OK):
        return [str(beside)], True
    found = shutil.which("mpiexec")
    return ([found] if found else None), True


def check_mpi(nprocs: int) -> None:
    """Refuse ``--np K > 1`` when there is no MPI launcher or LAMMPS was built without MPI."""
    words, _ = launcher()
    if words is None:
        given = os.environ.get(LAUNCHER_ENV, "").strip()
        where = (f"{LAUNCHER_ENV}={given!r} names no program that exists" if given else
                 f"no mpiexec next to {sys.executable} or on PATH")
        raise ParameterError("np", f"1 on this installation ({where}; the mpich wheel provides "
                             "one: pip install 'lammps[mpi]')", nprocs)
    from .lammps_engine import load_lammps

    probe = load_lammps()(cmdargs=["-log", "none", "-screen", "none", "-nocite"])
    try:
        has_mpi = bool(probe.has_mpi_support)
    finally:
        probe.close()
    if not has_mpi:
        raise ParameterError("np", "1 with this LAMMPS library (built without MPI)", nprocs)


def _spec_to_json(spec) -> dict:
    fields = {f.name: getattr(spec, f.name) for f in dataclasses.fields(spec)
              if f.name not in ("kernel", "eos")}
    out = {"class": type(spec).__name__, "h": spec.kernel.h, "dim": spec.kernel.dim, **fields}
    if hasattr(spec, "eos"):  # an EAM spec: its equation of state by class and fields
        out["eos"] = {"class": type(spec.eos).__name__, **dataclasses.asdict(spec.eos)}
    return out


def _spec_from_json(data: dict):
    from . import eos as eos_module
    from .kernels import Lucy
    from .pair_spec import EamSpec, LeptonSpec, TableSpec

    data = dict(data)
    cls = {"TableSpec": TableSpec, "LeptonSpec": LeptonSpec, "EamSpec": EamSpec}[data.pop("class")]
    if "eos" in data:
        law = dict(data.pop("eos"))
        data["eos"] = getattr(eos_module, law.pop("class"))(**law)
    return cls(Lucy(data.pop("h"), data.pop("dim", 2)), **data)


def _json_default(value):
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, np.ndarray):
        return value.tolist()
    raise TypeError(f"not JSON-able: {type(value).__name__}")


def _rebuild(info: dict, stop) -> PyspamError:
    """The parent's exception for a rank's ``mpi_error.<rank>.json``."""
    kind, msg, step = info["type"], info["message"], info.get("step")
    if stop is not None and stop.requested and kind not in ("InstabilityError", "LammpsError"):
        # the user's signal (a rank that met it before its handler existed stops with
        # KeyboardInterrupt): say which signal, and where
        where = f"at step {step}" if step is not None else "before the MD started"
        return Interrupted(f"interrupted by {stop.describe()} {where}", stop.signum, step)
    if kind == "Interrupted":
        return Interrupted(msg, info.get("signum") or 2, step)
    if kind == "InstabilityError":
        return InstabilityError(msg, step)
    if kind == "LammpsError":
        return LammpsError(msg)
    exc = PyspamError(msg if info.get("pyspam") else
                      f"MPI rank {info['rank']} failed: {kind}: {msg} (traceback in {LOG_FILE})")
    exc.exit_status = int(info.get("exit_status", 1))
    return exc


def run_mpi(run_dir, x, v, box_lo, box_hi, *, pair, nprocs: int, progress=None, stop=None,
            **kwargs):
    """:func:`~pyspam.lammps_engine.run_free_expansion` over ``nprocs`` MPI ranks.

    Parameters
    ----------
    run_dir : path
        The run directory (as for ``run_free_expansion``); also receives ``mpi_job.json`` and
        ``mpi.log``.
    x, v : ndarray, shape (N, 2)
        Initial positions and velocities.
    box_lo, box_hi : array_like, shape (2,)
        Periodic box bounds.
    pair : TableSpec or LeptonSpec
        The pair potential's specification.
    nprocs : int
        MPI ranks (> 1).
    progress, stop
        As for ``run_free_expansion``: progress comes from the checkpoints rank 0 writes; a signal
        caught by ``stop`` is forwarded to the launcher, which passes it to every rank.
    **kwargs
        Every other keyword of ``run_free_expansion`` (numbers, strings and bools only).

    Returns
    -------
    LammpsRecord
        As a serial run's; ``wall_setup`` here is everything but ``wall_md`` seen from the parent
        (launching the ranks included); ``extra`` holds ``np``, the atoms each rank owned at
        the first and last frames, and rank 0's peak resident memory (MB).
    """
    from .lammps_engine import CHECKPOINT_FILE, DUMP_PART, LammpsRecord, finalize_dump

    run_dir = Path(run_dir).resolve()
    run_dir.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    words, _ = launcher()
    if words is None:
        check_mpi(nprocs)  # raises with the reason
    for stale in [RESULT_FILE, *(p.name for p in run_dir.glob(ERROR_GLOB))]:
        (run_dir / stale).unlink(missing_ok=True)
    if not kwargs.get("resume"):  # progress (and the concurrent analysis) read it: not an old one
        (run_dir / CHECKPOINT_FILE).unlink(missing_ok=True)
    tmp = run_dir / f".{STATE_FILE}.tmp.npz"
    np.savez(tmp, x=np.asarray(x, float), v=np.asarray(v, float), box_lo=np.asarray(box_lo, float),
             box_hi=np.asarray(box_hi, float))
    os.replace(tmp, run_dir / STATE_FILE)
    write_json_atomic(run_dir / JOB_FILE, {"pair": _spec_to_json(pair), "kwargs": kwargs,
                                           "nprocs": int(nprocs)})
    # every rank runs this very pyspam's module (pyspam.child), not a package in the run dir
    cmd = [*words, "-n", str(int(nprocs)), *module_command("pyspam.mpi_worker"), str(run_dir)]
    frames = int(kwargs.get("frames", 0))
    with open(run_dir / LOG_FILE, "w") as log:
        log.write(shlex.join(cmd) + "\n")
        log.flush()
        proc = subprocess.Popen(cmd, stdout=log, stderr=subprocess.STDOUT, cwd=run_dir,
                                # numpy & co. in each rank: no more threads than its own
                                env=child_env(OMP_NUM_THREADS=str(int(kwargs.get("threads", 1)))),
                                process_group=0)

    def forward():
        if proc.poll() is None:
            proc.send_signal(stop.signum or signal.SIGINT)

    if stop is not None:
        stop.on_signal(forward)
    shown, reported = -1, None
    try:
        while True:
            try:
                rc = proc.wait(timeout=0.25)
            except subprocess.TimeoutExpired:
                rc = None
            if rc is None and reported is None and any(run_dir.glob(ERROR_GLOB)):
                reported = time.perf_counter()
            if rc is None and reported is not None and time.perf_counter() - reported > GRACE:
                # a rank reported an error but the job goes on: some rank waits for it forever
                os.killpg(proc.pid, signal.SIGKILL)
                rc = proc.wait()
            if progress is not None:
                try:
                    done = json.loads((run_dir / CHECKPOINT_FILE).read_text())["frame"] + 1
                except (OSError, ValueError, KeyError):
                    done = shown
                if done > shown:
                    progress(done, frames)
                    shown = done
            if rc is not None:
                break
    finally:
        if stop is not None:
            stop.remove(forward)
        if proc.poll() is None:  # the parent itself is failing: take the ranks down with it
            os.killpg(proc.pid, signal.SIGTERM)
            try:
                proc.wait(timeout=10)
            except subprocess.TimeoutExpired:
                os.killpg(proc.pid, signal.SIGKILL)
                proc.wait()
        (run_dir / STATE_FILE).unlink(missing_ok=True)
    errors = sorted(run_dir.glob(ERROR_GLOB), key=lambda p: int(p.name.split(".")[1]))
    result = run_dir / RESULT_FILE
    if errors or rc != 0 or not result.exists():
        if (run_dir / DUMP_PART).exists() and not kwargs.get("binary_frames"):
            finalize_dump(run_dir, len(x))  # an aborted job: keep its whole frames (binary
            # frames: the caller's, once the analysis process that formats them has stopped)
        if errors:
            raise _rebuild(json.loads(errors[0].read_text()), stop)
        if stop is not None and stop.requested:
            raise Interrupted(f"interrupted by {stop.describe()} before the MD started",
                              stop.signum, None)
        raise LammpsError(f"the MPI run failed (launcher exit status {rc}); its output is in "
                          f"{run_dir / LOG_FILE}")
    with np.load(result) as z:
        arrays = {k: z[k] for k in z.files}
    result.unlink()
    meta = json.loads(str(arrays.pop("meta")))
    wall_setup = time.perf_counter() - t0 - meta["wall_md"]
    return LammpsRecord(step=arrays["step"], pe=arrays["pe"], ke=arrays["ke"], press=arrays["press"],
                    e_self=meta["e_self"], x_final=arrays["x_final"], v_final=arrays["v_final"],
                    table_error=meta["table_error"], wall_md=meta["wall_md"],
                    wall_setup=wall_setup, lammps_version=meta["lammps_version"],
                    completed=meta["completed"], extra=meta["extra"])


def _rank() -> int:
    from . import lammps_session

    rank = lammps_session._world[0] if lammps_session._lammps_class is not None else None
    if rank is None:  # LAMMPS never started: the launcher's own variables
        for var in ("PMI_RANK", "OMPI_COMM_WORLD_RANK", "PMIX_RANK", "SLURM_PROCID"):
            if os.environ.get(var, "").isdigit():
                return int(os.environ[var])
        return 0
    return int(rank)


def _write_error(run_dir: Path, exc: BaseException) -> None:
    rank = _rank()
    info = {"rank": rank, "type": type(exc).__name__, "message": " ".join(str(exc).split()),
            "pyspam": isinstance(exc, PyspamError),
            "exit_status": int(getattr(exc, "exit_status", 1)), "step": getattr(exc, "step", None),
            "signum": getattr(exc, "signum", None)}
    write_json_atomic(run_dir / f"mpi_error.{rank}.json", info)


def _abort(code: int = 1) -> None:
    """End every rank of the job now (MPI_Abort), or at least this one."""
    sys.stdout.flush()
    sys.stderr.flush()
    try:
        ctypes.CDLL(None).MPI_Abort(ctypes.c_int(_MPICH_COMM_WORLD), ctypes.c_int(code))
    finally:
        os._exit(code)


def _finalize() -> None:
    """MPI_Finalize: a rank that exits without it makes the launcher kill the ranks still
    finishing (seen with 8 ranks on 2 cores)."""
    try:
        ctypes.CDLL(None).MPI_Finalize()
    except (OSError, AttributeError):
        pass


def main(argv=None) -> int:
    """One rank of ``pyspam expand --np K``: ``python -m pyspam.mpi_worker RUN_DIR``."""
    from .interrupt import StopRequest
    from .lammps_engine import load_lammps, run_free_expansion

    argv = sys.argv[1:] if argv is None else list(argv)
    run_dir = Path(argv[0]).resolve()
    try:
        load_lammps()  # MPI is initialised from here on, so MPI_Abort can end the job
        job = json.loads((run_dir / JOB_FILE).read_text())
        with np.load(run_dir / STATE_FILE) as z:
            x, v, box_lo, box_hi = z["x"], z["v"], z["box_lo"], z["box_hi"]
        pair = _spec_from_json(job["pair"])
        with StopRequest() as stop:
            md = run_free_expansion(run_dir, x, v, box_lo, box_hi, pair=pair, stop=stop,
                                    **job["kwargs"])
    except (Interrupted, InstabilityError, LammpsError) as exc:
        # decided from collective values (or LAMMPS's error->all): every rank is here alike
        _write_error(run_dir, exc)
        if getattr(exc, "mpi_abort", False):
            _abort(exc.exit_status)
        _finalize()
        return exc.exit_status
    except BaseException as exc:  # one rank only (a Python error, a refused state on rank 0)
        traceback.print_exc()
        _write_error(run_dir, exc)
        _abort(int(getattr(exc, "exit_status", 1)))
    if _rank() == 0:
        import resource

        md.extra["peak_rss_mb_rank0"] = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
        meta = {"e_self": md.e_self, "table_error": md.table_error, "wall_md": md.wall_md,
                "wall_setup": md.wall_setup, "lammps_version": md.lammps_version,
                "completed": md.completed, "extra": md.extra}
        tmp = run_dir / f".{RESULT_FILE}.tmp.npz"
        np.savez(tmp, step=md.step, pe=md.pe, ke=md.ke, press=md.press, x_final=md.x_final,
                 v_final=md.v_final, meta=np.array(json.dumps(meta, default=_json_default)))
        os.replace(tmp, run_dir / RESULT_FILE)
    _finalize()
    return 0


if __name__ == "__main__":
    sys.exit(main())
