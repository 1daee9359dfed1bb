"""LAMMPS over MPI ranks and OpenMP threads (``pyspam expand --np K --threads T``).

Tolerances. A parallel run sums the same forces in another order, so its trajectory leaves the
serial one at round-off (1e-16) and the separation can then grow by chaos (NOTES: 7e-8 after 20
time units for 100 particles). LAMMPS's float64 total energy must agree to 1e-9 relative, and the
entropies, computed from the dump as MDAnalysis reads it (float32), to 1e-6 absolute, the dump's
own resolution (the analysis of the float32 dump matches the in-memory float64 state to 2e-6).
Measured on this test's run (N = 256, 16 time units): 3e-14 in energy, up to 4e-9 in the
entropies with 2 ranks, none at all in the float32 dump with 2 threads; over a whole 2-tau run of
N = 1024 (128 time units): 1e-13 and 8e-10.
"""

import os
import signal
import subprocess
import sys

import numpy as np
import pytest

from helpers import run_cli, run_here, wait_for_frames
from pyspam.lammps_session import OMP_SPIN_COUNT, omp_wait_environment
from pyspam.results import read_results
from pyspam.runs import expand
from pyspam.scenes import FreeExpansion

SHORT = ("--side", 16, "--t-end", 0.5, "--frames", 5)
ENERGY_RTOL = 1e-9
ENTROPY_ATOL = 1e-6
ENTROPIES = ("S_lab", "S_lag", "S_grid", "S_gibbs")


@pytest.fixture(scope="module")
def serial(tmp_path_factory):
    scene = FreeExpansion(side=16, t_end=0.5, frames=5)
    return expand(scene, tmp_path_factory.mktemp("serial") / "run")


def assert_same_physics(report, attrs, series):
    s0 = report.series
    e0 = abs(s0["E_total_md"][0])
    assert np.array_equal(series["step"], s0["step"])
    assert np.max(np.abs(series["E_total_md"] - s0["E_total_md"])) <= ENERGY_RTOL * e0
    # from the float32 dump: its resolution, as for the entropies
    assert np.max(np.abs(series["E_total"] - s0["E_total"])) <= 1e-6 * e0
    for key in ENTROPIES:
        assert np.max(np.abs(series[key] - s0[key])) <= ENTROPY_ATOL, key


@pytest.mark.parametrize("flags, np_, threads, balance", [
    (("--np", 2), 2, 1, "dynamic"),
    (("--threads", 2), 1, 2, "none"),
], ids=["2-ranks", "2-threads"])
def test_parallel_run_matches_serial(tmp_path, serial, flags, np_, threads, balance):
    out = tmp_path / "run"
    p = run_cli("expand", *SHORT, *flags, "--out", out, "--quiet", "--oversubscribe")
    assert p.returncode == 0, p.stderr
    attrs, series = read_results(out / "results.h5")
    assert (attrs["np"], attrs["threads"], attrs["balance"]) == (np_, threads, balance)
    assert attrs["complete"]
    assert_same_physics(serial, attrs, series)
    ran = (out / "in.lammps").read_text()
    assert ("package         omp 2" in ran) == (threads == 2)
    assert ("balance         1 rcb" in ran) == (balance == "dynamic")
    if np_ > 1:  # rank 0 gathered every atom; the balanced ranks share them evenly
        start = attrs["atoms_per_rank_start"]
        assert sum(start) == 256 and max(start) - min(start) <= 16
        assert not (out / "mpi_result.npz").exists() and not (out / "mpi_state.npz").exists()


def test_serial_runs_no_parallel_commands(serial):
    ran = (serial.run_dir / "in.lammps").read_text()
    for word in ("package", "suffix", "comm_style", "balance", "stop_request"):
        assert word not in ran
    assert (serial.attrs["np"], serial.attrs["threads"], serial.attrs["balance"]) == (1, 1, "none")


CORES = os.cpu_count() or 1


@pytest.mark.parametrize("args, env, needle", [
    (("--np", 0), {}, "--np must be an integer >= 1"),
    (("--np", CORES + 1), {}, "--oversubscribe"),
    (("--threads", CORES + 1), {}, "--oversubscribe"),
    (("--np", 2, "--engine", "numpy", "--oversubscribe"), {}, "--np must be 1 with --engine numpy"),
    (("--balance", "static"), {}, "--balance must be none with --np 1"),
    (("--np", 2, "--balance", "rcb", "--oversubscribe"), {}, "--balance must be one of"),
    (("--np", 2, "--oversubscribe"), {"PYSPAM_MPIEXEC": "/nonexistent/mpiexec"}, "mpiexec"),
], ids=["np0", "np>cores", "threads>cores", "numpy", "balance-1-rank", "balance-word",
        "no-mpi"])
def test_bad_parallel_input(tmp_path, args, env, needle):
    out = tmp_path / "run"
    p = subprocess.run([sys.executable, "-m", "pyspam.cli", "expand", "--side", "12",
                        *map(str, args), "--out", str(out), "--quiet"],
                       capture_output=True, text=True, timeout=120,
                       env={**os.environ, **env})
    assert p.returncode == 2, p.stderr
    assert len(p.stderr.strip().splitlines()) == 1 and needle in p.stderr, p.stderr
    assert not out.exists()  # nothing written


def test_interrupt_and_resume_under_mpi(tmp_path):
    """SIGINT stops every rank at one step; the resumed run completes and agrees with an
    uninterrupted one (balance none: the same decomposition after the restart)."""
    args = ("expand", "--side", 32, "--np", 2, "--balance", "none", "--quiet", "--oversubscribe")
    whole = tmp_path / "whole"
    assert run_here(*args, "--out", whole).returncode == 0
    cut = tmp_path / "cut"
    proc = subprocess.Popen([sys.executable, "-m", "pyspam.cli", *map(str, args), "--out",
                             str(cut)], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    wait_for_frames(cut, 3, proc)  # the run must still be going then (else the test fails)
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 130, err
    assert "resume with: pyspam expand --resume" in err and len(err.strip().splitlines()) == 1
    attrs, series = read_results(cut / "results.h5")
    assert not attrs["complete"] and 4 <= len(series["step"]) < 41
    p = run_cli("expand", "--resume", cut, "--quiet")
    assert p.returncode == 0, p.stderr
    a_cut, s_cut = read_results(cut / "results.h5")
    a_whole, s_whole = read_results(whole / "results.h5")
    assert a_cut["complete"] and a_cut["np"] == 2
    assert np.array_equal(s_cut["step"], s_whole["step"])
    e0 = abs(s_whole["E_total_md"][0])
    assert np.max(np.abs(s_cut["E_total_md"] - s_whole["E_total_md"])) <= ENERGY_RTOL * e0
    for key in ENTROPIES:
        assert np.max(np.abs(s_cut[key] - s_whole[key])) <= ENTROPY_ATOL, key


@pytest.mark.parametrize("env, policy, spins", [
    ({}, "PASSIVE", OMP_SPIN_COUNT),
    ({"OMP_WAIT_POLICY": "active"}, "ACTIVE", "30000000000"),  # libgomp's own count for active
    ({"OMP_WAIT_POLICY": "passive"}, "PASSIVE", "0"),
    ({"GOMP_SPINCOUNT": "5"}, "PASSIVE", "5"),
], ids=["pyspam", "user-active", "user-passive", "user-spins"])
def test_openmp_wait_settings_reach_libgomp(env, policy, spins):
    """The wait settings of ``--threads`` runs are the ones LAMMPS's libgomp parses when it loads
    (it prints them under ``OMP_DISPLAY_ENV=verbose``): pyspam's short poll, then sleep, by
    default; the environment's own settings win."""
    clean = {k: v for k, v in os.environ.items() if k not in ("OMP_WAIT_POLICY", "GOMP_SPINCOUNT")}
    p = subprocess.run([sys.executable, "-c", "from pyspam.lammps_session import load_lammps\n"
                        "load_lammps()"], env={**clean, **env, "OMP_DISPLAY_ENV": "verbose"},
                       capture_output=True, text=True, timeout=120)
    assert p.returncode == 0, p.stderr
    assert f"OMP_WAIT_POLICY = '{policy}'" in p.stderr, p.stderr
    assert f"GOMP_SPINCOUNT = '{spins}'" in p.stderr, p.stderr


def test_openmp_wait_environment():
    assert omp_wait_environment({}) == {"OMP_WAIT_POLICY": "passive",
                                        "GOMP_SPINCOUNT": OMP_SPIN_COUNT}
    assert omp_wait_environment({"OMP_WAIT_POLICY": "active"}) == {}
    assert omp_wait_environment({"GOMP_SPINCOUNT": "0"}) == {"OMP_WAIT_POLICY": "passive"}
