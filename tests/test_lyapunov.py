"""Tangent dynamics and Lyapunov spectra of the Lucy pair potential (issue 16, first part)."""

import numpy as np
import pytest

from pyspam import numpy_engine as ne
from pyspam.eos import IsomorphicIdealGas
from pyspam.kernels import Lucy
from pyspam.lyapunov import (Tangent, TangentMap, hessian_product, pair_hessian, random_basis,
                             spectrum, verlet_tangent_step)
from pyspam.scenes import square_lattice, thermal_velocities
from pyspam.spam import SpamForce, spam_accelerations

K = Lucy(3.0)
BOX = np.full(2, 8.0)


def _state(n_side=8, spacing=1.0, seed=2):
    rng = np.random.default_rng(seed)
    x = square_lattice(n_side, spacing, 0.5) + rng.uniform(-0.3, 0.3, (n_side**2, 2))
    return x % BOX, thermal_velocities(n_side**2, seed, 0.3 * n_side**2)


def test_hessian_is_minus_the_acceleration_jacobian():
    """H dx = -m (a(x + eps dx) - a(x - eps dx)) / (2 eps), the SPAM accelerations of the numpy
    engine differentiated by central differences (an oracle that does not use the Hessian code);
    H is symmetric and annihilates a uniform translation."""
    x, _ = _state()
    rng = np.random.default_rng(5)
    dx = rng.standard_normal((len(x), 2, 1))
    eps = 1e-6
    ap, _ = spam_accelerations(x + eps * dx[:, :, 0], BOX, K, IsomorphicIdealGas())
    am, _ = spam_accelerations(x - eps * dx[:, :, 0], BOX, K, IsomorphicIdealGas())
    hv = hessian_product(x, BOX, K, dx)[:, :, 0]
    np.testing.assert_allclose(-hv, (ap - am) / (2 * eps), atol=1e-8 * np.max(np.abs(hv)))
    hess = pair_hessian(x, BOX, K)
    assert abs(hess - hess.T).max() < 1e-14
    shift = np.tile([1.0, 0.0], len(x))
    assert np.max(np.abs(hess @ shift)) < 1e-13


def test_tangent_map_is_the_linearised_verlet_step():
    """One tangent vector carried 50 steps by the tangent map equals the central difference of
    two velocity-Verlet trajectories started eps apart along it (the numpy engine's own steps)."""
    x, v = _state()
    rng = np.random.default_rng(9)
    d0 = rng.standard_normal((len(x), 2))
    d0 /= np.linalg.norm(d0)
    eps, steps = 1e-6, 50
    ends = []
    for sgn in (1, -1):
        X, V = ne.sample_trajectory(x + sgn * eps * d0, v, BOX, K, dt=0.05, every=steps,
                                    samples=2)
        ends.append(X[-1])
    fd = (ends[0] - ends[1]) / (2 * eps)
    # the tangent map by hand, as spectrum() applies it (no QR)
    force = ne.SpamForce(BOX, K, IsomorphicIdealGas())
    st = ne.init_state(x, v, force)
    dx, dv = d0[:, :, None].copy(), np.zeros((len(x), 2, 1))
    jdx = -hessian_product(st.x, BOX, K, dx)
    for _ in range(steps):
        dvh = dv + 0.025 * jdx
        dx = dx + 0.05 * dvh
        st = ne.verlet_step(st, 0.05, force)
        jdx = -hessian_product(st.x, BOX, K, dx)
        dv = dvh + 0.025 * jdx
    np.testing.assert_allclose(dx[:, :, 0], fd, atol=1e-6 * np.max(np.abs(fd)))
    assert np.max(np.abs(fd - d0)) > 1e-3  # the vector did change: not a trivial check


def test_full_spectrum_is_symplectic_and_chaotic():
    """The full spectrum of N = 64 (h = 3): every QR step's sum of ln R_ii is zero to round-off
    (the map is symplectic), so the exponents sum to zero; the largest is positive (chaos); the
    time averages come in conjugate pairs lambda_i + lambda_(2dN+1-i) ~ 0 (to the short run's
    convergence), and a handful of exponents are near zero (momentum, translation, energy)."""
    x, v = _state()
    res = spectrum(x, v, BOX, K, dt=0.05, steps=200, qr_every=5)
    e = np.sort(res["exponents"])[::-1]
    assert len(e) == 4 * 64
    assert res["sum_per_qr"] < 1e-12
    assert abs(e.sum()) < 1e-12
    assert e[0] > 0.1
    assert np.max(np.abs(e[:20] + e[::-1][:20])) < 0.05
    assert np.count_nonzero(np.abs(e) < 0.05) >= 4
    assert res["local"].shape == (40, 256)


def test_partial_spectrum_and_bad_input():
    x, v = _state()
    res = spectrum(x, v, BOX, K, dt=0.05, steps=20, n_vectors=8, qr_every=10)
    assert res["exponents"].shape == (8,) and np.isnan(res["sum_per_qr"])
    from pyspam.errors import ParameterError

    with pytest.raises(ParameterError, match="n_vectors must be an integer in"):
        spectrum(x, v, BOX, K, dt=0.05, steps=20, n_vectors=0)


# --- the checks of issue 16 -------------------------------------------------------------------


@pytest.mark.parametrize("r, h", [(1e-4, 3.0), (0.7, 3.0), (3.0 - 1e-3, 3.0), (6.0 - 2e-3, 6.0)])
def test_hessian_near_coincidence_and_cutoff(r, h):
    """Two particles at r (near 0, in between, just inside h): H against central differences of
    the SPAM accelerations in every direction. K is continuous at r = 0 and r = h (Lucy's w, w',
    w'' vanish at h), so the Hessian holds there too."""
    kern = Lucy(h)
    box = np.full(2, 4 * h)
    x = np.array([[h, h], [h + r * 0.6, h + r * 0.8]])
    hess = pair_hessian(x, box, kern).toarray()
    eps = min(1e-6, r / 100)
    fd = np.zeros((4, 4))
    for c in range(4):
        e = np.zeros(4)
        e[c] = eps
        ap, _ = spam_accelerations(x + e.reshape(2, 2), box, kern, IsomorphicIdealGas())
        am, _ = spam_accelerations(x - e.reshape(2, 2), box, kern, IsomorphicIdealGas())
        fd[:, c] = -(ap - am).ravel() / (2 * eps)
    scale = np.max(np.abs(hess))
    assert scale > 0
    np.testing.assert_allclose(hess, fd, atol=1e-6 * scale)


def _tangent(x, v, box=BOX, kern=K, k=1, seed=0):
    force = SpamForce(box, kern, IsomorphicIdealGas())
    dx, dv = random_basis(len(x), 2, k, seed)
    return Tangent(ne.init_state(x, v, force), dx, dv), force, TangentMap(force, box, kern)


def test_translation_and_momentum_are_exact_zero_modes():
    """The four exact zero modes of the periodic box: a uniform translation (dx = e, dv = 0) is
    carried unchanged by the tangent map, a uniform velocity change (dx = 0, dv = e) grows only
    linearly, dx(t) = t e (both since H annihilates uniform shifts). Together with the flow
    direction (v, a), carried along with the flow, and its symplectic partner (the energy), these
    are the six exponents that vanish; the spectrum tests below see them."""
    x, v = _state()
    tan, force, jac = _tangent(x, v, k=4)
    e = np.zeros((len(x), 2, 4))
    e[:, 0, 0] = e[:, 1, 1] = e[:, 0, 2] = e[:, 1, 3] = 1.0 / np.sqrt(len(x))
    dx = np.where(np.arange(4) < 2, e, 0.0)
    dv = np.where(np.arange(4) >= 2, e, 0.0)
    tan = Tangent(tan.state, dx, dv)
    for _ in range(200):
        tan = verlet_tangent_step(tan, 0.05, force, jac)
    t = 200 * 0.05
    scale = 1.0 / np.sqrt(len(x))
    np.testing.assert_allclose(tan.dx[:, :, :2], e[:, :, :2], atol=1e-12 * scale)
    np.testing.assert_allclose(tan.dv[:, :, :2], 0.0, atol=1e-12 * scale)
    np.testing.assert_allclose(tan.dx[:, :, 2:], t * e[:, :, 2:], atol=1e-10 * scale)
    np.testing.assert_allclose(tan.dv[:, :, 2:], e[:, :, 2:], atol=1e-12 * scale)


def test_flow_direction_is_carried_along_the_flow():
    """The tangent vector (v, a) at t = 0 is (v, a) at t, to the integrator's O(dt^2) per step
    (which the chaos amplifies, as any perturbation): equal to 0.5% at t = 5, and its length stays
    that of the flow vector to 1% to t = 20: no growth, a vanishing exponent."""
    x, v = _state()
    tan, force, jac = _tangent(x, v)
    st0 = tan.state
    tan = Tangent(st0, st0.v[:, :, None].copy(), st0.a[:, :, None].copy())
    for step in range(1, 401):
        tan = verlet_tangent_step(tan, 0.05, force, jac)
        flow = np.concatenate([tan.state.v.ravel(), tan.state.a.ravel()])
        carried = np.concatenate([tan.dx.ravel(), tan.dv.ravel()])
        if step == 100:
            assert np.linalg.norm(carried - flow) < 5e-3 * np.linalg.norm(flow)
        assert abs(np.linalg.norm(carried) / np.linalg.norm(flow) - 1.0) < 0.01


def test_qr_interval_changes_nothing():
    """Re-orthonormalising every step or every 10 gives the same exponents: the product of the
    intervals' R factors is the R of the whole product (up to round-off)."""
    x, v = _state()
    a = spectrum(x, v, BOX, K, dt=0.05, steps=200, qr_every=1, n_vectors=16)
    b = spectrum(x, v, BOX, K, dt=0.05, steps=200, qr_every=10, n_vectors=16)
    np.testing.assert_allclose(a["exponents"], b["exponents"], atol=1e-9)


def test_a_partial_spectrum_is_the_beginning_of_the_full_one():
    """The first j vectors never see the later ones (Gram-Schmidt order, and random_basis draws
    them first): --vectors ks is the first 2N exponents of --vectors full, to round-off."""
    x, v = _state()
    full = spectrum(x, v, BOX, K, dt=0.05, steps=100, qr_every=5)
    ks = spectrum(x, v, BOX, K, dt=0.05, steps=100, qr_every=5, n_vectors=128)
    np.testing.assert_allclose(ks["exponents"], full["exponents"][:128], atol=1e-10)
    np.testing.assert_allclose(ks["local"], full["local"][:, :128], atol=1e-9)


def _verlet_and_rk4_errors(x, v, box):
    """Errors of the exponents of 8 vectors over t = 2 (one QR at the end) by Verlet at dt = 0.05
    and 0.025 and by RK4 at 0.05, against the RK4 variational equations at dt = 0.05/8; and the
    reference's size."""
    def expo(integ, dt):
        steps = int(round(2.0 / dt))
        return spectrum(x, v, box, K, dt=dt, steps=steps, qr_every=steps, n_vectors=8,
                        integrator=integ)["exponents"]

    ref = expo("rk4", 0.05 / 8)
    return (*(np.max(np.abs(expo(i, dt) - ref)) for i, dt in
              (("verlet", 0.05), ("verlet", 0.025), ("rk4", 0.05))), np.max(np.abs(ref)))


def test_rk4_variational_equations_agree_with_verlet_at_second_order():
    """Verlet's error falls about fourfold per halving of dt (second order; measured 2.8e-5 and
    8.1e-6, ratio 3.4), at dt = 0.025 it is below 1e-3 of the exponents' size, and RK4 at dt beats
    Verlet at dt/2."""
    x, v = _state()
    e1, e2, rk, size = _verlet_and_rk4_errors(x, v, BOX)
    assert 3.0 < e1 / e2 < 5.0, (e1, e2)
    assert e2 < 1e-3 * size
    assert rk < e2


def test_the_leading_vectors_forget_their_initial_basis():
    """Two random tangent bases, 8 vectors over t = 60: the growth rate of the 8-volume they span
    (the sum of the 8 exponents) agrees to 1% (measured: 0.3%; 0.04% at t = 120), although the
    single exponents of this nearly degenerate top of the spectrum still differ by up to 6%; at
    t = 5 the bases' local sums differed by far more."""
    x, v = _state()
    a = spectrum(x, v, BOX, K, dt=0.05, steps=1200, qr_every=10, n_vectors=8, seed=0)
    b = spectrum(x, v, BOX, K, dt=0.05, steps=1200, qr_every=10, n_vectors=8, seed=7)
    sa, sb = a["exponents"].sum(), b["exponents"].sum()
    assert sa > 1.0 and abs(sa - sb) < 0.01 * sa
    early = abs(a["local"][:10].sum(axis=1).mean() - b["local"][:10].sum(axis=1).mean())
    assert early > 5 * abs(sa - sb)


def _two_trajectories(x, v, box, dt=0.05, every=10, blocks=60, d0=1e-8):
    """Benettin's original estimate of the largest exponent: a second trajectory d0 away along
    the first tangent vector of random_basis(seed 0), pulled back to distance d0 every ``every``
    steps; the mean log growth per unit time. Returns it and the tangent map's along the same
    vector over the same time."""
    tan = spectrum(x, v, box, K, dt=dt, steps=every * blocks, qr_every=every, n_vectors=1)
    dx, dv = random_basis(len(x), 2, 1, 0)
    xa, va, xb, vb = x.copy(), v.copy(), x + d0 * dx[:, :, 0], v + d0 * dv[:, :, 0]
    logs = []
    for _ in range(blocks):
        X, V = ne.sample_trajectory(xa, va, box, K, dt=dt, every=every, samples=2)
        Xb, Vb = ne.sample_trajectory(xb, vb, box, K, dt=dt, every=every, samples=2)
        xa, va = X[-1], V[-1]
        sep = np.concatenate([(Xb[-1] - xa).ravel(), (Vb[-1] - va).ravel()])
        dist = np.linalg.norm(sep)
        logs.append(np.log(dist / d0))
        xb = xa + (d0 / dist) * sep[: xa.size].reshape(xa.shape)
        vb = va + (d0 / dist) * sep[xa.size:].reshape(va.shape)
    return np.sum(logs) / (blocks * every * dt), tan["exponents"][0]


def test_largest_exponent_against_two_nearby_trajectories():
    """Two trajectories 1e-8 apart give the tangent map's largest exponent (measured: 0.314571
    both, 1.3e-8 apart relative; the nonlinear terms are O(d0) = 1e-8)."""
    x, v = _state()
    lam_two, lam_tan = _two_trajectories(x, v, BOX)
    assert lam_tan > 0.1
    assert abs(lam_two - lam_tan) < 1e-6 * lam_tan


def test_a_cold_stable_lattice_is_nearly_integrable():
    """The square lattice filling its box is a stable equilibrium at h = 2.5 (the Hessian is
    positive semi-definite there; at h = 3 it is not): with velocities of 1e-5, the motion is
    harmonic, tangent vectors grow at most linearly, and the largest exponent is below ln(T)/T and
    falling with T (measured 0.042 at T = 20, 0.025 at T = 80), against 0.3 in the fluid."""
    kern = Lucy(2.5)
    x = square_lattice(8, 1.0, 0.5)
    assert np.linalg.eigvalsh(pair_hessian(x, BOX, kern).toarray())[0] > -1e-12
    v = thermal_velocities(64, 1, 64 * 1e-10)
    short = spectrum(x, v, BOX, kern, dt=0.05, steps=400, qr_every=10, n_vectors=8)
    long = spectrum(x, v, BOX, kern, dt=0.05, steps=1600, qr_every=10, n_vectors=8)
    t = 1600 * 0.05
    assert long["exponents"][0] < np.log(t) / t
    assert long["exponents"][0] < 0.7 * short["exponents"][0]
    xf, vf = _state()
    fluid = spectrum(xf, vf, BOX, kern, dt=0.05, steps=1600, qr_every=10, n_vectors=1)
    assert long["exponents"][0] < 0.15 * fluid["exponents"][0]


@pytest.mark.slow
def test_six_exponents_vanish_and_the_next_do_not():
    """N = 16 (h = 1.8, a hot uniform fluid): the full spectrum over T = 500 and T = 1000. The six
    central exponents (translation, momentum, time and energy) fall towards zero roughly as 1/T,
    while their neighbours on both sides stay put; the spectrum pairs."""
    rng = np.random.default_rng(2)
    box = np.full(2, 4.0)
    x = (square_lattice(4, 1.0, 0.5) + rng.uniform(-0.3, 0.3, (16, 2))) % box
    v = thermal_velocities(16, 2, 16.0)
    mids = []
    for steps in (25000, 50000):
        e = spectrum(x, v, box, Lucy(1.8), dt=0.02, steps=steps, qr_every=10)["exponents"]
        mids.append((np.max(np.abs(e[29:35])), min(e[28], -e[35])))
        np.testing.assert_allclose(e[:32], -e[::-1][:32], atol=0.02)
    (zero1, next1), (zero2, next2) = mids
    assert zero2 < 0.7 * zero1           # the six fall ...
    assert next2 > 0.8 * next1           # ... their neighbours do not
    assert next2 > 1.8 * zero2


def _state_n(side, seed=2):
    """A uniform fluid of side^2 particles at rho0 in a side x side box (the tests' _state)."""
    rng = np.random.default_rng(seed)
    box = np.full(2, float(side))
    x = (square_lattice(side, 1.0, 0.5) + rng.uniform(-0.3, 0.3, (side**2, 2))) % box
    return x, thermal_velocities(side**2, seed, 0.3 * side**2), box


@pytest.mark.slow
def test_n256_full_spectrum_symplectic_paired_and_the_partial_one_its_beginning():
    """N = 256: the full spectrum (1024 vectors) is symplectic per QR step, sums to zero, pairs,
    and its first 512 exponents are the --vectors ks run's."""
    x, v, box = _state_n(16)
    full = spectrum(x, v, box, K, dt=0.05, steps=200, qr_every=5)
    e = np.sort(full["exponents"])[::-1]
    assert full["sum_per_qr"] < 1e-11 and abs(e.sum()) < 1e-11 and e[0] > 0.1
    assert np.max(np.abs(e[:50] + e[::-1][:50])) < 0.05
    ks = spectrum(x, v, box, K, dt=0.05, steps=200, qr_every=5, n_vectors=512)
    np.testing.assert_allclose(ks["exponents"], full["exponents"][:512], atol=1e-9)


@pytest.mark.slow
def test_n256_qr_interval_basis_and_two_trajectories():
    x, v, box = _state_n(16)
    a = spectrum(x, v, box, K, dt=0.05, steps=400, qr_every=1, n_vectors=16)
    b = spectrum(x, v, box, K, dt=0.05, steps=400, qr_every=10, n_vectors=16)
    np.testing.assert_allclose(a["exponents"], b["exponents"], atol=1e-9)
    c = spectrum(x, v, box, K, dt=0.05, steps=1200, qr_every=10, n_vectors=8, seed=0)
    d = spectrum(x, v, box, K, dt=0.05, steps=1200, qr_every=10, n_vectors=8, seed=7)
    sc, sd = c["exponents"].sum(), d["exponents"].sum()
    assert abs(sc - sd) < 0.01 * sc
    lam_two, lam_tan = _two_trajectories(x, v, box, blocks=40)
    assert abs(lam_two - lam_tan) < 1e-6 * lam_tan


@pytest.mark.slow
def test_n256_rk4_and_verlet_at_second_order():
    x, v, box = _state_n(16)
    e1, e2, rk, size = _verlet_and_rk4_errors(x, v, box)
    assert 3.0 < e1 / e2 < 5.0, (e1, e2)
    assert rk < e2 < 1e-3 * size
