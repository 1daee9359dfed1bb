"""pyspam: the smooth-particle / molecular-dynamics confined free expansion of Hoover and Posch.

Layers (data flows one way, top to bottom):

* kernel and space: :mod:`pyspam.kernels` (Lucy's w in 1, 2, 3 dimensions), :mod:`pyspam.space`
  (the periodic box: the one wrap and minimum image, tilt included), :mod:`pyspam.eos`;
* scenes: :mod:`pyspam.scenes` (free expansion), :mod:`pyspam.shear` (shear, Table I);
* engines: LAMMPS (:mod:`pyspam.lammps_session`, :mod:`pyspam.lammps_loop` the one chunked run
  loop, :mod:`pyspam.lammps_engine`, :mod:`pyspam.shear_engine` with :mod:`pyspam.shear_ergostat`,
  :mod:`pyspam.pair_spec` how LAMMPS evaluates the pair potential, :mod:`pyspam.mpi_worker`) and
  numpy (:mod:`pyspam.numpy_engine` with its one run loop ``drive``, :mod:`pyspam.spam`,
  :mod:`pyspam.neighbours`, :mod:`pyspam.numpy_shear`, :mod:`pyspam.lyapunov` the tangent map);
* analysis and storage: :mod:`pyspam.dump`, :mod:`pyspam.fastsum`, :mod:`pyspam.fields`,
  :mod:`pyspam.analysis`, :mod:`pyspam.exact` with :mod:`pyspam.exact_analysis`,
  :mod:`pyspam.shear_stats`, :mod:`pyspam.results`,
  :mod:`pyspam.rundir` (run directories opened for reading), :mod:`pyspam.plots`;
* pipelines and studies: :mod:`pyspam.runs` (its options checked in :mod:`pyspam.run_options`)
  and :mod:`pyspam.report`, :mod:`pyspam.analyze_dump` (any dump's analysis),
  :mod:`pyspam.shear_pipeline`, :mod:`pyspam.interrupt`, :mod:`pyspam.stability`,
  :mod:`pyspam.extremes`, :mod:`pyspam.accuracy` and :mod:`pyspam.accuracy_report`,
  :mod:`pyspam.exact_study`, :mod:`pyspam.validate`, :mod:`pyspam.movie` (the animation of a
  run), :mod:`pyspam.lyapunov_run` (the Lyapunov scene and pipeline);
* command line: :mod:`pyspam.cli`, :mod:`pyspam.shear_cli`, :mod:`pyspam.lyapunov_cli`,
  :mod:`pyspam.cli_args`;
  :mod:`pyspam.errors`.

What a run returns has one name per layer: engines return records (``LammpsRecord``,
``LammpsShearRecord``, ``NumpyRecord``, ``NumpyShearRecord``; the pipeline's engine-neutral
``EngineRecord``), pipelines return reports (``ExpandReport``, ``ShearReport``).

The public API is re-exported here (:data:`__all__`; each name is imported on first use, so that
``import pyspam`` and the command line's start stay light). The same validation and the same
exceptions as the command line: a bad parameter raises :class:`ParameterError` (naming it and
what is allowed), a bad dump :class:`DumpError`, an existing output :class:`OutputExistsError`;
the command line turns each into one line and exit status 2.

Examples
--------
>>> import pyspam
>>> scene = pyspam.FreeExpansion(side=16)                     # N = 256, h = 6, to t = 2 tau
>>> scene.n, scene.tau
(256, 32.0)
>>> report = pyspam.expand(scene, "runs/api-demo")            # doctest: +SKIP
>>> run = pyspam.open_run("runs/api-demo")                    # doctest: +SKIP
>>> run["S_lag"][-1] > run["S_lag"][0]                        # doctest: +SKIP
True
"""

__version__ = "0.1.0"

#: public name -> the module that defines it
_EXPORTS = {
    # scenes
    "FreeExpansion": "scenes", "Shear": "shear",
    # pipelines: what the commands run
    "expand": "runs", "resume": "runs", "analyze": "analyze_dump", "ExpandReport": "runs",
    "run_shear": "shear_pipeline", "shear_table": "shear_pipeline",
    "ShearReport": "shear_pipeline",
    "LyapunovScene": "lyapunov_run", "run_lyapunov": "lyapunov_run",
    "resume_lyapunov": "lyapunov_run", "LyapunovReport": "lyapunov_run",
    "spectrum": "lyapunov",
    # analysis of any trajectory
    "SPAMAnalysis": "analysis", "analyze_universe": "analysis", "open_dump": "analysis",
    "frame_quantities": "analysis", "SERIES": "analysis",
    # kernels and equations of state
    "Lucy": "kernels", "EquationOfState": "eos", "IsomorphicIdealGas": "eos",
    "Polytrope": "eos", "make_eos": "eos",
    # runs on disk, results and pictures
    "open_run": "rundir", "Run": "rundir", "read_results": "results", "make_movie": "movie",
    "Movie": "movie",
    # errors
    "PyspamError": "errors", "ParameterError": "errors", "DumpError": "errors",
    "OutputExistsError": "errors", "LammpsError": "errors", "InstabilityError": "errors",
    "Interrupted": "errors",
}

__all__ = ["__version__", *_EXPORTS]


#: exported under another name: ``pyspam.shear`` is the module of the Shear scene (a submodule's
#: name on its package is the module once imported), so the shear pipeline is ``run_shear``
_RENAMED = {"run_shear": "shear"}


def __getattr__(name: str):
    module = _EXPORTS.get(name)
    if module is None:
        raise AttributeError(f"module 'pyspam' has no attribute {name!r}")
    import importlib

    value = getattr(importlib.import_module(f".{module}", __name__), _RENAMED.get(name, name))
    globals()[name] = value  # later look-ups skip this function
    return value


def __dir__():
    return sorted(set(globals()) | set(_EXPORTS))
