"""Scene and pipeline, Lyapunov: ``pyspam lyapunov`` (issue 16), a free expansion carried with its
tangent vectors in the numpy engine, optionally continued in the expanded (equilibrium) state.

What is measured (:mod:`pyspam.lyapunov` for the tangent map and the QR step):

* the global spectrum, ``lyapunov/exponents``: the time averages of ln R_ii / dt_QR over every QR
  interval with t > 0 (the whole run after the warm-up), in the order of the vectors;
* per QR interval (so that any window can be formed later): the local exponents ``local``
  (n_qr, k), the interval's end time ``time``, the sum of all ln R_ii ``ln_r_sum`` (zero to
  round-off with the full spectrum: the map is symplectic), the largest local exponent
  ``lambda_1``, and two local Kolmogorov-Sinai entropies:
  ``h_ks`` = the sum of the first dN local exponents (the growth rate of the dN-volume spanned by
  the leading vectors, whose time average is the sum of the dN largest exponents: 2N - 3 positive
  and three of the six that vanish, so Pesin's sum; it needs only the first dN vectors,
  ``--vectors ks``), and ``h_positive`` = the sum of those local exponents that happen to be
  positive (the literal "instantaneous summed positive exponents"; biased upward by the
  fluctuations of the near-zero ones; the full spectrum only);
* on frames every few QR intervals, the usual series of :func:`pyspam.analysis.frame_quantities`
  (S_lab, S_lag, S_grid, S_gibbs, the energies) of the same states, from the float64 state (no dump:
  this scene needs none).

The tangent vectors are converged before t = 0 (``warmup``): the dynamics is reversible, so the
initial state is run back ``warmup`` tau (velocities reversed) and the vectors are carried forward
from there through t = 0; the intervals before t = 0 are kept (negative times) but not averaged.
Random vectors started at t = 0 would put their own convergence into the first intervals, where
the expansion is fastest.

Guards, each stopping the run with its results marked invalid in one line: the relative energy
error (:data:`ENERGY_LIMIT`), and with the full spectrum the per-interval sum of all ln R_ii
(:data:`SYMPLECTIC_LIMIT`).
"""

from __future__ import annotations

import math
import shlex
import time
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from .errors import OutputExistsError, ParameterError
from .scenes import FreeExpansion, check_int

RESULTS_FILE = "results.h5"
RUN_FILE = "run.json"
CHECKPOINT_FILE = "checkpoint.npz"
#: the largest relative energy error a run may reach (velocity Verlet at dt = 0.05 gives ~1e-5)
ENERGY_LIMIT = 1e-3
#: the largest |sum of all 2dN ln R_ii| of one QR interval (round-off gives ~1e-13 at N = 256)
SYMPLECTIC_LIMIT = 1e-9
#: units of the ``lyapunov`` datasets
RATE_UNITS = "1/(m/(D rho0)) (inverse time)"


@dataclass(frozen=True)
class LyapunovScene:
    """A free expansion (:class:`~pyspam.scenes.FreeExpansion`, 2D, the paper's gas) with k tangent
    vectors.

    Parameters
    ----------
    side, h, dt, seed :
        As :class:`~pyspam.scenes.FreeExpansion` (N = side^2, box 2 side; ``seed`` the random
        velocities).
    t_end : float
        The expansion's length in tau = 2L/c0 (> 0).
    equilibrium : float
        Its continuation in the expanded state, in tau (>= 0).
    vectors : str
        ``"full"`` (all 4N: the whole spectrum), ``"ks"`` (the first 2N, enough for the KS
        entropy) or an integer K in [1, 4N].
    qr_every : int
        Steps between QR re-orthonormalisations (>= 1).
    basis_seed : int
        Seed of the initial tangent basis.
    warmup : float
        The back-run before t = 0 over which the vectors converge, in tau (>= 0).
    frames : int
        Frames of the entropy series over the expansion (>= 2); the same spacing continues
        through the equilibrium part.
    integrator : {"verlet", "rk4"}
        The trajectory's and the tangent flow's integrator (RK4: the second implementation).

    Examples
    --------
    >>> scene = LyapunovScene(side=8, h=3.0, vectors="ks", equilibrium=1.0)
    >>> scene.n, scene.n_vectors, scene.tau, scene.steps
    (64, 128, 16.0, 960)
    >>> report = run_lyapunov(scene, "runs/ly-demo")                 # doctest: +SKIP
    >>> report.attrs["lambda_max"], report.lyapunov["h_ks"].shape      # doctest: +SKIP
    """

    side: int = 8
    h: float = 3.0
    dt: float = 0.05
    t_end: float = 2.0
    equilibrium: float = 0.0
    vectors: str = "full"
    qr_every: int = 5
    seed: int = 1
    basis_seed: int = 0
    warmup: float = 0.5
    frames: int = 41
    integrator: str = "verlet"

    def __post_init__(self):
        object.__setattr__(self, "side", check_int("side", self.side, 2, 64))
        object.__setattr__(self, "qr_every", check_int("qr_every", self.qr_every, 1))
        object.__setattr__(self, "basis_seed", check_int("basis_seed", self.basis_seed, 0))
        object.__setattr__(self, "frames", check_int("frames", self.frames, 2))
        for name, lo, strict in (("t_end", 0.0, True), ("equilibrium", 0.0, False),
                                 ("warmup", 0.0, False)):
            val = getattr(self, name)
            if not isinstance(val, (int, float)) or isinstance(val, bool) or not math.isfinite(val) \
                    or (val <= lo if strict else val < lo):
                raise ParameterError(name, f"a finite number {'>' if strict else '>='} {lo:g}", val)
        if self.integrator not in ("verlet", "rk4"):
            raise ParameterError("integrator", "verlet or rk4", self.integrator)
        vec = str(self.vectors)
        full = 4 * self.side ** 2
        if vec not in ("full", "ks"):
            try:
                k = int(vec)
            except ValueError:
                k = 0
            if not 1 <= k <= full or str(k) != vec.strip():
                raise ParameterError("vectors", f"full, ks or an integer in [1, {full}]",
                                     self.vectors)
            vec = str(k)
        object.__setattr__(self, "vectors", vec)
        self.expansion  # noqa: B018  (validates side, h, dt, seed through FreeExpansion)

    @property
    def expansion(self) -> FreeExpansion:
        return FreeExpansion(side=self.side, h=self.h, dt=self.dt, seed=self.seed, frames=2,
                             t_end=self.t_end)

    @property
    def n(self) -> int:
        return self.side ** 2

    @property
    def tau(self) -> float:
        return self.expansion.tau

    @property
    def n_vectors(self) -> int:
        return {"full": 4 * self.n, "ks": 2 * self.n}.get(self.vectors) or int(self.vectors)

    def _qr_steps(self, t_tau: float) -> int:
        """``t_tau`` tau in steps, rounded to whole QR intervals."""
        return self.qr_every * int(round(t_tau * self.tau / self.dt / self.qr_every))

    @property
    def warmup_steps(self) -> int:
        return self._qr_steps(self.warmup)

    @property
    def expansion_steps(self) -> int:
        return max(self.qr_every, self._qr_steps(self.t_end))

    @property
    def steps(self) -> int:
        """Steps after t = 0 (the expansion and its continuation)."""
        return self.expansion_steps + self._qr_steps(self.equilibrium)

    @property
    def frame_every(self) -> int:
        return max(1, int(round(self.expansion_steps / (self.frames - 1))))

    def arguments(self) -> dict:
        return asdict(self)

    def parameters(self) -> dict:
        return {"scene": "lyapunov", **self.arguments(), "N": self.n, "tau": self.tau,
                "n_vectors": self.n_vectors,
                "qr_interval": self.qr_every * self.dt, "steps": self.steps,
                "warmup_steps": self.warmup_steps, "expansion_steps": self.expansion_steps,
                "frame_every": self.frame_every, "engine": "numpy",
                "t_expansion_end": self.expansion_steps * self.dt}


@dataclass
class LyapunovReport:
    run_dir: Path
    results_file: Path
    attrs: dict
    series: dict
    lyapunov: dict


class _Recorder:
    """What the run keeps: the QR intervals and the frames (a checkpoint's arrays)."""

    def __init__(self, start: dict | None = None):
        if start is None:
            self.ln_r, self.qr_time, self.frames = [], [], {}
        else:
            self.ln_r = list(start["ln_r"])
            self.qr_time = list(start["qr_time"])
            self.frames = {key[6:]: list(start[key]) for key in start if key.startswith("frame_")}

    def frame(self, values: dict) -> None:
        for key, val in values.items():
            self.frames.setdefault(key, []).append(val)

    def arrays(self) -> dict:
        return {"ln_r": np.array(self.ln_r), "qr_time": np.array(self.qr_time),
                **{f"frame_{k}": np.array(v) for k, v in self.frames.items()}}


def _initial(scene: LyapunovScene):
    """``(x, v, t, step, box)`` at the start of the warm-up: the lattice run back ``warmup``
    tau (velocities reversed, then reversed again)."""
    from .numpy_engine import sample_trajectory

    st = scene.expansion.initial_state()
    x, v = st.x - st.box_lo, st.v
    w = scene.warmup_steps
    if w == 0:
        return x, v, 0.0, 0, st.box
    X, V = sample_trajectory(x, -v, st.box, scene.expansion.kernel, dt=scene.dt, every=w,
                             samples=2)
    return X[-1], -V[-1], -w * scene.dt, -w, st.box


def _lyapunov_datasets(scene: LyapunovScene, rec: _Recorder) -> dict:
    ln_r = np.array(rec.ln_r).reshape(-1, scene.n_vectors)
    t = np.array(rec.qr_time)
    interval = scene.qr_every * scene.dt
    local = ln_r / interval
    after = t > 1e-9 * scene.dt
    dn = 2 * scene.n
    out = {"time": t, "local": local, "ln_r_sum": ln_r.sum(axis=1), "lambda_1": local[:, 0],
           "exponents": local[after].mean(axis=0) if after.any() else np.full(local.shape[1],
                                                                              math.nan)}
    out["h_ks"] = local[:, :dn].sum(axis=1) if local.shape[1] >= dn else np.full(len(t), math.nan)
    out["h_positive"] = (np.where(local > 0, local, 0.0).sum(axis=1)
                         if local.shape[1] == 2 * dn else np.full(len(t), math.nan))
    return out


def summary(scene: LyapunovScene, lyap: dict) -> dict:
    """The run's headline numbers from its ``lyapunov`` datasets: lambda_max, the KS sum and its
    equilibrium value (the mean of h_ks over the continuation, if any), the excess integral
    int_0^{t_exp} [h_ks(t) - h_eq] dt, the symplectic check."""
    t, h = lyap["time"], lyap["h_ks"]
    interval = scene.qr_every * scene.dt
    t_exp = scene.expansion_steps * scene.dt
    e = lyap["exponents"]
    out = {"lambda_max": float(e[0]) if len(e) else math.nan,
           "ks_sum": float(np.sum(e[: 2 * scene.n])) if len(e) >= 2 * scene.n else math.nan,
           "sum_all_exponents": float(np.sum(e)) if len(e) == 4 * scene.n else math.nan,
           "ln_r_sum_max": (float(np.max(np.abs(lyap["ln_r_sum"])))
                            if len(e) == 4 * scene.n and len(t) else math.nan)}
    eq = t > t_exp + 1e-9 * scene.dt
    exp_part = (t > 1e-9 * scene.dt) & ~eq
    out["h_ks_eq"] = float(np.mean(h[eq])) if eq.any() else math.nan
    out["h_ks_eq_std"] = float(np.std(h[eq])) if eq.any() else math.nan
    out["h_ks_excess_integral"] = (float(np.sum(h[exp_part] - out["h_ks_eq"]) * interval)
                                   if eq.any() else math.nan)
    return out


def _clear(run_dir: Path) -> None:
    for name in (RESULTS_FILE, CHECKPOINT_FILE):
        (run_dir / name).unlink(missing_ok=True)


def _resume_hint(run_dir: Path) -> str:
    return f"resume with: pyspam lyapunov --resume {shlex.quote(str(run_dir))}"


def run_lyapunov(scene: LyapunovScene, out=None, *, force: bool = False, verbose: bool = False,
                 command_line: str = "", resume: bool = False,
                 checkpoint_every: int | None = None, blas_threads: int = 1) -> LyapunovReport:
    """Run ``scene`` with its tangent vectors and write ``results.h5`` in the run directory.

    ``results.h5``: root attributes (the scene's parameters, :func:`summary`, the energy error,
    wall times, versions), ``series`` (the entropy frames) and ``lyapunov`` (module notes).
    A checkpoint (``checkpoint.npz``: state, tangent vectors, everything recorded) is written
    every ``checkpoint_every`` steps (default: every frame) and when SIGINT or SIGTERM arrives;
    ``resume=True`` continues from it and gives the uninterrupted run's results bit for bit.

    ``blas_threads`` caps BLAS's threads for the QR steps and products (threadpoolctl): one thread
    is faster at these sizes, and far faster when the other core is busy (OpenBLAS's threads spin:
    N = 64 to 4 tau took 30 s with two threads beside another job, 2.2 s with one).
    """
    from .analysis import frame_quantities
    from .errors import InstabilityError, Interrupted
    from .interrupt import StopRequest
    from .lyapunov import TANGENT_STEPS, Tangent, TangentMap, orthonormalise, random_basis
    from .numpy_engine import Periodic, State, drive, init_state
    from .results import write_json_atomic, write_npz_atomic, write_results
    from .runs import new_run_dir, progress_bar, versions
    from .spam import SpamForce
    from threadpoolctl import threadpool_limits

    t0 = time.perf_counter()
    exp = scene.expansion
    kernel, eos = exp.kernel, exp.eos
    if resume:
        run_dir = Path(out)
    else:
        run_dir = new_run_dir(out, force, f"lyapunov-L{scene.side}")
        _clear(run_dir)
        write_json_atomic(run_dir / RUN_FILE, {"scene": scene.arguments(),
                                              "command_line": command_line,
                                              "checkpoint_every": checkpoint_every})
    every = checkpoint_every or scene.frame_every  # checkpoints fall on QR steps
    every = scene.qr_every * max(1, int(round(every / scene.qr_every)))
    k = scene.n_vectors
    start = dict(np.load(run_dir / CHECKPOINT_FILE)) if resume else None
    if start is None:
        x, v, t_start, step0, box = _initial(scene)
    else:  # the checkpoint holds the state: no warm-up to redo, only the box
        box = exp.box_extent
    force = SpamForce(box, kernel, eos, m=exp.m)
    jac = TangentMap(force, box, kernel, exp.m, exp.D)
    rec = _Recorder(start)
    if start is None:
        dx, dv = random_basis(scene.n, 2, k, scene.basis_seed)
        st = init_state(x, v, force, t=t_start)
        tan = Tangent(State(st.x, st.v, st.t, st.a, step0), dx, dv)
    else:
        st = init_state(start["x"], start["v"], force, t=float(start["t"]))
        tan = Tangent(State(st.x, st.v, st.t, st.a, int(start["step"])), start["dx"].copy(),
                      start["dv"].copy())
    energy0 = float(start["energy0"]) if start is not None else float(force.energy(x, v).total)
    full = k == 4 * scene.n
    state_box = np.asarray(box, float)
    wall_prior = float(start["wall_md"]) if start is not None else 0.0
    drift_max = [float(start["drift_max"]) if start is not None else 0.0]
    base_attrs = {**scene.parameters(), "command_line": command_line, "energy_limit": ENERGY_LIMIT,
                  "symplectic_limit": SYMPLECTIC_LIMIT, **versions()}

    def checkpoint(t: Tangent, wall_md: float) -> None:
        write_npz_atomic(run_dir / CHECKPOINT_FILE, x=t.state.x, v=t.state.v, t=t.state.t,
                         step=t.state.step, dx=t.dx, dv=t.dv, energy0=energy0,
                         drift_max=drift_max[0], wall_md=wall_md, **rec.arrays())

    tic = time.perf_counter()

    def qr(t: Tangent) -> Tangent:
        t, ln_r = orthonormalise(t, jac)
        rec.ln_r.append(ln_r)
        rec.qr_time.append(t.state.step * dt)  # not the summed t: exactly 0 at step 0
        if full and not abs(float(np.sum(ln_r))) <= SYMPLECTIC_LIMIT:
            raise InstabilityError(
                f"the sum of all ln R_ii of the QR interval ending at t = {t.state.t:g} is "
                f"{float(np.sum(ln_r)):.3g}, not zero to round-off (limit {SYMPLECTIC_LIMIT:g}): "
                "the tangent map lost its symplectic structure", t.state.step)
        return t

    def frame(t: Tangent) -> None:
        if t.state.step < 0:
            return
        q = frame_quantities(t.state.x % state_box, t.state.v, state_box, kernel,
                             m=exp.m, eos=eos, grid_spacing=exp.grid)
        drift = abs(q["E_total"] / energy0 - 1.0)
        drift_max[0] = max(drift_max[0], drift) if math.isfinite(drift) else math.inf
        rec.frame({"step": t.state.step, "time": t.state.step * dt, **q, "energy_error": drift})
        if not drift <= ENERGY_LIMIT:
            raise InstabilityError(f"energy error {drift:.2e} > {ENERGY_LIMIT:g} at t = "
                                   f"{t.state.t:g}", t.state.step)

    step_fn = TANGENT_STEPS[scene.integrator]
    dt = scene.dt
    status = {"complete": False}
    try:
        with (progress_bar(verbose, scene.steps + scene.warmup_steps,
                           f"lyapunov N={scene.n} k={k} (steps)", "step") as progress,
              StopRequest() as stop, threadpool_limits(limits=blas_threads, user_api="blas")):
            def tick(t: Tangent) -> None:
                wall = wall_prior + time.perf_counter() - tic
                if t.state.step % every == 0 or stop.requested:
                    checkpoint(t, wall)
                if progress is not None:
                    progress(t.state.step + scene.warmup_steps,
                             scene.steps + scene.warmup_steps)
                if stop.requested:
                    raise Interrupted(f"interrupted by {stop.describe()} at step "
                                      f"{t.state.step}; {CHECKPOINT_FILE} keeps the run so far; "
                                      f"{_resume_hint(run_dir)}", stop.signum, t.state.step)

            if start is None and tan.state.step == 0:
                frame(tan)
            tan = drive(tan, lambda t: step_fn(t, dt, force, jac), scene.steps,
                        [(Periodic(scene.qr_every), qr), (Periodic(scene.frame_every), frame),
                         (Periodic(scene.qr_every), tick)])
        status = {"complete": True, "valid": True}
    except InstabilityError as exc:
        status = {"complete": False, "valid": False, "invalid_reason": str(exc),
                  "invalid_step": -1 if exc.step is None else int(exc.step)}
        err = exc
    except Interrupted as exc:  # the checkpoint is written; the results so far, marked incomplete
        status = {"complete": False, "incomplete_reason": f"Interrupted: {exc}",
                  "last_step": -1 if exc.step is None else int(exc.step)}
        err = exc
    wall_md = wall_prior + time.perf_counter() - tic
    lyap = _lyapunov_datasets(scene, rec)
    series = {key: np.asarray(val) for key, val in rec.frames.items()}
    if "time" in series:
        series["t_over_tau"] = series["time"] / scene.tau
    attrs = {**base_attrs, **summary(scene, lyap), **status, "resumed": bool(resume),
             "energy_error_max": drift_max[0], "wall_md": wall_md,
             "wall_total": time.perf_counter() - t0 + (wall_prior if resume else 0.0)}
    units = {k2: RATE_UNITS for k2 in ("local", "exponents", "lambda_1", "h_ks", "h_positive")}
    units.update({"time": "m/(D rho0)", "ln_r_sum": "1"})
    path = write_results(run_dir / RESULTS_FILE, attrs, series, force=True,
                         groups={"lyapunov": (lyap, units)})
    if status["complete"]:
        (run_dir / CHECKPOINT_FILE).unlink(missing_ok=True)
    elif isinstance(err, Interrupted):
        raise err
    else:
        (run_dir / CHECKPOINT_FILE).unlink(missing_ok=True)  # its next step fails the same way
        raise InstabilityError(f"{err}; {RESULTS_FILE} (marked invalid) keeps the "
                               f"{len(rec.ln_r)} QR intervals so far", err.step) from None
    return LyapunovReport(run_dir, path, attrs, series, lyap)


def resume_lyapunov(run_dir, *, verbose: bool = False, command_line: str = "") -> LyapunovReport:
    """Continue an interrupted ``pyspam lyapunov`` run from its checkpoint."""
    import json

    run_dir = Path(run_dir)
    spec = run_dir / RUN_FILE
    if not spec.is_file():
        raise OutputExistsError(f"resume: {str(run_dir)!r} holds no pyspam lyapunov run "
                                f"({RUN_FILE} missing)")
    data = json.loads(spec.read_text())
    if not (run_dir / CHECKPOINT_FILE).is_file():
        raise OutputExistsError(f"resume: {str(run_dir)!r} has no checkpoint (the run is "
                                "complete, or stopped before its first one; start it again)")
    scene = LyapunovScene(**data["scene"])
    note = data.get("command_line", "") + (f" (resumed: {command_line})" if command_line else "")
    return run_lyapunov(scene, run_dir, verbose=verbose, command_line=note, resume=True,
                    checkpoint_every=data.get("checkpoint_every"))


def report_lines(attrs: dict) -> list[str]:
    """What ``pyspam lyapunov`` prints: the headline exponents, then the checks and run time."""
    n = int(attrs["N"])
    lines = [f"N = {n}, {int(attrs['n_vectors'])} tangent vectors, QR every "
             f"{attrs['qr_interval']:g} time units, t = 0 .. {attrs['steps'] * attrs['dt']:g} "
             f"({attrs['t_end']:g} tau expansion + {attrs['equilibrium']:g} tau equilibrium)",
             f"largest exponent: {attrs['lambda_max']:.4f}   KS sum (2N largest): "
             f"{attrs['ks_sum']:.4f} = {attrs['ks_sum'] / n:.4f} per particle"]
    if math.isfinite(attrs["h_ks_eq"]):
        lines.append(f"equilibrium local KS: {attrs['h_ks_eq'] / n:.4f} +- "
                     f"{attrs['h_ks_eq_std'] / n:.4f} per particle; excess integral over the "
                     f"expansion: {attrs['h_ks_excess_integral'] / n:.4f} per particle")
    checks = [f"energy error {attrs['energy_error_max']:.1e}"]
    if math.isfinite(attrs["ln_r_sum_max"]):
        checks.append(f"largest |sum ln R_ii| of a QR step {attrs['ln_r_sum_max']:.1e}")
    lines.append(f"checks: {', '.join(checks)} | run time: {attrs['wall_md']:.1f} s "
                 f"(total {attrs['wall_total']:.1f} s)")
    return lines
