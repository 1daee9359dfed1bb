"""Engine layer, numpy: homogeneous shear with Lees-Edwards images and the Gaussian isoenergetic SLLOD.

The reference for the LAMMPS construction of :mod:`pyspam.shear`, with the same discrete scheme, step
for step, so the two engines can be compared on a short run.

Equations (Evans and Morriss; Hoover and Posch, Sec. IV and their Ref. [14]). With the streaming
profile :math:`u_x = \\dot\\epsilon (y - y_{lo})` and peculiar velocities :math:`c = v - u`, SLLOD
with a Gaussian multiplier :math:`\\zeta` reads

.. math::

    \\dot x = c_x + \\dot\\epsilon (y - y_{lo}), \\quad \\dot y = c_y, \\quad
    m\\dot c_x = F_x - m\\dot\\epsilon c_y - \\zeta m c_x, \\quad m\\dot c_y = F_y - \\zeta m c_y .

For planar shear the lab velocity :math:`v = \\dot r` obeys :math:`m \\dot v = F - \\zeta m c`:
Newton's equations with Lees-Edwards images (images one box up are displaced by the tilt
:math:`\\delta(t) = \\dot\\epsilon L_y t` and move faster by :math:`\\dot\\epsilon L_y`), plus the
Gaussian force. The isoenergetic multiplier keeps :math:`E = \\Phi + \\sum m c^2/2` constant:

.. math::

    \\zeta = -\\dot\\epsilon\\, P_{xy} V / (2K), \\qquad P_{xy}V = \\sum_i m c_{x,i} c_{y,i}
    + \\sum_{i<j} x_{ij} F_{y,ij} .

Discrete scheme (shared with the LAMMPS run; velocity Verlet in the lab frame):

1. ``v_half = v + dt/(2m) (F + f_ext)``; ``x += dt v_half``; positions are wrapped into the primary
   cell (with ``v_x -= eps Ly`` for each upward crossing, as pyspam's LAMMPS callback does from
   the image flags) only when the neighbour list is rebuilt;
2. the pair forces ``F`` at the new positions, with the tilt of the new time, ``eps Ly t``
   (LAMMPS's ``fix deform`` changes the tilt at the end of each step, after the forces, so
   pyspam's LAMMPS box starts one step ahead; the step-0 forces therefore see ``eps Ly dt``, here
   too). With the plain one-step lag (``box_lag=True``) the discrete energy balance is off at
   first order in dt: at eps = 0.1 the multiplier exceeds the shear work by 1.5e-5 (dt = 0.005),
   growing to 1e-3 over 400 time units, against 1e-9 without the lag (measured, N = 81 and 1024);
3. the Gaussian constraint of the second half kick solved exactly: ``a = v_half + dt/(2m) F - u``
   is the peculiar velocity the step would reach without it, ``c = s a`` with
   ``s = sqrt(K_target / K(a))``, ``K_target = E - Phi`` (isoenergetic) or the initial ``K``
   (isokinetic), and ``v = c + u``; the multiplier of this half kick is
   ``zeta = (2/dt)(1/s - 1)`` (:func:`constrain_full_step`). The total energy is then constant to
   round-off at every step;
4. the first half kick of the next step takes its Gaussian force from the state alone:
   ``f_ext = -zeta_G m c`` with ``zeta_G`` the continuous multiplier above evaluated at the full
   step (:func:`half_kick_force`).

``zeta`` equals ``zeta_G`` up to the integrator's O(dt^2) energy fluctuation (both are recorded,
and their agreement is the energy-balance identity of isoenergetic SLLOD that pyspam's shear guards).

Why step 4 does not reuse the constraint's ``zeta`` (the scheme before issue 12 did, with
``f_ext = -zeta m c`` entering both half kicks): the constraint fixes only the friction of a whole
step, ``(zeta_n + zeta_{n+1}) dt / 2`` to first order, so a perturbation of ``zeta_n`` is answered
by the opposite one in ``zeta_{n+1}``: a period-2 mode of the multiplier, with a factor
``-(1 + zeta dt)`` per step, that grows as ``exp(zeta t)`` for the positive ``zeta`` of a sheared
fluid. Seeded at O(dt^2), it reached 1e-5 at t = 100, 0.3 at t = 700 and 400 at t = 1150 (N = 144,
eps = 0.1, ``zeta = 0.017``), while its sample means still cancelled; then the alternating half
kicks wiped out the velocity correlations and the fluid fell into a state without shear stress
(eta 0.0013 instead of 0.307 at t = 3000). Taking the first half's multiplier from the state
leaves the constraint nothing to alternate with.

``variant="lammps-legacy"`` adds the extra term ``-eps c_y`` to ``dv_x/dt`` that LAMMPS's
``fix nvt/sllod`` (legacy integrator, LAMMPS <= 22 Jul 2025) applies to lab-frame velocities: it
doubles the kinetic shear coupling (``m dc_x/dt = F_x - 2 m eps c_y``). It exists only to explain
the isothermal discrepancy of issue 5 with numbers.

Geometry: the sheared :class:`pyspam.space.Box` (tilt ``delta``), whose minimum image is
``ny = round(dy/Ly)``, ``dx -= ny delta``, ``dy -= ny Ly``, ``dx -= Lx round(dx/Lx)``, exact when both
sides exceed twice the cutoff stretched by the tilt. Pairs are found by
:func:`pyspam.neighbours.sheared_pairs` (the cell list in sheared coordinates
``x' = x - (delta/Ly) y``, the cutoff stretched by the largest singular value of the shear, 1.281 for
``|delta| <= Lx/2`` in a square box, then filtered by the true distance), and the forces are the
numpy engine's own SPAM sums over that box (:func:`pyspam.spam.spam_forces_virial`): no second
force routine for the shear.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numpy as np

from .errors import InstabilityError, ParameterError
from .kernels import Lucy
from .neighbours import sheared_pairs
from .numpy_engine import drive
from .spam import spam_forces_virial
from .space import Box, reduce_tilt, shear_stretch

__all__ = [
    "reduce_tilt",
    "shear_stretch",
    "lees_edwards_image",
    "wrap_lees_edwards",
    "sheared_pairs",
    "ShearForces",
    "shear_forces",
    "peculiar",
    "gaussian_zeta",
    "half_kick_force",
    "constrain_full_step",
    "ShearGuard",
    "NumpyShearRecord",
    "run_shear",
    "VARIANTS",
    "ENSEMBLES",
]

#: SLLOD variants: the SLLOD equations, or LAMMPS's legacy nvt/sllod coupling (kinetic term doubled)
VARIANTS = {"sllod": 1.0, "lammps-legacy": 2.0}
#: what the Gaussian multiplier holds constant
ENSEMBLES = ("isoenergetic", "isokinetic")


def lees_edwards_image(dx, box, tilt: float) -> np.ndarray:
    """Lees-Edwards minimum image of separations.

    Parameters
    ----------
    dx : array_like, shape (M, 2)
        Separations ``r_i - r_j`` (lattice spacings), positions possibly unwrapped.
    box : array_like, shape (2,)
        ``(Lx, Ly)``.
    tilt : float
        Current image displacement ``delta`` of the cell above (any value; only ``delta mod Lx``
        matters).

    Returns
    -------
    ndarray, shape (M, 2)
        ``dy`` in ``[-Ly/2, Ly/2]``, then ``dx`` in ``[-Lx/2, Lx/2]`` after the image's shift.
    """
    return Box(box, tilt).minimum_image(np.asarray(dx, dtype=np.float64).reshape(-1, 2))


def wrap_lees_edwards(x, v, box, tilt: float, rate: float):
    """Positions wrapped into the primary cell ``[0, Lx) x [0, Ly)``, velocities remapped.

    A particle that leaves through the top (``y >= Ly``) re-enters at the bottom displaced by
    ``-delta`` in x and with ``v_x -= rate * Ly`` (its image below moves slower by the streaming
    difference); through the bottom the signs are reversed. The convention of LAMMPS's
    ``fix deform ... remap v`` (which pyspam applies itself, see :mod:`pyspam.shear`); the peculiar
    velocity ``v_x - rate*y`` is unchanged.

    Parameters
    ----------
    x, v : array_like, shape (N, 2)
    box : array_like, shape (2,)
    tilt : float
        Current tilt ``delta``.
    rate : float
        Shear rate ``eps = du_x/dy``.

    Returns
    -------
    x, v : ndarray, shape (N, 2)
        Copies.
    """
    x, ny = Box(box, tilt).wrap_counting(x)
    v = np.array(v, dtype=np.float64, copy=True)
    v[:, 0] -= ny * rate * float(box[1])
    return x, v


@dataclass(frozen=True)
class ShearForces:
    """Forces and pair sums of one configuration.

    Attributes
    ----------
    f : ndarray, shape (N, 2)
        Pair forces ``m * a`` (SPAM form, :func:`pyspam.spam.spam_forces_virial`).
    rho : ndarray, shape (N,)
        Densities, self term included.
    internal : float
        ``m sum_i e(rho_i)`` (self terms included).
    virial : ndarray, shape (3,)
        ``sum_{i<j} (r_ij F_ij)`` components ``xx, xy, yy`` (energy units): ``P^Phi V``.
    """

    f: np.ndarray
    rho: np.ndarray
    internal: float
    virial: np.ndarray


def shear_forces(x, box, tilt: float, kernel: Lucy, eos, m: float = 1.0, pairs=None) -> ShearForces:
    """SPAM forces of Hoover & Posch Sec. II under Lees-Edwards images: the numpy engine's own
    sums (:func:`pyspam.spam.spam_forces_virial`) over the sheared :class:`pyspam.space.Box`.

    ``m a_i = m^2 sum_j [(P/rho^2)_i + (P/rho^2)_j] F(r_ij) r_ij`` with ``F(r) = -w'(r)/r`` and
    ``r_ij`` the Lees-Edwards minimum image; for the isomorphic gas this is the Lucy pair force.

    Parameters
    ----------
    x : array_like, shape (N, 2)
    box : array_like, shape (2,)
    tilt : float
    kernel : Lucy
    eos : pyspam.eos.EquationOfState
    m : float
    pairs : tuple (i, j), optional
        A pair list containing every pair within ``kernel.radius`` (extra pairs are harmless);
        default :func:`pyspam.neighbours.sheared_pairs`.
    """
    f, rho, virial = spam_forces_virial(x, Box(box, tilt), kernel, eos, m, pairs)
    internal = m * float(np.sum(eos.energy_per_mass(rho)))
    return ShearForces(f=f, rho=rho, internal=internal, virial=virial)


def peculiar(x, v, rate: float, ylo: float = 0.0) -> np.ndarray:
    """Peculiar velocities ``c = v - rate (y - ylo) e_x``, shape (N, 2)."""
    c = np.array(v, dtype=np.float64, copy=True)
    c[:, 0] -= rate * (np.asarray(x)[:, 1] - ylo)
    return c


def gaussian_zeta(c, f, virial_xy: float, rate: float, m: float, ensemble: str,
                  coupling: float = 1.0) -> float:
    """The continuous Gaussian multiplier at a full step.

    Isoenergetic: ``zeta = -rate (coupling * sum m c_x c_y + sum x_ij F_y,ij) / (2K)``;
    isokinetic: ``zeta = (sum c.F - coupling * rate * sum m c_x c_y) / (2K)``.
    """
    c = np.asarray(c)
    two_k = m * float(np.sum(c * c))
    pk_xy = m * float(np.sum(c[:, 0] * c[:, 1]))
    if ensemble == "isoenergetic":
        return -rate * (coupling * pk_xy + virial_xy) / two_k
    return (float(np.sum(c * np.asarray(f))) - coupling * rate * pk_xy) / two_k


def half_kick_force(c, f, virial_xy: float, rate: float, m: float, ensemble: str,
                    coupling: float = 1.0):
    """The Gaussian force of a first half kick, taken from the state alone (scheme step 4).

    ``f_ext = -zeta m c`` with ``zeta`` the continuous multiplier of the state
    (:func:`gaussian_zeta`), plus ``-(coupling - 1) m rate c_y`` in x for the legacy variant.

    Returns
    -------
    f_ext : ndarray, shape (N, 2)
    zeta : float
    """
    c = np.asarray(c)
    zeta = gaussian_zeta(c, f, virial_xy, rate, m, ensemble, coupling)
    f_ext = c * (-zeta * m)
    if coupling != 1.0:
        f_ext[:, 0] -= (coupling - 1.0) * m * rate * c[:, 1]
    return f_ext, zeta


def constrain_full_step(v_half, f, x, rate: float, dt: float, m: float, k_target: float,
                        coupling: float = 1.0, ylo: float = 0.0):
    """Solve the Gaussian constraint of one step exactly (scheme step 3 of the module notes).

    Parameters
    ----------
    v_half : ndarray, shape (N, 2)
        Lab velocities after the first half kick and the drift.
    f : ndarray, shape (N, 2)
        Pair forces at the new positions.
    x : ndarray, shape (N, 2)
        New positions.
    rate, dt, m : float
    k_target : float
        Peculiar kinetic energy the full step must have.
    coupling : float
        1 for SLLOD, 2 for the legacy LAMMPS nvt/sllod coupling.
    ylo : float
        Bottom of the box (the streaming velocity is ``rate * (y - ylo)``).

    Returns
    -------
    c : ndarray, shape (N, 2)
        Peculiar velocities at the full step (the lab velocity is ``c + rate (y - ylo) e_x``).
    zeta : float
        The multiplier of this second half kick, ``(2/dt)(1/s - 1)``.
    moments : ndarray, shape (2, 2)
        ``sum_i c_i c_i^T`` (for the kinetic pressure tensor, ``m`` times this).
    """
    a = f * (0.5 * dt / m)
    a += v_half
    u = x[:, 1] - ylo
    u *= rate
    a[:, 0] -= u
    if coupling != 1.0:  # the legacy extra SLLOD kick -(coupling-1) eps c_y dt/2 on v_x
        a[:, 0] += a[:, 1] * (-(coupling - 1.0) * 0.5 * dt * rate)
    g = a.T @ a
    k_a = 0.5 * m * float(g[0, 0] + g[1, 1])
    if not (k_target > 0.0 and k_a > 0.0):
        raise ParameterError("energy", "above the potential energy (the kinetic energy the "
                             "constraint asks for is not positive)", k_target)
    s = math.sqrt(k_target / k_a)
    a *= s
    return a, (2.0 / dt) * (1.0 / s - 1.0), g * (s * s)


class ShearGuard:
    """The invariants of a Gaussian SLLOD run, checked while it goes (issue 12).

    Fed once per step with the full-step state (:meth:`step`), it keeps

    * the **energy-balance identity**: the running ``<zeta>/<zeta_G> - 1``, weighted by
      ``2K dt`` per step, ``U / W`` with ``U = sum 2K (zeta - zeta_G) dt`` and the shear work
      ``W = sum 2K zeta_G dt``. For isoenergetic SLLOD ``zeta = zeta_G`` is an identity
      (``dE/dt = -eps P_xy V - 2 zeta K``), so ``U`` is only the integrator's O(dt^2) energy
      fluctuation: it fails past :attr:`identity_tol` of ``max(|W|, 0.1 E)`` (the floor keeps
      the start and rate 0, where ``W`` is near zero, from dividing by it);
    * the **energy error of one step**, ``K dt (zeta - zeta_G) / E``: what the constraint corrected
      beyond the Gaussian force. Velocity Verlet at dt = 0.005 gives about 2e-10 here (rms over a
      sample, N = 144, eps = 0.1, measured); the period-2 mode of the scheme before issue 12 passed
      1e-5 at about t = 400. It fails past :attr:`step_tol` (rms over a sample);
    * the **total peculiar momentum** ``|sum m c|``, zero for SLLOD from a zero-sum start
      (``dP/dt = -zeta P - eps P_y e_x``); round-off keeps it near 1e-11. It fails past
      :attr:`momentum_tol` of ``sqrt(2 m K)`` (checked only after a zero-sum start: a start that
      carries momentum on purpose, as a test of one particle may, is not held to it);
    * finite ``zeta`` and ``K``.

    The first step fed is not counted: it puts the start on the target energy, so its correction
    is the start's energy error (kept as :attr:`start_correction`), not the integrator's.
    :meth:`check` (once per sample) returns the first failure as one line, or None.
    """

    identity_tol = 1e-3
    step_tol = 1e-5
    momentum_tol = 1e-6
    STATE = ("U", "W", "e2", "count", "steps", "start_correction", "step_error_max",
             "momentum_max", "identity_max", "momentum_checked")

    def __init__(self, e_total: float, dt: float, m: float = 1.0):
        self.e_total, self.dt, self.m = float(e_total), float(dt), float(m)
        self.U = self.W = self.e2 = 0.0
        self.count = self.steps = 0
        self.start_correction = 0.0
        self.momentum_checked = True
        self.step_error_max = self.momentum_max = self.identity_max = 0.0
        self._bad = None

    def step(self, kinetic: float, zeta: float, zeta_gauss: float, momentum) -> None:
        """One full step: peculiar kinetic energy, the constraint's and the Gaussian multiplier,
        the total peculiar momentum (shape (2,))."""
        if self._bad is None and not (math.isfinite(zeta) and math.isfinite(kinetic)
                                      and kinetic > 0.0):
            self._bad = f"the multiplier or the kinetic energy is not finite (zeta {zeta!r}, K {kinetic!r})"
            return
        two_k_dt = 2.0 * kinetic * self.dt
        p = math.hypot(float(momentum[0]), float(momentum[1])) / math.sqrt(self.m * 2.0 * kinetic)
        self.momentum_max = max(self.momentum_max, p)
        self.steps += 1
        if self.steps == 1:
            self.start_correction = 0.5 * two_k_dt * (zeta - zeta_gauss) / self.e_total
            self.momentum_checked = p <= self.momentum_tol
            return
        self.U += two_k_dt * (zeta - zeta_gauss)
        self.W += two_k_dt * zeta_gauss
        e = 0.5 * two_k_dt * (zeta - zeta_gauss) / self.e_total
        self.e2 += e * e
        self.count += 1

    @property
    def identity(self) -> float:
        """The running ``<zeta>/<zeta_G> - 1`` (``U / max(|W|, 0.1 E)``)."""
        return self.U / max(abs(self.W), 0.1 * self.e_total)

    def check(self) -> str | None:
        """Close a sample: the first failed invariant as one line (None if all hold)."""
        rms = math.sqrt(self.e2 / self.count) if self.count else 0.0
        self.e2, self.count = 0.0, 0
        self.step_error_max = max(self.step_error_max, rms)
        ident = self.identity
        self.identity_max = max(self.identity_max, abs(ident))
        if self._bad is not None:
            return self._bad
        if not rms <= self.step_tol:
            return (f"the energy error of a step (rms over a sample) {rms:.1e} > {self.step_tol:g} "
                    "of the total energy: the integration broke down (try a smaller dt)")
        if not abs(ident) <= self.identity_tol:
            return (f"the energy-balance identity <zeta>/<zeta_G> - 1 = {ident:.1e} is past "
                    f"{self.identity_tol:g}: the multiplier no longer removes the shear work")
        if self.momentum_checked and not self.momentum_max <= self.momentum_tol:
            return (f"the total peculiar momentum {self.momentum_max:.1e} sqrt(2mK) is past "
                    f"{self.momentum_tol:g}: the run left the SLLOD equations")
        return None

    def state(self) -> dict:
        return {k: getattr(self, k) for k in self.STATE}

    def restore(self, state: dict) -> None:
        for k in self.STATE:
            setattr(self, k, type(getattr(self, k))(state[k]))

    def summary(self) -> dict:
        """Attributes for ``results.h5``: the tolerances and the largest values seen."""
        return {"guard_identity_tol": self.identity_tol, "guard_step_tol": self.step_tol,
                "guard_momentum_tol": self.momentum_tol, "guard_identity_final": self.identity,
                "guard_identity_max": self.identity_max,
                "guard_step_error_max": self.step_error_max,
                "guard_momentum_max": self.momentum_max,
                "guard_momentum_checked": self.momentum_checked,
                "guard_start_correction": self.start_correction}


@dataclass(eq=False)
class _Sheared:
    """The state :func:`run_shear` advances (mutable: one object for the whole run): positions,
    lab velocities, the next first half kick's external force, the forces, the Verlet list and
    the positions and tilt it was built at."""

    x: np.ndarray
    v: np.ndarray
    f_ext: np.ndarray
    sf: "ShearForces"
    pairs: object
    x_ref: np.ndarray
    tilt_ref: float
    step: int = 0


@dataclass(frozen=True, eq=False)
class NumpyShearRecord:
    """Per-step record of :func:`run_shear` (index 0 is the initial state).

    Attributes (arrays of shape (steps + 1,) unless said)
    ----------
    time : times
    pk : (steps + 1, 3) kinetic ``sum m c c`` components xx, xy, yy
    pphi : (steps + 1, 3) potential ``sum r F`` components xx, xy, yy
    internal, kinetic : SPAM internal energy (self terms included) and peculiar kinetic energy
    zeta, zeta_gauss : the multiplier used and the continuous Gaussian one
    x, v : final positions (wrapped) and lab velocities, (N, 2)
    tilt : final tilt
    wall : seconds
    guard : the invariants' tolerances and largest values (:meth:`ShearGuard.summary`)
    """

    time: np.ndarray
    pk: np.ndarray
    pphi: np.ndarray
    internal: np.ndarray
    kinetic: np.ndarray
    zeta: np.ndarray
    zeta_gauss: np.ndarray
    x: np.ndarray
    v: np.ndarray
    tilt: float
    wall: float
    guard: dict = field(default_factory=dict)

    @property
    def total(self) -> np.ndarray:
        return self.internal + self.kinetic


def run_shear(x0, v0, box, kernel: Lucy, eos, *, rate: float, dt: float, steps: int,
              energy: float | None = None, m: float = 1.0, ensemble: str = "isoenergetic",
              variant: str = "sllod", skin: float = 1.0, box_lag: bool = False) -> NumpyShearRecord:
    """Integrate Gaussian SLLOD with Lees-Edwards images (the scheme of the module notes).

    Parameters
    ----------
    x0 : array_like, shape (N, 2)
        Positions in the primary cell ``[0, Lx) x [0, Ly)``, tilt 0 at t = 0.
    v0 : array_like, shape (N, 2)
        Lab velocities (peculiar plus ``rate * y``).
    box : array_like, shape (2,)
    kernel, eos
        Weight function and equation of state (SPAM form).
    rate : float
        Shear rate (>= 0).
    dt : float
        Time step.
    steps : int
        Number of steps.
    energy : float, optional
        Total energy to hold (internal, self terms included, plus peculiar kinetic); default the
        initial one.
    ensemble : {"isoenergetic", "isokinetic"}
    variant : {"sllod", "lammps-legacy"}
    skin : float
        Verlet-list skin; the list is rebuilt (and positions wrapped) when twice the largest
        displacement plus the tilt change since the build exceeds it.
    box_lag : bool
        True: the forces of step n+1 see the tilt of step n (plain ``fix deform``; first-order
        error). False (default, pyspam's LAMMPS run): the tilt of their own time, and ``eps Ly dt``
        at step 0.
    """
    if ensemble not in ENSEMBLES:
        raise ParameterError("ensemble", f"one of {', '.join(ENSEMBLES)}", ensemble)
    if variant not in VARIANTS:
        raise ParameterError("variant", f"one of {', '.join(VARIANTS)}", variant)
    coupling = VARIANTS[variant]
    box = np.asarray(box, dtype=np.float64)
    ly = float(box[1])
    x = np.array(x0, dtype=np.float64)
    v = np.array(v0, dtype=np.float64)
    t0 = time.perf_counter()
    ahead = 0 if box_lag else 1  # the box the forces of step k see: tilt (k - 1 + ahead) eps Ly dt
    tilt0 = rate * ly * ahead * dt
    cut = kernel.radius + skin

    def build(xb, tilt):
        return sheared_pairs(xb, box, tilt, cut), xb.copy(), tilt

    pairs, x_ref, tilt_ref = build(x, tilt0)
    sf = shear_forces(x, box, tilt0, kernel, eos, m, pairs)
    c = peculiar(x, v, rate)
    f_ext, zeta0 = half_kick_force(c, sf.f, sf.virial[1], rate, m, ensemble, coupling)
    k0 = 0.5 * m * float(np.sum(c * c))
    e_target = sf.internal + k0 if energy is None else float(energy)
    n1 = steps + 1
    rec = {k: np.empty(n1) for k in ("internal", "kinetic", "zeta", "zeta_gauss")}
    pk, pphi = np.empty((n1, 3)), np.empty((n1, 3))

    def record(k, c, sf, zeta, zeta_gauss):
        pk[k] = m * np.array([np.sum(c[:, 0] ** 2), np.sum(c[:, 0] * c[:, 1]), np.sum(c[:, 1] ** 2)])
        pphi[k] = sf.virial
        rec["internal"][k] = sf.internal
        rec["kinetic"][k] = 0.5 * m * float(np.sum(c * c))
        rec["zeta"][k] = zeta
        rec["zeta_gauss"][k] = zeta_gauss

    record(0, c, sf, zeta0, zeta0)
    guard = ShearGuard(e_target, dt, m)
    check_every = max(1, int(round(1.0 / dt)))
    st = _Sheared(x=x, v=v, f_ext=f_ext, sf=sf, pairs=pairs, x_ref=x_ref, tilt_ref=tilt_ref)

    def advance(st: _Sheared) -> _Sheared:
        n = st.step
        v_half = st.v + (0.5 * dt / m) * (st.sf.f + st.f_ext)
        x = st.x + dt * v_half
        tilt_now = rate * ly * (n + ahead) * dt  # the box after the end of step n
        disp = np.sqrt(np.max(np.sum((x - st.x_ref) ** 2, axis=1)))
        if 2.0 * disp + abs(tilt_now - st.tilt_ref) > skin:
            x, v_half = wrap_lees_edwards(x, v_half, box, tilt_now, rate)
            st.pairs, st.x_ref, st.tilt_ref = build(x, tilt_now)
        sf = shear_forces(x, box, tilt_now, kernel, eos, m, st.pairs)
        k_target = e_target - sf.internal if ensemble == "isoenergetic" else k0
        c, zeta, _ = constrain_full_step(v_half, sf.f, x, rate, dt, m, k_target, coupling)
        v = c.copy()
        v[:, 0] += rate * x[:, 1]
        st.f_ext, zeta_gauss = half_kick_force(c, sf.f, sf.virial[1], rate, m, ensemble, coupling)
        st.x, st.v, st.sf, st.step = x, v, sf, n + 1
        record(n + 1, c, sf, zeta, zeta_gauss)
        guard.step(rec["kinetic"][n + 1], zeta, zeta_gauss, m * c.sum(axis=0))
        return st

    def check(st: _Sheared) -> None:
        failure = guard.check()
        if failure is not None:
            raise InstabilityError(f"shear stopped at t = {st.step * dt:g} (step {st.step}): "
                                   f"{failure}", st.step)

    st = drive(st, advance, steps,
               [(lambda k: k % check_every == 0 or k == steps, check)])
    x, v = st.x, st.v
    tilt_end = rate * ly * steps * dt  # the tilt at the final time
    xw, vw = wrap_lees_edwards(x, v, box, tilt_end, rate)
    return NumpyShearRecord(time=dt * np.arange(n1), pk=pk, pphi=pphi, internal=rec["internal"],
                       kinetic=rec["kinetic"], zeta=rec["zeta"], zeta_gauss=rec["zeta_gauss"],
                       x=xw, v=vw, tilt=tilt_end, wall=time.perf_counter() - t0,
                       guard=guard.summary())
