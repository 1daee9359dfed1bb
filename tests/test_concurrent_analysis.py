"""The analysis beside the MD (issue 17, pyspam.analysis_worker): the same results bit for bit
as the analysis after the MD and as ``pyspam analyze`` of the dump, and its failures reported
in one line with the frames kept and the command that redoes the analysis."""

import os
import shlex
import signal
import subprocess
import sys
import time
from pathlib import Path

import h5py
import numpy as np
import pytest

from helpers import INTERRUPTIBLE, assert_identical_runs, interrupt_at_frame, run_cli, run_here
from pyspam.analysis_worker import AnalysisFailed, ConcurrentAnalysis
from pyspam.pair_spec import TableSpec
from pyspam.results import read_results
from pyspam.runs import expand
from pyspam.scenes import FreeExpansion


def _same(a: dict, b: dict) -> None:
    assert set(a) == set(b)
    for k in a:
        assert np.array_equal(np.asarray(a[k]), np.asarray(b[k]), equal_nan=True), k
        assert np.asarray(a[k]).dtype == np.asarray(b[k]).dtype, k


@pytest.mark.parametrize("engine", ["lammps", "numpy"])
def test_beside_equals_after_and_analyze(tmp_path, engine):
    scene = FreeExpansion(side=16, t_end=0.5, frames=9)
    beside = expand(scene, tmp_path / "beside", engine=engine, concurrent_analysis=True)
    after = expand(scene, tmp_path / "after", engine=engine, concurrent_analysis=False)
    _same(beside.series, after.series)
    assert_identical_runs(tmp_path / "beside", tmp_path / "after")  # the files as well
    attrs, series = read_results(tmp_path / "beside" / "results.h5")
    _same(series, read_results(tmp_path / "after" / "results.h5")[1])
    assert attrs["complete"] == 1 and (tmp_path / "beside" / "entropy.png").stat().st_size
    after_attrs = read_results(tmp_path / "after" / "results.h5")[0]
    if engine == "lammps":  # the table checked beside the MD, as the run checks it itself
        assert "\npair_write" not in (tmp_path / "beside" / "in.lammps").read_text()
        assert "\npair_write" in (tmp_path / "after" / "in.lammps").read_text()
        table = [k for k in after_attrs if k.startswith("table_")]
        assert len(table) >= 5 and all(attrs[k] == after_attrs[k] for k in table)
    # the worker's figure, prepared while the MD ran, is the one drawn fresh after it
    assert ((tmp_path / "beside" / "entropy.png").read_bytes()
            == (tmp_path / "after" / "entropy.png").read_bytes())
    p = run_here("analyze", tmp_path / "beside" / "trajectory.lammpstrj", "--h", 6, "--dt", 0.05,
                 "--tau", scene.tau, "--out", tmp_path / "again.h5", "--quiet")
    assert p.returncode == 0, p.stderr
    _, again = read_results(tmp_path / "again.h5")
    _same({k: series[k] for k in again}, again)


@pytest.mark.parametrize("kw", [{"shape": "slab", "side": 24, "u0": 0.5},
                                {"shape": "ball", "side": 24},
                                {"shape": "slab", "side": 32, "dim": 1, "engine": "numpy"}],
                         ids=["double-rarefaction", "ball", "slab-1d-numpy"])
def test_exact_scenes_compared_beside_equal_after(tmp_path, kw):
    """A slab's or ball's comparison with its exact solution, computed frame by frame in the
    analysis process beside the MD (sharing the frame's densities), is bit for bit the
    MDAnalysis analysis of the dump after it (pyspam.exact_analysis.analyze_exact)."""
    from pyspam.exact import exact_series

    kw = dict(kw)
    engine = kw.pop("engine", "lammps")
    scene = FreeExpansion(frames=7, **kw)
    beside = expand(scene, tmp_path / "beside", engine=engine, concurrent_analysis=True)
    after = expand(scene, tmp_path / "after", engine=engine, concurrent_analysis=False)
    keys, units = exact_series(scene)
    assert set(keys) <= set(beside.series) and np.isfinite(beside.series["rho_error"][1:]).all()
    _same(beside.series, after.series)
    assert_identical_runs(tmp_path / "beside", tmp_path / "after")
    attrs, series = read_results(tmp_path / "beside" / "results.h5")
    assert attrs["analysis_beside_md"] == 1
    with h5py.File(tmp_path / "beside" / "results.h5") as f:
        assert {k: f["series"][k].attrs["units"] for k in keys} == units
    # the comparison pickles (MDAnalysis's multiprocessing and dask backends need it)
    import pickle

    from pyspam.exact_analysis import ExactComparison

    assert pickle.loads(pickle.dumps(ExactComparison(scene))).keys == keys


def test_an_exact_scene_resumed_compares_its_earlier_frames_too(tmp_path):
    """A double rarefaction interrupted mid-run and resumed: the resumed run's analysis process
    reads the frames before the checkpoint back from the text dump and compares them with the
    exact solution as well; series and files bit for bit those of the uninterrupted run."""
    args = ["expand", "--scene", "slab", "--side", "96", "--u0", "0.5", "--frames", "21",
            "--quiet"]
    p = run_here(*args, "--out", tmp_path / "whole")
    assert p.returncode == 0, p.stderr
    out = tmp_path / "run"
    interrupt_at_frame(args, out, 3)
    p = run_here("expand", "--resume", out, "--quiet")
    assert p.returncode == 0, p.stderr
    attrs, series = read_results(out / "results.h5")
    assert attrs["resumed"] == 1 and attrs["analysis_beside_md"] == 1
    assert np.isfinite(series["rho_centre_error"][1:]).all()
    assert_identical_runs(out, tmp_path / "whole")


def test_a_bad_frame_is_reported_with_the_frames_done(tmp_path):
    scene = FreeExpansion(side=12, t_end=0.25, frames=5)
    run = expand(scene, tmp_path / "run", concurrent_analysis=False)
    lines = (tmp_path / "run" / "trajectory.lammpstrj").read_text().splitlines(keepends=True)
    per_frame = scene.n + 9
    row = 2 * per_frame + 9 + 3  # an atom of frame 2
    words = lines[row].split()
    lines[row] = " ".join(words[:4] + ["nan"] + words[5:]) + "\n"
    bad = tmp_path / "bad.lammpstrj"
    bad.write_text("".join(lines))
    with ConcurrentAnalysis() as analysis:
        analysis.start(bad, bad, dt=scene.dt, kernel=scene.kernel, m=scene.m, eos=scene.eos,
                       grid=scene.grid, tau=scene.tau)
        for k in range(1, scene.frames + 1):
            analysis.frames_ready(k)
        with pytest.raises(AnalysisFailed, match="frame 2.*non-finite") as info:
            analysis.series(scene.frames)
    assert info.value.frames_done == 2
    # and the whole dump, analysed the same way, gives the run's series
    # with the run's table checked beside it: the run's own pair_write numbers; a table it
    # cannot check (no file) is left to the pipeline (None)
    spec = TableSpec(scene.kernel, m=scene.m, D=scene.D)
    for table_dir, expected in ((tmp_path / "run", {k: run.attrs[k] for k in run.attrs
                                                   if k.startswith("table_error") or k in
                                                   ("table_force_error", "table_energy_error")}),
                                (tmp_path, None)):
        with ConcurrentAnalysis() as analysis:
            dump = tmp_path / "run" / "trajectory.lammpstrj"
            analysis.start(dump, dump, dt=scene.dt, kernel=scene.kernel, m=scene.m,
                           eos=scene.eos, grid=scene.grid, tau=scene.tau,
                           table={"spec": spec, "run_dir": table_dir})
            got = analysis.series(scene.frames)
            _same(got, {k: run.series[k] for k in got})
            assert analysis.table_error() == expected


def _children(pid: int) -> list[int]:
    """The analysis processes ``pid`` started: a pipeline's worker, or a worker's helper."""
    found = []
    for d in Path("/proc").iterdir():
        if d.name.isdigit():
            try:
                stat = (d / "stat").read_text()
                cmd = (d / "cmdline").read_bytes()
            except OSError:
                continue
            if int(stat.rsplit(")", 1)[1].split()[1]) == pid and b"analysis_serve" in cmd:
                found.append(int(d.name))
    return found


def _gone(pid: int, seconds: float = 2.0) -> bool:
    """Whether ``pid`` has ended (a zombie awaiting its reaping counts) within ``seconds``."""
    t0 = time.time()
    while time.time() - t0 < seconds:
        try:
            with open(f"/proc/{pid}/stat") as fh:
                if fh.read().rsplit(")", 1)[1].split()[0] == "Z":
                    return True
        except FileNotFoundError:
            return True
        time.sleep(0.02)
    return False


def test_killed_analysis_is_one_line_and_its_command_redoes_it(tmp_path):
    out = tmp_path / "run"
    args = INTERRUPTIBLE
    proc = subprocess.Popen([sys.executable, "-m", "pyspam.cli", "expand", *map(str, args),
                             "--out", str(out)], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True)
    t0 = time.time()
    workers = []
    while not workers and time.time() - t0 < 60:
        assert proc.poll() is None, proc.communicate()
        workers = _children(proc.pid)
        time.sleep(0.02)
    assert workers, "no analysis process beside the MD"
    while not (out / "checkpoint.json").exists() and time.time() - t0 < 120:
        time.sleep(0.02)
    os.kill(workers[0], signal.SIGKILL)  # a real fault: the analysis process dies mid-run
    stdout, stderr = proc.communicate(timeout=300)
    assert proc.returncode == 2, (stdout, stderr)  # as any failed analysis after the MD
    lines = stderr.strip().splitlines()
    assert len(lines) == 1, stderr
    line = lines[0]
    assert "analysis" in line and "keeps all 41 frames" in line and "exit status -9" in line
    assert not (out / "results.h5").exists()
    redo = line.split("re-run the analysis alone with: ", 1)[1]
    argv = shlex.split(redo)
    assert argv[:2] == ["pyspam", "analyze"]
    p = run_here(*argv[1:], "--quiet")
    assert p.returncode == 0, p.stderr
    whole = tmp_path / "whole"
    p = run_here("expand", *args, "--out", whole)
    assert p.returncode == 0, p.stderr
    _, redone = read_results(out / "results.h5")
    _, series = read_results(whole / "results.h5")
    _same(redone, {k: series[k] for k in redone})


def test_two_ranks_over_an_old_run(tmp_path):
    """--np 2 reports its frames from checkpoint.json; over an old run (--force) the old
    checkpoint must not tell the analysis that frames are whole before they are written."""
    out = tmp_path / "run"
    args = ["expand", "--side", 48, "--t-end", 1.0, "--frames", 9, "--quiet", "--out", out]
    for extra in (["--seed", 7], ["--force"]):  # the old run another gas: its frames differ
        p = run_cli(*args, "--np", 2, *extra)
        assert p.returncode == 0, p.stderr
    serial = tmp_path / "serial"
    p = run_here(*args[:-1], serial, "--np", 1)
    assert p.returncode == 0, p.stderr
    _, a = read_results(out / "results.h5")
    _, b = read_results(serial / "results.h5")
    assert np.array_equal(a["step"], b["step"])
    assert np.allclose(a["S_lag"], b["S_lag"], rtol=0, atol=1e-6)  # ranks: round-off only


def test_the_early_worker_waits_for_the_run_and_a_refused_command_touches_nothing(tmp_path):
    """``pyspam expand`` starts the analysis process before it builds its parser (issue 17); a
    command refused afterwards leaves that worker idle (no file written), and the next run takes
    it rather than starting another, then hands it back for the run after."""
    from pyspam import analysis_worker
    from pyspam.cli import main

    out = tmp_path / "refused"
    assert main(["expand", "--side", "-3", "--out", str(out), "--quiet"]) == 2
    assert not out.exists()
    early = [w for w in analysis_worker._IDLE if w.alive()]
    assert len(early) == 1
    run = expand(FreeExpansion(side=12, t_end=0.25, frames=3), tmp_path / "run")
    assert analysis_worker._IDLE == early and early[0].alive()  # taken, used and kept
    assert run.attrs["analysis_beside_md"] and len(run.series["step"]) == 3


def test_a_kept_worker_serves_the_next_runs_bit_for_bit(tmp_path):
    """A worker handed back after a run serves the next runs of the process (no second start:
    its imports are paid) with the results, files and figure of a fresh worker's and of the
    analysis after the MD, whatever it served before (another size, another kind of figure)."""
    from pyspam import analysis_worker

    scene = FreeExpansion(side=12, t_end=0.25, frames=5)
    first = expand(FreeExpansion(side=10, t_end=0.2, frames=3, grid=None), tmp_path / "first")
    assert first.attrs["analysis_beside_md"]
    (kept,) = analysis_worker._IDLE
    pid = kept._proc.pid
    runs = {}
    for name in ("again", "third"):
        runs[name] = expand(scene, tmp_path / name)
        assert [w._proc.pid for w in analysis_worker._IDLE] == [pid]  # the same process
    gas = expand(FreeExpansion(side=10, t_end=0.2, frames=3, eos_name="polytrope", gamma=2.5),
                 tmp_path / "gas")  # no entropies: the energies' figure
    assert [w._proc.pid for w in analysis_worker._IDLE] == [pid]
    analysis_worker._close_idle()
    assert not kept.alive()
    fresh = expand(scene, tmp_path / "fresh")
    assert [w._proc.pid for w in analysis_worker._IDLE] != [pid]
    after = expand(scene, tmp_path / "after", concurrent_analysis=False)
    for name, run in runs.items():
        assert run.attrs["analysis_beside_md"]
        _same(run.series, after.series)
        assert_identical_runs(tmp_path / name, tmp_path / "after")
        for f in ("entropy.png", "trajectory.lammpstrj"):
            assert (tmp_path / name / f).read_bytes() == (tmp_path / "fresh" / f).read_bytes()
    assert gas.attrs["analysis_beside_md"] and np.all(np.isnan(gas.series["S_lag"]))


def test_a_failed_run_ends_its_worker_and_an_idle_one_expires(tmp_path, monkeypatch):
    """Only a run that ended well hands its worker back: one refused before it starts leaves
    the kept worker idle, one that fails (unstable here) ends it, and the next run starts
    another. A kept worker is ended after IDLE_SECONDS without a run."""
    from pyspam import analysis_worker
    from pyspam.errors import InstabilityError, OutputExistsError

    scene = FreeExpansion(side=12, t_end=0.25, frames=5)
    expand(scene, tmp_path / "ok")
    (kept,) = analysis_worker._IDLE
    with pytest.raises(OutputExistsError):
        expand(scene, tmp_path / "ok")
    assert analysis_worker._IDLE == [kept] and kept.alive()
    with pytest.raises(InstabilityError):
        expand(FreeExpansion(side=16, dt=3.2, frames=6), tmp_path / "unstable")
    assert analysis_worker._IDLE == [] and not kept.alive()
    monkeypatch.setattr(analysis_worker, "IDLE_SECONDS", 0.5)
    expand(scene, tmp_path / "next")
    (idle,) = analysis_worker._IDLE
    assert idle is not kept and idle.alive()
    t0 = time.time()
    while idle.alive() and time.time() - t0 < 30:
        time.sleep(0.05)
    assert not idle.alive() and analysis_worker._IDLE == []


def test_an_early_worker_serves_a_run_in_another_working_directory(tmp_path, monkeypatch):
    """A library caller may change directory between a refused command (which leaves its early
    worker idle) and the next run: that run's relative paths are its own directory's."""
    from pyspam.cli import main

    assert main(["expand", "--side", "-3", "--quiet"]) == 2
    monkeypatch.chdir(tmp_path)
    run = expand(FreeExpansion(side=12, t_end=0.25, frames=3), "rel")
    assert run.results_file == Path("rel") / "results.h5"
    assert (tmp_path / "rel" / "results.h5").exists() and (tmp_path / "rel" / "entropy.png").exists()


def test_the_worker_imports_this_pyspam_not_the_working_directorys(tmp_path):
    """A run started in a directory holding another ``pyspam`` package (a checkout of another
    version, say) analyses with the pipeline's own: ``python -m`` alone would put the working
    directory first on the analysis process's path (seen: a benchmark's second checkout)."""
    shadow = tmp_path / "pyspam"
    shadow.mkdir()
    (shadow / "__init__.py").write_text("open('shadow-imported', 'w').close()\n")
    p = subprocess.run([sys.executable, "-P", "-m", "pyspam.cli", "expand", "--side", "8",
                        "--t-end", "0.1", "--quiet", "--out", "run"], cwd=tmp_path,
                       capture_output=True, text=True, timeout=600)
    assert p.returncode == 0, p.stderr
    assert not (tmp_path / "shadow-imported").exists()
    assert "(it ran beside it)" in p.stdout  # and the analysis ran in that process
    assert read_results(tmp_path / "run" / "results.h5")[0]["complete"] == 1


def test_a_busy_worker_dies_with_its_pipeline(tmp_path):
    """SIGKILL of the pipeline ends its analysis process at once, busy or not (PR_SET_PDEATHSIG):
    an orphan would go on formatting frames while a resume formats the same ones."""
    code = (
        "import sys, time\n"
        "from pyspam.analysis_worker import ConcurrentAnalysis\n"
        "from pyspam.scenes import FreeExpansion\n"
        "w = ConcurrentAnalysis()\n"
        "w.request_state(FreeExpansion(dim=3, side=40, h=4.0))  # seconds of pair sums there\n"
        "print(w._proc.pid, flush=True)\n"
        "time.sleep(60)\n")
    parent = subprocess.Popen([sys.executable, "-c", code], stdout=subprocess.PIPE, text=True)
    pid = int(parent.stdout.readline())
    time.sleep(1.0)  # the worker is computing the state
    parent.send_signal(signal.SIGKILL)
    parent.wait(timeout=30)
    if not _gone(pid, 1.0):
        os.kill(pid, signal.SIGKILL)
        raise AssertionError("the analysis process outlived its pipeline")


def test_a_worker_dead_before_the_run_leaves_all_to_the_pipeline(tmp_path, monkeypatch):
    """An analysis process that died before the MD (killed here, as it is taken): the pipeline
    analyses after the MD and checks the pair table in the run's set-up itself; the results are
    those of a run without the worker, table errors included."""
    from pyspam import analysis_worker

    taken = analysis_worker.take

    def dead():
        worker = taken()
        worker._proc.kill()
        worker._proc.wait()
        return worker

    monkeypatch.setattr(analysis_worker, "take", dead)
    scene = FreeExpansion(side=12, t_end=0.25, frames=5)
    run = expand(scene, tmp_path / "dead")
    monkeypatch.undo()
    alone = expand(scene, tmp_path / "alone", concurrent_analysis=False)
    assert not run.attrs["analysis_beside_md"]
    assert "\npair_write" in (tmp_path / "dead" / "in.lammps").read_text()
    table = [k for k in alone.attrs if k.startswith("table_")]
    assert len(table) >= 5 and all(run.attrs[k] == alone.attrs[k] for k in table)
    _same(run.series, alone.series)


def test_the_worker_yields_in_the_pipelines_session(tmp_path):
    """The analysis process has a process group of its own (out of a terminal's Ctrl-C) but
    stays in the pipeline's session, and runs under SCHED_IDLE once it is given its work: Linux's
    autogroups schedule each session as one group, so in a session of its own its SCHED_IDLE was
    void against LAMMPS's threads (it took half the machine)."""
    from pyspam.kernels import Lucy

    w = ConcurrentAnalysis()
    try:
        pid = w._proc.pid
        assert os.getsid(pid) == os.getsid(0) and os.getpgid(pid) == pid != os.getpgid(0)
        w.start(tmp_path / "none.part", tmp_path / "none", dt=0.05, kernel=Lucy(6.0), m=1.0,
                eos=None, grid=None, tau=1.0)
        t0 = time.time()
        while os.sched_getscheduler(pid) != os.SCHED_IDLE and time.time() - t0 < 30:
            time.sleep(0.05)
        assert os.sched_getscheduler(pid) == os.SCHED_IDLE
    finally:
        w.close()


def test_the_helper_checks_and_draws_and_a_dead_one_leaves_both_to_the_worker(tmp_path):
    """The worker's helper, forked from it at its first run, checks the pair table and draws the
    figure while the worker analyses: one helper, under SCHED_IDLE, kept with the worker. Killed,
    it leaves both jobs to the worker: the next run's results, table errors and figure are those
    of a run analysed after the MD. Killed with the worker, it ends too (PR_SET_PDEATHSIG)."""
    from pyspam import analysis_worker

    scene = FreeExpansion(side=12, t_end=0.25, frames=5)
    expand(FreeExpansion(side=10, t_end=0.2, frames=3), tmp_path / "first")
    (kept,) = analysis_worker._IDLE
    (helper,) = _children(kept._proc.pid)
    assert os.sched_getscheduler(helper) == os.SCHED_IDLE
    with_helper = expand(scene, tmp_path / "with")
    assert _children(kept._proc.pid) == [helper]  # the same one, kept
    os.kill(helper, signal.SIGKILL)
    assert _gone(helper)
    without = expand(scene, tmp_path / "without")
    assert [w._proc.pid for w in analysis_worker._IDLE] == [kept._proc.pid]
    assert _children(kept._proc.pid) == []  # not forked again: the worker does its jobs
    after = expand(scene, tmp_path / "after", concurrent_analysis=False)
    table = [k for k in after.attrs if k.startswith("table_")]
    assert len(table) >= 5
    for name, run in (("with", with_helper), ("without", without)):
        assert run.attrs["analysis_beside_md"]
        _same(run.series, after.series)
        assert all(run.attrs[k] == after.attrs[k] for k in table), name
        assert ((tmp_path / name / "entropy.png").read_bytes()
                == (tmp_path / "after" / "entropy.png").read_bytes()), name
    analysis_worker._close_idle()
    expand(scene, tmp_path / "fresh")
    (worker,) = analysis_worker._IDLE
    (helper,) = _children(worker._proc.pid)
    worker._proc.kill()
    worker._proc.wait()
    assert _gone(helper), "the helper outlived its worker"
    analysis_worker._close_idle()


def test_a_figure_the_helper_cannot_write_is_one_error_with_the_results_kept(tmp_path):
    """The figure's failure in the helper (here its file's name is a directory's) is the run's
    error, on one line, after results.h5 is written, as with the analysis after the MD."""
    from pyspam.errors import PyspamError

    scene = FreeExpansion(side=10, t_end=0.2, frames=3)
    for name, beside, error in (("beside", True, "writing the results: IsADirectoryError"),
                                ("after", False, "Is a directory")):
        (tmp_path / name / "entropy.png" / "in-the-way").mkdir(parents=True)
        with pytest.raises((PyspamError, OSError)) as info:
            expand(scene, tmp_path / name, force=True, concurrent_analysis=beside)
        assert error in str(info.value) and "\n" not in str(info.value), name
        assert read_results(tmp_path / name / "results.h5")[0]["complete"] == 1
        assert [f.name for f in (tmp_path / name).glob(".entropy.png*")] == []  # no litter
