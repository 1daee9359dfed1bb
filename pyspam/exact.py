"""Analysis layer, exact continuum solutions: the centred rarefaction into vacuum (the slab scene),
the double rarefaction (the slab's halves moving apart) and the expanding ball (issue 15), in numpy
alone: a scene's constructor asks for them (its window, the ball's lattice), so the pipeline's
process gets them without MDAnalysis or numba. The particles are compared with them in
:mod:`pyspam.exact_analysis`.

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

The double rarefaction (Toro Ch. 4: his Test 2, the "123 problem", sampled as in Sec. 4.4; vacuum
generation Sec. 4.6): the gas at rho0, c0 with u = -u0 for x < 0 and u = +u0 for x > 0. Two
centred rarefactions leave x = 0, no shock. With xi = x / t and c* = c0 - (gamma - 1) u0 / 2,
the left one (the Riemann invariant u + 2c/(gamma - 1) = -u0 + 2 c0/(gamma - 1) carried across
it, u - c = xi along its characteristics)::

    xi < -u0 - c0:               rho = rho0, u = -u0                    (undisturbed)
    -u0 - c0 <= xi <= -c*:       c = [2 c0 - (gamma - 1)(u0 + xi)] / (gamma + 1),
                                 u = [2 (c0 + xi) - (gamma - 1) u0] / (gamma + 1),
                                 rho/rho0 = (c/c0)^(2/(gamma - 1))
    -c* < xi < 0:                rho/rho0 = (c*/c0)^(2/(gamma - 1)), u = 0  (the middle state)

and the right one its mirror image (rho(xi) = rho(-xi), u(xi) = -u(-xi)). For gamma = 2:
c = (2 c0 - u0 - xi)/3, u = (2 xi + 2 c0 - u0)/3, rho* = rho0 (1 - u0/(2 c0))^2. When
u0 >= 2 c0/(gamma - 1) (c* <= 0) the fans end in vacuum fronts at xi = -+(u0 - 2 c0/(gamma - 1))
and the middle is empty. Each half's fan is, in the frame moving with that half, the fan into
vacuum above cut where its outward velocity reaches u0 (:func:`double_rarefaction` uses that).
Isothermal (gamma = 1): rho/rho0 = exp(-(u0 + c0 + xi)/c0) in the fan -u0 - c0 <= xi <= -c0,
rho* = rho0 exp(-u0/c0), no vacuum.

The slab (``FreeExpansion(shape="slab")``) is a layer of thickness L, periodic across, in a box 2L
long, at rest or (``u0`` > 0) with its halves moving apart at -+u0: two fans run inward from its
faces at x = +-L/2 (each Ritter's in the frame of its half), two fronts outward, and with u0 > 0 the
double rarefaction from x = 0. Each holds while the heads have not met: at rest in the middle
(t < L / (2 c0)); with u0 > 0 inside each half, whose inner head runs out from x = 0 at c0 against
the outer one's in from L/2 (t < L / (4 c0)); and while the fronts have not met across the periodic
boundary, at x = +-L: t < L / (2 (u0 + 2 c0 / (gamma - 1))), (gamma - 1) L / (4 c0) at rest
(:func:`slab_valid_until`). In vacuum the velocity is the fan's at its front continued by free
streaming: s/t in the frame of the half, s the distance past the edge the gas left (x/t in the
double rarefaction's empty middle).

The expanding ball (``FreeExpansion(shape="ball")``, gamma = 1 + 2/d, at rest): rho = A0 (R0/R)^d
(1 - r^2/R^2)^(d/2), u = r R'/R, R(t)^2 = R0^2 + d c_c^2 t^2 with c_c the initial central sound
speed; the mass-weighted <r^2> is R^2 d / (2d + 2), which the particles' positions measure alone.
The initial state is a lattice moved radially (:func:`ball_lattice`).
"""

from __future__ import annotations

import functools
import math

import numpy as np

#: the slab analysis's series (per frame), beside :data:`pyspam.analysis.SERIES`
SLAB_SERIES = ("rho_error", "rho_error_rms", "rho_error_max", "u_error", "rho_smooth_error")
SLAB_UNITS = {"rho_error": "rho0", "rho_error_rms": "rho0", "rho_error_max": "rho0",
              "u_error": "c0", "rho_smooth_error": "rho0"}
#: the double rarefaction's own errors (a slab with u0 > 0): over :func:`slab_centre`'s particles
CENTRE_SERIES = ("rho_centre_error", "rho_centre_error_max", "u_centre_error")
CENTRE_UNITS = {"rho_centre_error": "rho0", "rho_centre_error_max": "rho0",
                "u_centre_error": "c0"}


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


def _fan_cut(u0: float, gamma: float, c0: float) -> float:
    """xi = s/(c0 t) at which the fan into vacuum's outward velocity reaches u0: (gamma + 1) u0 /
    (2 c0) - 1 (gamma = 1: u0/c0 - 1); the double rarefaction's middle state lies beyond it."""
    if gamma == 1.0:
        return u0 / c0 - 1.0
    return (gamma + 1.0) * u0 / (2.0 * c0) - 1.0


def middle_state(u0: float, gamma: float, c0: float = 1.0, rho0: float = 1.0):
    """The double rarefaction's middle state (module notes): ``(rho*, c*)``, c* = c0 - (gamma - 1)
    u0 / 2 and rho* = rho0 (c*/c0)^(2/(gamma - 1)) (gamma = 1: c0 and rho0 exp(-u0/c0)); both
    0 when u0 >= 2 c0/(gamma - 1), the middle then empty."""
    if gamma == 1.0:
        return rho0 * math.exp(-u0 / c0), c0
    c_star = max(c0 - 0.5 * (gamma - 1.0) * u0, 0.0)
    return rho0 * (c_star / c0) ** (2.0 / (gamma - 1.0)), c_star


def double_rarefaction(x, t: float, gamma: float, u0: float, c0: float = 1.0,
                       rho0: float = 1.0):
    """The exact double rarefaction at positions ``x`` and time ``t`` > 0: the gas at rho0, c0
    moving at -u0 for x < 0 and +u0 for x > 0 at t = 0 (module notes; Toro Sec. 4.4's fans with
    u_L = -u0, u_R = u0). Returns ``(rho, u)``, u the x velocity (free streaming, x/t, in the
    empty middle when u0 >= 2 c0/(gamma - 1)).

    Each half's fan is the centred fan into vacuum (:func:`rarefaction`) in the frame moving with
    it, at the distance s = u0 t - |x| past the plane x = 0 (towards it), cut at the
    xi = s/(c0 t) where its outward velocity u' reaches u0: there the middle state, at rest, begins.
    In the laboratory the velocity is sign(x) (u0 - u')."""
    x = np.asarray(x, dtype=np.float64)
    s = u0 * t - np.abs(x)
    cut = _fan_cut(u0, gamma, c0) * c0 * t
    rho, u_fan = rarefaction(np.minimum(s, cut), t, gamma, c0, rho0)
    u_fan = np.where(rho > 0.0, u_fan, s / t)  # vacuum: free streaming from x = 0
    return rho, np.sign(x) * (u0 - u_fan)


def slab_valid_until(thickness: float, gamma: float, c0: float = 1.0, u0: float = 0.0) -> float:
    """The time until which the slab's fans are the exact solution (module notes): the heads
    meet at L/(2 c0) (at rest) or L/(4 c0) (u0 > 0, inside each half), the fronts across the
    periodic boundary at L / (2 (u0 + 2 c0/(gamma - 1))); the earlier of the two."""
    heads_meet = thickness / ((4.0 if u0 > 0.0 else 2.0) * c0)
    if gamma == 1.0:
        return heads_meet
    if u0 == 0.0:  # the same number as below, written as the issue writes it
        return min(heads_meet, (gamma - 1.0) * thickness / (4.0 * c0))
    return min(heads_meet, thickness / (2.0 * (u0 + 2.0 * c0 / (gamma - 1.0))))


def slab_profile(x, t: float, thickness: float, gamma: float, c0: float = 1.0,
                 rho0: float = 1.0, u0: float = 0.0):
    """The exact density and x velocity at positions ``x`` (the slab's centre at 0) and time t,
    its halves moving apart at -+u0 (0: at rest): the fan into vacuum of each outer face in the
    frame of its half, s = |x| - u0 t - L/2 past the face, and between them the double
    rarefaction (:func:`double_rarefaction`; the undisturbed half at u0 = 0). Exact until
    :func:`slab_valid_until`."""
    x = np.asarray(x, dtype=np.float64)
    s = np.abs(x) - u0 * t - thickness / 2.0
    rho, u = rarefaction(s, t, gamma, c0, rho0)
    u = np.where(rho > 0.0, u, s / t)  # vacuum: free streaming from the face
    outer = s > -c0 * t  # inside the outer fan, or past its front
    if u0 == 0.0:
        return np.where(outer, rho, rho0), np.where(outer, np.sign(x) * u, 0.0)
    rho_in, v_in = double_rarefaction(x, t, gamma, u0, c0, rho0)
    return np.where(outer, rho, rho_in), np.where(outer, np.sign(x) * (u0 + u), v_in)


def slab_centre(x, t: float, thickness: float, u0: float):
    """The particles of the double rarefaction's own region, away from the outer fans and their
    fronts: |x| < L/4 + u0 t, halfway between the inner and the outer head until they meet."""
    return np.abs(np.asarray(x, dtype=np.float64)) < thickness / 4.0 + u0 * t


#: the ball's series besides those of the slab
BALL_SERIES = ("r2_error",)
BALL_UNITS = {"r2_error": "1"}

#: the integral of (1 - s^2)^(d/2) over the unit ball, by dimension: 2D pi/2, 3D pi^2/8
BALL_INTEGRAL = {2: math.pi / 2.0, 3: math.pi**2 / 8.0}


def ball_radius(t, r0: float, dim: int, c_centre: float = 1.0):
    """The expanding ball's radius, R(t)^2 = R0^2 + d c_c^2 t^2 (gamma = 1 + 2/d, at rest at 0)."""
    return np.sqrt(r0 * r0 + dim * c_centre**2 * np.asarray(t, dtype=np.float64) ** 2)


def ball_profile(x, t: float, r0: float, dim: int, a0: float = 1.0, c_centre: float = 1.0):
    """The exact expanding ball at positions ``x`` (N, d) about its centre: density
    A0 (R0/R)^d (1 - r^2/R^2)^(d/2) and velocity x R'/R, R' = d c_c^2 t / R (Monaghan and Price's
    toy stars without gravity; gamma = 1 + 2/d)."""
    x = np.asarray(x, dtype=np.float64)
    big_r = float(ball_radius(t, r0, dim, c_centre))
    q = np.minimum(np.sum(x * x, axis=1) / big_r**2, 1.0)
    rho = a0 * (r0 / big_r) ** dim * (1.0 - q) ** (dim / 2.0)
    rate = dim * c_centre**2 * t / big_r**2  # R'/R
    return rho, x * rate


def ball_r2(t, r0: float, dim: int, c_centre: float = 1.0):
    """The exact mass-weighted <r^2> of the ball: R(t)^2 d / (2d + 2)."""
    return ball_radius(t, r0, dim, c_centre) ** 2 * dim / (2.0 * dim + 2.0)


def ball_lattice(points, dim: int, r0: float) -> np.ndarray:
    """A uniform lattice's points inside a ball (positions about its centre) moved radially so
    that their density is the exact ball's, A0 (1 - r^2/R0^2)^(d/2): each point keeps its
    direction and the fraction of the mass inside it (the uniform fraction (r/R_u)^d, R_u the
    radius of a ball of that many lattice cells, mapped through the ball's cumulative mass)."""
    points = np.asarray(points, dtype=np.float64)
    n = len(points)
    r = np.sqrt(np.sum(points * points, axis=1))
    unit_ball = {2: math.pi, 3: 4.0 * math.pi / 3.0}[dim]
    r_u = (n / unit_ball) ** (1.0 / dim)
    frac = np.minimum((r / r_u) ** dim, 1.0)
    grid = np.linspace(0.0, 1.0, 200001)  # s = r'/R0
    cum = np.concatenate([[0.0], np.cumsum(np.diff(grid) * 0.5 * (
        (1 - grid[1:] ** 2) ** (dim / 2) * grid[1:] ** (dim - 1)
        + (1 - grid[:-1] ** 2) ** (dim / 2) * grid[:-1] ** (dim - 1)))])
    cum /= cum[-1]
    s = np.interp(frac, cum, grid)
    with np.errstate(invalid="ignore", divide="ignore"):
        scale = np.where(r > 0, r0 * s / r, 0.0)
    return points * scale[:, None]


def line_kernel(kernel, s):
    """Lucy's weight integrated over the directions a slab is uniform in: W1(s) = int w(|(s, y)|)
    dy (2D) or int w(|(s, y, z)|) dy dz (3D), w itself in 1D; it smooths a profile rho(x) into
    the SPAM density of that continuum, rho_bar(x) = int rho(x') W1(x - x') dx'."""
    s = np.abs(np.asarray(s, dtype=np.float64))
    if kernel.dim == 1:
        return kernel.w(s)
    h = kernel.h
    q = np.linspace(0.0, h, 4001)  # the transverse radius (2D: |y|, 3D: sqrt(y^2 + z^2))
    r = np.sqrt(s[..., None] ** 2 + q**2)
    weight = 2.0 * np.ones_like(q) if kernel.dim == 2 else 2.0 * np.pi * q
    return np.trapezoid(kernel.w(r) * weight, q, axis=-1)


@functools.lru_cache(maxsize=8)
def _slab_smoothing(kernel):
    """:func:`smoothed_slab_profile`'s quadrature for ``kernel``: the offsets, their weights
    (:func:`line_kernel`, normalised so that a uniform state stays uniform) and the step. The
    same for every frame of a run, and most of a frame's comparison (128 ms of 149 ms at N = 416):
    computed once (read only)."""
    ds = kernel.h / 200.0
    offsets = np.arange(-kernel.h, kernel.h + 0.5 * ds, ds)
    w1 = line_kernel(kernel, offsets)
    w1 /= np.sum(w1) * ds  # the quadrature's own normalisation: a uniform state stays uniform
    offsets.flags.writeable = False
    w1.flags.writeable = False
    return offsets, w1, ds


def smoothed_slab_profile(x, t: float, thickness: float, gamma: float, kernel, c0: float = 1.0,
                          rho0: float = 1.0, u0: float = 0.0):
    """The exact slab density smoothed by Lucy's kernel as the particles' SPAM density smooths it:
    what a perfect particle representation of the exact flow would give at ``x``."""
    x = np.asarray(x, dtype=np.float64)
    offsets, w1, ds = _slab_smoothing(kernel)
    rho = slab_profile((x[:, None] - offsets[None, :]).ravel(), t, thickness, gamma, c0,
                       rho0, u0)[0].reshape(len(x), len(offsets))
    return rho @ w1 * ds


def exact_series(scene) -> tuple[tuple, dict]:
    """The series a slab or ball scene is compared with its exact solution by (names in order)
    and their units: the slab's, with the double rarefaction's own for u0 > 0, or the ball's."""
    if scene.shape == "slab":
        if scene.u0 > 0.0:
            return SLAB_SERIES + CENTRE_SERIES, {**SLAB_UNITS, **CENTRE_UNITS}
        return SLAB_SERIES, dict(SLAB_UNITS)
    keys = tuple(k for k in SLAB_SERIES if k != "rho_smooth_error") + BALL_SERIES
    return keys, {k: u for k, u in {**SLAB_UNITS, **BALL_UNITS}.items() if k in keys}
