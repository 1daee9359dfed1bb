"""Exact continuum solutions (issue 15): the centred rarefaction into vacuum as a solution of the
flow equations, and the slab scene's particles against it, error falling with resolution."""

import numpy as np
import pytest

from helpers import run_main
from pyspam.exact import rarefaction, slab_profile, slab_valid_until
from pyspam.results import read_results
from pyspam.scenes import FreeExpansion


def test_ritter_closed_form():
    """gamma = 2: rho = rho0 (2 - xi)^2 / 9, u = (2/3)(c0 + s/t); head at xi = -1, front at 2."""
    t = 3.0
    s = np.linspace(-5.0, 8.0, 53)
    rho, u = rarefaction(s, t, 2.0)
    xi = s / t
    fan = (xi >= -1) & (xi <= 2)
    np.testing.assert_allclose(rho[fan], (2 - xi[fan]) ** 2 / 9, rtol=1e-14)
    np.testing.assert_allclose(u[fan], (2 / 3) * (1 + xi[fan]), rtol=1e-14, atol=1e-15)
    assert np.all(rho[xi < -1] == 1.0) and np.all(u[xi < -1] == 0.0)
    assert np.all(rho[xi > 2] == 0.0)


@pytest.mark.parametrize("gamma", [1.0, 1.4, 5 / 3, 2.0, 3.0])
def test_rarefaction_solves_the_flow_equations(gamma):
    """Inside the fan the profile satisfies d rho/dt + d(rho u)/ds = 0 and
    du/dt + u du/ds + (1/rho) dP/ds = 0 (P = K rho^gamma, K = c0^2 / gamma) by central
    differences, and it conserves mass: what left s < 0 is what lies in s > 0."""
    k = 1.0 / gamma
    t, dt, ds = 2.0, 1e-5, 1e-5
    front = np.inf if gamma == 1.0 else 2.0 / (gamma - 1.0)
    s = np.linspace(-0.95, min(0.95 * front, 1.5), 41) * t  # inside the fan
    def f(s_, t_):
        return rarefaction(s_, t_, gamma)
    rho, u = f(s, t)
    drho_dt = (f(s, t + dt)[0] - f(s, t - dt)[0]) / (2 * dt)
    du_dt = (f(s, t + dt)[1] - f(s, t - dt)[1]) / (2 * dt)
    (rp, up), (rm, um) = f(s + ds, t), f(s - ds, t)
    dflux_ds = (rp * up - rm * um) / (2 * ds)
    du_ds = (up - um) / (2 * ds)
    dp_ds = k * (rp**gamma - rm**gamma) / (2 * ds)
    np.testing.assert_allclose(drho_dt + dflux_ds, 0.0, atol=1e-7)
    np.testing.assert_allclose(du_dt + u * du_ds + dp_ds / rho, 0.0, atol=1e-7)
    grid = np.linspace(-1.0 * t - 1, 30 * t, 400001)
    rho_g, _ = f(grid, t)
    left = grid < 0
    lost = np.trapezoid(1.0 - rho_g[left], grid[left])
    gained = np.trapezoid(rho_g[~left], grid[~left])
    assert lost == pytest.approx(gained, rel=1e-4)


def _flow_residuals(f, x, t, gamma, eps=1e-5):
    """The residuals of d rho/dt + d(rho u)/dx = 0 and du/dt + u du/dx + (1/rho) dP/dx = 0 for
    P = K rho^gamma, K = c0^2/gamma (c0 = rho0 = 1), of ``f(x, t) -> (rho, u)`` by central
    differences (gamma = 1: P = rho)."""
    rho, u = f(x, t)
    (rp, up), (rm, um) = f(x + eps, t), f(x - eps, t)
    drho_dt = (f(x, t + eps)[0] - f(x, t - eps)[0]) / (2 * eps)
    du_dt = (f(x, t + eps)[1] - f(x, t - eps)[1]) / (2 * eps)
    dp_dx = (rp**gamma - rm**gamma) / (gamma * 2 * eps)
    return (drho_dt + (rp * up - rm * um) / (2 * eps),
            du_dt + u * (up - um) / (2 * eps) + dp_dx / rho)


@pytest.mark.parametrize("gamma, u0", [(2.0, 0.5), (2.0, 1.5), (2.0, 3.0), (1.4, 1.0),
                                       (3.0, 0.4), (3.0, 1.6), (1.0, 0.8)])
def test_double_rarefaction_solves_the_flow_equations(gamma, u0):
    """The double rarefaction (halves at -+u0): inside both fans and in the middle state the
    flow equations' residuals vanish (to the central differences' 1e-7), the middle state is
    c* = c0 - (gamma - 1) u0 / 2 at rest, the profile is continuous across the heads and tails
    (no shock), and it conserves mass: int (rho0 - rho) dx = 2 rho0 u0 t, the mass the two
    halves carried out through the heads. With u0 >= 2 c0/(gamma - 1) the middle is vacuum."""
    from pyspam.exact import double_rarefaction, middle_state

    t = 2.0
    rho_star, c_star = middle_state(u0, gamma)
    vacuum = gamma > 1 and u0 >= 2 / (gamma - 1)
    inner = (2 / (gamma - 1) - u0) if vacuum else -c_star  # the fan's inner end, in xi

    def f(x_, t_):
        return double_rarefaction(x_, t_, gamma, u0)

    head = -(u0 + 1.0)
    fan = np.linspace(head, inner, 43)[1:-1] * t  # inside the left fan
    for x in (fan, -fan):
        r_mass, r_mom = _flow_residuals(f, x, t, gamma)
        np.testing.assert_allclose(r_mass, 0.0, atol=1e-7)
        np.testing.assert_allclose(r_mom, 0.0, atol=1e-7)
    if not vacuum:
        mid = np.linspace(-0.9, 0.9, 7) * c_star * t
        rho, u = f(mid, t)
        np.testing.assert_allclose(rho, rho_star, rtol=1e-13)
        assert np.all(u == 0.0)
        if gamma != 1.0:
            assert rho_star == pytest.approx((1 - (gamma - 1) * u0 / 2) ** (2 / (gamma - 1)))
    else:
        rho, u = f(np.array([-0.5, 0.5]) * inner * t, t)
        assert np.all(rho == 0.0) and u[1] == pytest.approx(-u[0])
    for edge in (head, inner):  # continuous: a rarefaction has no jump
        rho, u = f(np.array([edge - 1e-9, edge + 1e-9]) * t, t)
        assert abs(rho[1] - rho[0]) < 1e-8 and abs(u[1] - u[0]) < 1e-8
    x = np.linspace(-(u0 + 3) * t, (u0 + 3) * t, 400001)
    rho, _ = f(x, t)
    assert np.trapezoid(1.0 - rho, x) == pytest.approx(2 * u0 * t, rel=1e-5)


def test_double_rarefaction_closed_form_at_gamma_2():
    """gamma = 2, the left fan: c = (2 c0 - u0 - xi)/3, u = (2 xi + 2 c0 - u0)/3, rho = c^2
    (c0 = rho0 = 1), between xi = -u0 - c0 and -c* = -(1 - u0/2); the right one mirrored."""
    from pyspam.exact import double_rarefaction

    u0, t = 0.5, 3.0
    xi = np.linspace(-1.5, -0.75, 31)
    rho, u = double_rarefaction(xi * t, t, 2.0, u0)
    c = (2 - u0 - xi) / 3
    np.testing.assert_allclose(rho, c**2, rtol=1e-13)
    np.testing.assert_allclose(u, (2 * xi + 2 - u0) / 3, atol=1e-14)
    rho_r, u_r = double_rarefaction(-xi * t, t, 2.0, u0)
    np.testing.assert_array_equal(rho_r, rho)
    np.testing.assert_array_equal(u_r, -u)


def test_slab_with_halves_apart_is_exact_and_valid_until():
    """A slab of thickness L whose halves move apart at -+u0: its profile solves the flow
    equations in each of its four fans (the outer ones Ritter's in the frame of their half) and
    in the middle; at u0 = 0 it is the slab at rest; the window is the heads' meeting inside a
    half, L/(4 c0), or the fronts' across the periodic boundary, L / (2 (u0 + 2 c0/(gamma - 1))).
    """
    big_l, u0, t = 60.0, 0.5, 10.0
    assert slab_valid_until(big_l, 2.0, u0=u0) == pytest.approx(big_l / 5)
    assert slab_valid_until(big_l, 2.0, u0=0.01) < big_l / 4  # gamma = 2: the fronts first
    assert slab_valid_until(big_l, 3.0, u0=0.5) == big_l / 4  # gamma = 3, u0 < c0: the heads
    assert slab_valid_until(big_l, 2.0, u0=0.0) == big_l / 4
    assert t <= slab_valid_until(big_l, 2.0, u0=u0)

    def f(x_, t_):
        return slab_profile(x_, t_, big_l, 2.0, u0=u0)

    outer = big_l / 2 + u0 * t + np.linspace(-0.95, 1.95, 30) * t  # the right outer fan
    inner = np.linspace(0.8, 1.45, 14) * t  # the right inner fan, tail 0.75 t, head 1.5 t
    for x in (outer, -outer, inner, -inner, np.array([-3.0, 0.0, 3.0, 20.0])):
        for r in _flow_residuals(f, x, t, 2.0):
            np.testing.assert_allclose(r, 0.0, atol=1e-7)
    rho, u = f(np.array([0.0, 20.0, 30.0 + 5.0 + 2.5 * t]), t)  # middle, undisturbed, vacuum
    assert rho[0] == pytest.approx(0.5625) and u[0] == 0.0
    assert (rho[1], u[1]) == (1.0, 0.5)
    assert rho[2] == 0.0 and u[2] == pytest.approx(u0 + 2.5)  # free streaming from the face
    x = np.linspace(-40, 40, 201)
    r0, v0 = slab_profile(x, t, big_l, 2.0)
    r_rest, v_rest = rarefaction(np.abs(x) - big_l / 2, t, 2.0)
    np.testing.assert_array_equal(r0, r_rest)
    np.testing.assert_array_equal(v0[r_rest > 0], (np.sign(x) * v_rest)[r_rest > 0])


def test_double_rarefaction_in_the_slab(tmp_path):
    """The slab's halves moving apart at -+u0 = 0.5 c0 (LAMMPS, h = 6): in the double
    rarefaction's region (|x| < L/4 + u0 t: its two fans and the middle state, no vacuum front)
    the particles' mean density error falls with resolution, 0.069 at L = 32 and 0.031 at
    L = 128 measured (bounds 0.09 and 0.04, and a fall by more than 0.6x); the middle state's
    mean particle density approaches rho* = (1 - u0/2)^2 = 0.5625 (2.6 % off at L = 128, bound
    5 %: the velocity jump at t = 0 leaves particle-scale noise, about 0.1 c0, that decays
    slowly); the flow is isentropic (S_lag within 0.004 measured) and energy is conserved."""
    from pyspam.analysis import open_dump
    from pyspam.fields import particle_fields
    from pyspam.report import error_report
    from pyspam.runs import expand

    err = {}
    for side in (32, 128):
        scene = FreeExpansion(shape="slab", side=side, u0=0.5)
        assert scene.exact_valid_until == pytest.approx(side / 5)  # L / (2 (u0 + 2 c0))
        rep = expand(scene, tmp_path / f"L{side}")
        s, attrs = rep.series, rep.attrs
        assert attrs["u0"] == 0.5 and "exact double rarefaction" in error_report(attrs)
        err[side] = s["rho_centre_error"][-1]
        assert abs(s["S_lag"][-1] - s["S_lag"][0]) < 0.01
        assert np.max(np.abs(s["energy_error"])) < 1e-5
    assert err[32] < 0.09 and err[128] < 0.04 and err[128] < 0.6 * err[32]
    u = open_dump(tmp_path / "L128" / "trajectory.lammpstrj", dt=scene.dt)
    ts = u.trajectory[-1]
    box = np.asarray(ts.dimensions[:2], float)
    x = u.atoms.positions.astype(float)[:, :2]
    rho = particle_fields(x, np.zeros_like(x), box, scene.kernel)["rho"]
    middle = np.abs(x[:, 0] - box[0] / 2) < 0.5 * 0.75 * ts.time  # inside |x| < c* t
    assert np.mean(rho[middle]) == pytest.approx(0.5625, rel=0.05)


def test_slab_geometry_and_validity():
    s = FreeExpansion(shape="slab", side=64)
    assert s.width == 13 and s.n == 64 * 13  # the smallest width above 2h = 12
    assert list(s.box_extent) == [128.0, 13.0]
    st = s.initial_state()
    assert np.all(st.v == 0.0) and np.ptp(st.x[:, 0]) == 63.0
    assert s.exact_valid_until == pytest.approx(16.0)  # (gamma - 1) L / (4 c0) with gamma = 2
    assert s.t_end * s.tau == pytest.approx(16.0)
    assert slab_valid_until(64, 3.0) == 32.0  # then the heads meet first: L / (2 c0)
    assert FreeExpansion.from_arguments(s.arguments()) == s
    rho, u = slab_profile(np.array([-40.0, 0.0, 40.0]), 4.0, 64, 2.0)
    assert rho[1] == 1.0 and u[0] == -u[2] < 0  # the two fronts move apart


def test_slab_against_the_exact_rarefaction(tmp_path, capsys):
    """pyspam expand --scene slab: the particles' SPAM densities and velocities follow the exact
    rarefaction (mean errors of a few percent at L = 64, h = 6), the flow is isentropic (S_lag
    stays put: a rarefaction makes no entropy, while S_lab grows), and the error falls with
    resolution (L = 32 -> 128 at fixed h: by more than half)."""
    err = {}
    for side in (32, 128):
        out = tmp_path / f"L{side}"
        code, stdout, e = run_main(["expand", "--scene", "slab", "--side", side, "--quiet",
                                    "--out", out], capsys)
        assert code == 0, e
        assert "exact rarefaction: density" in stdout
        attrs, s = read_results(out / "results.h5")
        assert attrs["shape"] == "slab" and np.isnan(s["rho_error"][0])
        err[side] = s["rho_error"][-1]
        assert s["u_error"][-1] < 0.06
        assert abs(s["S_lag"][-1] - s["S_lag"][0]) < 0.05
        assert s["S_lab"][-1] - s["S_lab"][0] > 0.1
        assert np.max(np.abs(s["energy_error"])) < 1e-5
    assert err[32] < 0.06 and err[128] < 0.02
    assert err[128] < 0.5 * err[32]


def test_slab_in_the_numpy_engine_and_eam(tmp_path, capsys):
    """The slab runs in the numpy engine, and with another gas (gamma = 1.4, LAMMPS EAM): the
    same exact comparison, the same small errors."""
    for args in (["--engine", "numpy"], ["--eos", "polytrope", "--gamma", 1.4]):
        out = tmp_path / args[1]
        code, _, e = run_main(["expand", "--scene", "slab", "--side", 64, "--quiet", *args,
                               "--out", out], capsys)
        assert code == 0, e
        _, s = read_results(out / "results.h5")
        assert s["rho_error"][-1] < 0.04 and s["u_error"][-1] < 0.05


@pytest.mark.parametrize("args, needle", [
    (["--scene", "cube"], "--scene must be one of block, slab, ball"),
    (["--scene", "slab", "--width", "8"], "--width must be an integer in [13,"),
    (["--scene", "slab", "--energy", "1"], "--energy must be left out for the slab"),
    (["--scene", "slab", "--cell", "hex"], "--cell must be square for the slab"),
    (["--width", "20"], "--width must be left out unless the scene is the slab"),
    (["--scene", "slab", "--u0", "-0.5"], "--u0 must be a finite number >= 0"),
    (["--scene", "slab", "--u0", "nan"], "--u0 must be a finite number >= 0"),
    (["--scene", "ball", "--side", "48", "--u0", "0.5"],
     "--u0 must be left out unless the scene is the slab"),
])
def test_bad_slab_input(tmp_path, capsys, args, needle):
    out = tmp_path / "run"
    code, _, err = run_main(["expand", *args, "--out", out], capsys)
    assert code == 2, err
    assert needle in err and len(err.strip().splitlines()) == 1
    assert not out.exists()


@pytest.mark.parametrize("dim", [2, 3])
def test_expanding_ball_solves_the_flow_equations(dim):
    """rho = A0 (R0/R)^d (1 - r^2/R^2)^(d/2), u = r R'/R with R^2 = R0^2 + d c^2 t^2 satisfies
    the radial continuity and momentum equations of P = K rho^gamma, gamma = 1 + 2/d,
    K = c^2/gamma (A0 = 1), by central differences; and <r^2> = R^2 d/(2d + 2)."""
    from pyspam.exact import ball_profile, ball_r2

    gamma, k, r0, t = 1 + 2 / dim, 1 / (1 + 2 / dim), 10.0, 3.0
    r = np.linspace(0.5, 9.0, 30)

    def f(r_, t_):
        x = np.zeros((len(r_), dim))
        x[:, 0] = r_
        rho, v = ball_profile(x, t_, r0, dim)
        return rho, v[:, 0]

    eps = 1e-5
    rho, u = f(r, t)
    drho_dt = (f(r, t + eps)[0] - f(r, t - eps)[0]) / (2 * eps)
    du_dt = (f(r, t + eps)[1] - f(r, t - eps)[1]) / (2 * eps)
    (rp, up), (rm, um) = f(r + eps, t), f(r - eps, t)
    div = ((r + eps) ** (dim - 1) * rp * up - (r - eps) ** (dim - 1) * rm * um) / (2 * eps)
    np.testing.assert_allclose(drho_dt + div / r ** (dim - 1), 0.0, atol=1e-8)
    dp = k * (rp**gamma - rm**gamma) / (2 * eps)
    np.testing.assert_allclose(du_dt + u * (up - um) / (2 * eps) + dp / rho, 0.0, atol=1e-8)
    s = np.linspace(0, 1, 200001)  # <r^2> of the profile, by quadrature, at t = 0 (R = R0)
    w = (1 - s**2) ** (dim / 2) * s ** (dim - 1)
    assert np.trapezoid(w * (r0 * s) ** 2, s) / np.trapezoid(w, s) == \
        pytest.approx(float(ball_r2(0.0, r0, dim)), rel=1e-6)


def test_ball_lattice_has_the_exact_density():
    """The radially moved lattice: N = the lattice points inside the inscribed ball, its SPAM
    density follows rho0 (1 - r^2/R0^2) inside 0.7 R0 (the kernel smooths the edge), and its
    <r^2> is R0^2 / 3 (2D) to 0.2 %."""
    from pyspam.fields import particle_fields

    s = FreeExpansion(shape="ball", side=48)
    st = s.initial_state()
    assert np.all(st.v == 0.0) and len(st.x) == s.n
    rho = particle_fields(st.x - st.box_lo, st.v, st.box, s.kernel)["rho"]
    r2 = np.sum(st.x**2, axis=1)
    inner = r2 < (0.7 * s.ball_r0) ** 2
    exact = 1.0 - r2 / s.ball_r0**2
    assert np.max(np.abs(rho[inner] - exact[inner])) < 0.02
    assert np.mean(r2) == pytest.approx(s.ball_r0**2 / 3, rel=2e-3)


def test_ball_against_the_exact_solution(tmp_path, capsys):
    """pyspam expand --scene ball: <r^2> of the positions follows R(t)^2 / 3 to 1 %, the density
    error falls with resolution (L = 24 -> 48 by more than half), S_lag stays put (isentropic)."""
    err = {}
    for side in (24, 48):
        out = tmp_path / f"L{side}"
        code, stdout, e = run_main(["expand", "--scene", "ball", "--side", side, "--quiet",
                                    "--out", out], capsys)
        assert code == 0, e
        assert "exact ball: density" in stdout
        _, s = read_results(out / "results.h5")
        assert np.nanmax(np.abs(s["r2_error"])) < 0.01
        assert abs(s["S_lag"][-1] - s["S_lag"][0]) < 0.02
        err[side] = s["rho_error"][-1]
    assert err[48] < 0.5 * err[24]


def test_ball_in_3d(tmp_path, capsys):
    out = tmp_path / "ball3"
    code, _, e = run_main(["expand", "--scene", "ball", "--dim", 3, "--side", 16, "--h", 3,
                           "--quiet", "--out", out], capsys)
    assert code == 0, e
    attrs, s = read_results(out / "results.h5")
    assert attrs["dim"] == 3 and attrs["shape"] == "ball"
    assert np.nanmax(np.abs(s["r2_error"])) < 0.02 and s["rho_error"][-1] < 0.05


@pytest.mark.parametrize("args, needle", [
    (["--scene", "ball", "--eos", "polytrope", "--gamma", "1.4"], "--eos must be ideal for the ball"),
    (["--scene", "ball", "--side", "16"], "--side must be larger for the ball"),
    (["--scene", "ball", "--side", "48", "--energy", "1"], "--energy must be left out for the ball"),
])
def test_bad_ball_input(tmp_path, capsys, args, needle):
    out = tmp_path / "run"
    code, _, err = run_main(["expand", *args, "--out", out], capsys)
    assert code == 2, err
    assert needle in err and len(err.strip().splitlines()) == 1
    assert not out.exists()


@pytest.mark.slow  # twelve runs, 55-72 s; the scenes' own comparisons above stay in the default suite
def test_bench_exact_quick(tmp_path, capsys):
    """pyspam bench exact --quick: the study's files, errors that fall from the coarse to the fine
    resolution (density L1 for every case, the ball's radius and Lagrange-Jacobi residual; the
    double rarefaction's own region, measured 0.069 -> 0.047; the 1D slab's, 0.023 -> 0.014;
    the 3D ball's, 0.012 -> 0.0081), and the slab's Linf error that does not (the front's
    density floor, docs/exact.md)."""
    import csv
    import json

    out = tmp_path / "exact"
    code, stdout, err = run_main(["bench", "exact", "--quick", "--out", out, "--quiet"], capsys)
    assert code == 0, err
    assert err == "" and "rho_L1" in stdout
    for f in ("exact.csv", "exact_orders.csv", "exact.json", "exact.png"):
        assert (out / f).stat().st_size > 0
    rows = [r for r in csv.DictReader(open(out / "exact.csv")) if r["frame"] == "30"]
    by = {(r["case"], int(r["L"])): {k: float(v) for k, v in r.items()
                                     if k not in ("case", "engine")} for r in rows}
    assert by[("slab", 64)]["rho_L1"] < 0.7 * by[("slab", 32)]["rho_L1"]
    assert by[("ball", 48)]["rho_L1"] < 0.5 * by[("ball", 24)]["rho_L1"]
    assert abs(by[("ball", 48)]["R_error"]) < abs(by[("ball", 24)]["R_error"]) < 0.01
    assert abs(by[("ball", 48)]["lj_residual"]) < 0.005
    assert by[("slab", 64)]["rho_Linf"] > 0.05  # the front's floor: it does not converge
    dbl = by[("double", 32)]["rho_centre_L1"], by[("double", 64)]["rho_centre_L1"]
    assert dbl[1] < 0.8 * dbl[0] and dbl[1] < 0.06
    assert by[("double", 64)]["u0"] == 0.5 and by[("double", 64)]["rho_L1"] < 0.06
    assert abs(by[("double", 64)]["rho_middle_error"]) < 0.12  # rho* = 0.5625, 7 % measured
    one = by[("slab-1d", 64)], by[("slab-1d", 128)]
    assert one[0]["dim"] == 1 and one[1]["rho_L1"] < 0.75 * one[0]["rho_L1"] < 0.02
    three = by[("ball-3d", 20)], by[("ball-3d", 24)]
    assert three[0]["dim"] == 3 and three[1]["rho_L1"] < 0.8 * three[0]["rho_L1"] < 0.012
    assert abs(three[1]["R_error"]) < 0.005 and abs(three[1]["lj_residual"]) < 0.005
    sweep = {float(r["h"]): float(r["rho_Linf"]) for r in rows if r["case"] == "slab-h"}
    assert set(sweep) == {4.0, 6.0} and sweep[6.0] < sweep[4.0]  # at fixed N the floor ~ 1/h
    smooth = by[("slab", 64)]["rho_smooth_L1"]
    assert 0 < smooth <= by[("slab", 64)]["rho_L1"]  # smoothing the exact profile helps a little
    assert json.loads((out / "exact.json").read_text())["quick"] is True
    code, _, err = run_main(["bench", "exact", "--quick", "--out", out], capsys)
    assert code == 2 and "already holds a study" in err


def test_slab_run_past_its_window_is_not_compared(tmp_path, capsys):
    """A slab run twice as long as its exact solution holds: the frames past the window get no
    error (NaN), the count is recorded and said in the run's one-line report."""
    out = tmp_path / "long"
    code, stdout, err = run_main(["expand", "--scene", "slab", "--side", 32, "--t-end", 0.25,
                                  "--frames", 11, "--quiet", "--out", out], capsys)
    assert code == 0, err
    attrs, s = read_results(out / "results.h5")
    late = ~np.isfinite(s["rho_error"])
    late[0] = False  # t = 0: no fan yet
    assert np.all(s["time"][late] > attrs["exact_valid_until"])
    assert 0 < np.count_nonzero(late) < len(late) - 1
    assert np.all(s["time"][1:][~late[1:]] <= attrs["exact_valid_until"] * 1.1)
    assert attrs["exact_frames_beyond_window"] == np.count_nonzero(late)
    assert f"{np.count_nonzero(late)} frames past its window not compared" in stdout


def test_true_1d_slab_in_the_numpy_engine(tmp_path, capsys):
    """--dim 1 --scene slab --engine numpy: the 1D ideal gas (gamma = 3) against its exact
    rarefaction (error falling with L), isentropic, and the front's floor is the self term
    itself: no particle is less dense than m w(0) = 5/(4h) (a lone particle); LAMMPS is refused."""
    from pyspam.analysis import open_dump
    from pyspam.fields import particle_fields

    err = {}
    for side in (64, 256):
        out = tmp_path / f"L{side}"
        code, _, e = run_main(["expand", "--dim", 1, "--scene", "slab", "--side", side,
                               "--engine", "numpy", "--quiet", "--out", out], capsys)
        assert code == 0, e
        attrs, s = read_results(out / "results.h5")
        assert attrs["dim"] == 1 and attrs["N"] == side and attrs["eos_gamma"] == 3.0
        assert abs(s["S_lag"][-1] - s["S_lag"][0]) < 0.01
        err[side] = s["rho_error"][-1]
    assert err[256] < 0.5 * err[64] and err[256] < 0.012
    scene = FreeExpansion(dim=1, shape="slab", side=256)
    u = open_dump(tmp_path / "L256" / "trajectory.lammpstrj", dt=scene.dt)
    u.trajectory[-1]
    x = u.atoms.positions.astype(float)[:, :1]
    rho = particle_fields(x, np.zeros_like(x), scene.box_extent, scene.kernel)["rho"]
    assert rho.min() == pytest.approx(scene.kernel.w0, rel=1e-6)  # lone front particles
    code, _, e = run_main(["expand", "--dim", 1, "--scene", "slab", "--out", tmp_path / "x"],
                          capsys)
    assert code == 2 and "--engine must be numpy in 1D" in e
