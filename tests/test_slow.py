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
