"""Helpers the tests share (not fixtures): running ``pyspam`` as a process, or in this process."""

from __future__ import annotations

import contextlib
import io
import json
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

from pyspam import cli
from pyspam.results import read_results


#: the side of a run long enough to be stopped by a signal sent once it has checkpointed an early
#: frame, and its ``pyspam expand`` arguments: N = 784 to t = 2 tau in 41 frames, MD 2.1 s here,
#: 50 ms a frame, so 1.8 s of MD is still to run after frame 5 against the 20 ms the tests poll at
INTERRUPTIBLE_SIDE = 28
INTERRUPTIBLE = ["--side", INTERRUPTIBLE_SIDE, "--t-end", 2.0, "--frames", 41, "--quiet"]


def run_cli(*args, cwd=None):
    """Run ``pyspam`` as a user would (a fresh Python process); return the CompletedProcess. For
    what needs a process of its own: signals, MPI, the whole start-up."""
    return subprocess.run([sys.executable, "-m", "pyspam.cli", *map(str, args)], cwd=cwd,
                          capture_output=True, text=True, timeout=600)


def run_here(*args, cwd=None):
    """``pyspam ARGS`` in this process, through :func:`pyspam.cli.main` as the console script calls
    it; a CompletedProcess as :func:`run_cli` returns. For a run that needs no process of its own
    (an uninterrupted reference, a resume): the imports and the analysis worker, kept between
    runs, are paid once per test process rather than once per run (a fresh `pyspam expand --side 8
    --t-end 0.1` takes 5.1-5.4 s of wall time and 6.1-6.2 s of CPU here, nearly all start-up)."""
    argv = [str(a) for a in args]
    out, err = io.StringIO(), io.StringIO()
    with (contextlib.chdir(cwd or "."), contextlib.redirect_stdout(out),
          contextlib.redirect_stderr(err)):
        code = main_status(argv)
    return subprocess.CompletedProcess(["pyspam", *argv], code, out.getvalue(), err.getvalue())


def main_status(argv) -> int:
    """The exit status of ``pyspam ARGV`` run through :func:`pyspam.cli.main` in this process."""
    try:
        return cli.main([str(a) for a in argv])
    except SystemExit as exc:  # argparse's own exit (usage errors)
        return exc.code


def run_main(argv, capsys):
    """``pyspam ARGV`` in this process (argument errors need no fresh interpreter): returns
    ``(exit status, stdout, stderr)``."""
    code = main_status(argv)
    out, err = capsys.readouterr()
    return code, out, err


def assert_identical_runs(out, whole) -> None:
    """Two run directories hold the same series bit for bit and, if they dumped, the same
    trajectory bytes: what a resumed run must give against the uninterrupted one."""
    out, whole = Path(out), Path(whole)
    _, a = read_results(out / "results.h5")
    _, b = read_results(whole / "results.h5")
    assert set(a) == set(b)
    for key in b:
        np.testing.assert_array_equal(a[key], b[key], err_msg=key)
    dump = "trajectory.lammpstrj"
    assert (out / dump).exists() == (whole / dump).exists()
    if (whole / dump).exists():
        assert (out / dump).read_bytes() == (whole / dump).read_bytes()


def wait_for(condition, proc=None, timeout=120, what="the run did not get far enough") -> None:
    """Wait until ``condition()`` holds; ``proc``, the run's process, must still be running
    meanwhile, if given (so the condition was met mid-run)."""
    t0 = time.time()
    while time.time() - t0 < timeout:
        if proc is not None:
            assert proc.poll() is None, proc.communicate()
        if condition():
            return
        time.sleep(0.02)
    raise AssertionError(f"{what} in {timeout} s")


def wait_for_frames(out, k, proc=None, engine="lammps", timeout=120) -> None:
    """Wait until the run in ``out`` has checkpointed frame ``k`` (then it is mid-run, past that
    frame); ``proc``, its process, must still be running meanwhile, if given."""
    path = Path(out) / ("checkpoint.json" if engine == "lammps" else "checkpoint.npz")

    def done() -> bool:
        try:
            if engine == "lammps":
                return json.loads(path.read_text())["frame"] >= k
            with np.load(path) as z:
                return len(z["frames"]) > k
        except (OSError, ValueError, KeyError):
            return False  # not written yet, or being replaced

    wait_for(done, proc, timeout, f"the run in {out} did not checkpoint frame {k}")


def interrupt_at_frame(args, out, k, sig=signal.SIGINT) -> str:
    """Run ``python -m pyspam.cli *args --out out``, send it ``sig`` once it has checkpointed
    frame ``k``, check it ended with status 128 + sig; its stderr."""
    proc = subprocess.Popen([sys.executable, "-m", "pyspam.cli", *map(str, args), "--out",
                             str(out)], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    wait_for_frames(out, k, proc)
    proc.send_signal(sig)
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 128 + sig, err
    return err
