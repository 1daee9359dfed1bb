"""``pyspam lyapunov``: the free expansion with its tangent vectors, end to end (results.h5 layout,
the checks it guards, interruption and resume bit for bit, bad input)."""

import signal
import subprocess
import sys
import time

import h5py
import numpy as np
import pytest

from helpers import run_cli, run_main
from pyspam.errors import InstabilityError, ParameterError
from pyspam.lyapunov_run import LyapunovScene, run_lyapunov


@pytest.fixture(scope="module")
def full_run(tmp_path_factory):
    """The issue's own example, ``pyspam lyapunov --side 8 --h 3`` (the full spectrum, N = 64),
    with 0.5 tau of equilibrium after the expansion."""
    out = tmp_path_factory.mktemp("ly") / "run"
    p = run_cli("lyapunov", "--side", 8, "--h", 3, "--equilibrium", 0.5, "--quiet", "--out", out)
    assert p.returncode == 0, p.stderr
    return out, p.stdout


def test_results_layout_and_its_identities(full_run):
    out, stdout = full_run
    with h5py.File(out / "results.h5") as f:
        assert f.attrs["complete"] == 1 and f.attrs["valid"] == 1
        g = f["lyapunov"]
        n, k = 64, 256
        local, t = g["local"][()], g["time"][()]
        assert g["exponents"].shape == (k,) and local.shape == (len(t), k)
        assert g["local"].attrs["units"].startswith("1/(m/(D rho0))")
        # the QR intervals: every 5 steps from the warm-up's start (-0.5 tau = -8) to 2.5 tau = 40
        np.testing.assert_allclose(np.diff(t), 0.25, atol=1e-9)
        assert t[0] == pytest.approx(-8 + 0.25) and t[-1] == pytest.approx(40.0)
        after = t > 0
        np.testing.assert_allclose(g["exponents"][()], local[after].mean(axis=0), rtol=1e-12)
        np.testing.assert_allclose(g["h_ks"][()], local[:, :2 * n].sum(axis=1), rtol=1e-12)
        assert np.all(g["h_positive"][()] >= g["h_ks"][()] - 1e-12)  # positives only: no less
        assert np.max(np.abs(g["ln_r_sum"][()])) < 1e-12          # symplectic, every interval
        assert abs(g["exponents"][()].sum()) < 1e-12
        assert f.attrs["lambda_max"] == g["exponents"][0] > 0.1
        assert f.attrs["ks_sum"] == pytest.approx(g["exponents"][:2 * n].sum())
        # the entropy frames of the same states: t = 0 .. 40 every 0.8 (41 over the expansion)
        s = f["series"]
        np.testing.assert_array_equal(s["time"][()], np.arange(51) * 16 * 0.05)
        assert s["S_lag"][0] < s["S_lag"][40] and np.max(s["energy_error"][()]) < 1e-4
        assert np.isfinite(f.attrs["h_ks_eq"]) and f.attrs["h_ks_eq_std"] > 0
    lines = stdout.strip().splitlines()
    assert lines[0].startswith("run directory:") and "largest exponent" in lines[2]
    assert "| run time:" in lines[-1] and "sum ln R_ii" in lines[-1]


def test_ks_vectors_give_the_beginning_of_the_full_spectrum(full_run, tmp_path):
    """--vectors ks runs the first 2N vectors only: its exponents are the full run's first 2N to
    round-off (same trajectory, same basis), h_ks the same series, h_positive not available."""
    out, _ = full_run
    scene = LyapunovScene(side=8, h=3.0, equilibrium=0.5, vectors="ks")
    rep = run_lyapunov(scene, tmp_path / "ks")
    with h5py.File(out / "results.h5") as f:
        full = {k: f["lyapunov"][k][()] for k in ("exponents", "h_ks")}
    assert rep.lyapunov["exponents"].shape == (128,)
    np.testing.assert_allclose(rep.lyapunov["exponents"], full["exponents"][:128], atol=1e-9)
    np.testing.assert_allclose(rep.lyapunov["h_ks"], full["h_ks"], atol=1e-8)
    assert np.all(np.isnan(rep.lyapunov["h_positive"]))
    assert np.isnan(rep.attrs["ln_r_sum_max"])  # no symplectic check without all vectors


def test_interrupt_keeps_the_run_and_resume_is_bit_identical(tmp_path):
    args = ["--side", 10, "--h", 3, "--vectors", 40, "--t-end", 3, "--quiet"]
    whole = tmp_path / "whole"
    p = run_cli("lyapunov", *args, "--out", whole)
    assert p.returncode == 0, p.stderr
    out = tmp_path / "cut"
    proc = subprocess.Popen([sys.executable, "-m", "pyspam.cli", "lyapunov", *map(str, args),
                             "--out", str(out)], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True)
    t0 = time.time()
    while not (out / "checkpoint.npz").exists():
        assert proc.poll() is None and time.time() - t0 < 120, proc.communicate()
        time.sleep(0.02)
    time.sleep(0.3)
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=120)
    if proc.returncode == 0:
        pytest.fail("the run finished before the signal; make it longer")
    assert proc.returncode == 130, err
    lines = err.strip().splitlines()
    assert len(lines) == 1 and "interrupted by SIGINT" in lines[0]
    assert f"pyspam lyapunov --resume {out}" in lines[0]
    with h5py.File(out / "results.h5") as f:
        assert f.attrs["complete"] == 0 and "SIGINT" in f.attrs["incomplete_reason"]
    p = run_cli("lyapunov", "--resume", out, "--quiet")
    assert p.returncode == 0, p.stderr
    with h5py.File(whole / "results.h5") as a, h5py.File(out / "results.h5") as b:
        assert b.attrs["complete"] == 1 and b.attrs["resumed"] == 1
        for group in ("lyapunov", "series"):
            for key in a[group]:
                np.testing.assert_array_equal(a[group][key][()], b[group][key][()], err_msg=key,
                                              strict=True)
    assert not (out / "checkpoint.npz").exists()
    p = run_cli("lyapunov", "--resume", out)
    assert p.returncode == 2 and "has no checkpoint" in p.stderr


def test_the_energy_guard_stops_and_marks_the_result_invalid(tmp_path, capsys):
    """dt = 0.6 at h = 3 is past Verlet's stability: the run stops at the first frame whose
    energy error passes the limit, says so in one line, and results.h5 is marked invalid."""
    code, out, err = run_main(["lyapunov", "--side", 8, "--dt", 0.6, "--quiet", "--out",
                               tmp_path / "bad"], capsys)
    assert code == 1 and len(err.strip().splitlines()) == 1
    assert "energy error" in err and "marked invalid" in err
    with h5py.File(tmp_path / "bad" / "results.h5") as f:
        assert f.attrs["valid"] == 0 and "energy error" in f.attrs["invalid_reason"]
    with pytest.raises(InstabilityError):
        run_lyapunov(LyapunovScene(side=8, dt=0.6), tmp_path / "bad2")


@pytest.mark.parametrize("argv, message", [
    (["--vectors", "0"], "--vectors must be full, ks or an integer in [1, 256]"),
    (["--vectors", "most"], "--vectors must be full, ks or an integer in [1, 256]"),
    (["--side", "1"], "--side must be"),
    (["--t-end", "0"], "--t-end must be a finite number > 0"),
    (["--equilibrium", "-1"], "--equilibrium must be a finite number >= 0"),
    (["--integrator", "euler"], "--integrator must be verlet or rk4"),
    (["--qr-every", "0"], "--qr-every must be"),
    (["--resume", "x", "--side", "8"], "--resume must be given alone"),
])
def test_bad_input_is_one_line_and_exit_2(argv, message, tmp_path, capsys):
    code, out, err = run_main(["lyapunov", *argv, "--out", tmp_path / "x"], capsys)
    assert code == 2 and err.count("\n") == 1 and message in err, err
    assert not (tmp_path / "x").exists()


def test_the_scene_validates_in_python_too():
    with pytest.raises(ParameterError, match="vectors"):
        LyapunovScene(vectors="7.5")
    assert LyapunovScene(side=8, vectors="ks").n_vectors == 128
    assert LyapunovScene(side=8, vectors="12").n_vectors == 12


def test_progress_bar_and_quiet(tmp_path, capsys):
    """A progress bar on stderr while it runs (MDAnalysis's, over the steps), none with --quiet."""
    argv = ["lyapunov", "--side", 4, "--t-end", 0.5, "--vectors", "ks"]
    code, out, err = run_main([*argv, "--out", tmp_path / "a"], capsys)
    assert code == 0 and "lyapunov N=16 k=32 (steps)" in err and "100%" in err
    code, out, err = run_main([*argv, "--quiet", "--out", tmp_path / "b"], capsys)
    assert code == 0 and err == "" and "largest exponent" in out


def test_open_run_reads_a_lyapunov_run(full_run):
    import pyspam

    out, _ = full_run
    run = pyspam.open_run(out)
    assert run.kind == "lyapunov" and run.complete and run.n == 64
    assert run.lyapunov["exponents"].shape == (256,) and "S_lag" in run.series
    assert run.scene() == LyapunovScene(side=8, h=3.0, equilibrium=0.5)
