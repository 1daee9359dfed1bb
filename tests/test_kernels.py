import math

import numpy as np
import pytest

from pyspam.errors import ParameterError
from pyspam.kernels import Lucy, lucy_weight


@pytest.mark.parametrize("h", [1.5, 3.0, 6.0, 12.0])
def test_normalisation_both_forms(h):
    """int 2 pi r w dr = 1 and int -pi r^2 w' dr = 1 (paper Secs. II-III)."""
    k = Lucy(h)
    r = np.linspace(0.0, h, 200001)
    assert np.trapezoid(2 * math.pi * r * k.w(r), r) == pytest.approx(1.0, abs=1e-9)
    assert np.trapezoid(-math.pi * r**2 * k.dwdr(r), r) == pytest.approx(1.0, abs=1e-9)


def test_values_and_support():
    k = Lucy(6.0)
    assert k.w0 == pytest.approx(5 / (math.pi * 36))
    assert k.w(0.0) == pytest.approx(k.w0)
    assert k.w(6.0) == 0.0 and k.w(7.5) == 0.0 and k.dwdr(6.0) == 0.0
    assert k.w(3.0) == pytest.approx(k.w0 * 2.5 * 0.125)


def test_derivative_matches_finite_difference():
    k = Lucy(6.0)
    r = np.linspace(0.01, 5.99, 500)
    eps = 1e-6
    fd = (k.w(r + eps) - k.w(r - eps)) / (2 * eps)
    np.testing.assert_allclose(k.dwdr(r), fd, rtol=0, atol=1e-10)


def test_force_form_finite_at_zero():
    k = Lucy(6.0)
    assert k.f_over_r(0.0) == pytest.approx(60 / (math.pi * 6.0**4))
    assert k.dwdr(0.0) == 0.0
    assert np.all(np.isfinite(k.f_over_r(np.array([0.0, 1e-300, 3.0]))))


@pytest.mark.parametrize("bad", [0.0, -1.0, math.nan, math.inf, "six"])
def test_bad_h(bad):
    with pytest.raises(ParameterError, match="^h must be a finite number > 0"):
        Lucy(bad)


@pytest.mark.parametrize("dim", [1, 2, 3])
@pytest.mark.parametrize("h", [2.0, 6.0])
def test_normalisation_in_each_dimension(dim, h):
    """int w d^d r = 1 with the measure of a d-ball shell (2, 2 pi r, 4 pi r^2): an oracle that
    does not use the normalisation constant; and w(0) = 5/(4h), 5/(pi h^2), 105/(16 pi h^3)."""
    k = Lucy(h, dim)
    r = np.linspace(0.0, h, 200001)
    shell = {1: 2.0 + 0.0 * r, 2: 2 * math.pi * r, 3: 4 * math.pi * r**2}[dim]
    assert np.trapezoid(shell * k.w(r), r) == pytest.approx(1.0, abs=1e-9)
    expected = {1: 5 / (4 * h), 2: 5 / (math.pi * h**2), 3: 105 / (16 * math.pi * h**3)}[dim]
    assert k.w0 == pytest.approx(expected, rel=1e-15)
    assert k.fr0 == pytest.approx(12 * k.w0 / h**2, rel=1e-14)


@pytest.mark.parametrize("dim", [1, 2, 3])
def test_derivatives_by_finite_differences_and_smooth_at_h(dim):
    """w' and w'' against central differences; w, w', w'' vanish at h (only w''' jumps)."""
    k = Lucy(6.0, dim)
    r = np.linspace(0.01, 5.99, 500)
    eps = 1e-5
    np.testing.assert_allclose(k.dwdr(r), (k.w(r + eps) - k.w(r - eps)) / (2 * eps),
                               rtol=0, atol=1e-9 * k.w0)
    np.testing.assert_allclose(k.d2wdr2(r), (k.dwdr(r + eps) - k.dwdr(r - eps)) / (2 * eps),
                               rtol=0, atol=1e-9 * k.w0)
    assert k.w(6.0) == k.dwdr(6.0) == k.d2wdr2(6.0) == 0.0
    assert k.d2wdr2(0.0) == pytest.approx(-k.fr0)


def test_compiled_weight_is_the_same_formula():
    """lucy_weight (the scalar form pyspam.fastsum compiles) equals Lucy.w to an ulp."""
    k = Lucy(6.0)
    r = np.linspace(0.0, 6.0, 1001)
    scalar = np.array([lucy_weight(k.w0, x / 6.0) for x in r])
    np.testing.assert_allclose(scalar, k.w(r), rtol=4e-16, atol=1e-300)


@pytest.mark.parametrize("bad", [0, 4, 2.5, True, "2"])
def test_bad_dim(bad):
    with pytest.raises(ParameterError, match="^dim must be 1, 2 or 3"):
        Lucy(6.0, bad)
