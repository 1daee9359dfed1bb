"""Run options, checked before anything runs: which engine, integrator and pair form
(:func:`check_engine`), the pair specification LAMMPS gets (:func:`pair_spec`), the EAM table's
measured error (:func:`check_eam_table`), the parallel options (:func:`check_parallel`) and the
numpy engine's hexagonal cell (:func:`check_numpy_hex`). Each refusal is a
:class:`~pyspam.errors.ParameterError` naming the option and what is allowed; :mod:`pyspam.runs`
calls them before it makes a run directory.
"""

from __future__ import annotations

import os
from dataclasses import replace

import numpy as np

from .errors import ParameterError
from .pair_spec import EAM_POINTS, EamSpec, LeptonSpec, TableSpec
from .scenes import FreeExpansion, check_int

#: the Verlet skin of both engines' neighbour lists, lattice spacings
NEIGHBOUR_SKIN = 1.0

#: engines and the integrators each offers
ENGINES = {"lammps": ("verlet",), "numpy": ("verlet", "rk4")}


#: the largest force error (of the largest force) an EAM table may have; a coarser one is refused
MAX_TABLE_ERROR = 1e-5

#: the largest density of a 3D EAM table (rho0 units): the run stops before a particle passes it
EAM_RHO_MAX_3D = 2.0

#: how LAMMPS evaluates the SPAM forces: a pair table or Lepton (the paper's gas only), EAM (any)
PAIRS = ("table", "lepton", "eam")


def check_engine(engine: str, integrator: str, pair: str | None = None,
                 scene: FreeExpansion | None = None) -> str:
    """Refuse an unknown engine, an integrator the engine does not offer, or a pair form that
    cannot evaluate the scene's forces; return the pair form LAMMPS uses (``pair`` None: a table
    for the paper's gas, whose forces are a pair potential, EAM for any other equation of state;
    the numpy engine always evaluates the exact SPAM sums and takes no ``pair``)."""
    if engine not in ENGINES:
        raise ParameterError("engine", f"one of {', '.join(ENGINES)}", engine)
    if integrator not in ENGINES[engine]:
        raise ParameterError("integrator", f"one the {engine} engine offers: "
                             f"{', '.join(ENGINES[engine])}", integrator)
    if pair is not None and pair not in PAIRS:
        raise ParameterError("pair", f"one of {', '.join(PAIRS)}", pair)
    if engine != "lammps" and pair not in (None, "table"):
        raise ParameterError("pair", "left at its default with --engine numpy (the numpy engine "
                             "evaluates the exact kernel)", pair)
    pair_potential = scene is None or scene.pair_potential
    if pair is None or engine != "lammps":
        return "table" if pair_potential else "eam"
    if pair in ("table", "lepton") and not pair_potential:
        raise ParameterError("pair", f"eam (or left out) with --eos {scene.eos_name}: only the "
                             "paper's gas has a pair potential", pair)
    return pair


def pair_spec(scene: FreeExpansion, pair: str, eam_points: int = EAM_POINTS):
    """The pair specification of ``pair`` (:data:`PAIRS`) for the scene (``eam_points`` points in
    r and in rho for an EAM table)."""
    if pair == "lepton":
        return LeptonSpec(scene.kernel, m=scene.m, D=scene.D)
    if pair == "eam":  # in 3D the table covers 2 rho0, so that its check can probe all of it
        return EamSpec(scene.kernel, scene.eos, m=scene.m, n_r=eam_points, n_rho=eam_points,
                       **({"rho_max": EAM_RHO_MAX_3D} if scene.dim == 3 else {}))
    return TableSpec(scene.kernel, m=scene.m, D=scene.D)


def check_eam_table(scene: FreeExpansion, eam_points, max_error: float) -> dict:
    """Measure the EAM table's error (:meth:`EamSpec.check`, in a scratch directory, before any
    run directory exists) and refuse a table too coarse for ``max_error`` (the largest force
    error allowed, of the largest force). Returns the measurement, for the run directory."""
    import tempfile

    from .kernels import check_positive

    max_error = check_positive("max-table-error", max_error)
    if isinstance(eam_points, bool) or not isinstance(eam_points, (int, np.integer)) \
            or not 5 <= eam_points <= 200_000:
        raise ParameterError("eam-points", "an integer in [5, 200000]", eam_points)
    with tempfile.TemporaryDirectory(prefix="pyspam-eam-check-") as tmp:
        measured = pair_spec(scene, "eam", int(eam_points)).check(tmp)
    if not measured["table_force_error"] <= max_error:
        raise ParameterError("eam-points", f"more than {eam_points}: that table's force error, "
                             f"{measured['table_force_error']:.2g} of the largest force (measured "
                             f"from LAMMPS), is above --max-table-error {max_error:g}", eam_points)
    return measured


def check_parallel(engine: str, nprocs=1, threads=1, balance: str | None = None,
                   oversubscribe: bool = False) -> tuple[int, int, str]:
    """Refuse parallel options that cannot run; return ``(nprocs, threads, balance)``.

    ``nprocs`` MPI ranks and ``threads`` OpenMP threads per rank are LAMMPS's (>= 1; 1 with the
    numpy engine); ``balance`` (:data:`pyspam.lammps_engine.BALANCE`) defaults to ``"dynamic"``
    for several ranks and must be ``"none"`` for one. More ranks x threads than this machine's
    cores (``os.cpu_count()``) need ``oversubscribe`` (unless ``PYSPAM_MPIEXEC`` names a launcher
    that may use other nodes), and several ranks need an MPI launcher and an MPI-enabled LAMMPS.
    """
    from .lammps_engine import BALANCE
    from .mpi_worker import check_mpi, launcher

    nprocs = check_int("np", nprocs, 1)
    threads = check_int("threads", threads, 1)
    if balance is None:
        balance = "dynamic" if nprocs > 1 else "none"
    if balance not in BALANCE:
        raise ParameterError("balance", f"one of {', '.join(BALANCE)}", balance)
    if nprocs == 1 and balance != "none":
        raise ParameterError("balance", "none with --np 1 (one rank has nothing to balance)",
                             balance)
    if engine != "lammps":
        for name, value in (("np", nprocs), ("threads", threads)):
            if value != 1:
                raise ParameterError(name, "1 with --engine numpy (the MPI ranks and OpenMP "
                                     "threads are LAMMPS's)", value)
    cores = os.cpu_count() or 1
    local = nprocs == 1 or launcher()[1]
    if local and nprocs * threads > cores and not oversubscribe:
        if nprocs > 1:
            raise ParameterError("np", f"at most {max(1, cores // threads)} with --threads "
                                 f"{threads} on this machine ({cores} cores, os.cpu_count()); add "
                                 "--oversubscribe to run more ranks than cores", nprocs)
        raise ParameterError("threads", f"at most {cores} on this machine (its cores, "
                             "os.cpu_count()); add --oversubscribe to run more threads than "
                             "cores", threads)
    if nprocs > 1:
        check_mpi(nprocs)
    return nprocs, threads, balance


def check_numpy_hex(scene: FreeExpansion) -> None:
    """The numpy engine's hexagonal cell finds pairs through sheared images, which needs the
    cell's sides above twice the cutoff plus skin stretched by its tilt
    (:func:`pyspam.neighbours.check_sheared_box`): refuse a smaller ``side`` up front, naming the
    smallest that works (LAMMPS runs any hexagonal cell the scene allows)."""
    from .neighbours import check_sheared_box

    cut = scene.kernel.radius + NEIGHBOUR_SKIN
    try:
        check_sheared_box(scene.box_extent, cut)
    except ParameterError:
        side = scene.side
        while True:
            side += 1
            try:
                check_sheared_box(replace(scene, side=side).box_extent, cut)
                break
            except ParameterError:
                continue
        raise ParameterError("side", f"at least {side} for the hexagonal cell with --engine numpy "
                             f"at h = {scene.h:g} (its sheared images need the cell wider than "
                             "twice h + skin, stretched by the tilt); LAMMPS runs smaller cells",
                             scene.side) from None
