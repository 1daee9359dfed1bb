"""Stiff and extreme cases (small versions of ``pyspam bench stability``), judged by behaviour."""

import pytest

from pyspam import extremes


@pytest.mark.parametrize("case", extremes.CASES, ids=lambda c: c.__name__)
def test_case_behaves(case, tmp_path):
    rows = case(tmp_path, quick=True)
    assert rows
    wrong = [(r.run, r.happened) for r in rows if not r.ok]
    assert not wrong


def test_dt_limit_stops_with_step_and_suggestion(tmp_path):
    rows = extremes.case_dt_limit(tmp_path, quick=True)
    ran = [r for r in rows if r.happened.startswith("ran")]
    stopped = [r for r in rows if r.happened.startswith("stopped")]
    assert ran and stopped
    assert all("step" in r.happened and "try --dt" in r.happened for r in stopped)
    assert all(r.figure < 1e-4 for r in ran if "dt 0.05" in r.run)


def test_stale_neighbour_list_is_seen(tmp_path):
    """The boundary-crossing check has teeth: a stale list gives a visibly different trajectory."""
    (row,) = extremes.case_boundary_crossing(tmp_path, quick=True)
    assert "stale list" in row.happened and row.ok
