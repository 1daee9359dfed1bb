"""Space layer: the periodic box, with the only wrap and the only minimum image in pyspam.

A :class:`Box` has a dimension d (1, 2 or 3), side lengths ``L`` (d,) and, in 2D, an xy tilt
``delta``: the cell's edge vectors are ``(Lx, 0)`` and ``(delta, Ly)``, so the images one cell up
are displaced by ``delta`` in x. Lees-Edwards shear is a tilt that grows with time,
``delta(t) = eps Ly t`` (:meth:`Box.with_tilt` gives the box of a time; only ``delta mod Lx``
matters). The 60-degree hexagonal cell of the paper is the tilt ``Lx/2`` with ``Ly = Lx sqrt(3)/2``.

Wrapping (:meth:`Box.wrap`) maps positions into the primary cell ``[0, Lx) x [0, Ly)`` (in the
sheared coordinates of a tilted cell): first through y, shifting x by the tilt for each cell
crossed, then x modulo Lx. The minimum image (:meth:`Box.minimum_image`) reduces separations the
same way, ``ny = floor(dy/Ly + 1/2)``, ``dx -= ny delta``, ``dy -= ny Ly``, then
``dx -= Lx floor(dx/Lx + 1/2)``: the nearest image whenever every side exceeds twice the cutoff
stretched by the tilt (:func:`shear_stretch`), which the engines check. For a box without tilt this
is ``dx - L floor(dx/L + 1/2)`` per component.

Floating point: ``np.mod`` can return exactly ``L`` for a tiny negative input
(``(-1e-17) % 64.0 == 64.0``); such a component is mapped to 0, an equivalent image.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .errors import ParameterError

__all__ = ["Box", "shear_stretch", "reduce_tilt"]


def reduce_tilt(tilt: float, lx: float) -> float:
    """The tilt reduced to ``[-Lx/2, Lx/2)``: an equivalent cell (what LAMMPS's box flip does)."""
    return float(tilt - lx * math.floor(tilt / lx + 0.5))


def shear_stretch(s: float) -> float:
    """Largest singular value of ``[[1, -s], [0, 1]]``: how much the map ``x' = x - s y`` can
    lengthen a vector. 1.2808 for ``|s| = 1/2``."""
    s2 = s * s
    lam = (2.0 + s2 + math.sqrt((2.0 + s2) ** 2 - 4.0)) / 2.0
    return math.sqrt(lam)


@dataclass(frozen=True)
class Box:
    """A periodic cell: side lengths and, in 2D, an xy tilt.

    Parameters
    ----------
    lengths : array_like, shape (d,)
        Side lengths ``(Lx[, Ly[, Lz]])`` (finite, > 0), d = 1, 2 or 3; for a tilted cell ``Ly``
        is its height.
    tilt : float
        xy tilt ``delta`` (2D only; finite), the x displacement of the images one cell up.

    Examples
    --------
    >>> Box([10.0, 10.0]).minimum_image([[9.0, -6.0]]).tolist()
    [[-1.0, 4.0]]
    >>> Box([10.0, 10.0], tilt=3.0).minimum_image([[0.0, 9.0]]).tolist()
    [[3.0, -1.0]]
    """

    lengths: tuple
    tilt: float = 0.0

    def __post_init__(self):
        try:
            lengths = tuple(float(v) for v in np.atleast_1d(np.asarray(self.lengths, dtype=float)))
        except (TypeError, ValueError):
            raise ParameterError("box", "1 to 3 finite side lengths > 0", self.lengths) from None
        if not 1 <= len(lengths) <= 3 or not all(math.isfinite(v) and v > 0 for v in lengths):
            raise ParameterError("box", "1 to 3 finite side lengths > 0", self.lengths)
        tilt = float(self.tilt)
        if not math.isfinite(tilt) or (tilt != 0.0 and len(lengths) != 2):
            raise ParameterError("tilt", "a finite number, and 0 unless the box is 2D", self.tilt)
        object.__setattr__(self, "lengths", lengths)
        object.__setattr__(self, "tilt", tilt)

    @property
    def dim(self) -> int:
        return len(self.lengths)

    @property
    def sides(self) -> np.ndarray:
        """The side lengths as a float64 array, shape (d,)."""
        return np.array(self.lengths)

    @property
    def volume(self) -> float:
        """Length, area or volume of the cell (the tilt does not change it)."""
        return float(np.prod(self.lengths))

    def with_tilt(self, tilt: float) -> "Box":
        """The same cell with another tilt (the Lees-Edwards box of another time)."""
        return Box(self.lengths, tilt)

    def _columns(self, a) -> np.ndarray:
        """A float64 copy of ``a``, shape (..., >= d): the vectors run along the last axis."""
        a = np.array(a, dtype=np.float64, copy=True)
        if a.ndim < 1 or a.shape[-1] < self.dim:
            raise ParameterError("positions", f"an array of shape (..., {self.dim})", a.shape)
        return a

    def wrap_counting(self, x):
        """Positions wrapped into the primary cell, and how many cells up each crossed.

        Returns
        -------
        x : ndarray, shape (..., d)
            A wrapped copy (extra columns beyond d are left as given).
        ny : ndarray, shape (...,)
            The number of cells each position was moved down in y (0 in 1D; negative for up):
            what a Lees-Edwards velocity remap ``v_x -= ny eps Ly`` needs.
        """
        x = self._columns(x)
        ny = np.zeros(x.shape[:-1])
        if self.tilt != 0.0:
            ly = self.lengths[1]
            ny = np.floor(x[..., 1] / ly)
            x[..., 1] -= ny * ly
            x[..., 0] -= ny * self.tilt
        elif self.dim >= 2:
            ny = np.floor(x[..., 1] / self.lengths[1])
        for k, L in enumerate(self.lengths):
            xk = np.mod(x[..., k], L)
            xk[xk >= L] = 0.0
            x[..., k] = xk
        return x, ny

    def wrap(self, x) -> np.ndarray:
        """Positions wrapped into the primary cell, shape (N, d): a copy (:meth:`wrap_counting`)."""
        return self.wrap_counting(x)[0]

    def minimum_image(self, dx) -> np.ndarray:
        """The minimum image of separations ``dx`` (..., d): a reduced copy (module notes)."""
        d = self._columns(dx)
        if self.tilt != 0.0:
            ly = self.lengths[1]
            ny = np.floor(d[..., 1] / ly + 0.5)
            d[..., 0] -= ny * self.tilt
            d[..., 1] -= ny * ly
            d[..., 0] -= self.lengths[0] * np.floor(d[..., 0] / self.lengths[0] + 0.5)
            return d
        L = self.sides
        k = slice(0, self.dim)
        d[..., k] -= L * np.floor(d[..., k] / L + 0.5)
        return d

    def minimum_image_components(self, components) -> np.ndarray:
        """:meth:`minimum_image` in place on separate component arrays (the numpy engine's hot
        path: no (M, d) copy); returns a scratch array of their shape for the caller to reuse.

        ``components`` is a sequence of d float64 arrays of shape (M,) (x, y[, z]); the same
        arithmetic as :meth:`minimum_image`, so the same bits."""
        comps = list(components)
        if len(comps) != self.dim:
            raise ParameterError("components", f"{self.dim} arrays", len(comps))
        tmp = np.empty_like(comps[0])
        if self.tilt != 0.0:
            ly = self.lengths[1]
            np.divide(comps[1], ly, out=tmp)
            tmp += 0.5
            np.floor(tmp, out=tmp)
            comps[0] -= tmp * self.tilt
            comps[1] -= tmp * ly
            order = [(comps[0], self.lengths[0])]
        else:
            order = list(zip(comps, self.lengths))
        for dx, L in order:  # dx -= L floor(dx/L + 1/2)  (np.floor is vectorised; np.rint ~10x slower)
            np.divide(dx, L, out=tmp)
            tmp += 0.5
            np.floor(tmp, out=tmp)
            tmp *= L
            dx -= tmp
        return tmp

    def distance(self, a, b) -> np.ndarray:
        """Minimum-image distances between the rows of ``a`` and ``b`` (same shape), shape (N,)."""
        d = self.minimum_image(np.asarray(a, dtype=np.float64) - np.asarray(b, dtype=np.float64))
        return np.sqrt(np.einsum("ij,ij->i", d[:, :self.dim], d[:, :self.dim]))
