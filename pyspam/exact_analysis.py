"""Analysis layer: a slab's or ball's particles against its exact solution (:mod:`pyspam.exact`),
frame by frame (issue 15).

:class:`ExactComparison` is one frame's comparison, built from the scene alone;
:class:`ExactAnalysis`, an MDAnalysis ``AnalysisBase``, runs it over a dump's frames
(:func:`analyze_exact`, the analysis after the MD and of any dump), and the concurrent analysis
(:mod:`pyspam.analysis_serve`) runs it on each frame as LAMMPS dumps it, beside the MD, from the
same float32 Timestep: the same numbers, bit for bit (tested).
"""

from __future__ import annotations

import numpy as np
from MDAnalysis.analysis.base import AnalysisBase
from MDAnalysis.analysis.results import ResultsGroup

from .exact import (ball_profile, ball_r2, exact_series, slab_centre, slab_profile,
                    smoothed_slab_profile)
from .fields import particle_fields


class ExactComparison:
    """One frame of a slab or ball scene against its exact solution.

    Per frame (t > 0): ``rho_error`` = mean_i |rho_i - rho_exact(x_i, t)| / rho0 with the SPAM
    density rho_i (:func:`pyspam.fields.particle_fields`; an L1 norm per particle),
    ``rho_error_rms`` its root mean square (L2), ``rho_error_max`` the largest (Linf),
    ``u_error`` = mean_i |v_i - v_exact(x_i, t)| / c0, for the slab ``rho_smooth_error``, the L1
    against the exact profile smoothed by the kernel (:func:`pyspam.exact.smoothed_slab_profile`:
    what a perfect particle representation of the exact flow would have), for a slab whose halves
    move apart ``rho_centre_error``, ``rho_centre_error_max`` and ``u_centre_error``, the L1, Linf
    and velocity L1 over the particles of the double rarefaction's region alone
    (:func:`pyspam.exact.slab_centre`: its fans and middle state, no vacuum front), and for the
    ball ``r2_error`` = <r^2> / <r^2>_exact - 1 (positions alone); no values at t = 0 and after
    the scene's ``exact_compared_until``, where the solution no longer holds (a longer run is not
    compared). Positions are MDAnalysis's (the box shifted to the origin): the scene's centre is
    at half the box. ``keys`` and ``units`` name the series (:func:`pyspam.exact.exact_series`).
    """

    def __init__(self, scene):
        self.keys, self.units = exact_series(scene)
        self.kernel, self.c0, self.rho0, self.m = scene.kernel, scene.c0, scene.rho0, scene.m
        self.valid_until = float(scene.exact_compared_until)
        self.shape, self.dim = scene.shape, scene.dim
        if self.shape == "slab":  # plain numbers and methods: the comparison pickles (backends)
            self.side, self.gamma, self.u0 = float(scene.side), float(scene.eos.gamma), scene.u0
        else:
            self.r0 = scene.ball_r0

    def profile(self, x, t: float):
        """The exact density and velocity at positions ``x`` (N, d) about the centre."""
        if self.shape == "ball":
            return ball_profile(x, t, self.r0, self.dim, self.rho0, self.c0)
        rho, u = slab_profile(x[:, 0], t, self.side, self.gamma, self.c0, self.rho0, self.u0)
        v = np.zeros_like(x)
        v[:, 0] = u
        return rho, v

    def row(self, time: float, dimensions, x, v, rho=None) -> dict:
        """The frame's values by name (none outside the solution's window): ``time``, the
        Timestep's ``dimensions``, the positions ``x`` and velocities ``v`` (N, 3) as MDAnalysis
        holds them; ``rho``, the particles' SPAM densities if already computed from the same
        ``x`` and box (:func:`pyspam.analysis.frame_quantities`'s ``fields``), else computed
        here."""
        if not 0.0 < time <= self.valid_until:
            return {}
        dim = self.kernel.dim
        box = np.asarray(dimensions[:dim], dtype=np.float64)
        x = np.asarray(x, dtype=np.float64)[:, :dim]
        v = np.asarray(v, dtype=np.float64)[:, :dim]
        if rho is None:
            rho = particle_fields(x, v, box, self.kernel, self.m)["rho"]
        xc = x - box / 2.0
        t = float(time)
        rho_x, v_x = self.profile(xc, t)
        d = np.abs(rho - rho_x) / self.rho0
        dv = v - v_x
        out = {"rho_error": float(np.mean(d)), "rho_error_rms": float(np.sqrt(np.mean(d * d))),
               "rho_error_max": float(np.max(d)),
               "u_error": float(np.mean(np.sqrt(np.sum(dv * dv, axis=1)))) / self.c0}
        if self.shape == "slab":
            rho_bar = smoothed_slab_profile(xc[:, 0], t, self.side, self.gamma, self.kernel,
                                            self.c0, self.rho0, self.u0)
            out["rho_smooth_error"] = float(np.mean(np.abs(rho - rho_bar))) / self.rho0
        if self.shape == "slab" and self.u0 > 0.0:
            inner = slab_centre(xc[:, 0], t, self.side, self.u0)
            out["rho_centre_error"] = float(np.mean(d[inner]))
            out["rho_centre_error_max"] = float(np.max(d[inner]))
            out["u_centre_error"] = float(np.mean(np.sqrt(np.sum(dv[inner] ** 2,
                                                                 axis=1)))) / self.c0
        if self.shape == "ball":
            r2 = float(np.mean(np.sum(xc * xc, axis=1)))
            out["r2_error"] = r2 / float(ball_r2(t, self.r0, self.dim, self.c0)) - 1.0
        return out

    def series(self, rows) -> dict:
        """The series of a run's frames from their :meth:`row` values (NaN where none)."""
        return {k: np.array([r.get(k, np.nan) for r in rows], dtype=np.float64)
                for k in self.keys}


class ExactAnalysis(AnalysisBase):
    """:class:`ExactComparison` over a trajectory's frames, as an MDAnalysis analysis.

    Parameters
    ----------
    atomgroup : MDAnalysis.AtomGroup
    comparison : ExactComparison
    """

    _analysis_algorithm_is_parallelizable = True

    @classmethod
    def get_supported_backends(cls):
        return ("serial", "multiprocessing", "dask")

    def _get_aggregator(self):
        return ResultsGroup(lookup={k: ResultsGroup.ndarray_hstack for k in self.comparison.keys})

    def __init__(self, atomgroup, comparison: ExactComparison, **kwargs):
        super().__init__(atomgroup.universe.trajectory, **kwargs)
        self._ag = atomgroup
        self.comparison = comparison

    def _prepare(self):
        for k in self.comparison.keys:
            self.results[k] = np.full(self.n_frames, np.nan)

    def _single_frame(self):
        ts = self._ts
        row = self.comparison.row(ts.time, ts.dimensions, self._ag.positions,
                                  self._ag.velocities)
        for k, value in row.items():
            self.results[k][self._frame_index] = value


def analyze_exact(universe, scene) -> tuple[dict, dict]:
    """:class:`ExactAnalysis` of a slab or ball scene's dump: its series by name, and units."""
    comparison = ExactComparison(scene)
    ana = ExactAnalysis(universe.atoms, comparison)
    ana.run()
    return {k: ana.results[k] for k in comparison.keys}, dict(comparison.units)
