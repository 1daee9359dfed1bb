"""Kernel layer: Lucy's two-dimensional weight function (paper Sec. III).

.. math::

    w(r) = \\frac{5}{\\pi h^2}\\,\\Bigl(1 + 3\\frac{r}{h}\\Bigr)\\Bigl(1 - \\frac{r}{h}\\Bigr)^3,
    \\qquad r < h, \\qquad \\int_0^h 2\\pi r\\, w(r)\\,dr = 1 .

Its derivative is :math:`w'(r) = -\\frac{60}{\\pi h^4}\\, r\\,(1 - r/h)^2`, so the pair force of the
isomorphic potential :math:`\\phi = m D^2 w` (paper Sec. II) is central with
:math:`F(r)/r = -\\phi'(r)/r = m D^2 \\frac{60}{\\pi h^4}(1 - r/h)^2`, finite at :math:`r = 0`.
All functions take distances in units of the initial lattice spacing :math:`\\sqrt{m/\\rho_0}`.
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


def check_nonnegative(name: str, value: float) -> float:
    """Return ``value`` as a float if it is finite and >= 0, else raise :class:`ParameterError`."""
    return _check_number(name, value, "a finite number >= 0", lambda x: x >= 0.0)


@dataclass(frozen=True)
class Lucy:
    """Lucy's 2D weight function with range ``h`` (paper Sec. III).

    Parameters
    ----------
    h : float
        Range of the kernel, in lattice spacings (finite, > 0). The paper uses ``h = 6``.
    """

    h: float = 6.0

    def __post_init__(self):
        object.__setattr__(self, "h", check_positive("h", self.h))

    @property
    def radius(self) -> float:
        """Support radius: ``w(r) = 0`` for ``r >= radius``."""
        return self.h

    @property
    def w0(self) -> float:
        """``w(0) = 5 / (pi h^2)``, the self contribution per unit mass to each density."""
        return 5.0 / (math.pi * self.h**2)

    def w(self, r):
        """Weight ``w(r)``, shape of ``r``, units 1/length^2."""
        q = np.minimum(np.abs(np.asarray(r, dtype=np.float64)) / self.h, 1.0)
        return self.w0 * (1.0 + 3.0 * q) * (1.0 - q) ** 3

    def dwdr(self, r):
        """Derivative ``dw/dr = -(60 / (pi h^4)) r (1 - r/h)^2``, shape of ``r``."""
        r = np.asarray(r, dtype=np.float64)
        return -r * self.f_over_r(r)

    def f_over_r(self, r):
        """``-w'(r)/r = (60 / (pi h^4)) (1 - r/h)^2``: finite at r = 0, zero for r >= h."""
        q = np.minimum(np.abs(np.asarray(r, dtype=np.float64)) / self.h, 1.0)
        return (60.0 / (math.pi * self.h**4)) * (1.0 - q) ** 2
