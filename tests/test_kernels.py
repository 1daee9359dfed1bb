import math

import numpy as np
import pytest

from pyspam.errors import ParameterError
from pyspam.kernels import Lucy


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
