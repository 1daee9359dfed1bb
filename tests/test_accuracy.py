"""The work-precision study (pyspam.accuracy): a reduced study through the Python API.

One tiny configuration (side 8, N = 64, one tau), two ordinary time steps and one far past the
stability limit per method, one repeat: about 10 s.
"""

import math

import numpy as np
import pytest

from pyspam.accuracy import (COLUMNS, METHODS, AccuracyConfig, asymptotic_points, full_config,
                             method_spec, quick_config, recommendations)
from pyspam.accuracy_report import accuracy_main, add_accuracy_parser, read_csv, run_accuracy
from pyspam.errors import OutputExistsError, ParameterError
from pyspam.kernels import Lucy

DTS = (0.1, 0.2, 12.8)


@pytest.fixture(scope="module")
def study(tmp_path_factory):
    out = tmp_path_factory.mktemp("accuracy") / "study"
    config = AccuracyConfig(side=8, dts=DTS, repeats=1, min_timed_s=0.0, max_repeats=1,
                            t_end_tau=1.0)
    lines = []
    result = run_accuracy(out, config=config, progress=lines.append)
    return out, result, lines


def rows_of(result, method):
    return {r["dt"]: r for r in result["rows"] if r["method"] == method}


def test_every_method_and_dt_is_a_row(study):
    _, result, lines = study
    assert [(r["method"], r["dt"]) for r in result["rows"]] == [(m, d) for m in METHODS
                                                                for d in DTS]
    assert len([ln for ln in lines if ln.startswith("[")]) == len(METHODS) * len(DTS)


def test_ordinary_dts_run_ok_and_errors_fall_with_dt(study):
    _, result, _ = study
    for m in METHODS:
        r = rows_of(result, m)
        for dt in (0.1, 0.2):
            assert r[dt]["status"] == "ok", (m, dt, r[dt]["status"])
            assert r[dt]["wall_s"] > 0 and r[dt]["repeats"] == 1
        for key in ("position_error", "energy_error", "entropy_error"):
            assert 0 < r[0.1][key] < r[0.2][key], (m, key)


def test_orders_verlet_two_rk4_higher(study):
    _, result, _ = study
    orders = {o["method"]: o for o in result["orders"]}
    for m in METHODS:
        assert orders[m]["fit_points"] == 2
    for m in [m for m in METHODS if "verlet" in m]:
        assert orders[m]["order"] == pytest.approx(2.0, abs=0.2), m
        assert orders[m]["order_entropy"] == pytest.approx(2.0, abs=0.3), m
    assert orders["numpy-rk4"]["order"] > 3.0
    assert orders["numpy-rk4"]["order"] > orders["numpy-verlet"]["order"] + 0.8


def test_all_engines_agree_on_verlet(study):
    """Verlet through LAMMPS (any force form) and numpy: the same errors to the table's error."""
    _, result, _ = study
    ref = rows_of(result, "numpy-verlet")[0.1]["position_error"]
    for m in [m for m in METHODS if "verlet" in m]:
        assert rows_of(result, m)[0.1]["position_error"] == pytest.approx(ref, rel=0.05)


def test_failure_past_the_stability_limit_is_a_status(study):
    """dt = 12.8 fails in every method (LAMMPS loses atoms or the energy runs away); the study
    goes on and says how."""
    _, result, _ = study
    for m in METHODS:
        r = rows_of(result, m)[12.8]
        assert r["status"] != "ok", m
        if m.startswith("numpy"):
            assert r["status"].startswith("energy error") or "non-finite" in r["status"]
    lammps = [rows_of(result, m)[12.8]["status"] for m in METHODS if m.startswith("lammps")]
    assert any(s.startswith("lammps: ") for s in lammps)
    assert all("\n" not in s and len(s) <= 90 for s in lammps)


def test_reference_error_is_below_every_method_error(study):
    _, result, _ = study
    est = result["reference"]["estimate"]
    assert result["reference"]["dt"] == pytest.approx(0.1 / 8)
    for key in ("position_error", "entropy_error"):
        smallest = min(r[key] for r in result["rows"] if r["status"] == "ok")
        assert 0 < est[key] < smallest / 10, key


def test_outputs(study):
    out, result, _ = study
    rows = read_csv(out / "accuracy.csv")
    assert set(COLUMNS) <= set(rows[0])
    assert len(rows) == len(METHODS) * len(DTS)
    assert {r["status"] for r in rows} >= {"ok"}
    assert all(r["N"] == 64 for r in rows)
    by = {(r["method"], r["dt"]): r for r in rows}
    assert by[("numpy-rk4", 0.1)]["position_error"] == pytest.approx(
        rows_of(result, "numpy-rk4")[0.1]["position_error"], rel=1e-5)
    assert math.isnan(by[("lammps-verlet-lepton", 12.8)]["wall_s"])
    orders = read_csv(out / "orders.csv")
    assert [o["method"] for o in orders] == list(METHODS) and "order" in orders[0]
    png = (out / "accuracy.png").read_bytes()
    assert png[:8] == b"\x89PNG\r\n\x1a\n" and len(png) > 10_000
    machine = (out / "machine.txt").read_text()
    for word in ("version_lammps", "version_numpy", "cpu_count", "estimate_position_error"):
        assert word in machine
    assert (out / "recommendations.csv").exists()


def test_existing_study_is_not_overwritten(study):
    out, _, _ = study
    before = (out / "accuracy.csv").read_text()
    with pytest.raises(OutputExistsError):
        run_accuracy(out, config=AccuracyConfig(side=8, dts=(0.2,), repeats=1, t_end_tau=0.25,
                                                methods=("numpy-verlet",)))
    assert (out / "accuracy.csv").read_text() == before


def test_short_runs_are_repeated_until_the_timed_total(tmp_path):
    config = AccuracyConfig(side=8, dts=(0.2, 12.8), methods=("numpy-verlet",), t_end_tau=1.0,
                            repeats=2, min_timed_s=100.0, max_repeats=4)
    rows = run_accuracy(tmp_path / "r", config=config, progress=None)["rows"]
    assert [r["repeats"] for r in rows] == [4, 4]  # energy-error failures are still timed
    assert rows[0]["status"] == "ok" and rows[1]["status"] != "ok"


def test_recommendations_pick_the_cheapest_row_that_meets_the_target():
    rows = [
        {"method": "a", "dt": 0.05, "status": "ok", "entropy_error": 1e-5, "wall_s": 1.0},
        {"method": "a", "dt": 0.1, "status": "ok", "entropy_error": 4e-5, "wall_s": 0.5},
        {"method": "b", "dt": 0.1, "status": "ok", "entropy_error": 1e-7, "wall_s": 3.0},
        {"method": "b", "dt": 6.4, "status": "energy error 0.2 > 0.1", "entropy_error": 1e-9,
         "wall_s": 0.01},
    ]
    recs = recommendations(rows, targets=(1e-4, 1e-6), baseline=("a", 0.05))
    best = {p["target"]: p for p in recs if p["best"]}
    assert (best[1e-4]["method"], best[1e-4]["dt"], best[1e-4]["ratio_to_default"]) == ("a", 0.1, 0.5)
    assert (best[1e-6]["method"], best[1e-6]["dt"], best[1e-6]["ratio_to_default"]) == ("b", 0.1, 3.0)
    assert [p["method"] for p in recs if p["target"] == 1e-6] == ["b"]


def test_asymptotic_range_drops_a_plateau():
    """A table's error floor at small dt is left out of the order fit."""
    dts = [0.00625, 0.0125, 0.025, 0.05, 0.1, 0.2]
    errs = [1e-6 + 0.01 * d**2 for d in dts]
    rows = [{"dt": d, "status": "ok", "e": e} for d, e in zip(dts, errs)]
    d, e = asymptotic_points(rows, "e", 0.2, 1e-12)
    assert d[0] >= 0.0125 and d[-1] == 0.2  # 0.00625 sits on the floor (local slope 0.9)
    p = np.polyfit(np.log(d), np.log(e), 1)[0]
    assert p > 1.8
    all_p = np.polyfit(np.log(dts), np.log(errs), 1)[0]
    assert all_p < 1.7  # what a fit over every point would have said


def test_configs_and_method_names():
    assert full_config().side in (16, 24) and full_config().repeats == 3
    assert min(full_config().dts) <= 0.00625 and max(full_config().dts) >= 6.4
    assert quick_config().repeats == 1 and len(quick_config().dts) <= 10
    spec = method_spec("lammps-verlet-table-linear-2000", Lucy(6.0))
    assert (spec.engine, spec.pair.style, spec.pair.n) == ("lammps", "linear", 2000)
    with pytest.raises(ParameterError):
        method_spec("lammps-rk4", Lucy(6.0))
    with pytest.raises(ParameterError):  # 0.3 neither divides nor is a multiple of 1.6
        AccuracyConfig(side=8, dts=(0.3,))
    with pytest.raises(ParameterError):  # longer than the run (t_end = 0.25 tau = 4)
        AccuracyConfig(side=8, dts=(0.2, 6.4), t_end_tau=0.25)


def test_parser_wiring(tmp_path):
    import argparse

    parser = argparse.ArgumentParser(prog="pyspam bench")
    sub = parser.add_subparsers(dest="bench")
    add_accuracy_parser(sub)
    args = parser.parse_args(["accuracy", "--quick", "--out", str(tmp_path / "x")])
    assert args.quick and args.out == str(tmp_path / "x")
    assert not args.force


@pytest.mark.parametrize("failure, expect", [
    ("nan", "non-finite values by t = 3.2"),
    ("lammps", "lammps: Pair distance < table inner cutoff: ijtype 1 1 dist 1e-07"),
    ("other", "FloatingPointError: overflow"),
])
def test_a_failed_run_is_a_row_not_an_exception(monkeypatch, failure, expect):
    import pyspam.accuracy as acc
    from pyspam.errors import LammpsError

    config = AccuracyConfig(side=8, dts=(0.2,), methods=("numpy-verlet",), repeats=3,
                            min_timed_s=0.0, t_end_tau=0.5)
    st = config.scene().initial_state()

    def fake_run(spec, state, kernel, dt, every, samples, work_dir):
        if failure == "lammps":
            raise LammpsError("LAMMPS error: ERROR: Pair distance < table inner cutoff: ijtype 1 1 "
                              "dist 1e-07 (src/pair_table.cpp:134) For more information see "
                              "https://docs.lammps.org/err0014")
        if failure == "other":
            raise FloatingPointError("overflow")
        X = np.repeat(st.x[None] - st.box_lo, samples, axis=0)
        X[2:] = np.nan
        return X, np.zeros_like(X), {"run": 0.5}

    monkeypatch.setattr(acc, "run_method", fake_run)
    row = acc.measure(method_spec("numpy-verlet", Lucy(6.0)), 0.2, config, st, Lucy(6.0), None,
                      None)
    assert row["status"] == expect
    assert math.isnan(row["energy_error"]) and math.isnan(row["entropy_error"])
    assert row["repeats"] == (1 if failure == "nan" else 0)


def test_accuracy_main_prints_table_and_summary(tmp_path, monkeypatch, capsys):
    import argparse

    import pyspam.accuracy_report as acc

    tiny = AccuracyConfig(side=8, dts=(0.1, 0.2), methods=("lammps-verlet-table-linear-20000",
                                                            "numpy-rk4"),
                          repeats=1, min_timed_s=0.0, max_repeats=1, t_end_tau=0.5)
    monkeypatch.setattr(acc, "quick_config", lambda: tiny)
    parser = argparse.ArgumentParser()
    add_accuracy_parser(parser.add_subparsers(dest="study"))
    args = parser.parse_args(["accuracy", "--quick", "--out", str(tmp_path / "q")])
    assert accuracy_main(args, command_line="pyspam bench accuracy --quick") == 0
    out = capsys.readouterr().out
    assert "numpy-rk4" in out and "order" in out and "cheapest way" in out
    assert "command: pyspam bench accuracy --quick" in (tmp_path / "q" / "machine.txt").read_text()
    with pytest.raises(OutputExistsError):
        accuracy_main(args)
