"""Helpers the tests share (not fixtures): running ``pyspam`` as a process, or in this process."""

from __future__ import annotations

import json
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

from pyspam import cli
from pyspam.results import read_results


def run_cli(*args, cwd=None):
    """Run ``pyspam`` as a user would (a fresh Python process); return the CompletedProcess. For
    what needs a process of its own: signals, MPI, the whole start-up."""
    return subprocess.run([sys.executable, "-m", "pyspam.cli", *map(str, args)], cwd=cwd,
                          capture_output=True, text=True, timeout=600)


def run_main(argv, capsys):
    """``pyspam ARGV`` in this process (argument errors need no fresh interpreter): returns
    ``(exit status, stdout, stderr)``."""
    try:
        code = cli.main([str(a) for a in argv])
    except SystemExit as exc:  # argparse's own exit (usage errors)
        code = exc.code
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


def wait_for_frames(out, k, proc=None, engine="lammps", timeout=120) -> None:
    """Wait until the run in ``out`` has checkpointed frame ``k`` (then it is mid-run, past that
    frame); ``proc``, its process, must still be running meanwhile, if given."""
    path = Path(out) / ("checkpoint.json" if engine == "lammps" else "checkpoint.npz")
    t0 = time.time()
    while time.time() - t0 < timeout:
        if proc is not None:
            assert proc.poll() is None, proc.communicate()
        try:
            if engine == "lammps":
                if json.loads(path.read_text())["frame"] >= k:
                    return
            else:
                with np.load(path) as z:
                    if len(z["frames"]) > k:
                        return
        except (OSError, ValueError, KeyError):
            pass  # not written yet, or being replaced
        time.sleep(0.02)
    raise AssertionError(f"the run in {out} did not checkpoint frame {k} in {timeout} s")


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
