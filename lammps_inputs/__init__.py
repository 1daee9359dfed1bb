"""LAMMPS input templates of pyspam (installed as ``pyspam.lammps_inputs``)."""
