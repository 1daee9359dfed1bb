"""Tangent dynamics and Lyapunov spectra of the Lucy pair potential (issue 16, first part)."""

import numpy as np
import pytest

from pyspam import numpy_engine as ne
from pyspam.eos import IsomorphicIdealGas
from pyspam.kernels import Lucy
from pyspam.lyapunov import hessian_product, pair_hessian, spectrum
from pyspam.scenes import square_lattice, thermal_velocities
from pyspam.spam import spam_accelerations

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
