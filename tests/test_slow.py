"""Long validations, not in the default run: ``python -m pytest -m slow``."""

import pytest

from pyspam import extremes
from pyspam.validate import validate

pytestmark = pytest.mark.slow


def test_validate_side_32(tmp_path):
    """The cross-validation on a 1024-particle state (the default suite runs side 16)."""
    checks, _ = validate(32, tmp_path / "v", progress=lambda m: None)
    assert not [c.name for c in checks if c.passed is False]


@pytest.mark.parametrize("case", extremes.CASES, ids=lambda c: c.__name__)
def test_extreme_case_full_size(case, tmp_path):
    """Every stiff and extreme case at the size ``pyspam bench stability`` runs it."""
    from test_extremes import CHECKS  # the bounds, pinned in the tests

    CHECKS[case.__name__](case(tmp_path, quick=False))


def test_one_kept_worker_serves_every_kind_of_run(tmp_path):
    """Past the default suite's few runs: one analysis process kept over 27 runs of every kind
    (both engines; 2D and 3D; grid on and off; block, slab; a gas without entropies), three
    times over: each run's series and figure are those of the analysis after the MD, and the
    worker's open files do not grow (measured: 27 runs, 23 files throughout, 275 MB)."""
    import itertools
    import os

    import numpy as np

    from pyspam import analysis_worker
    from pyspam.runs import expand
    from pyspam.scenes import FreeExpansion

    cases = [dict(side=10, t_end=0.2, frames=3), dict(side=10, t_end=0.2, frames=3, grid=None),
             dict(side=12, t_end=0.2, frames=4, dim=3, h=4.0),
             dict(side=16, t_end=0.2, frames=3, shape="slab"),
             dict(side=10, t_end=0.2, frames=3, eos_name="polytrope", gamma=2.0)]
    pid, files = None, set()
    for k, (case, engine) in enumerate(itertools.product(cases * 3, ("lammps", "numpy"))):
        if engine == "numpy" and case.get("dim") == 3:
            continue
        scene = FreeExpansion(**case)
        beside = expand(scene, tmp_path / f"beside-{k}", engine=engine)
        after = expand(scene, tmp_path / f"after-{k}", engine=engine, concurrent_analysis=False)
        assert beside.attrs["analysis_beside_md"]
        for key in after.series:
            assert np.array_equal(beside.series[key], after.series[key], equal_nan=True), key
        assert ((tmp_path / f"beside-{k}" / "entropy.png").read_bytes()
                == (tmp_path / f"after-{k}" / "entropy.png").read_bytes())
        (worker,) = analysis_worker._IDLE
        pid = worker._proc.pid if pid is None else pid
        assert worker._proc.pid == pid  # the same process throughout
        files.add(len(os.listdir(f"/proc/{pid}/fd")))
    assert len(files) == 1


def test_a_killed_run_of_many_frames_resumes_bit_for_bit(tmp_path):
    """Past the default suite's resumes (N up to 784, 41 frames): N = 4096 in 257 frames of 10
    steps, whose checkpoints come every 100 frames, killed (SIGKILL) once it has recorded frame
    150 and resumed from its last checkpoint: results.h5 and the dump are the uninterrupted
    run's bit for bit, and so are the thermo record's step, pe and ke (LAMMPS's own pressure may
    differ in the last bit: :class:`pyspam.lammps_engine.LammpsRecord`)."""
    import json
    import subprocess
    import sys

    from helpers import assert_identical_runs, run_here, wait_for_frames
    from pyspam.lammps_engine import THERMO_FILE

    args = ["expand", "--side", 64, "--t-end", 1.0, "--frames", 257, "--quiet"]
    whole, cut = tmp_path / "whole", tmp_path / "cut"
    assert run_here(*args, "--out", whole).returncode == 0
    proc = subprocess.Popen([sys.executable, "-m", "pyspam.cli", *map(str, args), "--out",
                             str(cut)], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    wait_for_frames(cut, 150, proc)
    proc.kill()
    proc.wait()
    ckpt = json.loads((cut / "checkpoint.json").read_text())
    assert ckpt["checkpoint_every"] == 100 and ckpt["checkpoint_frame"] < ckpt["frame"] < 256
    p = run_here("expand", "--resume", cut, "--quiet")
    assert p.returncode == 0, p.stderr
    assert_identical_runs(cut, whole)

    def record(run_dir):
        return [json.loads(line)[:3] for line in (run_dir / THERMO_FILE).read_text().splitlines()]

    assert record(cut) == record(whole) and len(record(whole)) == 257
