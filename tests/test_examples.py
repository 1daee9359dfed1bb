"""The scripts in ``examples/`` run in their quick modes (so that they never rot) and do what they
say; the foreign-dump example's S_lag is exactly that of ``pyspam analyze`` of the same file."""

from __future__ import annotations

import contextlib
import importlib.util
import io
import math
from pathlib import Path

import numpy as np
import pytest

from helpers import run_main
from pyspam.results import read_results

EXAMPLES = Path(__file__).resolve().parent.parent / "examples"


def run_example(name: str, *argv) -> tuple[dict, str]:
    """``python examples/NAME.py ARGV`` in this process: its returned dict and what it printed."""
    spec = importlib.util.spec_from_file_location(f"example_{name}", EXAMPLES / f"{name}.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    buf = io.StringIO()
    with contextlib.redirect_stdout(buf):
        result = module.main([str(a) for a in argv])
    return result, buf.getvalue()


def test_every_example_is_tested_here():
    names = {p.stem for p in EXAMPLES.glob("*.py")}
    assert names == {"free_expansion", "shear_table", "foreign_dump", "exact_slab"}


def test_free_expansion(tmp_path):
    res, out = run_example("free_expansion", "--quick", "--out", tmp_path)
    assert res["frames"] == 21
    assert 0.8 < res["rise"] < math.log(4)  # S_lag climbs toward ln 4 (1.01 at N = 256)
    assert res["energy_error_max"] < 1e-4
    assert f"S_lag rose by {res['rise']:.3f}" in out and "entropy.png" in out


def test_shear_table(tmp_path):
    res, out = run_example("shear_table", "--quick", "--out", tmp_path)
    rows = res["rows"]
    assert [r["eps"] for r in rows] == [0.1, 0.05]
    for r in rows:
        assert r["eta"] > 0 and 0 < r["eta_error"] < r["eta"] / 2
        assert r["kT"] == pytest.approx(0.375, abs=0.02)  # the ergostat's temperature
    assert (res["root"] / "table1.csv").is_file() and (res["root"] / "table1.md").is_file()
    assert "Table I" in out and f"{rows[0]['eta']:7.3f}" in out


def test_foreign_dump_equals_pyspam_analyze(tmp_path, capsys):
    res, out = run_example("foreign_dump", "--quick", "--out", tmp_path)
    dump = res["dump"]
    header = dump.read_text().split("\n", 9)[8]
    assert header == "ITEM: ATOMS id type vx vy vz x y z"  # not pyspam's dump
    code, _, err = run_main(["analyze", dump, "--h", 6, "--dt", 0.05, "--out",
                             tmp_path / "cli.h5", "--quiet"], capsys)
    assert code == 0, err
    attrs, series = read_results(tmp_path / "cli.h5")
    assert attrs["N"] == res["n"] == 289 and attrs["tau"] == res["tau"] == 34.0
    np.testing.assert_array_equal(res["S_lag"], series["S_lag"])
    np.testing.assert_array_equal(res["S_lag_h5md"], series["S_lag"])  # another format
    assert res["S_lag"][-1] - res["S_lag"][0] > 0.8
    assert "differ by at most 0.0e+00" in out


def test_exact_slab(tmp_path):
    res, out = run_example("exact_slab", "--quick", "--out", tmp_path)
    assert res["rho_error"] < 0.06  # 0.042 at L = 32 (README)
    assert res["S_lag_drift"] < 0.03 and res["S_lab_rise"] > 0.1  # isentropic; S_lab rises
    assert "rho_error" in out
