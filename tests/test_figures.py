"""The figure and claim scripts of ``analysis/``, run as a user runs them (``--quick``, a fresh
Python process each), with assertions on the numbers they write (their JSON summaries).

All scripts share one run directory (``--runs``), as they do in a full reproduction: ``claims.py``
reuses the Fig. 3 runs with ``--reuse``. About a minute in all.
"""

from __future__ import annotations

import json
import math
import subprocess
import sys
from pathlib import Path

import pytest

ANALYSIS = Path(__file__).resolve().parents[1] / "analysis"
MAX_PNG = 300 * 1024


@pytest.fixture(scope="module")
def dirs(tmp_path_factory):
    base = tmp_path_factory.mktemp("figures")
    return base / "runs", base / "out"


def run_script(name, dirs, *extra):
    runs, out = dirs
    p = subprocess.run([sys.executable, str(ANALYSIS / name), "--quick", "--runs", str(runs),
                        "--out", str(out), *extra], capture_output=True, text=True, timeout=300)
    assert p.returncode == 0, f"{name} failed:\n{p.stdout[-2000:]}\n{p.stderr[-3000:]}"
    return p


def load(dirs, name):
    return json.loads((dirs[1] / name).read_text())


@pytest.fixture(scope="module")
def fig3(dirs):
    p = run_script("fig3_entropy.py", dirs)
    return p, load(dirs, "fig3.json")


@pytest.fixture(scope="module")
def claims(dirs, fig3):
    p = run_script("claims.py", dirs, "--reuse")
    return p, load(dirs, "claims.json")


def png_ok(path):
    return path.is_file() and 0 < path.stat().st_size < MAX_PNG and path.read_bytes()[:4] == b"\x89PNG"


def test_fig3_rises_and_table(fig3, dirs):
    _, res = fig3
    out = dirs[1]
    assert png_ok(out / "fig3_entropy.png")
    for f in ("fig3_table.csv", "fig3_table.md"):
        assert (out / f).stat().st_size > 0
    rows = {r["N"]: r for r in res["rows"]}
    assert sorted(rows) == [256, 1024]
    for r in rows.values():
        assert 0.6 < r["dS_lag_ln4"] < 1.0  # short of ln 4, but most of it
        assert r["dS_lab_ln4"] > 0.5
        assert 0.15 < r["t50_tau"] < r["t90_tau"] < 1.0  # most of the rise within one tau
        assert r["max_grid_minus_lag_late"] < 0.1
        assert r["energy_error"] < 1e-5 and r["md_energy_error"] < 1e-5
        assert 30 < r["pairs_0"] < 60 and 12 < r["pairs_final"] < 16
    # the larger system starts nearer the cold lattice (less surface energy to make up) and rises more
    assert math.log(0.5) < rows[1024]["S_lag_0"] < rows[256]["S_lag_0"]
    assert rows[1024]["dS_lag_ln4"] > rows[256]["dS_lag_ln4"]
    csv_lines = (out / "fig3_table.csv").read_text().splitlines()
    assert csv_lines[0].startswith("N,") and len(csv_lines) == 3


def test_fig1_snapshots(dirs):
    run_script("fig1_snapshots.py", dirs)
    res = load(dirs, "fig1.json")
    assert png_ok(dirs[1] / "fig1_snapshots.png")
    snaps = res["snapshots"]
    assert [s["t_over_tau"] for s in snaps] == pytest.approx([0.125, 0.25, 0.5, 1.0, 2.0])
    first, last = snaps[0], snaps[-1]
    assert first["empty_fraction"] > 0.2 and last["empty_fraction"] == 0.0  # the gas fills the box
    assert first["rho_max"] > 0.9 > 0.7 > last["rho_max"]
    # the expansion's kinetic energy is mostly mean flow early, mostly comoving (heat) late
    assert first["comoving_share_of_K"] < 0.5 < 0.8 < last["comoving_share_of_K"]
    assert all(0.2 < s["area_above_mean_rho"] < 0.8 for s in snaps)


def test_claims_rarefaction_and_one_tau(claims):
    p, res = claims
    assert p.stdout.count("reused") == 2  # the Fig. 3 runs, not made again
    for r in res["per_n"]:
        assert 0.1 < r["t_meet_tau"] < 0.3
        # S_lab rises during the rarefaction; S_lag waits for the fans to meet
        assert r["lab_frac_at_meet"] > 0.4 and r["lag_frac_at_meet"] < 0.1
        assert r["lab_frac_at_eighth"] > 3 * r["lag_frac_at_eighth"]
        assert r["t05_lab"] < 0.5 * r["t05_lag"]
        assert r["lag_frac_at_tau"] > 0.9
        # with the particle's own v_i^2, S_lab ends below S_lag; with <v^2>_i it never does
        assert 0.2 < r["t_lab_below_lag"] < 1.0
        assert r["smooth_lab_minus_lag_min"] >= 0.0
    assert res["verdicts"]["rarefaction"] and res["verdicts"]["one_tau"]


def test_claims_long_run_is_flat(claims, dirs):
    _, res = claims
    long = res["long"]
    assert long["t_end_tau"] == pytest.approx(20.0)
    assert long["change_over_std"] < 1.0 and res["verdicts"]["long"]
    blocks = [b["mean_rise_ln4"] for b in long["blocks"]]
    assert max(blocks) - min(blocks) < 0.05
    assert long["energy_error"] < 1e-4
    # the velocity distribution relaxes to Maxwell's (kurtosis 3) only slowly, after the rise. One
    # frame's kurtosis of 2N velocity components has a sampling error of about sqrt(24 / 2N)
    # (0.22 at the quick run's N = 256; the bound 2.8 it had was within one of them, and a change
    # of the trajectory at round-off gave 2.75): the end is Maxwell's within three
    assert long["kurtosis_2tau"] < 2.8
    assert abs(long["kurtosis_end"] - 3.0) < 3 * math.sqrt(24 / (2 * long["N"]))
    assert png_ok(dirs[1] / "long_run.png")
    assert "## 4. Long run" in (dirs[1] / "claims.md").read_text()


def test_continuum_limit(dirs):
    run_script("continuum_limit.py", dirs)
    res = load(dirs, "continuum.json")
    assert png_ok(dirs[1] / "continuum_limit.png")
    rows = res["rows"]
    assert [r["h"] for r in rows] == [3.0, 4.5, 6.0]
    rises = [r["dS_lag_ln4"] for r in rows]
    assert rises == sorted(rises) and rises[-1] < 1.0  # approaches ln 4 from below as h grows
    sw = [r["self_weight"] for r in rows]
    assert sw == sorted(sw, reverse=True)
    parts = ("short_initial", "short_self", "short_variance", "short_jensen", "short_positions",
             "short_vdist", "short_vcorr")
    for r in rows:
        # the numpy re-computation from the dump is the library's S_lag
        assert r["dS_check_ln4"] == pytest.approx(r["dS_lag_ln4"], abs=1e-6)
        assert sum(r[k] for k in parts) == pytest.approx(r["short_total"], abs=1e-9)
        assert r["short_self"] > 0 and r["short_variance"] > 0 and r["short_initial"] > 0
        assert r["dS_unbiased_ln4"] > r["dS_lag_ln4"]
        assert r["dS_lag_ln4"] < r["dS_b_ln4"] < 1.0
    # h = 6: the self term is the largest single part of the shortfall
    h6 = rows[-1]
    assert h6["short_self"] == max(h6[k] for k in parts)
    assert (dirs[1] / "continuum_table.md").read_text().count("\n| ") == 4


def test_hex_vs_square(dirs):
    p = run_script("hex_vs_square.py", dirs)
    assert "skipped" not in p.stdout  # the library has the hexagonal cell
    res = load(dirs, "hex.json")["pairs"][0]
    assert res["N_hex"] == res["N_square"] == 256
    # paper Sec. IV: "very similar" histories in the two cells
    assert res["max_diff_S_lag_ln4"] < 0.15 and res["max_diff_S_lab_ln4"] < 0.15
    assert abs(res["hex"]["dS_lag_ln4"] - res["square"]["dS_lag_ln4"]) < 0.1
    assert abs(res["hex"]["t90"] - res["square"]["t90"]) < 0.1
    assert png_ok(dirs[1] / "hex_vs_square.png")


@pytest.mark.slow  # four 3D processes, 49 s in the suite; test_3d keeps a 3D rise of S_lag
def test_expansion_3d_quick(dirs):
    """analysis/expansion_3d.py --quick (h = 3, 4; L = 8, 10): the 3D rise of S_lag is a good part
    of ln 8 and grows with h, energies are conserved, and the decomposition adds up."""
    run_script("expansion_3d.py", dirs)
    res = load(dirs, "expansion_3d.json")
    rows = res["rows"]
    assert rows and all(r["N"] == r["side"] ** 3 for r in rows)
    for r in rows:
        assert 0.4 < r["dS_lag_ln8"] < 1.0, r
        assert r["energy_error"] < 1e-4 and r["finite"]
    by = {(r["h"], r["side"]): r["dS_lag_ln8"] for r in rows}
    assert by[(4.0, 10)] > by[(3.0, 10)]
    assert png_ok(dirs[1] / "expansion_3d.png")


def test_conjecture_quick(dirs):
    """analysis/conjecture.py --quick (N = 36, two tangent bases): the pre-registered quantities
    of each run, from real pyspam lyapunov runs: the equilibrium local KS entropy positive, the
    early excess (the block tearing open) above it, the Lagrangian rise in range, and the two bases
    of one seed agreeing on E far better than E's size."""
    p = run_script("conjecture.py", dirs)
    res = load(dirs, "conjecture-h3.json")
    (row,) = res["summary"]
    assert row["N"] == 36 and row["runs"] == 2
    assert 0.1 < row["h_eq"] < 0.4 and row["h_t0"] > row["h_eq"]
    assert 0.3 < row["delta_S_lag"] < math.log(4)
    assert row["E_basis_spread"] < 0.1
    assert all(r["energy_error_max"] < 1e-3 for r in res["runs"])
    assert png_ok(dirs[1] / "conjecture-h3.png") and "| 36 | 2 |" in p.stdout
