"""Kernel layer: Lucy's weight function in one, two and three dimensions (paper Sec. III).

.. math::

    w(r) = \\frac{C_d}{h^d}\\,\\Bigl(1 + 3\\frac{r}{h}\\Bigr)\\Bigl(1 - \\frac{r}{h}\\Bigr)^3,
    \\qquad r < h, \\qquad \\int w\\, d^d r = 1,

with :math:`C_1 = 5/4`, :math:`C_2 = 5/\\pi` (the paper's kernel, :math:`w(0) = 5/(\\pi h^2)`) and
:math:`C_3 = 105/(16\\pi)`. With :math:`q = r/h`,
:math:`w'(r) = -\\frac{12 C_d}{h^{d+2}}\\, r\\,(1 - q)^2` and
:math:`w''(r) = -\\frac{12 C_d}{h^{d+2}}\\,(1 - q)(1 - 3q)`: w, w' and w'' vanish at r = h (only
w''' jumps). The pair force of the isomorphic potential :math:`\\phi = m D^2 w` (paper Sec. II) is
central with :math:`F(r)/r = -\\phi'(r)/r = m D^2 \\frac{12 C_d}{h^{d+2}}(1 - q)^2`, finite at
:math:`r = 0` (2D: :math:`60/(\\pi h^4)`). All functions take distances in units of the initial
lattice spacing :math:`\\sqrt{m/\\rho_0}`.

This module is the one source of the formula: the compiled sums of :mod:`pyspam.fastsum` compile
:func:`lucy_weight` itself and take the normalisation :attr:`Lucy.w0`; the numpy engine and the
stability estimate take :attr:`Lucy.fr0` and the methods of :class:`Lucy`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .errors import ParameterError


def _check_number(name: str, value, allowed: str, ok) -> float:
    try:
        x = float(value)
    except (TypeError, ValueError):
        raise ParameterError(name, allowed, value) from None
    if not math.isfinite(x) or not ok(x):
        raise ParameterError(name, allowed, value)
    return x


def check_positive(name: str, value: float) -> float:
    """Return ``value`` as a float if it is finite and > 0, else raise :class:`ParameterError`."""
    return _check_number(name, value, "a finite number > 0", lambda x: x > 0.0)


def check_finite(name: str, value: float) -> float:
    """Return ``value`` as a float if it is a finite number, else raise :class:`ParameterError`."""
    return _check_number(name, value, "a finite number", lambda x: True)


def check_nonnegative(name: str, value: float) -> float:
    """Return ``value`` as a float if it is finite and >= 0, else raise :class:`ParameterError`."""
    return _check_number(name, value, "a finite number >= 0", lambda x: x >= 0.0)


#: Lucy's normalisation constants C_d by dimension: w(0) = C_d / h^d
LUCY_NORMALISATION = {1: 5.0 / 4.0, 2: 5.0 / math.pi, 3: 105.0 / (16.0 * math.pi)}
#: w(0) and -w'(r)/r at 0 as functions of h, written so that the 2D values keep the bits of the
#: paper's form 5/(pi h^2) and 60/(pi h^4)
_W0 = {1: lambda h: 5.0 / (4.0 * h), 2: lambda h: 5.0 / (math.pi * h**2),
       3: lambda h: 105.0 / (16.0 * math.pi * h**3)}
_FR0 = {1: lambda h: 15.0 / h**3, 2: lambda h: 60.0 / (math.pi * h**4),
        3: lambda h: 315.0 / (4.0 * math.pi * h**5)}


def lucy_weight(w0: float, q: float) -> float:
    """Lucy's kernel ``w0 (1 + 3q)(1 - q)^3`` at one ``q = r/h`` in ``[0, 1]``, for compiled loops:
    :mod:`pyspam.fastsum` compiles this very function (scalar arithmetic in a fixed order, the
    compiled sums' bits). :meth:`Lucy.w` is the array form; the two agree to an ulp (tested)."""
    p = 1.0 - q
    return w0 * (1.0 + 3.0 * q) * p * p * p


@dataclass(frozen=True)
class Lucy:
    """Lucy's weight function with range ``h`` in ``dim`` dimensions (paper Sec. III).

    Parameters
    ----------
    h : float
        Range of the kernel, in lattice spacings (finite, > 0). The paper uses ``h = 6``.
    dim : {1, 2, 3}
        Dimension; the paper's is 2.

    Examples
    --------
    >>> Lucy(6.0).w0 == 5 / (math.pi * 36)
    True
    """

    h: float = 6.0
    dim: int = 2

    def __post_init__(self):
        object.__setattr__(self, "h", check_positive("h", self.h))
        if isinstance(self.dim, bool) or self.dim not in LUCY_NORMALISATION:
            raise ParameterError("dim", "1, 2 or 3", self.dim)

    @property
    def radius(self) -> float:
        """Support radius: ``w(r) = 0`` for ``r >= radius``."""
        return self.h

    @property
    def w0(self) -> float:
        """``w(0) = C_d / h^d`` (2D: ``5 / (pi h^2)``), the self contribution per unit mass to each
        density."""
        return _W0[self.dim](self.h)

    @property
    def fr0(self) -> float:
        """``-w'(r)/r`` at ``r = 0``: ``12 C_d / h^(d+2)`` (2D: ``60 / (pi h^4)``)."""
        return _FR0[self.dim](self.h)

    def w(self, r):
        """Weight ``w(r)``, shape of ``r``, units 1/length^dim."""
        q = np.minimum(np.abs(np.asarray(r, dtype=np.float64)) / self.h, 1.0)
        return self.w0 * (1.0 + 3.0 * q) * (1.0 - q) ** 3

    def dwdr(self, r):
        """Derivative ``dw/dr = -fr0 r (1 - r/h)^2``, shape of ``r``."""
        r = np.asarray(r, dtype=np.float64)
        return -r * self.f_over_r(r)

    def d2wdr2(self, r):
        """Second derivative ``-fr0 (1 - q)(1 - 3q)`` with ``q = |r|/h``; zero for ``|r| >= h``."""
        q = np.minimum(np.abs(np.asarray(r, dtype=np.float64)) / self.h, 1.0)
        return -self.fr0 * (1.0 - q) * (1.0 - 3.0 * q)

    def f_over_r(self, r):
        """``-w'(r)/r = fr0 (1 - r/h)^2``: finite at r = 0, zero for r >= h."""
        q = np.minimum(np.abs(np.asarray(r, dtype=np.float64)) / self.h, 1.0)
        return self.fr0 * (1.0 - q) ** 2
