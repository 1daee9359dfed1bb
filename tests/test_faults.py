"""Long runs survive faults: real signals to a running ``pyspam expand``, resume, determinism,
atomic outputs, aborts that keep the frames so far."""

import json
import signal
import subprocess
import sys

import numpy as np
import pytest

from helpers import (INTERRUPTIBLE, INTERRUPTIBLE_SIDE, assert_identical_runs, run_cli, run_here,
                     run_main, wait_for_frames)
from pyspam.results import read_results

RUN = INTERRUPTIBLE
#: each engine's run: long enough to be interrupted after its third frame. The numpy engine is
#: 3-4 times slower a step than LAMMPS at N = 1600 (MD 20.4 s against 6.0 s, measured), so it
#: runs N = 576 (MD 5.7 s, measured) against LAMMPS's N = 784 (MD 2.1 s)
SIDE = {"lammps": INTERRUPTIBLE_SIDE, "numpy": 24}


def engine_run(engine: str) -> list:
    """RUN at the engine's side (:data:`SIDE`), with ``--engine``."""
    return ["--side", SIDE[engine], *RUN[2:], "--engine", engine]


def start(out, *extra, engine="lammps"):
    return subprocess.Popen([sys.executable, "-m", "pyspam.cli", "expand",
                             *map(str, engine_run(engine)), *map(str, extra), "--out", str(out)],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


@pytest.fixture(scope="module")
def uninterrupted(tmp_path_factory):
    out = {}
    for engine in ("lammps", "numpy"):
        d = tmp_path_factory.mktemp(f"whole-{engine}") / "run"
        p = run_here("expand", *engine_run(engine), "--out", d)
        assert p.returncode == 0, p.stderr
        out[engine] = d
    return out


@pytest.mark.parametrize("engine, sig", [("lammps", signal.SIGINT), ("numpy", signal.SIGTERM),
                                         ("lammps", signal.SIGTERM)])
def test_interrupt_keeps_work_and_resume_is_identical(tmp_path, uninterrupted, engine, sig):
    out = tmp_path / "run"
    proc = start(out, engine=engine)
    wait_for_frames(out, 3, proc, engine)
    proc.send_signal(sig)
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 128 + sig, err
    lines = err.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in err
    assert f"interrupted by {signal.Signals(sig).name}" in lines[0]
    assert f"resume with: pyspam expand --resume {out}" in lines[0]
    # the partial results: valid, marked incomplete, every frame dumped so far analysed
    attrs, series = read_results(out / "results.h5")
    assert attrs["complete"] == 0 and signal.Signals(sig).name in attrs["incomplete_reason"]
    n = attrs["frames_analysed"]
    assert n >= 4 and len(series["S_lag"]) == n and attrs["last_step"] >= series["step"][-1]
    text = (out / "trajectory.lammpstrj").read_text()
    assert text.count("ITEM: TIMESTEP") == n and len(text.splitlines()) == n * (SIDE[engine] ** 2 + 9)
    assert not list(out.glob(".*tmp*")) and not (out / "trajectory.lammpstrj.part").exists()
    # resume: the same results as the uninterrupted run, bit for bit
    p = run_cli("expand", "--resume", out, "--quiet")
    assert p.returncode == 0, p.stderr
    attrs, _ = read_results(out / "results.h5")
    assert attrs["complete"] == 1 and attrs["resumed"] == 1
    # times are this session's; the MD time of all sessions is kept beside them
    assert 0 <= attrs["wall_md_setup"] and attrs["wall_md"] <= attrs["wall_total"]
    assert attrs["wall_md_all_sessions"] > attrs["wall_md"]
    if engine == "numpy":  # its work counters are the whole run's: those up to the checkpoint
        whole, _ = read_results(uninterrupted[engine] / "results.h5")  # and this session's
        # the resumed session computes the checkpoint's forces again, in a fresh neighbour list
        assert 0 < attrs["force_evaluations"] - whole["force_evaluations"] <= 2
        assert abs(attrs["neighbour_builds"] - whole["neighbour_builds"]) <= 2
    assert_identical_runs(out, uninterrupted[engine])


def test_same_seed_same_bits(tmp_path, uninterrupted):
    """Determinism: the same parameters and seed give bit-identical series (serial, both engines),
    in a fresh process as in the test process that ran the reference after other runs; another
    seed does not."""
    for engine in ("lammps", "numpy"):
        p = run_cli("expand", *engine_run(engine), "--out", tmp_path / engine)
        assert p.returncode == 0, p.stderr
        _, a = read_results(tmp_path / engine / "results.h5")
        _, b = read_results(uninterrupted[engine] / "results.h5")
        for key in b:
            np.testing.assert_array_equal(a[key], b[key], err_msg=f"{engine} {key}")
    p = run_here("expand", *engine_run("lammps"), "--seed", 2, "--out", tmp_path / "seed2")
    assert p.returncode == 0, p.stderr
    _, c = read_results(tmp_path / "seed2" / "results.h5")
    _, b = read_results(uninterrupted["lammps"] / "results.h5")
    assert not np.array_equal(c["K_lab"], b["K_lab"])


def test_results_record_how_to_rerun(uninterrupted):
    attrs, _ = read_results(uninterrupted["lammps"] / "results.h5")
    spec = json.loads((uninterrupted["lammps"] / "run.json").read_text())
    assert spec["scene"]["side"] == SIDE["lammps"] and spec["options"]["engine"] == "lammps"
    for key in ("side", "h", "dt", "t_end_tau", "frames", "seed", "energy_per_particle",
                "grid_spacing", "engine", "integrator", "pair", "command_line"):
        assert key in attrs, key


def test_unstable_run_keeps_its_frames(tmp_path):
    out = tmp_path / "run"
    p = run_cli("expand", "--side", 16, "--dt", 3.2, "--frames", 6, "--out", out, "--quiet")
    assert p.returncode == 1 and "went unstable at step" in p.stderr
    assert len(p.stderr.strip().splitlines()) == 1
    attrs, series = read_results(out / "results.h5")
    assert attrs["complete"] == 0 and "InstabilityError" in attrs["incomplete_reason"]
    assert len(series["step"]) == attrs["frames_analysed"] >= 1
    assert (out / "log.lammps").exists() and (out / "in.lammps").exists()


def test_resume_refusals(tmp_path, uninterrupted, capsys):
    for argv, needle in ((["--resume", uninterrupted["lammps"]], "already complete"),
                         (["--resume", tmp_path], "holds no pyspam run"),
                         (["--resume", uninterrupted["lammps"], "--side", 8],
                          "--resume must be given alone")):
        code, _, err = run_main(["expand", *argv], capsys)
        assert code == 2 and needle in err, err


def test_hex_cell_resume_is_identical(tmp_path):
    """The hexagonal cell is a triclinic box, whose positions read_restart round-trips through box
    units; the checkpoint puts them back, and the resumed run is still bit for bit."""
    whole = tmp_path / "whole"
    p = run_here("expand", *RUN, "--cell", "hex", "--out", whole)
    assert p.returncode == 0, p.stderr
    out = tmp_path / "run"
    proc = start(out, "--cell", "hex")
    wait_for_frames(out, 5, proc, "lammps")
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 130, err
    assert json.loads((out / "checkpoint.json").read_text())["positions_file"]
    p = run_here("expand", "--resume", out, "--quiet")
    assert p.returncode == 0, p.stderr
    assert_identical_runs(out, whole)
