"""Stiff and extreme cases (small versions of ``pyspam bench stability``), judged by behaviour.

Every bound is written here, not read from the case's own ``ok``: loosening a case's verdict in
the package cannot make these tests pass.
"""

import csv
import json

import pytest

from helpers import run_cli
from pyspam import extremes


def _one_line(text: str) -> bool:
    return "\n" not in text and "Traceback" not in text


def check_dt_limit(rows):
    """Below the stability estimate the run is clean; past it, it stops in one line naming the
    step and a dt to try (never an unexplained abort)."""
    by_dt = {r.detail["dt"]: r for r in rows}
    assert {0.05, 1.6, 6.4} <= set(by_dt)
    est = by_dt[0.05].detail["estimate"]
    assert not by_dt[0.05].detail["stopped"] and by_dt[0.05].figure < 1e-4
    assert by_dt[6.4].detail["stopped"]  # 6.4 is far past the estimate
    for r in rows:
        if r.detail["stopped"]:
            assert r.detail["dt"] > est / 2
            assert "step" in r.happened and "try --dt" in r.happened and _one_line(r.happened)
        else:  # a run far past the estimate that "ran" would mean the guard missed it
            assert r.happened.startswith("ran") and r.figure < 1e-2 and r.detail["dt"] <= 2 * est


def check_stiff(rows):
    """A short kernel (h = 1.5) and a gas compressed to rho = 4 rho0 run in both engines with
    energy errors below 1e-3."""
    assert len(rows) >= 3
    for r in rows:
        assert r.happened.startswith("ran") and r.figure < 1e-3, (r.run, r.happened)


def check_hot_gas(rows):
    assert len(rows) >= 2
    for r in rows:
        assert r.happened.startswith("ran") and r.figure < 1e-2, (r.run, r.happened)


def check_coincident(rows):
    """The numpy engine is exact at r = 0 (the pair separates, energy kept); both LAMMPS pair
    styles refuse in one line that points to the numpy engine."""
    numpy_row, *lammps_rows = rows
    assert numpy_row.figure < 1e-5 and "forces finite" in numpy_row.happened
    sep = float(numpy_row.happened.rsplit("separated to ", 1)[1])
    assert sep > 1.0
    assert len(lammps_rows) == 2
    for r in lammps_rows:
        assert r.happened.startswith("refused") and "engine numpy" in r.happened
        assert _one_line(r.happened)


def check_tiny(rows):
    assert len(rows) == 6  # three sizes, two engines
    for r in rows:
        assert "entropies finite" in r.happened and r.figure < 1e-4, (r.run, r.happened)


def check_cold_dense(rows):
    (row,) = rows
    assert row.happened.startswith("ran") and row.figure < 1e-4
    assert row.detail["close_pairs_max"] >= 0


def check_boundary_crossing(rows):
    """The boundary-crossing check has teeth: the default list agrees with one rebuilt every
    step to round-off, a deliberately stale list gives a visibly different trajectory."""
    (row,) = rows
    assert row.figure < 1e-9
    assert row.detail["stale"] > 1e-6
    assert row.detail["crossings"] > 1.0  # the atoms did cross the boundaries


def check_long_run(rows):
    (row,) = rows
    assert row.happened.startswith("ran") and row.figure < 1e-4


#: each case's bounds, by case function name (tests/test_slow.py applies them at full size)
CHECKS = {"case_dt_limit": check_dt_limit, "case_stiff": check_stiff,
          "case_hot_gas": check_hot_gas, "case_coincident": check_coincident,
          "case_tiny": check_tiny, "case_cold_dense": check_cold_dense,
          "case_boundary_crossing": check_boundary_crossing, "case_long_run": check_long_run}


@pytest.fixture(scope="module")
def study(tmp_path_factory):
    """``pyspam bench stability --quick`` as a user runs it, once: the process, its report
    directory and the rows of every case, read back from its stability.json."""
    out = tmp_path_factory.mktemp("stability") / "st"
    p = run_cli("bench", "stability", "--quick", "--quiet", "--out", out)
    return p, out, extremes.read_stability(out / "stability.json")


def test_the_study_runs_end_to_end(study):
    p, out, by_case = study
    assert p.returncode == 0, p.stdout + p.stderr
    assert p.stderr == ""  # --quiet
    n = sum(len(rows) for rows in by_case.values())
    assert f"{n} of {n} behaved as promised" in p.stdout
    with open(out / "stability.csv", newline="") as fh:
        assert len(list(csv.DictReader(fh))) == n
    assert (out / "stability.md").read_text().count("\n") == n + 2
    assert json.loads((out / "stability.json").read_text())["quick"] is True


@pytest.mark.parametrize("case", extremes.CASES, ids=lambda c: c.__name__)
def test_case_behaves(case, study):
    CHECKS[case.__name__](study[2][case.__name__])


def test_every_case_has_its_bounds():
    assert {c.__name__ for c in extremes.CASES} == set(CHECKS)
