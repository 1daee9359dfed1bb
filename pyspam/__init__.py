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
  :mod:`pyspam.analysis`, :mod:`pyspam.exact`, :mod:`pyspam.shear_stats`, :mod:`pyspam.results`,
  :mod:`pyspam.plots`;
* pipelines and studies: :mod:`pyspam.runs` and :mod:`pyspam.report`, :mod:`pyspam.shear_pipeline`,
  :mod:`pyspam.interrupt`, :mod:`pyspam.stability`, :mod:`pyspam.extremes`, :mod:`pyspam.accuracy`
  and :mod:`pyspam.accuracy_report`, :mod:`pyspam.exact_study`, :mod:`pyspam.validate`;
* command line: :mod:`pyspam.cli`, :mod:`pyspam.shear_cli`, :mod:`pyspam.cli_args`;
  :mod:`pyspam.errors`.

What a run returns has one name per layer: engines return records (``LammpsRecord``,
``LammpsShearRecord``, ``NumpyRecord``, ``NumpyShearRecord``; the pipeline's engine-neutral
``EngineRecord``), pipelines return reports (``ExpandReport``, ``ShearReport``).
"""

__version__ = "0.1.0"
