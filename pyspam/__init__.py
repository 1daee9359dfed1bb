"""pyspam: the smooth-particle / molecular-dynamics confined free expansion of Hoover and Posch.

Layers (data flows one way): kernel (:mod:`pyspam.kernels`) and space (:mod:`pyspam.space`, the
periodic box), equation of state (:mod:`pyspam.eos`), table (:mod:`pyspam.table`), scene
(:mod:`pyspam.scenes`), engine (:mod:`pyspam.lammps_engine`), dump (:mod:`pyspam.dump`), analysis
(:mod:`pyspam.analysis`), storage (:mod:`pyspam.results`), report (:mod:`pyspam.plots`), the run
pipeline (:mod:`pyspam.runs`) and the command line (:mod:`pyspam.cli`, :mod:`pyspam.cli_args`).
The shear scene has the same layers: :mod:`pyspam.shear` (scene), :mod:`pyspam.shear_engine`
(LAMMPS) and :mod:`pyspam.numpy_shear` (numpy), :mod:`pyspam.shear_stats`,
:mod:`pyspam.shear_pipeline`, :mod:`pyspam.shear_cli`.
"""

__version__ = "0.1.0"
