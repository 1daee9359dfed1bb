"""Long shear runs survive faults: real signals to a running ``pyspam shear`` (in the shear and in
the melt before it), resume bit for bit across box flips, checkpoints placed away from flips, a
resumed Table I, refusals."""

import csv
import json
import math
import shutil
import signal
import subprocess
import sys

import numpy as np
import pytest

from helpers import assert_identical_runs, run_cli, run_here, run_main, wait_for
from pyspam.results import read_results
from pyspam.shear import Shear
from pyspam.shear_engine import _lammps_run, chunk_ends, fluid_start
from pyspam.pair_spec import TableSpec

#: N = 64, a melt of 4000 steps, then 16000 steps in 16 checkpointed chunks, a box flip every
#: 2000 steps (the interrupted shear is stopped after step 9000, with 7000 steps, about 3 s, to go)
RUN = ["--rate", 0.1, "--time", 80, "--side", 8, "--checkpoint-every", 5, "--t-melt", 20,
       "--quiet"]


def start(*args):
    return subprocess.Popen([sys.executable, "-m", "pyspam.cli", "shear", *map(str, args)],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


def checkpointed(path, step):
    def ok():
        try:
            return json.loads(path.read_text())["step"] >= step
        except (OSError, ValueError, KeyError):
            return False
    return ok


@pytest.fixture(scope="module")
def whole(tmp_path_factory):
    out = tmp_path_factory.mktemp("shear-whole") / "run"
    p = run_here("shear", *RUN, "--dump", "--out", out)
    assert p.returncode == 0, p.stderr
    return out


def assert_same_run(out, whole):
    attrs, series = read_results(out / "results.h5")
    whole_attrs, whole_series = read_results(whole / "results.h5")
    assert attrs["complete"] == 1 and attrs["resumed"] == 1
    assert set(series) == set(whole_series)
    for key in whole_series:
        np.testing.assert_array_equal(series[key], whole_series[key], err_msg=key)
    for key in ("eta", "eta_error", "kT", "energy_error_max", "velocity_remaps", "tilt_final"):
        assert attrs[key] == whole_attrs[key], key


def test_interrupted_shear_keeps_samples_and_resumes_bit_for_bit(tmp_path, whole):
    out = tmp_path / "run"
    proc = start(*RUN, "--dump", "--out", out)
    wait_for(checkpointed(out / "checkpoint.json", 9000), proc)
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 130, err
    lines = err.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in err
    assert "interrupted by SIGINT" in lines[0] and f"pyspam shear --resume {out}" in lines[0]
    attrs, series = read_results(out / "results.h5")
    assert attrs["complete"] == 0 and "SIGINT" in attrs["incomplete_reason"]
    n = attrs["samples_done"]
    assert n >= 45 and len(series["Pxy"]) == n  # a sample every 200 steps, past step 9000
    assert attrs["last_step"] >= series["sample_time"][-1] / 0.005
    assert "eta" in attrs  # the samples so far fill the blocks
    frames = (out / "trajectory.lammpstrj").read_text().count("ITEM: TIMESTEP")
    assert frames >= n and not (out / "trajectory.lammpstrj.part").exists()
    assert not list(out.glob(".*tmp*"))
    p = run_cli("shear", "--resume", out, "--quiet")
    assert p.returncode == 0, p.stderr
    assert_same_run(out, whole)
    attrs = read_results(out / "results.h5")[0]
    assert 0 <= attrs["wall_md_setup"] and attrs["wall_md"] < attrs["wall_md_all_sessions"]
    assert_identical_runs(out, whole)


def test_interrupted_melt_resumes_from_the_start(tmp_path, whole):
    """SIGTERM while the lattice melts: nothing sampled yet, results.h5 says so; the resumed run
    melts again and is the uninterrupted run (run without --dump: the results do not depend on
    it)."""
    out = tmp_path / "run"
    proc = start(*RUN, "--out", out)
    wait_for(lambda: (out / "melt" / "in.lammps").exists(), proc)
    proc.send_signal(signal.SIGTERM)
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 143, err
    assert len(err.strip().splitlines()) == 1 and "pyspam shear --resume" in err
    attrs, series = read_results(out / "results.h5")
    assert attrs["complete"] == 0 and attrs["samples_done"] == len(series["Pxy"]) == 0
    assert not (out / "start.npz").exists() and not (out / "checkpoint.json").exists()
    p = run_here("shear", "--resume", out, "--quiet")
    assert p.returncode == 0, p.stderr
    assert_same_run(out, whole)


@pytest.mark.parametrize("at", [5, 9])
def test_resume_across_box_flips_is_bit_identical(tmp_path, at):
    """The Python API: a copy of the run directory taken at checkpoint ``at`` of 12 (the box has
    flipped 2 or 4 times by then) resumes to the same bits as the run it was copied from."""
    scene = Shear(side=8, rate=0.1, time=60.0, t_melt=5.0, blocks=4)
    st = fluid_start(scene, tmp_path / "start")
    pair = TableSpec(scene.kernel)
    ends = chunk_ends(scene.steps, 12, 1.0 / (0.1 * scene.dt))

    def copy(done, n):
        if done == ends[at - 1]:
            shutil.copytree(tmp_path / "A", tmp_path / "B")

    a = _lammps_run(scene, tmp_path / "A", st.x, st.v, rate=0.1, steps=scene.steps, pair=pair,
                    checkpoints=12, save=True, progress=copy)
    b = _lammps_run(scene, tmp_path / "B", st.x, st.v, rate=0.1, steps=scene.steps, pair=pair,
                    checkpoints=12, save=True, resume=True)
    assert a.extra["velocity_remaps"] > 0 and abs(a.tilt_final) <= scene.box_side / 2
    np.testing.assert_array_equal(a.samples, b.samples)
    np.testing.assert_array_equal(a.x_final, b.x_final)
    np.testing.assert_array_equal(a.v_final, b.v_final)
    np.testing.assert_array_equal(a.checkpoint_E_total, b.checkpoint_E_total)


@pytest.mark.parametrize("steps, chunks, flip_every", [
    (60000, 20, 2000.0), (30000, 30, 1000.0), (80000, 20, 1.0 / (0.05 * 0.005)),
    (1000, 7, 33.3), (100, 100, 7.0), (500, 20, math.inf)])
def test_checkpoints_keep_away_from_box_flips(steps, chunks, flip_every):
    ends = chunk_ends(steps, chunks, flip_every)
    assert ends[-1] == steps and np.all(np.diff(ends) > 0) and ends[0] > 0
    if math.isfinite(flip_every):
        flips = np.floor((np.arange(1, steps / flip_every + 2) - 0.5) * flip_every)
        gap = np.min(np.abs(ends[:-1, None] - flips[None, :]), axis=1)
        assert np.all(gap >= 3)
    else:
        assert len(ends) == chunks


def test_interrupted_table_resumes(tmp_path):
    """--table: SIGINT during the second rate; --resume reads the first back, resumes the second
    and gives the table of an uninterrupted run."""
    args = ["--table", "--rates", 0.1, 0.2, "--time", 30, "--side", 8, "--checkpoint-every", 5,
            "--t-melt", 10, "--quiet"]
    p = run_here("shear", *args, "--out", tmp_path / "whole")
    assert p.returncode == 0, p.stderr
    out = tmp_path / "run"
    proc = start(*args, "--out", out)
    wait_for(checkpointed(out / "eps-0.2" / "checkpoint.json", 3000), proc)
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 130 and f"pyspam shear --resume {out}" in err, err
    p = run_here("shear", "--resume", out, "--quiet")
    assert p.returncode == 0, p.stderr

    def rows(d):
        with open(d / "table1.csv") as fh:
            return [{k: v for k, v in r.items() if not k.startswith("wall")}
                    for r in csv.DictReader(fh)]

    assert rows(out) == rows(tmp_path / "whole")
    assert read_results(out / "eps-0.1" / "results.h5")[0]["resumed"] == 0  # read back, not rerun
    assert read_results(out / "eps-0.2" / "results.h5")[0]["resumed"] == 1


def test_shear_resume_refusals(tmp_path, whole, capsys):
    for argv, needle in ((["--resume", whole], "already complete"),
                         (["--resume", tmp_path], "holds no pyspam shear run"),
                         (["--resume", whole, "--rate", 0.1], "--resume must be given alone")):
        code, _, err = run_main(["shear", *argv], capsys)
        assert code == 2 and needle in err, err
    for bad in (0, -1, "nan"):
        code, _, err = run_main(["shear", "--rate", 0.1, "--checkpoint-every", bad, "--out",
                                 tmp_path / "x"], capsys)
        assert code == 2 and "--checkpoint-every must be" in err, err
        assert len(err.strip().splitlines()) == 1
    assert not (tmp_path / "x").exists()  # refused before anything was written
