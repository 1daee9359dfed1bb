"""The compiled ``%.17g`` of the text dump (pyspam.text_frame) writes Python's (and C's) bytes:
on random doubles of every magnitude it handles, on exact ties of the 17th digit, around powers
of ten (where log10 misjudges the exponent) and on the values it hands to Python. Against
LAMMPS's own text dump: tests/test_dump_frames.py."""

import numpy as np
import pytest

from pyspam.text_frame import _format_rows, format_frame, format_rows


def python_rows(ids, values) -> bytes:
    fmt = "%d" + " %.17g" * values.shape[1] + "\n"
    return "".join(fmt % (i, *row) for i, row in zip(ids.tolist(), values.tolist())).encode()


def check(values, compiled=True):
    values = np.asarray(values, dtype=np.float64).reshape(-1, 1)
    ids = np.arange(1, len(values) + 1)
    if compiled:  # the compiled path itself, not its fallback to Python
        assert len(_format_rows(ids, values)) > 0
    got, want = format_rows(ids, values).split(b"\n"), python_rows(ids, values).split(b"\n")
    bad = [(g, w) for g, w in zip(got, want) if g != w]
    assert not bad and len(got) == len(want), bad[:5]


@pytest.mark.parametrize("seed", [0, 1])
def test_random_doubles_of_every_magnitude(seed):
    rng = np.random.default_rng(seed)
    n = 100_000
    sign = rng.choice([-1.0, 1.0], n)
    check(sign * rng.uniform(1.0, 10.0, n) * 10.0 ** rng.integers(-10, 17, n))
    bits = rng.integers(0, 2 ** 63 - 1, n, dtype=np.int64).view(np.float64)  # random mantissas
    bits = bits[(np.abs(bits) >= 1e-11) & (np.abs(bits) < 1e17)]
    check(np.concatenate([bits, -bits]))


def test_powers_of_ten_zeros_and_ties():
    p = 10.0 ** np.arange(-10, 17)
    near = np.concatenate([p, np.nextafter(p, 0), np.nextafter(p, np.inf), -p,
                           np.nextafter(1e17, 0) * np.ones(1), [2e-11, 2.5, 0.1, 1 / 3]])
    check(near)
    check([1e-11, -1e-11], compiled=False)  # the double just below 1e-11: either path
    check([0.0, -0.0, 1.0, -1.0, 63.5, -63.5, 1e16, 123456789.0])
    # exact ties at the 17th digit: n + 1/4 and n + 3/4 in [2^50, 2^51) have 18 digits ending in
    # 5, which half to even rounds to .2 (down) and .8 (up)
    n = np.arange(2.0 ** 50, 2.0 ** 50 + 200)
    ties = np.concatenate([n + 0.25, n + 0.75])
    assert {("%.17g" % t)[-1] for t in ties} == {"2", "8"}  # .25 down, .75 up
    check(ties)
    check(np.arange(-1000, 1000) / 8.0)  # short exact decimals


def test_values_out_of_the_compiled_range_fall_back_to_python():
    odd = [1e-12, -3e-300, 5e-324, 1e17, -2.5e20, 1.7976931348623157e308, float("inf")]
    for x in odd:
        check([1.0, x], compiled=False)


def test_frame_header_as_lammps_writes_it():
    ids = np.array([1, 2])
    values = np.array([[0.5, -1.25, 0.0], [1e-5, 2.0, -0.0]])
    text = format_frame(7, np.array([-2.0, 2.0, -1.0, 1.0, -0.5, 0.5]), np.zeros(3), False,
                        ids, values, ("id", "x", "y", "z")).decode()
    assert text == ("ITEM: TIMESTEP\n7\nITEM: NUMBER OF ATOMS\n2\nITEM: BOX BOUNDS pp pp pp\n"
                    "-2.0000000000000000e+00 2.0000000000000000e+00\n"
                    "-1.0000000000000000e+00 1.0000000000000000e+00\n"
                    "-5.0000000000000000e-01 5.0000000000000000e-01\n"
                    "ITEM: ATOMS id x y z\n1 0.5 -1.25 0\n2 1.0000000000000001e-05 2 -0\n")
