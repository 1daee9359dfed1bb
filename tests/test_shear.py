"""Shear scene (issue 5): isoenergetic SLLOD with Lees-Edwards images, LAMMPS and numpy engines.

Real LAMMPS, no mocks; N = 256 (side 16) or 64 systems, a few thousand steps each.
"""

from __future__ import annotations

import argparse
import math
from dataclasses import replace

import numpy as np
import pytest

import pyspam.shear_pipeline as shear_pipeline
from pyspam.errors import OutputExistsError, ParameterError
from pyspam.numpy_shear import (lees_edwards_image, reduce_tilt, sheared_pairs,
                                wrap_lees_edwards)
from pyspam.results import read_results
from pyspam.shear import QUANTITIES, Shear, enskog_eta
from pyspam.shear_cli import add_shear_parser, run_shear_command
from pyspam.shear_engine import (ShearStart, fluid_start, measure_sllod_coupling,
                                 run_lammps_shear, run_numpy_shear)
from pyspam.shear_pipeline import shear
from pyspam.shear_stats import summarize
from pyspam.pair_spec import LeptonSpec


def q(name):
    return QUANTITIES.index(name)


@pytest.fixture(scope="module")
def start256(tmp_path_factory):
    """An equilibrium fluid start, N = 256 (box 32), rate 0 (10 time units of melting)."""
    scene = Shear(rate=0.0, time=5.0, side=16, t_melt=10.0, blocks=5)
    return scene, fluid_start(scene, tmp_path_factory.mktemp("start256"))


def with_rate(start: ShearStart, rate: float) -> ShearStart:
    v = start.v.copy()
    v[:, 0] += rate * start.x[:, 1]
    return ShearStart(start.x, v, start.info)


def test_energy_constant_under_isoenergetic_shear(start256, tmp_path):
    """eps = 0.1, 22 time units (4400 steps, 4 box flips): LAMMPS's own PE + temp/deform kinetic
    energy + self terms equals N/2 at every checkpoint to 1e-12 (the constraint is solved exactly
    each step, so only round-off of sums of N terms remains; the check goes through LAMMPS's own
    computes, an independent path), and the multiplier removes exactly the shear work:
    <zeta> 2K = -eps <Pxy> V to 1e-6 (measured 4e-8; its difference from the continuous Gaussian
    value is the integrator's energy fluctuation; with the box one step behind, as plain
    fix deform has it, it was 1e-4 and growing)."""
    base, start = start256
    scene = replace(base, rate=0.1, time=22.0)
    run = run_lammps_shear(scene, tmp_path, with_rate(start, 0.1), checkpoints=11)
    err = np.abs(run.checkpoint_E_total - scene.e_total) / scene.e_total
    assert len(err) == 11 and err.max() < 1e-12
    zeta, zg = run.samples[:, q("zeta")], run.samples[:, q("zeta_gauss")]
    assert abs(zeta.mean() / zg.mean() - 1.0) < 1e-6
    assert np.sqrt(np.mean((zeta - zg) ** 2)) < 1e-5 * zg.mean()
    # the peculiar kinetic energy moved while the total stayed put
    total = run.samples[:, q("K")] + run.samples[:, q("PE")] + scene.e_self
    assert np.max(np.abs(total - scene.e_total)) < 1e-12 * scene.e_total
    assert np.ptp(run.samples[:, q("K")]) > 0.1
    # the tilt went through flips: LAMMPS keeps it within half the box
    lx = scene.box_side
    assert abs(run.tilt_final) <= lx / 2 + 1e-9
    assert run.tilt_final == pytest.approx(reduce_tilt(0.1 * lx * scene.time, lx), abs=1e-9)
    assert run.extra["velocity_remaps"] > 0


def test_pxy_sign_and_linear_response(start256, tmp_path):
    """From one equilibrium start, eps = 0.002 and 0.004 for 5 time units against eps = 0: the
    response dPxy = Pxy(eps) - Pxy(0) is negative, linear in eps (the two dPxy/eps agree to 1%),
    and has the size linear response gives at times short against this weakly scattering gas's
    collision time: d(Pxy_kin V/N)/dt = -eps Pyy_kin V/N (kinetic infinite-frequency shear modulus
    rho kT), so dPxy_kin/eps = -int Pyy_kin dt to 3%, with the potential part below 3% of it."""
    base, start = start256
    runs = {}
    for eps in (0.0, 0.002, 0.004):
        scene = replace(base, rate=eps)
        runs[eps] = run_lammps_shear(scene, tmp_path / f"e{eps}", with_rate(start, eps),
                                     checkpoints=1).samples
    dt_s = base.sample_every * base.dt
    t_mid = (np.arange(len(runs[0.0])) + 0.5) * dt_s
    d1 = (runs[0.002] - runs[0.0]) / 0.002
    d2 = (runs[0.004] - runs[0.0]) / 0.004
    tot1 = d1[:, q("Pxy_kin")] + d1[:, q("Pxy_pot")]
    tot2 = d2[:, q("Pxy_kin")] + d2[:, q("Pxy_pot")]
    assert np.all(tot1 < 0) and np.all(tot2 < 0)
    np.testing.assert_allclose(tot2, tot1, rtol=1e-2)
    expected = -np.cumsum(runs[0.0][:, q("Pyy_kin")]) * dt_s + 0.5 * dt_s * runs[0.0][:, q("Pyy_kin")]
    np.testing.assert_allclose(d1[:, q("Pxy_kin")], expected, rtol=3e-2)
    assert np.all(np.abs(d1[:, q("Pxy_pot")]) < 3e-2 * np.abs(d1[:, q("Pxy_kin")]).max())
    assert t_mid[-1] == pytest.approx(base.time - 0.5 * dt_s)


def test_lees_edwards_images_numpy():
    """Wrapping through the top: y - Ly, x - tilt, v_x - eps Ly; through the bottom the reverse.
    Pair separations are the same before and after wrapping, and continuous as the tilt grows
    through a flip (reduce_tilt changes it by Lx: the same cell)."""
    box = np.array([20.0, 20.0])
    eps, tilt = 0.1, 3.0
    x = np.array([[5.0, 20.5], [5.0, -0.25]])
    v = np.array([[1.0, 2.0], [1.0, -2.0]])
    xw, vw = wrap_lees_edwards(x, v, box, tilt, eps)
    np.testing.assert_allclose(xw, [[2.0, 0.5], [8.0, 19.75]])
    np.testing.assert_allclose(vw, [[1.0 - eps * 20.0, 2.0], [1.0 + eps * 20.0, -2.0]])
    # peculiar velocity v_x - eps y unchanged by the wrap
    np.testing.assert_allclose(vw[:, 0] - eps * xw[:, 1], v[:, 0] - eps * x[:, 1])
    # a pair straddling the top boundary: the image of j below i
    rng = np.random.default_rng(3)
    pts = rng.uniform(0, 20, (40, 2))
    pts[:20, 1] = 19.5 + rng.uniform(0, 1.0, 20)  # some above the top (unwrapped)
    for tl in (0.0, 3.0, 9.999, 10.001, 27.0):
        d_raw = lees_edwards_image(pts[:, None] - pts[None], box, tl).reshape(-1, 2)
        pw, _ = wrap_lees_edwards(pts, np.zeros_like(pts), box, tl, eps)
        d_wr = lees_edwards_image(pw[:, None] - pw[None], box, tl).reshape(-1, 2)
        np.testing.assert_allclose(np.hypot(*d_raw.T), np.hypot(*d_wr.T), atol=1e-12)
        # reducing the tilt by Lx changes nothing
        d_red = lees_edwards_image(pts[:, None] - pts[None], box, reduce_tilt(tl, 20.0)).reshape(-1, 2)
        np.testing.assert_allclose(d_raw, d_red, atol=1e-12)
    # continuity in the tilt: a pair across the boundary moves smoothly through the flip at Lx/2
    a, b = np.array([[10.0, 19.0]]), np.array([[0.5, 1.0]])
    tilts = np.linspace(9.0, 11.0, 201)
    dist = [np.hypot(*lees_edwards_image(a - b, box, t)[0]) for t in tilts]
    assert np.max(np.abs(np.diff(dist))) < 2 * (tilts[1] - tilts[0])
    # the sheared pair search finds exactly the pairs within the cutoff
    pts = rng.uniform(0, 20, (120, 2))
    for tl in (0.0, 4.0, 10.0, -7.0):
        i, j = sheared_pairs(pts, box, tl, 4.0)
        d = lees_edwards_image((pts[:, None] - pts[None]).reshape(-1, 2), box, tl)
        r = np.hypot(d[:, 0], d[:, 1]).reshape(len(pts), len(pts))
        ii, jj = np.nonzero(np.triu(r < 4.0, 1))
        assert set(zip(i.tolist(), j.tolist())) == set(zip(ii.tolist(), jj.tolist()))


def test_lammps_particle_crossing_y_boundary_gains_minus_eps_ly(tmp_path):
    """N = 64, box 16, eps = 0.1: a particle started just below the top with v_y = +2 leaves
    through the top within 0.05 time units; at the end (1 time unit) it is near y = 1.9 and its
    lab v_x has changed by -eps Ly = -1.6 (up to the small pair forces and the multiplier), while
    its peculiar velocity went on as SLLOD says, c_x(t) = c_x(0) - eps c_y t (no jump)."""
    scene = Shear(rate=0.1, time=1.0, side=8, t_melt=0.0, blocks=2)
    x, c = scene.lattice_state()
    x[0] = [7.3, 15.95]
    c[0] = [0.3, 2.0]
    v = c.copy()
    v[:, 0] += 0.1 * x[:, 1]
    run = run_lammps_shear(scene, tmp_path, ShearStart(x, v, {}), checkpoints=4)
    y_end = run.x_final[0, 1]
    assert 1.0 < y_end < 3.0  # wrapped: it crossed the top once
    dv = run.v_final[0, 0] - v[0, 0]
    assert dv == pytest.approx(-0.1 * 16.0, abs=0.05)
    c_end = run.v_final[0, 0] - 0.1 * y_end
    assert c_end == pytest.approx(c[0, 0] - 0.1 * c[0, 1] * 1.0, abs=0.03)
    assert run.extra["velocity_remaps"] >= 1


def test_lammps_and_numpy_shear_agree(start256, tmp_path):
    """Same start, eps = 0.1, 1200 steps (6 time units, a box flip at t = 5 and boundary
    crossings), LAMMPS with the exact Lepton Lucy against the numpy engine (SPAM form, exact Lucy):
    the final states agree to 1e-8 and the sampled pressure tensor to 1e-9; the LAMMPS table
    engine agrees to its force error."""
    base, start = start256
    scene = replace(base, rate=0.1, time=6.0, blocks=3)
    st = with_rate(start, 0.1)
    lam = run_lammps_shear(scene, tmp_path, st, pair=LeptonSpec(scene.kernel), checkpoints=3)
    num = run_numpy_shear(scene, st)
    xl, vl = wrap_lees_edwards(lam.x_final, lam.v_final, scene.box, lam.tilt_final, 0.1)
    xn, vn = wrap_lees_edwards(num.x, num.v, scene.box, num.tilt, 0.1)
    dx = xl - xn
    dx -= scene.box * np.round(dx / scene.box)
    assert np.abs(dx).max() < 1e-8 and np.abs(vl - vn).max() < 1e-8
    se = scene.sample_every
    pk = num.pk[1:].reshape(-1, se, 3).mean(axis=1) / scene.n
    pp = num.pphi[1:].reshape(-1, se, 3).mean(axis=1) / scene.n
    np.testing.assert_allclose(lam.samples[:, q("Pxy_kin")], pk[:, 1], atol=1e-9)
    np.testing.assert_allclose(lam.samples[:, q("Pxy_pot")], pp[:, 1], atol=1e-9)
    np.testing.assert_allclose(lam.samples[:, q("Pxx_kin")], pk[:, 0], atol=1e-9)
    np.testing.assert_allclose(lam.samples[:, q("Pyy_pot")], pp[:, 2], atol=1e-9)
    assert lam.tilt_final == pytest.approx(reduce_tilt(num.tilt, scene.box_side), abs=1e-9)
    assert abs(lam.tilt_final) < abs(num.tilt)  # LAMMPS flipped the box
    tab = run_lammps_shear(scene, tmp_path / "table", st, checkpoints=1)
    np.testing.assert_allclose(tab.samples[:, q("Pxy_kin")], pk[:, 1], atol=1e-6)


def test_results_file_and_refusal(tmp_path):
    """``shear`` writes eta, eta_error, the pressure parts and their series; refuses to overwrite."""
    scene = Shear(rate=0.05, time=10.0, side=8, t_melt=2.0, blocks=2)
    rep = shear(scene, tmp_path / "run")
    attrs, series = read_results(rep.results_file)
    for k in ("eta", "eta_error", "Pxy_kin", "Pxy_pot", "Pxx_kin_error", "kT", "energy_error_max",
              "wall_md", "enskog_eta", "rate", "N"):
        assert k in attrs
    assert attrs["eta"] == pytest.approx(-attrs["Pxy"] * 0.25 / 0.05)
    assert attrs["energy_error_max"] < 1e-12
    for k in ("sample_time", "Pxx_kin", "Pxy_pot", "Pyy_kin", "kT", "checkpoint_E_total"):
        assert len(series[k]) > 0
    assert series["Pxy"].shape == series["sample_time"].shape
    with pytest.raises(OutputExistsError):
        shear(scene, tmp_path / "run")


def test_summarize_blocks_and_rate_zero():
    scene = Shear(rate=0.0, time=10.0, side=8, blocks=4)
    rng = np.random.default_rng(0)
    samples = rng.normal(1.0, 0.1, size=(80, len(QUANTITIES)))
    out = summarize(scene, samples)
    assert math.isnan(out["eta"]) and math.isnan(out["eta_error"])
    half = samples[40:, q("kT")]
    assert out["kT"] == pytest.approx(half.mean())
    e4 = half.reshape(4, 10).mean(1).std(ddof=1) / 2
    e2 = half.reshape(2, 20).mean(1).std(ddof=1) / math.sqrt(2)
    assert out["kT_error"] == pytest.approx(max(e4, e2))
    assert enskog_eta(0.375) == pytest.approx(18.6, abs=0.05)  # the paper's 19


@pytest.mark.parametrize("kwargs, name", [
    ({"rate": -0.1}, "rate"), ({"rate": float("nan")}, "rate"), ({"rate": float("inf")}, "rate"),
    ({"dt": float("inf")}, "dt"), ({"dt": float("nan")}, "dt"), ({"dt": 0.0}, "dt"),
    ({"side": 7}, "side"), ({"side": 4}, "side"), ({"time": 0.01}, "time"),
    ({"rate": 5.0}, "rate"), ({"variant": "dolls"}, "variant"), ({"seed": -1}, "seed"),
])
def test_bad_input_is_a_parameter_error(kwargs, name):
    with pytest.raises(ParameterError) as err:
        Shear(**kwargs)
    assert err.value.name == name and "\n" not in str(err.value)


def _args(*argv):
    p = argparse.ArgumentParser(prog="pyspam")
    add_shear_parser(p.add_subparsers(dest="command"))
    return p.parse_args(["shear", *argv])


def test_bad_input_on_the_command_line(tmp_path):
    for argv, name in ((("--rate", "-1"), "rate"), (("--rate", "nan"), "rate"),
                       (("--rate", "0.1", "--dt", "inf"), "dt"), (("--rate", "0.1", "--side", "5"), "side"),
                       ((), "rate"), (("--table", "--rate", "0.1"), "rate"),
                       (("--table", "--rates", "0.1", "-0.2"), "rates"),
                       (("--rate", "0.1", "--t-melt", "-1"), "t-melt"),
                       (("--table", "--rates", "0.1", "--t-melt", "inf"), "t-melt")):
        with pytest.raises(ParameterError) as err:
            run_shear_command(_args(*argv, "--out", str(tmp_path / "x")))
        assert err.value.name == name
    assert not (tmp_path / "x").exists()  # nothing written before validation


def test_cli_one_line_error_exit_2(tmp_path, capsys):
    """Through ``pyspam shear`` (in-process): bad values give one line naming the option, exit
    status 2, and nothing written."""
    from pyspam import cli

    for argv, flag in ((("--rate", "-1"), "--rate"), (("--rate", "0.1", "--dt", "nan"), "--dt"),
                       (("--rate", "0.1", "--side", "5"), "--side"),
                       (("--rate", "0.1", "--t-melt", "-2"), "--t-melt")):
        rc = cli.main(["shear", *argv, "--out", str(tmp_path / "x")])
        err = capsys.readouterr().err
        assert rc == 2, err
        assert len(err.strip().splitlines()) == 1 and "Traceback" not in err
        assert err.startswith(f"pyspam shear: {flag} must be ")
    assert not (tmp_path / "x").exists()


def test_table_in_the_shape_of_table_i(tmp_path):
    """``shear_table`` (``pyspam shear --table``): a row per rate with Table I's values beside ours,
    stored as CSV and markdown."""
    lines = []
    rows, root = shear_pipeline.shear_table([0.1, 0.05], times=4.0, out=tmp_path / "t",
                                       base=Shear(side=8, t_melt=1.0, blocks=2), echo=lines.append)
    assert [r["eps"] for r in rows] == [0.1, 0.05]
    assert rows[0]["paper_eta"] == 0.307 and rows[1]["paper_Pxy_kin"] == -0.1447
    assert all(r["eta_error"] > 0 for r in rows)
    md = (root / "table1.md").read_text()
    assert "0.6706+0.1207" in md and md.count("\n") == 4
    assert (root / "table1.csv").read_text().startswith("eps,")
    assert (root / "eps-0.1" / "results.h5").exists()


def test_lammps_nvt_sllod_doubles_the_sllod_term(tmp_path):
    """Why pyspam does not use LAMMPS's fix nvt/sllod (the isothermal discrepancy of issue 5): on an
    ideal gas (no forces, thermostat off) the peculiar velocity under nvt/sllod follows
    dc_x/dt = -2 eps c_y, under fix nve with the same Lees-Edwards box -eps c_y (SLLOD). If this
    fails, LAMMPS has changed (upstream PR #4781) and analysis/table1_results.md needs a rerun."""
    alpha = measure_sllod_coupling(tmp_path, rate=0.1, n=200)
    assert alpha["nve"] == pytest.approx(1.0, abs=1e-6)
    assert alpha["nvt/sllod"] == pytest.approx(2.0, abs=1e-6)
