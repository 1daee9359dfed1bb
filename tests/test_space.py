"""The periodic box (pyspam.space): wrapping and the minimum image against brute-force image
searches, in 1, 2 and 3 dimensions and with a Lees-Edwards tilt; the functions that now use it
give the bits they gave before."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest

from pyspam.errors import ParameterError
from pyspam.space import Box, reduce_tilt, shear_stretch


def brute_nearest(d, lengths, tilt=0.0, reach=3):
    """The shortest of the separations ``d + sum_k n_k a_k`` over image shifts |n_k| <= reach
    (cell vectors a_x = (Lx, 0, ..), a_y = (tilt, Ly, ..), a_z = (0, 0, Lz))."""
    dim = len(lengths)
    cells = np.zeros((dim, dim))
    for k in range(dim):
        cells[k, k] = lengths[k]
    if dim == 2:
        cells[1, 0] = tilt
    best = None
    for n in itertools.product(range(-reach, reach + 1), repeat=dim):
        c = d + np.asarray(n, dtype=float) @ cells
        if best is None or c @ c < best @ best - 1e-12:
            best = c
    return best


@pytest.mark.parametrize("lengths", [(7.0,), (10.0, 6.0), (5.0, 6.0, 7.0)])
def test_minimum_image_is_the_nearest_image(lengths):
    rng = np.random.default_rng(1)
    box = Box(lengths)
    d = rng.uniform(-12, 12, (200, len(lengths)))
    got = box.minimum_image(d)
    want = np.array([brute_nearest(row, lengths, reach=4) for row in d])
    np.testing.assert_allclose(got, want, atol=1e-12)


@pytest.mark.parametrize("tilt", [0.0, 2.5, -4.0, 13.0, 25.0])
def test_lees_edwards_image_is_the_nearest_within_the_cutoff(tilt):
    """With a tilt, the reduction (y first, then x) finds the nearest image of every separation
    shorter than L / (2 stretch): the range the engines use it in."""
    lengths = (20.0, 20.0)
    box = Box(lengths, tilt)
    reach = 20.0 / (2 * shear_stretch(reduce_tilt(tilt, 20.0) / 20.0))
    rng = np.random.default_rng(2)
    near = rng.uniform(-reach, reach, (400, 2))
    near = near[np.hypot(*near.T) < reach * 0.999]
    shift = rng.integers(-3, 4, (len(near), 2)).astype(float)
    d = near + shift @ np.array([[20.0, 0.0], [tilt, 20.0]])  # far images of short separations
    np.testing.assert_allclose(box.minimum_image(d), near, atol=1e-10)
    np.testing.assert_allclose(
        np.hypot(*box.minimum_image(d).T),
        [np.linalg.norm(brute_nearest(row, lengths, tilt)) for row in d], atol=1e-10)


def test_wrap_into_the_cell_and_count_crossings():
    box = Box((20.0, 20.0), tilt=3.0)
    x = np.array([[5.0, 20.5], [5.0, -0.25], [-1e-17, 3.0], [45.0, 41.0]])
    xw, ny = box.wrap_counting(x)
    np.testing.assert_allclose(xw, [[2.0, 0.5], [8.0, 19.75], [0.0, 3.0], [19.0, 1.0]])
    np.testing.assert_array_equal(ny, [1, -1, 0, 2])
    assert np.all((xw >= 0) & (xw < 20.0))
    # the wrapped position is an image of the original: its separation reduces to zero
    np.testing.assert_allclose(box.minimum_image(xw - x), 0.0, atol=1e-12)
    assert Box((64.0, 64.0)).wrap([[-1e-17, 64.0]]).tolist() == [[0.0, 0.0]]


def test_component_form_gives_the_same_bits():
    rng = np.random.default_rng(3)
    for box in (Box((30.0, 20.0)), Box((30.0, 20.0), tilt=7.5)):
        d = rng.uniform(-80, 80, (1000, 2))
        c0, c1 = d[:, 0].copy(), d[:, 1].copy()
        box.minimum_image_components((c0, c1))
        ref = box.minimum_image(d)
        assert np.array_equal(c0, ref[:, 0]) and np.array_equal(c1, ref[:, 1])


def test_the_old_formulas_keep_their_bits():
    """numpy_engine.minimum_image was dx - L floor(dx/L + 1/2); the Lees-Edwards image of
    numpy_shear reduced y then x with the same floor form: the Box gives the same bits."""
    from pyspam.numpy_engine import minimum_image, wrap_positions
    from pyspam.numpy_shear import lees_edwards_image

    rng = np.random.default_rng(4)
    d = rng.uniform(-100, 100, (5000, 2))
    L = np.array([64.0, 48.0])
    assert np.array_equal(minimum_image(d, L), d - L * np.floor(d / L + 0.5))
    xw = np.mod(d, L)
    assert np.array_equal(wrap_positions(d, L), np.where(xw >= L, xw - L, xw))
    e = d.copy()
    ny = np.floor(e[:, 1] / 48.0 + 0.5)
    e[:, 0] -= ny * 5.0
    e[:, 1] -= ny * 48.0
    e[:, 0] -= 64.0 * np.floor(e[:, 0] / 64.0 + 0.5)
    assert np.array_equal(lees_edwards_image(d, L, 5.0), e)


@pytest.mark.parametrize("kwargs, name", [
    ({"lengths": (0.0, 1.0)}, "box"), ({"lengths": (1.0, math.inf)}, "box"),
    ({"lengths": (1.0,) * 4}, "box"), ({"lengths": "wide"}, "box"),
    ({"lengths": (5.0, 5.0, 5.0), "tilt": 1.0}, "tilt"), ({"lengths": (5.0, 5.0), "tilt": math.nan}, "tilt"),
])
def test_bad_boxes(kwargs, name):
    with pytest.raises(ParameterError) as err:
        Box(**kwargs)
    assert err.value.name == name
