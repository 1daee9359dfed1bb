"""Equations of state for the smooth-particle equations of motion.

Hoover and Posch, Sec. II, use the special polytropic ("isomorphic") ideal gas

.. math::

    P = \\frac{D^2}{2m}\\,\\rho^2, \\qquad e = \\frac{D^2}{2m}\\,\\rho ,

for which the smooth-particle forces are exactly the forces of the pair potential
:math:`\\phi(r) = m D^2 w(r)`, so SPAM and molecular dynamics give identical trajectories.

An equation of state here is barotropic, :math:`P = P(\\rho)`, and supplies three functions of the
mass density :math:`\\rho` (mass per area, 2D):

``pressure(rho)``
    :math:`P(\\rho)`, force per length (2D pressure).
``p_over_rho2(rho)``
    :math:`P/\\rho^2`, the combination that enters the SPAM equation of motion (paper Sec. II).
``energy_per_mass(rho)``
    :math:`e(\\rho) = \\int^\\rho P(\\rho')/\\rho'^2\\, d\\rho'`, the isentropic internal energy per unit
    mass. With this choice :math:`m \\sum_i (e_i + v_i^2/2)` is conserved exactly by the SPAM equations
    of motion (paper Sec. II), and the SPAM acceleration is :math:`-\\nabla_i \\sum_k e(\\rho_k)`.

A new equation of state is a frozen dataclass subclassing :class:`EquationOfState` that implements
:meth:`~EquationOfState.pressure` and :meth:`~EquationOfState.energy_per_mass` (and, for speed,
:meth:`~EquationOfState.p_over_rho2`). :class:`Polytrope` (:math:`P = K\\rho^\\gamma`) is the
general polytrope; :class:`IsomorphicIdealGas` is its :math:`\\gamma = 2`, :math:`K = D^2/2m` case.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .kernels import check_positive

__all__ = ["EquationOfState", "IsomorphicIdealGas", "Polytrope"]


class EquationOfState:
    """Base class of barotropic equations of state :math:`P(\\rho)`.

    Subclasses implement :meth:`pressure` and :meth:`energy_per_mass`; :meth:`p_over_rho2` has a
    generic default ``pressure(rho) / rho**2``.
    """

    def pressure(self, rho):
        """Pressure :math:`P(\\rho)`.

        Parameters
        ----------
        rho : array_like
            Mass density, mass per area (> 0).

        Returns
        -------
        ndarray
            Pressure, shape of ``rho``, force per length.
        """
        raise NotImplementedError

    def p_over_rho2(self, rho):
        """:math:`P/\\rho^2`, the factor in the SPAM equation of motion.

        Parameters
        ----------
        rho : array_like
            Mass density, mass per area (> 0).

        Returns
        -------
        ndarray
            :math:`P/\\rho^2`, shape of ``rho``, units of energy per mass times area per mass.
        """
        rho = np.asarray(rho, dtype=np.float64)
        return self.pressure(rho) / (rho * rho)

    def energy_per_mass(self, rho):
        """Isentropic internal energy per unit mass :math:`e(\\rho)`, :math:`de/d\\rho = P/\\rho^2`.

        Parameters
        ----------
        rho : array_like
            Mass density, mass per area (> 0).

        Returns
        -------
        ndarray
            Internal energy per unit mass, shape of ``rho``.
        """
        raise NotImplementedError


@dataclass(frozen=True)
class Polytrope(EquationOfState):
    """General polytrope :math:`P = K \\rho^\\gamma`.

    Parameters
    ----------
    K : float
        Polytropic constant (finite, > 0), units of pressure / density**gamma.
    gamma : float
        Polytropic exponent (finite, > 0). ``gamma = 1`` is the isothermal gas, whose energy
        :math:`e = K \\ln \\rho` is defined up to an additive constant (zero at :math:`\\rho = 1`).

    Notes
    -----
    :math:`e(\\rho) = K \\rho^{\\gamma - 1} / (\\gamma - 1)` for :math:`\\gamma \\neq 1`, the integration
    constant chosen so that :math:`e(0) = 0` for :math:`\\gamma > 1`.
    """

    K: float
    gamma: float

    def __post_init__(self):
        object.__setattr__(self, "K", check_positive("K", self.K))
        object.__setattr__(self, "gamma", check_positive("gamma", self.gamma))

    def pressure(self, rho):
        """:math:`K \\rho^\\gamma`, shape of ``rho``."""
        rho = np.asarray(rho, dtype=np.float64)
        return self.K * rho**self.gamma

    def p_over_rho2(self, rho):
        """:math:`K \\rho^{\\gamma - 2}`, shape of ``rho``."""
        rho = np.asarray(rho, dtype=np.float64)
        if self.gamma == 2.0:
            return np.full(rho.shape, self.K)
        return self.K * rho ** (self.gamma - 2.0)

    def energy_per_mass(self, rho):
        """:math:`K \\rho^{\\gamma-1}/(\\gamma-1)` (or :math:`K \\ln\\rho` for gamma = 1), shape of ``rho``."""
        rho = np.asarray(rho, dtype=np.float64)
        if self.gamma == 1.0:
            return self.K * np.log(rho)
        return self.K * rho ** (self.gamma - 1.0) / (self.gamma - 1.0)


@dataclass(frozen=True)
class IsomorphicIdealGas(EquationOfState):
    """The paper's two-dimensional ideal gas :math:`P = (D^2/2m)\\rho^2` (Hoover & Posch, Sec. II).

    With this equation of state the SPAM forces equal those of the pair potential
    :math:`\\phi = m D^2 w`, and :math:`E = P V = N k T` in 2D.

    Parameters
    ----------
    D : float
        Constitutive constant (finite, > 0), units length^2 / time (a diffusion coefficient in 2D).
    m : float
        Particle mass (finite, > 0).
    """

    D: float = 1.0
    m: float = 1.0

    def __post_init__(self):
        object.__setattr__(self, "D", check_positive("D", self.D))
        object.__setattr__(self, "m", check_positive("m", self.m))

    @property
    def K(self) -> float:
        """Polytropic constant :math:`D^2/(2m)`."""
        return self.D * self.D / (2.0 * self.m)

    @property
    def gamma(self) -> float:
        """Polytropic exponent, 2."""
        return 2.0

    def pressure(self, rho):
        """:math:`D^2 \\rho^2 / (2m)`, shape of ``rho``."""
        rho = np.asarray(rho, dtype=np.float64)
        return self.K * rho * rho

    def p_over_rho2(self, rho):
        """The constant :math:`D^2/(2m)`, as an array of the shape of ``rho``."""
        return np.full(np.shape(rho), self.K, dtype=np.float64)

    def energy_per_mass(self, rho):
        """:math:`D^2 \\rho / (2m)`, shape of ``rho``."""
        rho = np.asarray(rho, dtype=np.float64)
        return self.K * rho

    def as_polytrope(self) -> Polytrope:
        """The same equation of state as a :class:`Polytrope` (K = D^2/2m, gamma = 2)."""
        return Polytrope(K=self.K, gamma=2.0)
