"""Tests of the pure-numpy SPAM engine (pyspam.numpy_engine).

The references here are written independently of the engine: O(N^2) searches over explicit periodic
images, finite differences of energies, and the exact properties of the integrators.
"""

import io
import itertools
import math

import numpy as np
import pytest

from pyspam.eos import IsomorphicIdealGas, Polytrope
from pyspam.errors import ParameterError
from pyspam.kernels import Lucy
from pyspam.numpy_engine import (
    INTEGRATORS,
    SpamForce,
    State,
    build_neighbour_list,
    density,
    init_state,
    needs_rebuild,
    neighbour_pairs,
    pair_vectors,
    rk4_step,
    run,
    spam_accelerations,
    spam_energy,
    update_neighbour_list,
    verlet_step,
    wrap_positions,
)

ISO = IsomorphicIdealGas()
POLY = Polytrope(K=0.5, gamma=1.4)


# --------------------------------------------------------------------------------------------------
# independent references


def lattice(n, spacing=1.0, origin=(0.0, 0.0)):
    g = (np.arange(n) + 0.5) * spacing
    X, Y = np.meshgrid(g, g, indexing="ij")
    return np.stack([X.ravel() + origin[0], Y.ravel() + origin[1]], axis=1)


def disordered(n, box, noise, rng, spacing=1.0, origin=(0.0, 0.0)):
    return lattice(n, spacing, origin) + noise * rng.standard_normal((n * n, 2))


def brute_pairs(x, box, rc):
    """Set of pairs (i < j) whose nearest periodic image is closer than rc: explicit 3x3 images."""
    box = np.asarray(box, float)
    xw = np.mod(x, box)
    d = xw[:, None, :] - xw[None, :, :]
    best = np.full(d.shape[:2], np.inf)
    for sx, sy in itertools.product((-1, 0, 1), repeat=2):
        s = np.array([sx, sy]) * box
        best = np.minimum(best, np.sqrt(((d + s) ** 2).sum(-1)))
    i, j = np.nonzero(np.triu(best < rc, k=1))
    return set(zip(i.tolist(), j.tolist())), best


def images(box, reach):
    nx = int(math.ceil(reach / box[0])) + 1
    ny = int(math.ceil(reach / box[1])) + 1
    return np.array([(a * box[0], b * box[1]) for a in range(-nx, nx + 1) for b in range(-ny, ny + 1)])


def brute_spam(x, box, kernel, eos, m=1.0):
    """SPAM densities and accelerations by an O(N^2) sum over *all* periodic images within reach."""
    box = np.asarray(box, float)
    d = x[:, None, :] - x[None, :, :]
    rho = np.zeros(len(x))
    acc = np.zeros_like(x)
    terms = []
    for s in images(box, kernel.radius):
        ds = d + s
        r = np.sqrt((ds**2).sum(-1))
        rho += m * kernel.w(r).sum(axis=1)
        terms.append((ds, r))
    A = eos.p_over_rho2(rho)
    for ds, r in terms:
        coef = m * (A[:, None] + A[None, :]) * kernel.f_over_r(r)
        acc += (coef[:, :, None] * ds).sum(axis=1)  # grad_i w_ij = -f_over_r r_ij
    return acc, rho


def pair_potential(x, box, kernel, m=1.0, D=1.0):
    """Phi = m D^2 sum_{i<j} w(r_ij), minimum image (box > 2h)."""
    d = x[:, None, :] - x[None, :, :]
    d -= box * np.round(d / box)
    r = np.sqrt((d**2).sum(-1))
    iu = np.triu_indices(len(x), 1)
    return m * D * D * kernel.w(r[iu]).sum()


def internal_energy(x, box, kernel, eos, m=1.0):
    """sum_i m e(rho_i), rho_i = m sum_j w(r_ij) by a minimum-image O(N^2) sum (box > 2h)."""
    d = x[:, None, :] - x[None, :, :]
    d -= box * np.round(d / box)
    rho = m * kernel.w(np.sqrt((d**2).sum(-1))).sum(axis=1)
    return m * eos.energy_per_mass(rho).sum()


def fd_gradient(fun, x, eps):
    g = np.zeros_like(x)
    for k in range(x.shape[0]):
        for d in range(2):
            xp = x.copy()
            xm = x.copy()
            xp[k, d] += eps
            xm[k, d] -= eps
            g[k, d] = (fun(xp) - fun(xm)) / (2 * eps)
    return g


# --------------------------------------------------------------------------------------------------
# neighbour search


@pytest.mark.parametrize(
    "box, cutoff, skin, n",
    [
        ((20.0, 20.0), 3.0, 0.5, 400),  # many cells per side: half-shell path
        ((20.0, 13.0), 2.5, 0.0, 260),
        ((6.01, 30.0), 3.0, 0.0, 180),  # just over 2*cutoff: one cell across x
        ((6.2, 9.0), 3.0, 0.7, 56),  # below 2*(cutoff+skin) in both directions: 1 and 2 cells
        ((7.5, 7.5), 3.0, 1.0, 60),  # 2*cutoff < box < 2*(cutoff+skin) in both directions
    ],
)
def test_neighbour_pairs_equal_brute_force(box, cutoff, skin, n):
    rng = np.random.default_rng(7)
    box = np.array(box)
    x = rng.random((n, 2)) * box
    # unwrapped positions: several box lengths away, and tiny negatives that np.mod maps onto box
    x[: n // 3] += rng.integers(-3, 4, size=(n // 3, 2)) * box
    x[-1] = (-1e-17, -1e-300)
    i, j = neighbour_pairs(x, box, cutoff, skin)
    want, best = brute_pairs(x, box, cutoff + skin)
    got = list(zip(i.tolist(), j.tolist()))
    assert len(got) == len(set(got)), "duplicate pairs"
    assert set(got) == want
    assert len(want) > n  # non-trivial
    assert np.all(i < j)
    key = i * n + j
    assert np.all(np.diff(key) > 0), "pairs are not sorted by (i, j)"
    # and the distances the engine reports are those minimum-image distances
    _, r = pair_vectors(x, box, i, j)
    np.testing.assert_allclose(r, best[i, j], rtol=0, atol=1e-12)


def test_wrap_positions_stays_inside_box():
    box = np.array([64.0, 10.0])
    x = np.array([[-1e-17, 10.0], [64.0, -10.0], [-64.0 - 1e-15, 1e-17], [130.5, 9.999999999999998]])
    xw = wrap_positions(x, box)
    assert np.all(xw >= 0) and np.all(xw < box)
    d = xw - x
    np.testing.assert_allclose(d / box, np.round(d / box), atol=1e-15)


@pytest.mark.parametrize("box", [(6.0, 20.0), (20.0, 5.0), (3.0, 3.0)])
def test_box_not_larger_than_twice_cutoff_is_refused(box):
    rng = np.random.default_rng(0)
    x = rng.random((30, 2)) * np.array(box)
    with pytest.raises(ParameterError) as err:
        neighbour_pairs(x, box, 3.0, 0.5)
    assert err.value.name == "box"
    kernel = Lucy(3.0)
    for call in (
        lambda: density(x, box, kernel),
        lambda: spam_accelerations(x, box, kernel, ISO),
        lambda: SpamForce(box, kernel, ISO),
        lambda: run(x, np.zeros_like(x), box, kernel, ISO, 0.01, 1, 1),
    ):
        with pytest.raises(ParameterError) as err:
            call()
        assert err.value.name == "box"


@pytest.mark.parametrize("eos", [ISO, POLY], ids=["isomorphic", "polytrope"])
def test_small_box_matches_all_image_brute_force(eos):
    """Box sides just above 2h, below 2(h + skin): SPAM densities and forces equal the all-image sums."""
    rng = np.random.default_rng(3)
    h = 6.0
    box = np.array([12.3, 13.1])
    n = int(box.prod())
    x = rng.random((n, 2)) * box
    kernel = Lucy(h)
    nbrs = build_neighbour_list(x, box, h, skin=1.0)
    a, rho = spam_accelerations(x, box, kernel, eos, pairs=nbrs)
    a_ref, rho_ref = brute_spam(x, box, kernel, eos)
    np.testing.assert_allclose(rho, rho_ref, rtol=1e-12)
    scale = np.abs(a_ref).max()
    assert scale > 1e-2
    np.testing.assert_allclose(a, a_ref, rtol=0, atol=1e-12 * scale)


# --------------------------------------------------------------------------------------------------
# densities and forces


@pytest.mark.parametrize("h, tol", [(6.0, 2e-4), (3.0, 5e-3)])
def test_density_of_square_lattice_is_one(h, tol):
    """The kernel is normalised, so a unit-density lattice has rho ~ 1.

    Measured deviations (lattice sum vs. integral): 9.0e-5 for h = 6 and 2.9e-3 for h = 3; the
    density is uniform to round-off. Dropping the self term would give 1 - 5/(pi h^2), far outside.
    """
    x = lattice(32)
    rho = density(x, (32.0, 32.0), Lucy(h))
    assert np.all(np.abs(rho - 1.0) < tol)
    assert np.ptp(rho) < 1e-12


def test_density_scales_with_mass_and_includes_self_term():
    kernel = Lucy(6.0)
    x = np.array([[5.0, 5.0], [7.0, 5.0], [20.0, 20.0]])
    rho = density(x, (30.0, 30.0), kernel, m=2.5)
    w = kernel.w(2.0)
    np.testing.assert_allclose(rho, 2.5 * np.array([kernel.w0 + w, kernel.w0 + w, kernel.w0]), rtol=1e-14)


def test_isomorphic_forces_are_minus_gradient_of_pair_potential():
    """SPAM form with P = D^2 rho^2 / 2m gives m a = -grad (m D^2 sum_{i<j} w_ij) (paper Sec. II)."""
    rng = np.random.default_rng(11)
    D, m = 1.5, 2.0
    eos = IsomorphicIdealGas(D=D, m=m)
    kernel = Lucy(6.0)
    box = np.array([13.0, 13.0])
    x = disordered(13, box, 0.2, rng)
    a, _ = spam_accelerations(x, box, kernel, eos, m=m)
    grad = fd_gradient(lambda y: pair_potential(y, box, kernel, m, D), x, 1e-5)
    scale = np.abs(grad).max()
    assert scale > 1e-2
    np.testing.assert_allclose(m * a, -grad, rtol=0, atol=1e-7 * scale)


def test_polytrope_forces_are_minus_gradient_of_internal_energy_not_pair_potential():
    """For P = K rho^gamma, gamma != 2, SPAM forces are -grad sum_i m e(rho_i) (e' = P/rho^2),
    which differs from any pair-potential force: the engine really evaluates the SPAM form."""
    rng = np.random.default_rng(12)
    kernel = Lucy(6.0)
    box = np.array([13.0, 13.0])
    x = disordered(13, box, 0.2, rng)
    # a density gradient, so that (P/rho^2)_i varies strongly
    x[:, 0] = 13.0 * (x[:, 0] / 13.0) ** 1.3
    m = 1.0
    a, rho = spam_accelerations(x, box, kernel, POLY, m=m)
    assert np.ptp(rho) > 0.1
    grad_e = fd_gradient(lambda y: internal_energy(y, box, kernel, POLY, m), x, 1e-5)
    scale = np.abs(grad_e).max()
    np.testing.assert_allclose(m * a, -grad_e, rtol=0, atol=1e-7 * scale)
    # the pair-potential force with the same mean coefficient 2 m K <rho^(gamma-2)> is different
    a_pair, _ = spam_accelerations(x, box, kernel, Polytrope(POLY.K * np.mean(rho**-0.6), 2.0), m=m)
    assert np.abs(a_pair - a).max() > 0.05 * np.abs(a).max()


def test_isomorphic_internal_energy_is_pair_energy_plus_self_constant():
    rng = np.random.default_rng(13)
    kernel = Lucy(6.0)
    box = np.array([14.0, 14.0])
    x = disordered(14, box, 0.3, rng)
    v = rng.standard_normal(x.shape)
    e = spam_energy(x, v, box, kernel, ISO)
    n = len(x)
    assert e.internal == pytest.approx(pair_potential(x, box, kernel) + n * kernel.w0 / 2, rel=1e-13)
    assert e.kinetic == pytest.approx(0.5 * (v**2).sum(), rel=1e-14)
    assert e.total == pytest.approx(e.internal + e.kinetic)


@pytest.mark.parametrize("eos", [ISO, POLY], ids=["isomorphic", "polytrope"])
def test_total_force_vanishes(eos):
    rng = np.random.default_rng(5)
    box = np.array([24.0, 20.0])
    x = rng.random((480, 2)) * box
    a, _ = spam_accelerations(x, box, Lucy(6.0), eos)
    assert np.abs(a.sum(axis=0)).max() < 1e-14 * np.abs(a).sum()
    assert np.abs(a).max() > 1e-2


def test_coincident_particles_give_finite_forces_and_trajectories():
    kernel = Lucy(6.0)
    # an isolated coincident pair: zero force, each density 2 m w(0)
    x = np.array([[5.0, 5.0], [5.0, 5.0]])
    a, rho = spam_accelerations(x, (20.0, 20.0), kernel, POLY)
    assert np.all(a == 0.0)
    np.testing.assert_allclose(rho, 2 * kernel.w0, rtol=1e-15)
    # coincident pairs inside a disordered fluid
    rng = np.random.default_rng(21)
    box = np.array([16.0, 16.0])
    x = disordered(16, box, 0.1, rng)
    x[17] = x[18]
    x[100] = x[200] = x[201]
    v = 0.1 * rng.standard_normal(x.shape)
    for eos in (ISO, POLY):
        a, rho = spam_accelerations(x, box, kernel, eos)
        assert np.all(np.isfinite(a)) and np.all(np.isfinite(rho))
        for name in ("verlet", "rk4"):
            state, rec = run(x, v, box, kernel, eos, 0.05, 40, 40, integrator=name)
            assert np.all(np.isfinite(state.x)) and np.all(np.isfinite(state.v))
            assert abs(rec.total[-1] - rec.total[0]) < 1e-4 * abs(rec.total[0])


# --------------------------------------------------------------------------------------------------
# Verlet neighbour list


@pytest.mark.parametrize("eos", [ISO, POLY], ids=["isomorphic", "polytrope"])
def test_cached_list_gives_identical_forces_and_rebuilds_rarely(eos):
    rng = np.random.default_rng(8)
    box = np.array([20.0, 20.0])
    x = disordered(20, box, 0.1, rng)
    v = 0.8 * rng.standard_normal(x.shape)
    kernel = Lucy(6.0)
    force = SpamForce(box, kernel, eos, skin=1.0)
    state = init_state(x, v, force)
    steps = 40
    for _ in range(steps):
        state = verlet_step(state, 0.05, force)
        fresh, rho = spam_accelerations(state.x, box, kernel, eos)  # new list, no skin
        assert np.array_equal(state.a, fresh)
        assert np.array_equal(force.rho, rho)
    assert 2 <= force.n_builds <= steps // 4
    assert force.n_calls == steps + 1


def test_needs_rebuild_threshold_is_half_skin():
    rng = np.random.default_rng(9)
    box = np.array([20.0, 20.0])
    x = rng.random((200, 2)) * box
    nbrs = build_neighbour_list(x, box, 3.0, skin=1.0)
    y = x.copy()
    y[5, 0] += 0.49
    assert not needs_rebuild(nbrs, y)
    assert update_neighbour_list(nbrs, y) is nbrs
    y[5, 0] += 0.02
    assert needs_rebuild(nbrs, y)
    new = update_neighbour_list(nbrs, y)
    assert new is not nbrs and np.array_equal(new.x_ref, y)
    # a list built with skin still holds every pair within the cutoff after moves below skin/2
    z = x + rng.uniform(-0.35, 0.35, size=x.shape)
    assert not needs_rebuild(nbrs, z)
    want, _ = brute_pairs(z, box, 3.0)
    assert want <= set(zip(nbrs.i.tolist(), nbrs.j.tolist()))


# --------------------------------------------------------------------------------------------------
# integrators


def expanding_block(rng, n=10, box=20.0):
    """An n x n lattice block in the middle of a larger periodic box: a small free expansion."""
    off = (box - n) / 2
    x = disordered(n, None, 0.05, rng, origin=(off, off))
    v = 0.1 * rng.standard_normal(x.shape)
    v -= v.mean(axis=0)
    return x, v, np.array([box, box])


@pytest.mark.parametrize("eos", [ISO, POLY], ids=["isomorphic", "polytrope"])
def test_energy_conservation_both_integrators(eos):
    """E + K over a free expansion (T = 4, kinetic energy grows ~20x).

    Verlet is symplectic: its energy error is a bounded O(dt^2) oscillation; measured max
    |dE|/|E| = 1.1e-5 (iso) and 5.0e-6 (polytrope) at dt = 0.05, bound 5e-5, and the error must
    shrink ~4x when dt is halved. RK4 has a secular O(T dt^4) drift; measured 1e-10 and 2.3e-10 at
    dt = 0.05, bound 2e-9.
    """
    rng = np.random.default_rng(1)
    x, v, box = expanding_block(rng)
    kernel = Lucy(6.0)
    drift = {}
    for name, dt in (("verlet", 0.05), ("verlet", 0.025), ("rk4", 0.05)):
        _, rec = run(x, v, box, kernel, eos, dt, int(round(4.0 / dt)), 1, integrator=name)
        assert rec.kinetic[-1] > 10 * rec.kinetic[0]  # the run really converts energy
        drift[name, dt] = np.abs(rec.total - rec.total[0]).max() / abs(rec.total[0])
    assert drift["verlet", 0.05] < 5e-5
    assert 3.0 < drift["verlet", 0.05] / drift["verlet", 0.025] < 5.5
    assert drift["rk4", 0.05] < 2e-9


def test_momentum_conserved_in_run():
    rng = np.random.default_rng(2)
    x, v, box = expanding_block(rng)
    v += np.array([0.3, -0.2])
    p0 = v.sum(axis=0)
    for name in ("verlet", "rk4"):
        state, _ = run(x, v, box, Lucy(6.0), POLY, 0.05, 60, 60, integrator=name)
        np.testing.assert_allclose(state.v.sum(axis=0), p0, rtol=0, atol=1e-12)


def test_verlet_time_reversal():
    """k steps forward, velocities reversed, k steps: back to the start (measured 5e-15 for k = 100)."""
    rng = np.random.default_rng(4)
    x, v, box = expanding_block(rng)
    force = SpamForce(box, Lucy(6.0), ISO, skin=1.0)
    state = init_state(x, v, force)
    k = 100
    for _ in range(k):
        state = verlet_step(state, 0.05, force)
    assert np.abs(state.x - x).max() > 0.5  # it went somewhere
    state = State(x=state.x, v=-state.v, t=state.t)
    for _ in range(k):
        state = verlet_step(state, 0.05, force)
    assert np.abs(state.x - x).max() < 1e-10
    assert np.abs(state.v + v).max() < 1e-10


def _integrate(name, x, v, box, eos, dt, T):
    force = SpamForce(box, Lucy(6.0), eos, skin=1.0)
    state = init_state(x, v, force)
    for _ in range(int(round(T / dt))):
        state = INTEGRATORS[name](state, dt, force)
    return state


def _order(name, x, v, box, eos, dts, T, dt_ref):
    ref = _integrate("rk4", x, v, box, eos, dt_ref, T)
    errs = [np.abs(_integrate(name, x, v, box, eos, dt, T).x - ref.x).max() for dt in dts]
    return np.polyfit(np.log(dts), np.log(errs), 1)[0], errs


@pytest.mark.parametrize("eos", [ISO, POLY], ids=["isomorphic", "polytrope"])
def test_rk4_fourth_order(eos):
    """Order of RK4 from a dt sweep at T = 1 (measured 3.97 isomorphic, 3.98 polytrope).

    The system is a compact cluster whose pairs all stay inside the kernel range: the Lucy force
    ~ (h - r)^2 is only C^1 at r = h, and every cutoff crossing adds an O(dt^3) local velocity
    error, so in a dense fluid the observed RK4 order falls to ~3 at small dt.
    """
    rng = np.random.default_rng(6)
    x = disordered(5, None, 0.1, rng, spacing=0.8, origin=(8.0, 8.0))
    v = 0.1 * rng.standard_normal(x.shape)
    box = np.array([20.0, 20.0])
    order, errs = _order("rk4", x, v, box, eos, [0.2, 0.1, 0.05, 0.025], 1.0, 0.2 / 64)
    end = _integrate("rk4", x, v, box, eos, 0.2 / 64, 1.0).x
    d = np.sqrt(((end[:, None] - end[None]) ** 2).sum(-1))
    assert d.max() < 6.0  # premise: no pair left the kernel range
    assert min(errs) > 1e-12  # above round-off
    assert 3.5 < order < 4.5


def test_verlet_second_order_in_dense_fluid():
    """Order of velocity Verlet from a dt sweep at T = 1, in the expanding block (measured 2.000)."""
    rng = np.random.default_rng(1)
    x, v, box = expanding_block(rng)
    order, errs = _order("verlet", x, v, box, ISO, [0.1, 0.05, 0.025, 0.0125], 1.0, 0.0025)
    assert 1.8 < order < 2.2


def test_integrator_bookkeeping():
    rng = np.random.default_rng(10)
    x, v, box = expanding_block(rng, n=8, box=16.0)
    force = SpamForce(box, Lucy(6.0), ISO)
    s0 = init_state(x, v)
    assert s0.a is None
    s1 = verlet_step(s0, 0.01, force)
    assert force.n_calls == 2 and s1.step == 1 and s1.t == pytest.approx(0.01)
    s2 = rk4_step(s1, 0.01, force)
    assert force.n_calls == 6 and s2.step == 2  # 3 stages + the cached end-point acceleration
    np.testing.assert_array_equal(s2.a, spam_accelerations(s2.x, box, Lucy(6.0), ISO)[0])
    # inputs are not modified
    np.testing.assert_array_equal(s0.x, x)
    assert set(INTEGRATORS) == {"verlet", "rk4"}


# --------------------------------------------------------------------------------------------------
# driver


def test_run_writes_frames_and_records_energies():
    rng = np.random.default_rng(14)
    x, v, box = expanding_block(rng, n=8, box=16.0)
    x[0] = (-1e-17, 3.0)  # wraps onto the box edge in floating point
    x[1] += box  # outside the box
    fh = io.StringIO()
    seen = []
    state, rec = run(x, v, box, Lucy(6.0), ISO, 0.05, 10, 4, dump=fh, progress=lambda s, n: seen.append((s, n)))
    text = fh.getvalue()
    assert text.count("ITEM: TIMESTEP") == 3
    assert seen == [(0, 10), (4, 10), (8, 10)]
    np.testing.assert_array_equal(rec.dump_steps, [0, 4, 8])
    np.testing.assert_allclose(rec.times, [0.0, 0.2, 0.4])
    assert rec.steps == 10 and state.step == 10 and rec.wall_time > 0
    lines = text.splitlines()
    n = len(x)
    first = np.array([ln.split() for ln in lines[9 : 9 + n]], dtype=float)
    assert np.all(first[:, 1:3] >= 0) and np.all(first[:, 1:3] < box)
    np.testing.assert_allclose(first[:, 4:6], v, rtol=0, atol=0)
    e0 = spam_energy(x, v, box, Lucy(6.0), ISO)
    assert rec.internal[0] == pytest.approx(e0.internal, rel=1e-13)
    assert rec.kinetic[0] == pytest.approx(e0.kinetic, rel=1e-13)
    # the run is the same as stepping by hand
    force = SpamForce(box, Lucy(6.0), ISO)
    s = init_state(x, v, force)
    for _ in range(10):
        s = verlet_step(s, 0.05, force)
    np.testing.assert_array_equal(s.x, state.x)


@pytest.mark.parametrize(
    "kwargs, name",
    [
        ({"dt": 0.0}, "dt"),
        ({"dt": -0.1}, "dt"),
        ({"dt": float("nan")}, "dt"),
        ({"dt": float("inf")}, "dt"),
        ({"steps": -1}, "steps"),
        ({"steps": 2.5}, "steps"),
        ({"steps": True}, "steps"),
        ({"dump_every": 0}, "dump_every"),
        ({"integrator": "euler"}, "integrator"),
        ({"m": 0.0}, "m"),
        ({"skin": -1.0}, "skin"),
    ],
)
def test_run_validates_inputs(kwargs, name):
    rng = np.random.default_rng(15)
    x, v, box = expanding_block(rng, n=6, box=14.0)
    args = dict(dt=0.05, steps=2, dump_every=1)
    args.update(kwargs)
    with pytest.raises(ParameterError) as err:
        run(x, v, box, Lucy(6.0), ISO, **args)
    assert err.value.name == name
    if name == "integrator":
        assert "'rk4'" in str(err.value) and "'verlet'" in str(err.value)


def test_run_rejects_bad_arrays_and_accepts_numpy_ints():
    rng = np.random.default_rng(16)
    x, v, box = expanding_block(rng, n=6, box=14.0)
    with pytest.raises(ParameterError):
        run(x, v[:-1], box, Lucy(6.0), ISO, 0.05, 1, 1)
    bad = x.copy()
    bad[0, 0] = np.nan
    with pytest.raises(ParameterError):
        run(bad, v, box, Lucy(6.0), ISO, 0.05, 1, 1)
    with pytest.raises(ParameterError) as err:
        run(x, v, (14.0, -1.0), Lucy(6.0), ISO, 0.05, 1, 1)
    assert err.value.name == "box"
    state, rec = run(x, v, box, Lucy(6.0), ISO, 0.05, np.int64(3), np.int32(1), integrator="rk4")
    assert state.step == 3 and len(rec.dump_steps) == 4
    state, rec = run(x, v, box, Lucy(6.0), ISO, 0.05, 0, 5)
    np.testing.assert_array_equal(state.x, x)
    assert len(rec.dump_steps) == 1


def test_energy_guard_stops_an_unstable_numpy_run():
    """The numpy engine's guard names the step where the energy error passes the threshold, at the
    same step as LAMMPS's (tests/test_lammps_engine.py: step 4 at dt = 3.2, side 16)."""
    from pyspam.errors import InstabilityError
    from pyspam.scenes import FreeExpansion

    scene = FreeExpansion(side=16)
    st = scene.initial_state()
    with pytest.raises(InstabilityError) as err:
        run(st.x - st.box_lo, st.v, st.box, scene.kernel, IsomorphicIdealGas(), 3.2, 20, 4,
            energy_threshold=1e-2)
    assert err.value.step == 4 and "try --dt 0.2" in str(err.value)


def test_hexagonal_cell_forces_equal_lammps_triclinic_box(tmp_path):
    """The numpy engine's tilted cell (sheared images, Verlet list with skin) against LAMMPS's
    triclinic box on a disordered hexagonal-cell state: the same forces to LAMMPS's Lepton
    round-off (an independent evaluation of the exact Lucy pair force), and a cached list that
    gives the fresh list's forces bit for bit after the particles move."""
    from pyspam.lammps_engine import lammps_forces
    from pyspam.scenes import FreeExpansion
    from pyspam.space import Box
    from pyspam.pair_spec import LeptonSpec

    scene = FreeExpansion(side=12, cell="hex")
    st = scene.initial_state()
    rng = np.random.default_rng(11)
    cell = Box(st.box, st.tilt)
    x = cell.wrap(st.x - st.box_lo + rng.uniform(-0.4, 0.4, st.x.shape))
    k = scene.kernel
    force = SpamForce(cell, k, IsomorphicIdealGas(), skin=1.0)
    a = force(x)
    f, _, _ = lammps_forces(tmp_path, x + st.box_lo, st.box_lo, st.box_hi, LeptonSpec(k),
                            tilt=st.tilt)
    scale = np.max(np.abs(f))
    assert scale > 1e-3  # a disordered state: real forces
    assert np.max(np.abs(a - f)) < 1e-10 * scale
    moved = x + rng.uniform(-0.2, 0.2, x.shape)  # within half the skin: the cached list serves
    builds = force.n_builds
    a_cached = force(moved)
    assert force.n_builds == builds
    fresh = SpamForce(cell, k, IsomorphicIdealGas(), skin=1.0)
    np.testing.assert_array_equal(a_cached, fresh(moved))
