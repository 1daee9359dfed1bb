"""Engine layer: LAMMPS's per-atom arrays and global computes, read every step from a Python
callback at the cost of a pointer read.

The shear's Gaussian ergostat (:mod:`pyspam.shear_ergostat`) runs in Python after the forces of
every step. Through the LAMMPS Python module each of its reads builds new objects:
``lmp.numpy.extract_atom("v")`` asks the library for the array's type and size and wraps it in a
new numpy view (37 us a call on these machines, ``N = 64``), ``extract_compute`` sets a return
type and enters an exception check (12 us; 34 us for a vector through ``lmp.numpy``), and the
wrapper of ``set_fix_external_callback`` builds three more views before each call. At ``N = 64``
that was about a third of a shear step (``benchmarks/callback_cost.py``).

:class:`StepAccess` calls the same C-library functions (``lammps_extract_atom``,
``lammps_extract_compute``: the latter computes the compute as the module's call does) through
prototypes of its own, and keeps one numpy view per array, rebuilt only when LAMMPS has moved the
array (its address or the number of local atoms changed). The views are of the same memory, so
every number is the one the module's views hold, bit for bit. :func:`set_external_callback`
registers a ``fix external`` callback that receives those views.
"""

from __future__ import annotations

import ctypes
from ctypes import CFUNCTYPE, c_char_p, c_double, c_int, c_void_p, py_object

import numpy as np

from .errors import LammpsError

#: LAMMPS's per-atom arrays of doubles with three columns (``double **``, rows contiguous)
DOUBLE_ROWS = ("x", "v", "f")
#: LAMMPS's per-atom integer vectors, by the module's name of their C type
INT_VECTORS = {"id": "c_tagint", "image": "c_imageint", "type": None}


class StepAccess:
    """Views of one LAMMPS instance's per-atom arrays and reads of its global computes, for a
    callback called every step.

    Parameters
    ----------
    lmp : lammps.lammps
        The instance (its ``lib``, the loaded C library, and ``lmp``, the handle).
    """

    def __init__(self, lmp):
        self._lmp = lmp
        self._handle = lmp.lmp
        self._atom = CFUNCTYPE(c_void_p, c_void_p, c_char_p)(("lammps_extract_atom", lmp.lib))
        self._compute = CFUNCTYPE(c_void_p, c_void_p, c_char_p, c_int, c_int)(
            ("lammps_extract_compute", lmp.lib))
        self._int_types = {name: (getattr(lmp, attr) if attr else c_int)
                           for name, attr in INT_VECTORS.items()}
        self._views: dict = {}  # name -> ((address, rows), view)

    def _view(self, name: str, address: int, rows: int, ctype, cols: int) -> np.ndarray:
        key = (address, rows)
        held = self._views.get(name)
        if held is not None and held[0] == key:
            return held[1]
        if rows == 0:  # no local atoms: LAMMPS may not have allocated the array at all
            return np.empty((0, cols) if cols > 1 else 0, dtype=np.dtype(ctype))
        if not address:
            raise LammpsError(f"LAMMPS error: per-atom array {name!r} is not allocated")
        flat = np.ctypeslib.as_array((ctype * (rows * cols)).from_address(address))
        view = flat.reshape(rows, cols) if cols > 1 else flat
        self._views[name] = (key, view)
        return view

    def rows(self, name: str, nlocal: int, pointer: int | None = None) -> np.ndarray:
        """The ``(nlocal, 3)`` view of per-atom array ``name`` (``x``, ``v``, ``f``), or of the
        ``double **`` at ``pointer`` (a ``fix external`` force array)."""
        if pointer is None and name not in DOUBLE_ROWS:
            raise ValueError(f"rows: name must be one of {', '.join(DOUBLE_ROWS)}, got {name!r}")
        pp = self._atom(self._handle, name.encode()) if pointer is None else pointer
        if not pp:
            raise LammpsError(f"LAMMPS error: no per-atom array {name!r}")
        return self._view(name, c_void_p.from_address(pp).value, nlocal, c_double, 3)

    def vector(self, name: str, nlocal: int, pointer: int | None = None) -> np.ndarray:
        """The ``(nlocal,)`` view of integer per-atom vector ``name`` (``id``, ``image``,
        ``type``), or of the one at ``pointer``."""
        if name not in INT_VECTORS:
            raise ValueError(f"vector: name must be one of {', '.join(INT_VECTORS)}, got {name!r}")
        p = self._atom(self._handle, name.encode()) if pointer is None else pointer
        return self._view(name, p, nlocal, self._int_types[name], 1)

    def _compute_address(self, compute_id: str, ctype: int) -> int:
        p = self._compute(self._handle, compute_id.encode(), 0, ctype)  # LMP_STYLE_GLOBAL
        if not p:  # the library returns NULL on an error, which it keeps
            raise_lammps_error(self._lmp)
            raise LammpsError(f"LAMMPS error: compute {compute_id!r} has no global "
                              f"{'scalar' if ctype == 0 else 'vector'}")
        return p

    def scalar(self, compute_id: str) -> float:
        """The global scalar of compute ``compute_id``, computed for this step."""
        return c_double.from_address(self._compute_address(compute_id, 0)).value

    def global_vector(self, compute_id: str, length: int) -> np.ndarray:
        """The first ``length`` entries of compute ``compute_id``'s global vector (a view, valid
        until the compute runs again)."""
        return self._view("compute " + compute_id, self._compute_address(compute_id, 1), length,
                          c_double, 1)


def raise_lammps_error(lmp) -> None:
    """Raise LAMMPS's last error, if a library call left one (what the module's own
    ``ExceptionCheck`` does after each of its calls), as a :class:`~pyspam.errors.LammpsError`."""
    if lmp.has_exceptions and lmp.lib.lammps_has_error(lmp.lmp):
        buf = ctypes.create_string_buffer(1024)
        lmp.lib.lammps_get_last_error_message(lmp.lmp, buf, 1024)
        raise LammpsError("LAMMPS error: " + buf.value.decode(errors="replace").strip())


#: ``void (*)(void *caller, bigint step, int nlocal, tagint *id, double **x, double **fext)``,
#: with the pointers as plain addresses
def _callback_type(lmp):
    return CFUNCTYPE(None, py_object, lmp.c_bigint, c_int, c_void_p, c_void_p, c_void_p)


def set_external_callback(lmp, fix_id: str, callback, access: StepAccess | None = None):
    """Register ``callback(step, nlocal, tag, x, fext)`` with ``fix external`` ``fix_id``
    (``pf/callback``): ``tag`` is the ``(nlocal,)`` view of the atom ids, ``x`` and ``fext`` the
    ``(nlocal, 3)`` views of the positions and the fix's force, as
    ``lmp.set_fix_external_callback`` would pass them (without their caller argument), made by
    ``access``. Returns the C function object, which must be kept alive as long as LAMMPS may call
    it (the caller keeps it)."""
    access = access or StepAccess(lmp)
    proto = _callback_type(lmp)

    def trampoline(_caller, step, nlocal, tag_ptr, x_ptr, fext_ptr):
        callback(step, nlocal, access.vector("id", nlocal, tag_ptr),
                 access.rows("x", nlocal, x_ptr), access.rows("fext", nlocal, fext_ptr))

    func = proto(trampoline)
    setter = CFUNCTYPE(None, c_void_p, c_char_p, proto, py_object)(
        ("lammps_set_fix_external_callback", lmp.lib))
    setter(lmp.lmp, fix_id.encode(), func, None)
    raise_lammps_error(lmp)
    return func
