"""Analysis layer, exact continuum solutions: the centred rarefaction into vacuum, and the slab
scene's comparison of the particles with it (issue 15).

Centred rarefaction of a polytrope P = K rho^gamma at rest (density rho0, sound speed c0) into
vacuum, the gas initially filling s < 0 (Toro, *Riemann solvers*, Sec. 4.3; for gamma = 2 Ritter's
dam break onto a dry bed). With xi = s / (c0 t)::

    xi < -1:                     rho = rho0, u = 0                      (undisturbed)
    -1 <= xi <= 2/(gamma - 1):   c/c0 = [2 - (gamma - 1) xi] / (gamma + 1),
                                 rho/rho0 = (c/c0)^(2/(gamma - 1)),
                                 u/c0 = 2 (1 + xi) / (gamma + 1)
    xi > 2/(gamma - 1):          vacuum

For the isothermal gas (gamma = 1) the fan has no vacuum front: rho/rho0 = exp(-(1 + xi)),
u/c0 = 1 + xi for xi >= -1. For the paper's gas (gamma = 2): rho/rho0 = (2 - xi)^2 / 9,
u = (2/3)(c0 + s/t).

The slab (``FreeExpansion(shape="slab")``) is a layer of thickness L, periodic across, in a box 2L
long: two fans run inward from its faces at x = +-L/2, two fronts outward. Each holds while the
heads have not met in the middle (t < L / (2 c0)) and the fronts have not met across the
periodic boundary (t < (gamma - 1) L / (4 c0)): :func:`slab_valid_until`.
"""

from __future__ import annotations

import numpy as np
from MDAnalysis.analysis.base import AnalysisBase
from MDAnalysis.analysis.results import ResultsGroup

from .fields import particle_fields

#: the slab analysis's series (per frame), beside :data:`pyspam.analysis.SERIES`
SLAB_SERIES = ("rho_error", "u_error", "rho_error_max")
SLAB_UNITS = {"rho_error": "rho0", "u_error": "c0", "rho_error_max": "rho0"}


def rarefaction(s, t: float, gamma: float, c0: float = 1.0, rho0: float = 1.0):
    """The exact centred rarefaction into vacuum at distances ``s`` past the initial edge
    (outward positive) and time ``t`` > 0: ``(rho, u)``, u the outward velocity (module notes)."""
    s = np.asarray(s, dtype=np.float64)
    xi = s / (c0 * t)
    if gamma == 1.0:
        fan = xi >= -1.0
        rho = np.where(fan, rho0 * np.exp(-(1.0 + np.maximum(xi, -1.0))), rho0)
        u = np.where(fan, c0 * (1.0 + xi), 0.0)
        return rho, u
    head, front = -1.0, 2.0 / (gamma - 1.0)
    xc = np.clip(xi, head, front)
    c = (2.0 - (gamma - 1.0) * xc) / (gamma + 1.0)
    rho = rho0 * c ** (2.0 / (gamma - 1.0))
    u = c0 * 2.0 * (1.0 + xc) / (gamma + 1.0)
    rho = np.where(xi > front, 0.0, np.where(xi < head, rho0, rho))
    u = np.where(xi > front, 0.0, np.where(xi < head, 0.0, u))
    return rho, u


def slab_valid_until(thickness: float, gamma: float, c0: float = 1.0) -> float:
    """The time until which the slab's two fans are the exact solution (module notes)."""
    heads_meet = thickness / (2.0 * c0)
    if gamma == 1.0:
        return heads_meet
    return min(heads_meet, (gamma - 1.0) * thickness / (4.0 * c0))


def slab_profile(x, t: float, thickness: float, gamma: float, c0: float = 1.0,
                 rho0: float = 1.0):
    """The exact density and x velocity at positions ``x`` (the slab's centre at 0) and time t."""
    x = np.asarray(x, dtype=np.float64)
    rho, u = rarefaction(np.abs(x) - thickness / 2.0, t, gamma, c0, rho0)
    return rho, np.sign(x) * u


class SlabAnalysis(AnalysisBase):
    """The slab's particles against the exact rarefaction, frame by frame.

    Per frame (t > 0): ``rho_error`` = mean_i |rho_i - rho_exact(x_i, t)| / rho0 with the SPAM
    density rho_i (:func:`pyspam.fields.particle_fields`), ``u_error`` = mean_i |v_x,i -
    u_exact(x_i, t)| / c0, and ``rho_error_max`` the largest |rho_i - rho_exact| / rho0; NaN at
    t = 0, where the fans have no width. Positions are MDAnalysis's (the box shifted to the
    origin): the slab's centre is then at half the box length.

    Parameters
    ----------
    atomgroup : MDAnalysis.AtomGroup
    kernel : Lucy
    thickness : float
        The slab's initial thickness L (along x).
    gamma, c0, rho0 : float
        The polytrope's exponent, its sound speed and density at rest.
    m : float
    """

    _analysis_algorithm_is_parallelizable = True

    @classmethod
    def get_supported_backends(cls):
        return ("serial", "multiprocessing", "dask")

    def _get_aggregator(self):
        return ResultsGroup(lookup={k: ResultsGroup.ndarray_hstack for k in SLAB_SERIES})

    def __init__(self, atomgroup, kernel, thickness: float, gamma: float, c0: float = 1.0,
                 rho0: float = 1.0, m: float = 1.0, **kwargs):
        super().__init__(atomgroup.universe.trajectory, **kwargs)
        self._ag = atomgroup
        self.kernel, self.thickness, self.gamma = kernel, float(thickness), float(gamma)
        self.c0, self.rho0, self.m = float(c0), float(rho0), float(m)

    def _prepare(self):
        for k in SLAB_SERIES:
            self.results[k] = np.full(self.n_frames, np.nan)

    def _single_frame(self):
        ts = self._ts
        if not ts.time > 0.0:
            return
        dim = self.kernel.dim
        box = np.asarray(ts.dimensions[:dim], dtype=np.float64)
        x = np.asarray(self._ag.positions, dtype=np.float64)[:, :dim]
        v = np.asarray(self._ag.velocities, dtype=np.float64)[:, :dim]
        rho = particle_fields(x, v, box, self.kernel, self.m)["rho"]
        xc = x[:, 0] - box[0] / 2.0
        rho_x, u_x = slab_profile(xc, float(ts.time), self.thickness, self.gamma, self.c0,
                                  self.rho0)
        row = self._frame_index
        d = np.abs(rho - rho_x) / self.rho0
        self.results["rho_error"][row] = float(np.mean(d))
        self.results["rho_error_max"][row] = float(np.max(d))
        self.results["u_error"][row] = float(np.mean(np.abs(v[:, 0] - u_x))) / self.c0


def analyze_slab(universe, scene) -> dict:
    """:class:`SlabAnalysis` of a slab scene's dump: its series, by name."""
    eos = scene.eos
    ana = SlabAnalysis(universe.atoms, scene.kernel, scene.side, float(eos.gamma), scene.c0,
                       scene.rho0, scene.m)
    ana.run()
    return {k: ana.results[k] for k in SLAB_SERIES}

