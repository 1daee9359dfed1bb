"""Engine layer, shear: the LAMMPS construction of :class:`pyspam.shear.Shear`, its fluid start and
checkpoints, and the numpy engine's adapter (:func:`run_numpy_shear`).

The LAMMPS construction
-----------------------
* Lees-Edwards images: a triclinic box whose xy tilt grows at the engineering rate eps
  (``fix deform 1 xy erate eps``; flips keep the tilt within half the box). A particle that
  leaves through the top re-enters at the bottom with ``v_x -= eps Ly``: the callback applies this
  from the change of the atom's y image flag. Not ``remap v``: LAMMPS applies that remap only when it
  wraps atoms at re-neighbouring, while a box flip wraps the atoms that crossed since the last
  re-neighbouring through ``Domain::remap``, which leaves velocities alone. Such an atom keeps a
  peculiar velocity off by eps Ly (6.4 at eps = 0.1), the Gaussian multiplier then cools everyone
  else, and the run drifts into a spurious zero-stress ordered state (seen at t = 320 at eps = 0.1
  before this was fixed; analysis/table1_results.md).
* The box runs one step ahead: ``fix deform`` sets the tilt at the end of a step, after the
  forces, so the template starts the tilt at ``eps Ly dt`` and the forces of every step see the
  box of their own time. With the plain one-step lag the discrete energy balance is off at first
  order in dt, by an excess that grows during the run (1e-3 of the shear work after 400 time
  units at eps = 0.1; 4e-8 without it; :mod:`pyspam.numpy_shear`).
* SLLOD. For planar shear the SLLOD equations for the peculiar velocity ``c = v - eps (y - ylo) e_x``
  are exactly Newton's equations for the lab velocity ``v`` with these images (the term
  ``-eps c_y`` in ``dc_x/dt`` is the convective change of the streaming velocity), so the lab
  velocities are integrated by ``fix nve``.
* The isoenergetic Gaussian multiplier and the guard: :class:`GaussianErgostat`
  (:mod:`pyspam.shear_ergostat`), a ``fix external`` callback called after the forces of each step.
* LAMMPS's own ``fix nvt/sllod`` (Nose-Hoover) is not used. In this LAMMPS (22 Jul 2025, legacy
  integrator) it subtracts ``eps c_y dt`` from the *lab* ``v_x`` each step, on top of the images:
  the kinetic shear coupling is doubled, ``dc_x/dt = F_x/m - 2 eps c_y`` (measured in
  ``tests/test_shear.py``; fixed upstream in LAMMPS PR #4781). That is the isothermal discrepancy
  of issue 5; ``variant="lammps-legacy"`` reproduces it with the Gaussian multiplier.

Fluid start
-----------
``side x side`` square lattice with spacing 2 in the periodic ``2 side x 2 side`` box (N/V = 1/4),
zero-sum Gaussian velocities scaled to the target energy, run ``t_melt`` time units at rate 0 with
the same isoenergetic construction (so the energy stays exactly the target while the lattice
melts), then the streaming profile ``eps (y - ylo)`` is added to the velocities.

Checkpoints, interruption, resume
---------------------------------
The shear is a sequence of LAMMPS runs (:func:`chunk_ends`), each with its own set-up, and after
each a checkpoint: a restart file, the callback's state (accumulators, samples, image flags, the
last step's force and positions) and ``checkpoint.json``. A resumed run repeats the same sequence
from the last checkpoint, so it is bit-identical to an uninterrupted one. Three things make that
hold: the set-up of a run puts back the held force (its own pair forces would see the next
step's box, :meth:`GaussianErgostat.hold_force`); chunk ends keep 3 steps from a box flip (a
restart does not carry a pending flip); a resumed run puts back the positions (``read_restart``
round-trips a triclinic box's positions through box units).
"""

from __future__ import annotations

import json
import math
import time
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np

from .errors import LammpsError
from .lammps_access import set_external_callback
from .lammps_loop import ChunkActions, ChunkLoop
from .lammps_session import LammpsSession, fill_template, setup_commands
from .neighbours import wrap_positions
from .spam import density
from .numpy_shear import reduce_tilt, run_shear
from .results import write_json_atomic, write_npz_atomic
from .shear import DEFAULT_CHUNKS, NEIGHBOUR_SKIN, QUANTITIES, Shear
from .pair_spec import TableSpec
from .shear_ergostat import GaussianErgostat

MELT_DIR = "melt"
FIX_ERGOSTAT = "ergostat"  # the fix external ID in lammps_inputs/shear.in
START_FILE = "start.npz"  # the melted fluid start, kept so that a resumed run need not melt again
CHECKPOINT_FILE = "checkpoint.json"
#: alternating (restart file, callback state) pairs; checkpoint.json names the last one written
CHECKPOINT_SETS = (("checkpoint-a.restart", "checkpoint-a.npz"),
                   ("checkpoint-b.restart", "checkpoint-b.npz"))


@dataclass
class LammpsShearRecord:
    """What a LAMMPS shear run returns.

    ``samples`` (S, len(QUANTITIES)) are means over ``sample_every`` steps ending at
    ``sample_steps``; ``checkpoints`` hold LAMMPS's own thermo (PE, temp/deform kinetic energy,
    the P_xy of ``compute pressure`` with ``temp/deform``) at a few steps, an independent check.
    """

    samples: np.ndarray
    sample_steps: np.ndarray
    checkpoint_step: np.ndarray
    checkpoint_E_total: np.ndarray
    checkpoint_Pxy_lammps: np.ndarray
    x_final: np.ndarray
    v_final: np.ndarray
    tilt_final: float
    wall_md: float
    wall_setup: float
    table_error: dict
    lammps_version: str
    callback_calls: int
    extra: dict = field(default_factory=dict)


def chunk_ends(steps: int, chunks: int, flip_every: float = math.inf) -> np.ndarray:
    """The last step of each of ``chunks`` nearly equal runs of ``steps`` steps, none of them near
    a box flip.

    ``fix deform ... flip yes`` decides at the end of a step that the box must flip and flips it
    during the next one; a restart file does not carry that decision, so a run resumed from such
    a step would flip one step late. The flips come at the steps ``k`` with
    ``(k + 1) eps Ly dt`` (the tilt, one step ahead) passing ``(j + 1/2) Lx``: ``flip_every`` is
    ``Lx / (eps Ly dt)`` steps (inf without shear), and ends within 2 steps of one are moved 3
    steps earlier."""
    ends = np.unique(np.linspace(0, steps, min(chunks, steps) + 1).round().astype(np.int64))[1:]
    if math.isfinite(flip_every):
        for i, e in enumerate(ends[:-1]):
            j = math.floor((e + 1) / flip_every - 0.5)  # the flips just before and after e
            for c in (math.floor((j + 0.5) * flip_every), math.floor((j + 1.5) * flip_every)):
                if abs(e - c) <= 2:
                    e = c - 3
            ends[i] = e
        ends = np.unique(ends[ends > 0])
    return ends


def _load_checkpoint(run_dir: Path) -> dict:
    """The last checkpoint of ``run_dir``: ``checkpoint.json`` with the callback's arrays from the
    state file it names."""
    ckpt = json.loads((run_dir / CHECKPOINT_FILE).read_text())
    with np.load(run_dir / ckpt["state_file"]) as z:
        ckpt["callback"].update({k: z[k] for k in z.files})
    return ckpt


class _ShearActions(ChunkActions):
    """The shear's actions on the chunk loop: after each chunk LAMMPS's own energy and P_xy (an
    independent check), the held force (:meth:`GaussianErgostat.hold_force`) and, with ``save``, a
    checkpoint (a restart file, the callback's state in an ``.npz``, then ``checkpoint.json``
    naming them; two alternating sets, so a crash while writing leaves the previous one whole).
    The guard is the callback's: it stops LAMMPS after the step an invariant failed."""

    def __init__(self, s, run_dir, scene, cb, *, rate, record, save, steps, progress, ck):
        self.s, self.run_dir, self.scene, self.cb = s, run_dir, scene, cb
        self.rate, self.record, self.save, self.steps = rate, record, save, steps
        self.progress = progress
        self.ck_step, self.ck_e, self.ck_pxy = ck

    def _with_samples(self, exc):
        exc.samples = np.array(self.cb.samples).reshape(-1, len(QUANTITIES))
        exc.sample_steps = np.array(self.cb.sample_steps, dtype=np.int64)
        return exc

    def interrupted(self, loop, step):
        return self._with_samples(super().interrupted(loop, step))

    def failure(self, loop, step, end):
        if self.cb.failure is None:
            return None
        from .errors import InstabilityError

        bad_step, what = self.cb.failure
        name = "melt" if self.rate == 0.0 and not self.record else "shear"
        exc = InstabilityError(f"{name} stopped at t = {bad_step * self.scene.dt:g} "
                               f"(step {bad_step}): {what}", bad_step)
        exc.reason, exc.guard = what, self.cb.guard.summary()
        return self._with_samples(exc)

    def after_chunk(self, loop, k, step):
        s, n = self.s, self.scene.n
        pe = s.thermo("pe")
        t_def = float(s.lmp.extract_compute("tdeform", 0, 0))
        kinetic = t_def * (n - 1)  # temp/deform in 2D: dof = 2N - 2
        p = s.lmp.numpy.extract_compute("pdeform", 0, 1)
        self.ck_step.append(step)
        self.ck_e.append(pe + kinetic + self.scene.e_self)
        self.ck_pxy.append(float(p[3]) * self.scene.volume / n)
        self.cb.hold_force()
        if self.save:
            restart, state_file = CHECKPOINT_SETS[k % 2]
            s.command(f"write_restart {restart}")
            state = self.cb.state()
            # read_restart maps a triclinic box's atoms to box units and back (the last bits of x
            # change): keep the positions this run continues from, put back on resume
            state["x_by_id"] = s.atoms_by_id("x")
            arrays = {key: state.pop(key) for key in list(state)
                      if isinstance(state[key], np.ndarray)}
            write_npz_atomic(self.run_dir / state_file, **arrays)
            write_json_atomic(self.run_dir / CHECKPOINT_FILE, {
                "step": step, "restart_file": restart, "state_file": state_file,
                "callback": state, "wall_md": loop.wall, "ck_step": self.ck_step,
                "ck_e": self.ck_e, "ck_pxy": self.ck_pxy})
        if self.progress is not None:
            self.progress(step, self.steps)


def _lammps_run(scene: Shear, run_dir: Path, x, v, *, rate: float, steps: int, pair,
                record: bool = True, checkpoints: int = 20, dump_every: int = 0,
                progress=None, lammps_remap: bool = False, stop=None, save: bool = False,
                resume: bool = False) -> LammpsShearRecord:
    """One LAMMPS session of the shear template (also the melt, at rate 0).

    The run is split into ``checkpoints`` chunks, each one LAMMPS ``run`` with its own set-up;
    after each, LAMMPS's own energy and P_xy are read and, with ``save=True``, a checkpoint is
    written (a restart file, the callback's state in an ``.npz``, then ``checkpoint.json`` naming
    them; two alternating sets, so a crash while writing leaves the previous one whole).
    ``resume=True`` continues from ``run_dir``'s checkpoint with the same sequence of chunks, so
    the result is that of the uninterrupted run bit for bit (``x``, ``v`` then only give N).
    ``stop`` (:class:`pyspam.interrupt.StopRequest`): a signal makes LAMMPS stop within a step
    (its soft timeout) and :class:`~pyspam.errors.Interrupted` is raised, carrying the samples
    so far in ``exc.samples`` (and ``exc.sample_steps``).

    ``lammps_remap=True`` leaves the velocity remap to LAMMPS's ``remap v`` (which misses atoms
    wrapped at box flips): only for the study that shows the consequence.
    """
    from .lammps_session import DUMP_PART, finalize_dump, reopen_dump

    run_dir = Path(run_dir).resolve()
    run_dir.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    lo, hi = np.zeros(2), scene.box
    thermo_every = max(1, steps // max(1, checkpoints))
    values = {"skin": NEIGHBOUR_SKIN, "dt": scene.dt, "rate": rate, "ergostat": FIX_ERGOSTAT,
              "thermo_every": thermo_every, "remap": "v" if lammps_remap else "none"}
    n = scene.n
    ckpt = _load_checkpoint(run_dir) if resume else None
    if ckpt is None:
        lines = (setup_commands(run_dir, x, v, lo, hi, pair)
                 + fill_template("shear_box", {"tilt0": rate * scene.box_side * scene.dt})
                 + fill_template("shear", values))
        ck_step, ck_e, ck_pxy, wall_md, done = [], [], [], 0.0, 0
    else:
        pair.prepare(run_dir)
        lines = ([f"# --- resumed from the checkpoint at step {int(ckpt['step'])} ---"]
                 + fill_template("resume", {"restart_file": ckpt["restart_file"]})
                 + pair.commands()
                 + fill_template("shear", values))
        ck_step, ck_e, ck_pxy = ckpt["ck_step"], ckpt["ck_e"], ckpt["ck_pxy"]
        wall_md, done = float(ckpt["wall_md"]), int(ckpt["step"])
        if dump_every:  # keep the frames up to the checkpoint's; the rest is written again
            reopen_dump(run_dir, n, done // dump_every + 1)
    with LammpsSession(run_dir, append=resume) as s:
        version = str(s.lmp.version())
        s.commands(lines)
        if dump_every:
            s.command(f"dump trajectory all custom {int(dump_every)} {DUMP_PART} id x y z vx vy vz")
            s.command("dump_modify trajectory sort id format float %.17g"
                      + (f" append yes delay {done + 1}" if resume else ""))
        terr = pair.measured_error(run_dir)
        blo, bhi = s.lmp.extract_box()[:2]
        cb = GaussianErgostat(s.lmp, scene, rate, ylo=float(blo[1]), ly=float(bhi[1] - blo[1]),
                              record=record, remap=not lammps_remap)
        if ckpt is not None:
            cb.restore(ckpt["callback"])
            s.set_positions(ckpt["callback"]["x_by_id"])
        cb.c_function = set_external_callback(s.lmp, FIX_ERGOSTAT, cb, cb.access)

        actions = _ShearActions(s, run_dir, scene, cb, rate=rate, record=record, save=save,
                                steps=steps, progress=progress, ck=(ck_step, ck_e, ck_pxy))
        # steps between box flips, Lx / (rate Ly dt) (inf without shear, or if it underflows)
        per_step = rate * scene.dt
        flip_every = 1.0 / per_step if per_step > 0.0 else math.inf
        chunks = [(k, int(end)) for k, end in enumerate(chunk_ends(steps, checkpoints, flip_every))
                  if end > done]
        try:
            with ChunkLoop(s, done=done, wall=wall_md, stop=stop) as loop:
                loop.run(chunks, actions)
            wall_md = loop.wall
        finally:
            if dump_every:
                s.close_dumps()
                finalize_dump(run_dir, n)
        if cb.calls != steps + 1:
            raise LammpsError(f"LAMMPS error: the ergostat callback ran {cb.calls} times for "
                              f"{steps} steps (expected {steps + 1})")
        xf, vf = s.atoms_by_id("x"), s.atoms_by_id("v")
        box = s.lmp.extract_box()
        # the box runs one step ahead (lammps_inputs/shear.in): the tilt at the final time is
        lx = float(box[1][0] - box[0][0])
        tilt = reduce_tilt(float(box[2]) - rate * (box[1][1] - box[0][1]) * scene.dt, lx)
    wall_all = wall_md  # a resumed run's checkpoint carries the MD time of the sessions before
    wall_md -= float(ckpt["wall_md"]) if ckpt else 0.0
    wall_setup = time.perf_counter() - t0 - wall_md
    samples = np.array(cb.samples).reshape(-1, len(QUANTITIES))
    return LammpsShearRecord(samples=samples, sample_steps=np.array(cb.sample_steps, dtype=np.int64),
                    checkpoint_step=np.array(ck_step), checkpoint_E_total=np.array(ck_e),
                    checkpoint_Pxy_lammps=np.array(ck_pxy), x_final=xf, v_final=vf,
                    tilt_final=tilt, wall_md=wall_md, wall_setup=wall_setup, table_error=terr,
                    lammps_version=version, callback_calls=cb.calls,
                    extra={"velocity_remaps": cb.remaps, "wall_md_all_sessions": wall_all,
                           "guard": cb.guard.summary()})


@dataclass(frozen=True)
class ShearStart:
    """The fluid start: positions in ``[0, 2 side)^2`` and lab velocities (peculiar + eps y),
    with how it was made."""

    x: np.ndarray
    v: np.ndarray
    info: dict


def fluid_start(scene: Shear, run_dir, *, pair=None, stop=None) -> ShearStart:
    """Melt the lattice at constant energy (rate 0, ``t_melt``) in LAMMPS, in ``run_dir/melt``;
    then add the streaming profile ``rate * y`` to the velocities.

    The melt runs the same isoenergetic construction as the shear, so the melted state has total
    energy ``N * energy`` to round-off in LAMMPS's (table) energy; its exact-Lucy energy differs by
    at most the table's energy error (both stored).
    """
    pair = pair or TableSpec(scene.kernel, m=scene.m, D=scene.D)
    x, v = scene.lattice_state()
    t0 = time.perf_counter()
    info = {"start": "lattice, spacing 2, Gaussian velocities at the target energy"}
    if scene.melt_steps > 0:
        melt_scene = replace(scene, ensemble="isoenergetic")
        r = _lammps_run(melt_scene, Path(run_dir) / MELT_DIR, x, v, rate=0.0,
                        steps=scene.melt_steps, pair=pair, record=False, checkpoints=1,
                        stop=stop)
        x = wrap_positions(r.x_final, scene.box)
        v = r.v_final - r.v_final.mean(axis=0)
        info["start"] = (f"lattice, spacing 2, Gaussian velocities, then {scene.t_melt:g} time units"
                         " at rate 0 and constant total energy")
        info["melt_energy_error"] = float(abs(r.checkpoint_E_total[-1] - scene.e_total) / scene.e_total)
    rho = density(x, scene.box, scene.kernel, scene.m)
    k = 0.5 * scene.m * float(np.sum(v * v))
    info["start_energy_exact_lucy"] = 0.5 * scene.D**2 * float(np.sum(rho)) + k
    info["start_kT"] = k / (scene.n - 1)
    info["wall_melt"] = time.perf_counter() - t0
    v = v.copy()
    v[:, 0] += scene.rate * x[:, 1]
    return ShearStart(x=x, v=v, info=info)


def saved_start(scene: Shear, run_dir, *, pair=None, stop=None) -> ShearStart:
    """:func:`fluid_start`, kept in ``run_dir/start.npz`` (written atomically once the melt is
    done): a resumed run reads it instead of melting again."""
    path = Path(run_dir) / START_FILE
    if path.is_file():
        with np.load(path) as z:
            return ShearStart(x=z["x"], v=z["v"], info=json.loads(str(z["info"])))
    start = fluid_start(scene, run_dir, pair=pair, stop=stop)
    write_npz_atomic(path, x=start.x, v=start.v, info=json.dumps(start.info))
    return start


def run_lammps_shear(scene: Shear, run_dir, start: ShearStart, *, pair=None, dump: bool = False,
                     checkpoints: int = DEFAULT_CHUNKS, progress=None, stop=None,
                     save: bool = False, resume: bool = False) -> LammpsShearRecord:
    """Run the shear in LAMMPS from ``start`` (template ``lammps_inputs/shear.in``).

    Parameters
    ----------
    scene : Shear
    run_dir : path
        Receives ``in.lammps``, ``log.lammps``, the data and table files (and the dump).
    start : ShearStart
    pair : TableSpec or LeptonSpec, optional
        How LAMMPS evaluates Lucy's potential (default the pyspam table).
    dump : bool
        Write ``trajectory.lammpstrj`` every ``sample_every`` steps.
    checkpoints : int
        How many times LAMMPS's own energy and P_xy are read (the run is split into that many
        ``run`` commands); with ``save``, a checkpoint is written after each.
    stop, save, resume
        Interruption, checkpoints and resume, as in :func:`_lammps_run`.
    """
    pair = pair or TableSpec(scene.kernel, m=scene.m, D=scene.D)
    return _lammps_run(scene, run_dir, start.x, start.v, rate=scene.rate, steps=scene.steps,
                       pair=pair, checkpoints=checkpoints,
                       dump_every=scene.sample_every if dump else 0, progress=progress,
                       stop=stop, save=save, resume=resume)


def run_numpy_shear(scene: Shear, start: ShearStart, steps: int | None = None):
    """The same scene in the numpy engine (:func:`pyspam.numpy_shear.run_shear`), exact Lucy."""
    return run_shear(start.x, start.v, scene.box, scene.kernel,
                     scene.eos, rate=scene.rate, dt=scene.dt,
                     steps=scene.steps if steps is None else steps, energy=scene.e_total,
                     m=scene.m, ensemble=scene.ensemble, variant=scene.variant,
                     skin=NEIGHBOUR_SKIN)


def measure_sllod_coupling(workdir, rate: float = 0.1, n: int = 400) -> dict:
    """The SLLOD coupling alpha in dc_x/dt = F_x/m - alpha eps c_y, measured on an ideal gas
    (pair_style zero, ``n`` atoms, 100 steps of 0.001) for LAMMPS's fix nvt/sllod (thermostat
    switched off by a huge damping time) and for fix nve with the Lees-Edwards box (pyspam's
    construction without the multiplier). SLLOD is alpha = 1; LAMMPS 22 Jul 2025's nvt/sllod
    gives 2 (the isothermal discrepancy of issue 5, fixed upstream in PR #4781)."""
    from .lammps_session import write_data_file

    workdir = Path(workdir).resolve()
    workdir.mkdir(parents=True, exist_ok=True)
    out = {}
    rng = np.random.default_rng(1)
    side = 20.0
    x = rng.uniform(0, side, (n, 2))
    c = rng.standard_normal((n, 2))
    c -= c.mean(axis=0)
    v = c.copy()
    v[:, 0] += rate * x[:, 1]
    for name, fix in (("nvt/sllod", "fix s all nvt/sllod temp 1 1 1e12"), ("nve", "fix s all nve")):
        with LammpsSession(workdir) as s:
            write_data_file(workdir / "ideal.data", x, v, [0, 0], [side, side])
            s.commands(["units lj", "dimension 2", "boundary p p p", "atom_style atomic",
                        "atom_modify map array", "read_data ideal.data", "mass 1 1",
                        "change_box all triclinic", "pair_style zero 1.0", "pair_coeff * *",
                        "neighbor 0.3 bin", "timestep 0.001",
                        f"fix d all deform 1 xy erate {rate} remap v", fix, "run 100"])
            xf, vf = s.atoms_by_id("x"), s.atoms_by_id("v")
        keep = np.abs(xf[:, 1] - x[:, 1]) < 1.0  # atoms that did not cross the y boundary
        cx = vf[keep, 0] - rate * xf[keep, 1]
        alpha = -(cx - c[keep, 0]) / (rate * c[keep, 1] * 0.1)
        out[name] = float(np.median(alpha))
    return out
