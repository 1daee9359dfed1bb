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

__all__ = ["EquationOfState", "IsomorphicIdealGas", "Polytrope", "EOS_NAMES", "make_eos"]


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

    def sound_speed(self, rho):
        """Sound speed :math:`c = \\sqrt{dP/d\\rho}`, shape of ``rho``."""
        raise NotImplementedError

    #: the densities where the law holds, (low, high): every positive density for the laws here
    #: (a LAMMPS table narrows it: :class:`pyspam.pair_spec.EamSpec` stops a run that leaves its)
    density_range = (0.0, float("inf"))

    def internal_energy(self, rho, m: float = 1.0) -> float:
        """Total internal energy :math:`m \\sum_i e(\\rho_i)` of particles of mass ``m``."""
        return float(m) * float(np.sum(self.energy_per_mass(rho)))

    @property
    def ideal_gas_dim(self) -> int | None:
        """The dimension d in which this is the isentrope of the monatomic ideal gas
        (:math:`\\gamma = 1 + 2/d`), or None. Only then is the particles' ideal-gas entropy
        :math:`\\ln[(e + \\text{comoving kinetic energy}) / \\rho]` (in d dimensions, with the
        exponent d/2 on the energy) the entropy of the fluid the equation of state describes."""
        gamma = getattr(self, "gamma", None)
        for d in (1, 2, 3):
            if gamma is not None and abs(gamma - (1.0 + 2.0 / d)) < 1e-12:
                return d
        return None

    def describe(self) -> str:
        """One line: the law and its constants."""
        return repr(self)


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

    def sound_speed(self, rho):
        """:math:`\\sqrt{\\gamma K \\rho^{\\gamma - 1}}`, shape of ``rho``."""
        rho = np.asarray(rho, dtype=np.float64)
        return np.sqrt(self.gamma * self.K * rho ** (self.gamma - 1.0))

    def describe(self) -> str:
        if self.gamma == 1.0:
            return f"isothermal P = {self.K:.6g} rho"
        return f"polytrope P = {self.K:.6g} rho^{self.gamma:.6g}"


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

    def sound_speed(self, rho):
        """:math:`D \\sqrt{\\rho/m}` (c^2 = dP/drho = D^2 rho/m), shape of ``rho``."""
        rho = np.asarray(rho, dtype=np.float64)
        return self.D * np.sqrt(rho / self.m)

    def internal_energy(self, rho, m: float = 1.0) -> float:
        """:math:`(D^2/2) \\sum_i \\rho_i` (the pair-potential energy plus the self terms); ``m``
        is this gas's own (it enters through ``K``)."""
        return 0.5 * self.D**2 * float(np.sum(rho))

    def describe(self) -> str:
        return f"the paper's gas P = (D^2/2m) rho^2, D = {self.D:.6g}, m = {self.m:.6g}"

    def as_polytrope(self) -> Polytrope:
        """The same equation of state as a :class:`Polytrope` (K = D^2/2m, gamma = 2)."""
        return Polytrope(K=self.K, gamma=2.0)


#: the equations of state a scene can be given by name (``--eos NAME``)
EOS_NAMES = ("ideal", "polytrope", "isothermal")


def make_eos(name: str = "ideal", *, dim: int = 2, gamma: float | None = None, c0: float = 1.0,
             rho0: float = 1.0, m: float = 1.0, D: float = 1.0) -> EquationOfState:
    """An equation of state by name, with sound speed ``c0`` at density ``rho0``.

    ``"ideal"``
        The monatomic ideal gas's isentrope in ``dim`` dimensions, gamma = 1 + 2/dim. In 2D this
        is the paper's gas :class:`IsomorphicIdealGas` (Sec. II), whose SPAM forces are a pair
        potential (``c0`` is then D sqrt(rho0/m) and cannot be chosen apart from D).
    ``"polytrope"``
        :math:`P = K \\rho^\\gamma` with ``gamma`` > 1 (required), K = c0^2 / (gamma rho0^(gamma-1)).
    ``"isothermal"``
        :math:`P = c_0^2 \\rho` (gamma = 1).
    """
    from .errors import ParameterError

    if not isinstance(name, str) or name not in EOS_NAMES:
        raise ParameterError("eos", f"one of {', '.join(EOS_NAMES)}", name)
    if name != "polytrope" and gamma is not None:
        raise ParameterError("gamma", f"left out with --eos {name} (it sets its own)", gamma)
    c0 = check_positive("c0", c0)
    rho0 = check_positive("rho0", rho0)
    if name == "ideal":
        if dim == 2:
            return IsomorphicIdealGas(D=D, m=m)
        g = 1.0 + 2.0 / dim
        return Polytrope(K=c0 * c0 / (g * rho0 ** (g - 1.0)), gamma=g)
    if name == "isothermal":
        return Polytrope(K=c0 * c0, gamma=1.0)
    if gamma is None:
        raise ParameterError("gamma", "given with --eos polytrope (a number > 1)", gamma)
    g = check_positive("gamma", gamma)
    if not g > 1.0:
        raise ParameterError("gamma", "> 1 (--eos isothermal is gamma = 1)", gamma)
    return Polytrope(K=c0 * c0 / (g * rho0 ** (g - 1.0)), gamma=g)


def default_eos(m: float = 1.0, eos: EquationOfState | None = None) -> EquationOfState:
    """``eos``, or the paper's gas P = (D^2/2m) rho^2 with D = 1 and mass ``m`` if None."""
    return IsomorphicIdealGas(D=1.0, m=m) if eos is None else eos
