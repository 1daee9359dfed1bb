"""Tests of pyspam.eos: values, thermodynamic consistency (de/drho = P/rho^2), validation."""

import dataclasses

import numpy as np
import pytest

from pyspam.eos import EquationOfState, IsomorphicIdealGas, Polytrope
from pyspam.errors import ParameterError

RHO = np.array([[0.2, 0.5, 1.0], [1.7, 3.0, 10.0]])


def test_isomorphic_values_default_units():
    eos = IsomorphicIdealGas()
    assert eos.pressure(2.0) == pytest.approx(2.0)  # D^2 rho^2 / 2m = 4/2
    assert eos.energy_per_mass(2.0) == pytest.approx(1.0)  # D^2 rho / 2m
    np.testing.assert_allclose(eos.p_over_rho2(RHO), np.full(RHO.shape, 0.5), rtol=0, atol=0)


def test_isomorphic_values_general_D_m():
    eos = IsomorphicIdealGas(D=1.5, m=2.0)
    k = 1.5**2 / (2 * 2.0)
    np.testing.assert_allclose(eos.pressure(RHO), k * RHO**2, rtol=1e-15)
    np.testing.assert_allclose(eos.energy_per_mass(RHO), k * RHO, rtol=1e-15)
    np.testing.assert_allclose(eos.p_over_rho2(RHO), eos.pressure(RHO) / RHO**2, rtol=1e-15)
    # the paper's P = rho e for this gas (Sec. III)
    np.testing.assert_allclose(eos.pressure(RHO), RHO * eos.energy_per_mass(RHO), rtol=1e-15)


@pytest.mark.parametrize("shape", [(), (5,), (3, 4)])
def test_p_over_rho2_keeps_shape(shape):
    rho = np.full(shape, 1.3)
    for eos in (IsomorphicIdealGas(), Polytrope(0.7, 1.4), Polytrope(0.7, 2.0)):
        out = np.asarray(eos.p_over_rho2(rho))
        assert out.shape == shape
        assert out.dtype == np.float64


@pytest.mark.parametrize(
    "eos",
    [IsomorphicIdealGas(), IsomorphicIdealGas(D=0.8, m=3.0), Polytrope(0.5, 1.4), Polytrope(2.0, 3.0), Polytrope(1.0, 1.0)],
    ids=repr,
)
def test_energy_is_isentropic_integral_of_p_over_rho2(eos):
    """de/drho = P/rho^2 (the condition under which SPAM conserves E + K), by central differences."""
    rho = np.linspace(0.2, 4.0, 25)
    eps = 1e-5
    dedrho = (eos.energy_per_mass(rho + eps) - eos.energy_per_mass(rho - eps)) / (2 * eps)
    np.testing.assert_allclose(dedrho, eos.p_over_rho2(rho), rtol=1e-8)
    np.testing.assert_allclose(eos.p_over_rho2(rho), eos.pressure(rho) / rho**2, rtol=1e-14)


def test_polytrope_gamma2_equals_isomorphic():
    iso = IsomorphicIdealGas(D=1.3, m=0.9)
    poly = iso.as_polytrope()
    assert poly == Polytrope(K=1.3**2 / 1.8, gamma=2.0)
    for f in ("pressure", "p_over_rho2", "energy_per_mass"):
        np.testing.assert_allclose(getattr(poly, f)(RHO), getattr(iso, f)(RHO), rtol=1e-15)


def test_polytrope_values():
    eos = Polytrope(K=0.5, gamma=1.4)
    np.testing.assert_allclose(eos.pressure(RHO), 0.5 * RHO**1.4, rtol=1e-15)
    np.testing.assert_allclose(eos.energy_per_mass(RHO), 0.5 * RHO**0.4 / 0.4, rtol=1e-15)
    # gamma != 2 really depends on rho (what the SPAM-form tests rely on)
    assert np.ptp(eos.p_over_rho2(RHO)) > 0.1


@pytest.mark.parametrize(
    "make, name",
    [
        (lambda: IsomorphicIdealGas(D=0.0), "D"),
        (lambda: IsomorphicIdealGas(D=-1.0), "D"),
        (lambda: IsomorphicIdealGas(m=float("nan")), "m"),
        (lambda: IsomorphicIdealGas(m="heavy"), "m"),
        (lambda: Polytrope(K=0.0, gamma=2.0), "K"),
        (lambda: Polytrope(K=1.0, gamma=-1.0), "gamma"),
        (lambda: Polytrope(K=1.0, gamma=float("inf")), "gamma"),
    ],
)
def test_invalid_parameters_raise(make, name):
    with pytest.raises(ParameterError) as err:
        make()
    assert err.value.name == name


def test_frozen_and_base_class():
    eos = IsomorphicIdealGas()
    with pytest.raises(dataclasses.FrozenInstanceError):
        eos.D = 2.0
    assert isinstance(eos, EquationOfState)
    assert isinstance(Polytrope(1.0, 2.0), EquationOfState)
    assert hash(Polytrope(1.0, 2.0)) == hash(Polytrope(1.0, 2.0))


@pytest.mark.parametrize("name, gamma, dim", [("ideal", None, 2), ("ideal", None, 3),
                                              ("polytrope", 1.4, 2), ("isothermal", None, 2)])
def test_named_gases_sound_speed_and_range(name, gamma, dim):
    """make_eos: c^2 = dP/drho (central differences), c = 1 at rho0 = 1, u' = P/rho^2; the ideal
    gas is gamma = 1 + 2/d (the paper's gas in 2D); every positive density is in range."""
    from pyspam.eos import make_eos

    eos = make_eos(name, dim=dim, gamma=gamma)
    rho = np.linspace(0.2, 3.0, 15)
    eps = 1e-6
    dp = (eos.pressure(rho + eps) - eos.pressure(rho - eps)) / (2 * eps)
    np.testing.assert_allclose(eos.sound_speed(rho) ** 2, dp, rtol=1e-7)
    assert float(eos.sound_speed(1.0)) == pytest.approx(1.0, rel=1e-14)
    assert eos.density_range == (0.0, float("inf"))
    if name == "ideal":
        assert eos.ideal_gas_dim == dim
        assert isinstance(eos, IsomorphicIdealGas) == (dim == 2)
    else:
        assert eos.ideal_gas_dim is None
