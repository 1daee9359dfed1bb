"""Pure-numpy reference engine: smooth-particle (SPAM) dynamics of a barotropic gas in a periodic 2D box.

The engine integrates the SPAM equation of motion of Hoover & Posch, Sec. II,

.. math::

    m \\dot v_i = -m^2 \\sum_j \\Bigl[\\Bigl(\\frac{P}{\\rho^2}\\Bigr)_i + \\Bigl(\\frac{P}{\\rho^2}\\Bigr)_j\\Bigr]
    \\nabla_i w_{ij}, \\qquad \\rho_i = m \\sum_j w(r_{ij}) \\ \\text{(self term included)},

with :math:`P(\\rho)` from an equation-of-state object (:mod:`pyspam.eos`). For the isomorphic gas
:math:`P = (D^2/2m)\\rho^2` this equals molecular dynamics with the pair potential
:math:`\\phi = m D^2 w`; the engine nevertheless evaluates the SPAM form (densities first, then
:math:`P/\\rho^2`), so that equality is something the project can test, not something assumed.

Design (in the style of jax-md): small pure functions over arrays, a frozen :class:`State`, and
integrators ``step(state, dt, accel_fn) -> State`` that know nothing about kernels or neighbour
lists. The engine is three modules: this one (state, integrators, :func:`run`), :mod:`pyspam.spam`
(densities, accelerations, energy, :class:`SpamForce`) and :mod:`pyspam.neighbours` (pair geometry
over :class:`pyspam.space.Box`, cell lists, Verlet lists); their public names are re-exported here. The only mutable object is :class:`SpamForce`, the acceleration function used by :func:`run`,
which caches a Verlet neighbour list and rebuilds it only when some particle has moved more than
half the skin since the last build.

Conventions
-----------
* Reduced units, ``m = D = 1`` by default, lengths in initial lattice spacings, 2D.
* ``x`` and ``v`` have shape (N, 2), float64. ``box`` has shape (2,): the side lengths of a periodic
  box whose lower corner is at the origin. Positions need not lie inside the box: every pair
  separation is reduced by the minimum-image convention, and the integrators never wrap positions
  (so trajectories stay continuous and exactly time-reversible). :func:`run` writes positions wrapped
  into ``[0, box)`` to the dump.
* ``r_ij = r_i - r_j``; ``grad_i w_ij = w'(r) r_ij / r = -f_over_r(r) r_ij``, which is finite (zero)
  for coincident particles.
* Pair lists ``(i, j)`` hold every unordered pair once with ``i < j``, sorted by ``(i, j)``.

Minimum image and small boxes
-----------------------------
The interaction is evaluated with the minimum-image convention, which is exact only if no particle
can see two images of another, i.e. every box side is larger than ``2 * cutoff`` (twice the kernel
radius). Smaller boxes are refused with :class:`~pyspam.errors.ParameterError` naming ``box``.
A Verlet list with skin is built as "all pairs whose minimum-image distance is below
``cutoff + skin``"; this stays exact even when a side lies between ``2 * cutoff`` and
``2 * (cutoff + skin)``: a pair that comes within ``cutoff`` (through its unique near image) before
the next rebuild was within ``cutoff + skin`` of that image at the build, hence its minimum-image
distance then was below ``cutoff + skin`` and it is in the list. Only the pair's identity is stored,
the image is re-chosen at each evaluation.
"""

from __future__ import annotations

import math
import numbers
import time
from dataclasses import dataclass, field
from typing import Callable

import numpy as np

from .dump import write_frame
from .errors import ParameterError
from .kernels import check_positive
from .neighbours import (NeighbourList, as_box, as_positions, build_neighbour_list, minimum_image,
                         needs_rebuild, neighbour_pairs, pair_vectors, update_neighbour_list,
                         wrap_positions)
from .space import Box
from .spam import Energies, SpamForce, density, spam_accelerations, spam_energy

__all__ = [
    "wrap_positions",
    "minimum_image",
    "neighbour_pairs",
    "pair_vectors",
    "density",
    "spam_accelerations",
    "NeighbourList",
    "build_neighbour_list",
    "needs_rebuild",
    "update_neighbour_list",
    "SpamForce",
    "State",
    "init_state",
    "verlet_step",
    "rk4_step",
    "INTEGRATORS",
    "Energies",
    "spam_energy",
    "NumpyRecord",
    "Periodic",
    "drive",
    "run",
    "sample_trajectory",
]

def _check_int(name: str, value, minimum: int) -> int:
    if isinstance(value, bool) or not isinstance(value, numbers.Integral) or int(value) < minimum:
        raise ParameterError(name, f"an integer >= {minimum}", value)
    return int(value)


# --------------------------------------------------------------------------------------------------
# state and integrators


@dataclass(frozen=True, eq=False)
class State:
    """Frozen dynamical state.

    Attributes
    ----------
    x : ndarray, shape (N, 2)
        Positions, lattice spacings (continuous, not wrapped).
    v : ndarray, shape (N, 2)
        Velocities, lattice spacings per time unit.
    t : float
        Time, units of ``m / (D rho_0)``.
    a : ndarray, shape (N, 2), or None
        Cached acceleration at ``x`` (``None``: not yet computed; the integrators compute it).
    step : int
        Number of steps taken.
    """

    x: np.ndarray
    v: np.ndarray
    t: float = 0.0
    a: np.ndarray | None = field(default=None, repr=False)
    step: int = 0


AccelFn = Callable[[np.ndarray], np.ndarray]


def init_state(x, v, accel_fn: AccelFn | None = None, t: float = 0.0) -> State:
    """A :class:`State` from positions and velocities (copied), with ``a = accel_fn(x)`` if given.

    Parameters
    ----------
    x : array_like, shape (N, 2)
        Positions, lattice spacings.
    v : array_like, shape (N, 2)
        Velocities, lattice spacings per time unit.
    accel_fn : callable, optional
        ``accel_fn(x) -> a`` (shape (N, 2)); without it ``a`` is left ``None`` and the first step
        computes it.
    t : float, optional
        Initial time.

    Returns
    -------
    State
    """
    x = as_positions(x, "x").copy()
    v = as_positions(v, "v").copy()
    if v.shape != x.shape:
        raise ParameterError("v", f"an array of the shape of x {x.shape}", v.shape)
    a = None if accel_fn is None else accel_fn(x)
    return State(x=x, v=v, t=float(t), a=a)


def _accel(state: State, accel_fn: AccelFn) -> np.ndarray:
    return accel_fn(state.x) if state.a is None else state.a


def verlet_step(state: State, dt: float, accel_fn: AccelFn) -> State:
    """One velocity-Verlet step (kick-drift-kick, as LAMMPS ``fix nve``).

    ``v += a dt/2; x += v dt; a = accel_fn(x); v += a dt/2``. One force evaluation per step
    (the acceleration at the new positions is cached in the returned state).

    Parameters
    ----------
    state : State
    dt : float
        Time step, > 0 (not validated here; :func:`run` validates).
    accel_fn : callable
        ``accel_fn(x) -> a``, both shape (N, 2).

    Returns
    -------
    State
    """
    a = _accel(state, accel_fn)
    half = 0.5 * dt
    v = state.v + half * a
    x = state.x + dt * v
    a_new = accel_fn(x)
    v += half * a_new
    return State(x=x, v=v, t=state.t + dt, a=a_new, step=state.step + 1)


def rk4_step(state: State, dt: float, accel_fn: AccelFn) -> State:
    """One classical fourth-order Runge-Kutta step on ``(x, v)``, ``dx/dt = v``, ``dv/dt = a(x)``.

    The paper's integrator (Sec. IV). Four force evaluations per step: the stage-1 acceleration is
    the one cached in ``state`` (computed if absent) and the acceleration at the new positions is
    cached in the returned state for the next step.

    Parameters
    ----------
    state : State
    dt : float
        Time step, > 0.
    accel_fn : callable
        ``accel_fn(x) -> a``, both shape (N, 2).

    Returns
    -------
    State
    """
    x, v = state.x, state.v
    a1 = _accel(state, accel_fn)
    half = 0.5 * dt
    v2 = v + half * a1
    a2 = accel_fn(x + half * v)
    v3 = v + half * a2
    a3 = accel_fn(x + half * v2)
    v4 = v + dt * a3
    a4 = accel_fn(x + dt * v3)
    sixth = dt / 6.0
    x_new = x + sixth * (v + 2.0 * (v2 + v3) + v4)
    v_new = v + sixth * (a1 + 2.0 * (a2 + a3) + a4)
    return State(x=x_new, v=v_new, t=state.t + dt, a=accel_fn(x_new), step=state.step + 1)


INTEGRATORS = {"verlet": verlet_step, "rk4": rk4_step}


class Periodic:
    """A trigger that fires on the steps that are multiples of ``period`` (as HOOMD-blue's
    ``trigger.Periodic``)."""

    def __init__(self, period: int):
        self.period = _check_int("period", period, 1)

    def __call__(self, step: int) -> bool:
        return step % self.period == 0


def drive(state, advance, steps: int, actions=()):
    """The numpy engine's one run loop: ``state = advance(state)`` until ``state.step`` reaches
    ``steps``, and after each step every ``(trigger, action)`` of ``actions`` whose
    ``trigger(step)`` is true, in the order given: ``action(state)``, which may return a
    replacement state (a velocity reversal) or None.

    ``state`` is anything with an integer ``step``: the frozen :class:`State` of the free expansion,
    the sheared state of :func:`pyspam.numpy_shear.run_shear`. Dumps, energy guards, checkpoints,
    progress and stopping on a signal are all actions (:func:`run`); an action stops the run by
    raising.
    """
    while state.step < steps:
        state = advance(state)
        for trigger, action in actions:
            if trigger(state.step):
                new = action(state)
                if new is not None:
                    state = new
    return state


@dataclass(frozen=True, eq=False)
class NumpyRecord:
    """Summary of a :func:`run`.

    Attributes
    ----------
    steps : int
        Steps taken.
    wall_time : float
        Wall-clock seconds of this call's integration loop (dumps and energies included).
    integrator : str
        Name of the integrator.
    dt : float
        Time step.
    dump_steps : ndarray of int, shape (F,)
        Step numbers of the dumped frames.
    times : ndarray, shape (F,)
        Times of the dumped frames.
    internal, kinetic : ndarray, shape (F,)
        Internal and kinetic energies at the dumped frames.
    neighbour_builds, force_evaluations : int
        Work counters of the whole run: a resumed run's (``start``) are those its checkpoint
        carries plus this call's.
    wall_time_all : float
        :attr:`wall_time` plus, for a resumed run, the loop's seconds its checkpoint carries
        (the earlier sessions' work up to that checkpoint).
    """

    steps: int
    wall_time: float
    integrator: str
    dt: float
    dump_steps: np.ndarray
    times: np.ndarray
    internal: np.ndarray
    kinetic: np.ndarray
    neighbour_builds: int
    force_evaluations: int
    wall_time_all: float

    @property
    def total(self) -> np.ndarray:
        """Total energy at the dumped frames, shape (F,)."""
        return self.internal + self.kinetic


def run(
    x0,
    v0,
    box,
    kernel,
    eos,
    dt,
    steps,
    dump_every,
    integrator="verlet",
    m=1.0,
    dump=None,
    progress=None,
    *,
    skin=1.0,
    energy_threshold=None,
    rho_max=1.0,
    v_max=None,
    start=None,
    on_frame=None,
    stop=None,
):
    """Integrate the SPAM equations of motion with a fixed time step.

    Parameters
    ----------
    x0, v0 : array_like, shape (N, 2)
        Initial positions (lattice spacings) and velocities (lattice spacings per time unit).
    box : array_like, shape (2,), or Box
        Periodic box side lengths, lower corner at the origin; each > ``2 * kernel.radius``; or a
        :class:`pyspam.space.Box` with a fixed tilt (the hexagonal cell; see :class:`SpamForce`).
    kernel : Lucy
        Weight function.
    eos : pyspam.eos.EquationOfState
        Equation of state.
    dt : float
        Time step (finite, > 0), units ``m / (D rho_0)``.
    steps : int
        Number of steps (>= 0).
    dump_every : int
        Frame interval (>= 1): frames (and energies) at steps 0, dump_every, 2 dump_every, ...
    integrator : {"verlet", "rk4"}
        Velocity Verlet (as LAMMPS ``fix nve``) or classical RK4 (the paper's choice).
    m : float, optional
        Particle mass.
    dump : text file, optional
        Open file; each frame is written with :func:`pyspam.dump.write_frame`, box ``(0, 0)`` to
        ``box``, positions wrapped into ``[0, box)``.
    progress : callable, optional
        ``progress(step, steps)``, called after each frame.
    skin : float, optional
        Verlet-list skin, lattice spacings (keyword only).
    energy_threshold : float, optional
        If given, the relative total-energy error is checked every ``min(dump_every, 10)`` steps
        and the run stops with :class:`~pyspam.errors.InstabilityError` once it passes the
        threshold or is not finite (keyword only).
    rho_max, v_max : float, optional
        Densest state and fastest speed expected, for the stability estimate in that message.
    start : dict, optional
        Resume from a checkpoint: ``x``, ``v``, ``t``, ``step`` of the last frame and the lists
        ``frames``, ``times``, ``internal``, ``kinetic`` up to it, with the counters
        ``neighbour_builds``, ``force_evaluations`` and ``wall_time`` so far (as given to
        ``on_frame``; a checkpoint without the counters counts from zero).
        The forces are recomputed from ``x``, which gives bit-identical continuations (a fresh
        neighbour list gives the same forces as a cached one).
    on_frame : callable, optional
        ``on_frame(state, records)`` after each frame is written (for checkpoints).
    stop : pyspam.interrupt.StopRequest, optional
        Checked after each frame: if a signal arrived, :class:`~pyspam.errors.Interrupted` is
        raised there.

    Returns
    -------
    state : State
        Final state (positions continuous, not wrapped).
    record : NumpyRecord
        Steps, wall time and energies at the dumped frames.
    """
    dt = check_positive("dt", dt)
    steps = _check_int("steps", steps, 0)
    dump_every = _check_int("dump_every", dump_every, 1)
    if not isinstance(integrator, str) or integrator not in INTEGRATORS:
        raise ParameterError("integrator", "one of " + ", ".join(repr(k) for k in sorted(INTEGRATORS)), integrator)
    step_fn = INTEGRATORS[integrator]
    cell = box if isinstance(box, Box) else Box(as_box(box))  # the dump's wrap and bounds
    force = SpamForce(box, kernel, eos, m=m, skin=skin)
    x0 = as_positions(x0, "x0")
    v0 = as_positions(v0, "v0")
    if v0.shape != x0.shape:
        raise ParameterError("v0", f"an array of the shape of x0 {x0.shape}", v0.shape)
    lo = (0.0,) * cell.dim
    hi = tuple(float(L) for L in cell.sides)
    frames, times, internal, kinetic = [], [], [], []
    builds0, calls0, wall0 = 0, 0, 0.0  # the counters of the sessions before a resumed one
    if start is not None:
        frames, times = list(start["frames"]), list(start["times"])
        internal, kinetic = list(start["internal"]), list(start["kinetic"])
        builds0 = int(start.get("neighbour_builds", 0))
        calls0 = int(start.get("force_evaluations", 0))
        wall0 = float(start.get("wall_time", 0.0))

    def frame(state: State) -> None:
        e = force.energy(state.x, state.v)
        frames.append(state.step)
        times.append(state.t)
        internal.append(e.internal)
        kinetic.append(e.kinetic)
        if dump is not None:
            write_frame(dump, state.step, lo, hi, cell.wrap(state.x), state.v, tilt=cell.tilt)
        if progress is not None:
            progress(state.step, steps)
        if on_frame is not None:
            on_frame(state, {"frames": frames, "times": times, "internal": internal,
                             "kinetic": kinetic, "neighbour_builds": builds0 + force.n_builds,
                             "force_evaluations": calls0 + force.n_calls,
                             "wall_time": wall0 + time.perf_counter() - t0})
        if stop is not None and stop.requested:
            from .errors import Interrupted

            raise Interrupted(f"interrupted by {stop.describe()} at step {state.step}",
                              stop.signum, state.step)

    t0 = time.perf_counter()
    if start is None:
        state = init_state(x0, v0, force)
        frame(state)
    else:
        state = init_state(np.asarray(start["x"], float), np.asarray(start["v"], float), force,
                           t=float(start["t"]))
        state = State(x=state.x, v=state.v, t=state.t, a=state.a, step=int(start["step"]))
    e0 = internal[0] + kinetic[0]
    check_every = max(1, min(dump_every, 10))
    if v_max is None:
        v_max = max(float(np.max(np.sqrt(np.sum(v0 * v0, axis=1)))), math.sqrt(2.0))

    def guard(state: State) -> None:
        e = force.energy(state.x, state.v).total if np.all(np.isfinite(state.x)) else math.nan
        drift = abs(e / e0 - 1.0)
        if not drift <= energy_threshold:  # also catches NaN
            from .errors import InstabilityError
            from .stability import instability_message

            what = (f"energy error {drift:.2e} > {energy_threshold:g}" if math.isfinite(drift)
                    else "the energy is not finite")
            raise InstabilityError(instability_message(
                state.step, state.t, what, dt, kernel.h, rho_max, v_max), state.step)

    actions = [(Periodic(dump_every), frame)]
    if energy_threshold is not None:
        actions.append((Periodic(check_every), guard))
    state = drive(state, lambda st: step_fn(st, dt, force), steps, actions)
    wall = time.perf_counter() - t0
    record = NumpyRecord(
        steps=steps,
        wall_time=wall,
        integrator=integrator,
        dt=dt,
        dump_steps=np.asarray(frames, dtype=np.int64),
        times=np.asarray(times),
        internal=np.asarray(internal),
        kinetic=np.asarray(kinetic),
        neighbour_builds=builds0 + force.n_builds,
        force_evaluations=calls0 + force.n_calls,
        wall_time_all=wall0 + wall,
    )
    return state, record


def sample_trajectory(x, v, box, kernel, eos=None, *, dt, every, samples, reverse_at=None,
                      integrator="verlet", m=1.0, skin=1.0, timing: dict | None = None):
    """Counterpart of :func:`pyspam.lammps_engine.sample_trajectory`: ``(X, V)`` of shape
    (samples, N, 2) every ``every`` steps, the start included, velocities negated after sample
    ``reverse_at`` if given. Positions are continuous, not wrapped. ``eos`` defaults to the
    isomorphic ideal gas; ``timing['run']`` receives the seconds spent stepping."""
    if eos is None:
        from .eos import IsomorphicIdealGas

        eos = IsomorphicIdealGas(m=m)
    force = SpamForce(box, kernel, eos, m=m, skin=skin)
    state = init_state(np.asarray(x, float), np.asarray(v, float), force)
    step = INTEGRATORS[integrator]
    X, V = [state.x], [state.v]

    def sample(st: State):
        X.append(st.x)
        V.append(st.v)
        if reverse_at is not None and len(X) == reverse_at + 1:
            return State(x=st.x, v=-st.v, t=st.t, a=st.a, step=st.step)
        return None

    if reverse_at is not None and reverse_at == 0:
        state = State(x=state.x, v=-state.v, t=state.t, a=state.a, step=state.step)
    tic = time.perf_counter()
    drive(state, lambda st: step(st, dt, force), every * (samples - 1), [(Periodic(every), sample)])
    wall = time.perf_counter() - tic
    if timing is not None:
        timing["run"] = wall
    return np.array(X), np.array(V)
