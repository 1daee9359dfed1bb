"""Property-based tests (hypothesis) over the command line's parameter space and over damaged
dumps: every case either works or ends in the one-line error with exit status 2; never a
traceback, a hang or a silently wrong number. Example counts are bounded to keep the suite fast."""

import random

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from helpers import run_main

from pyspam.results import read_results
from pyspam.runs import expand
from pyspam.scenes import FreeExpansion

FUZZ = settings(max_examples=30, deadline=None,
                suppress_health_check=[HealthCheck.function_scoped_fixture,
                                       HealthCheck.too_slow])

numbers = st.one_of(st.floats(allow_nan=True, allow_infinity=True), st.integers(-10**6, 10**6))
texts = st.one_of(numbers.map(str), st.text(max_size=12), st.sampled_from(["off", "1e400", "-0",
                                                                            "nan", "", " 3"]))


VALID = {"side": st.integers(7, 9), "h": st.floats(2.0, 6.5), "dt": st.floats(0.02, 0.5),
         "t_end": st.floats(0.01, 0.2), "frames": st.integers(2, 4),
         "grid": st.one_of(st.just("off"), st.floats(0.5, 4.0)), "energy": st.floats(0.45, 3.0)}


@st.composite
def parameters(draw):
    """Half the time every value from a small valid range (so runs really run, or fail on a
    combination such as side <= h), otherwise each value valid or anything at all."""
    if draw(st.booleans()):
        return {k: str(draw(v)) for k, v in VALID.items()}
    return {k: draw(st.one_of(v.map(str), texts)) for k, v in VALID.items()}


@FUZZ
@given(p=parameters())
def test_expand_parameters(tmp_path_factory, capsys, p):
    """Any values for the run parameters: a one-line error (exit 2) naming a parameter, or, for
    values that make a valid scene, a complete run with finite entropies (kept tiny; a valid but
    big run is skipped; a valid run may also stop as unstable, in one line, exit 1)."""
    side, h, dt, t_end, frames, grid, energy = (p[k] for k in VALID)
    argv = ["expand", "--side", side, "--h", h, "--dt", dt, "--t-end", t_end, "--frames", frames,
            "--grid", grid, "--energy", energy, "--quiet"]
    try:
        scene = FreeExpansion(side=int(side), h=float(h), dt=float(dt), t_end=float(t_end),
                              frames=int(frames),
                              grid=None if grid.strip().lower() == "off" else float(grid),
                              energy=float(energy))
        valid = scene.steps * scene.n <= 2e5 and scene.frames <= 20
        if not valid:
            return  # a valid but big run: not run here
        scene.initial_state()
    except Exception:
        valid = False
    out = tmp_path_factory.mktemp("fuzz") / "run"
    code, stdout, err = run_main([*argv, "--out", out], capsys)
    if valid and code == 1:
        assert "went unstable" in err and len(err.strip().splitlines()) == 1, err
    elif valid:
        assert code == 0, err
        attrs, series = read_results(out / "results.h5")
        assert np.all(np.isfinite(series["S_lag"])) and attrs["complete"] == 1
    else:
        assert code == 2, (argv, code, err)
        assert len(err.strip().splitlines()) == 1 and "Traceback" not in err
        assert " must be " in err or "argument" in err
        assert not (out / "results.h5").exists()


@pytest.fixture(scope="module")
def good_dump(tmp_path_factory):
    rep = expand(FreeExpansion(side=8, t_end=0.2, frames=3),
                 tmp_path_factory.mktemp("dump") / "run")
    return (rep.run_dir / "trajectory.lammpstrj").read_text(), rep.series


DAMAGES = ("truncate", "shuffle_columns", "drop_column", "nan", "atom_count", "non_numeric",
           "huge_header", "shuffle_rows", "extra_column", "empty_lines")


def damage(text, kind, rnd):
    lines = text.splitlines()
    n = int(lines[3])
    body = [i for i in range(len(lines)) if i % (n + 9) >= 9]
    if kind == "truncate":
        cut = rnd.randrange(1, len(text) - 1)
        return text[:cut], "error"
    if kind in ("shuffle_columns", "extra_column", "drop_column"):
        names = lines[8].split()[2:]
        perm = list(range(len(names)))
        rnd.shuffle(perm)
        if kind == "drop_column":
            perm.remove(rnd.randrange(len(names)))
        out = []
        for i, line in enumerate(lines):
            if i % (n + 9) == 8:
                line = "ITEM: ATOMS " + " ".join(names[p] for p in perm)
                line += " c_x" if kind == "extra_column" else ""
            elif i % (n + 9) >= 9:
                f = line.split()
                line = " ".join(f[p] for p in perm) + (" 7" if kind == "extra_column" else "")
            out.append(line)
        return "\n".join(out) + "\n", "error" if kind == "drop_column" else "same"
    if kind == "shuffle_rows":
        out = list(lines)
        for start in range(0, len(lines), n + 9):
            rows = out[start + 9:start + 9 + n]
            rnd.shuffle(rows)
            out[start + 9:start + 9 + n] = rows
        return "\n".join(out) + "\n", "same"
    i = rnd.choice(body)
    f = lines[i].split()
    if kind == "nan":
        f[rnd.choice([1, 2, 4, 5])] = rnd.choice(["nan", "inf", "-inf"])
        lines[i] = " ".join(f)
        return "\n".join(lines) + "\n", "error"
    if kind == "non_numeric":
        f[rnd.randrange(len(f))] = rnd.choice(["abc", "1.2.3", "--", "0x1g"])
        lines[i] = " ".join(f)
        return "\n".join(lines) + "\n", "error"
    if kind == "atom_count":
        frame = rnd.randrange(len(lines) // (n + 9))
        lines[frame * (n + 9) + 3] = str(n + rnd.choice([-5, -1, 1, 3, 10**6]))
        return "\n".join(lines) + "\n", "error"
    if kind == "huge_header":
        lines[0] = "ITEM: TIMESTEP " + "x" * 200000
        return "\n".join(lines) + "\n", "any"
    if kind == "empty_lines":
        lines.insert(rnd.choice(body), "")
        return "\n".join(lines) + "\n", "error"
    raise ValueError(kind)


@FUZZ
@given(kind=st.sampled_from(DAMAGES), seed=st.integers(0, 2**32 - 1))
def test_damaged_dumps(good_dump, tmp_path_factory, capsys, kind, seed):
    text, series = good_dump
    bad, expect = damage(text, kind, random.Random(seed))
    d = tmp_path_factory.mktemp("bad")
    (d / "t.dump").write_text(bad)
    code, _, err = run_main(["analyze", d / "t.dump", "--out", d / "r.h5", "--quiet"], capsys)
    assert "Traceback" not in err
    if code == 0:
        assert expect in ("same", "any"), (kind, "accepted a damaged dump")
        _, got = read_results(d / "r.h5")
        for key in ("S_lab", "S_lag", "E_total"):
            np.testing.assert_allclose(got[key], series[key], rtol=1e-12, err_msg=key)
    else:
        assert expect in ("error", "any"), (kind, err)
        assert code == 2 and len(err.strip().splitlines()) == 1 and "dump" in err
        assert not (d / "r.h5").exists()


SHEAR_VALID = {"rate": st.floats(0.0, 0.5), "time": st.floats(0.2, 2.0),
               "dt": st.floats(0.005, 0.02), "side": st.integers(8, 9),
               "seed": st.integers(0, 10**6), "checkpoint_every": st.floats(0.05, 3.0),
               "t_melt": st.floats(0.0, 5.0)}


@st.composite
def shear_parameters(draw):
    """As :func:`parameters`: half the time all from small valid ranges, else anything."""
    if draw(st.booleans()):
        return {k: str(draw(v)) for k, v in SHEAR_VALID.items()}
    return {k: draw(st.one_of(v.map(str), texts)) for k, v in SHEAR_VALID.items()}


@settings(max_examples=10, deadline=None,
          suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow])
@given(p=shear_parameters())
def test_shear_parameters(tmp_path_factory, capsys, p):
    """``pyspam shear`` over its parameters: a complete run with finite eta (or NaN at rate 0)
    for a valid scene, otherwise a one-line error with exit status 2 and nothing written."""
    from pyspam.shear import Shear

    try:
        scene = Shear(rate=float(p["rate"]), time=float(p["time"]), dt=float(p["dt"]),
                      side=int(p["side"]), seed=int(p["seed"]), t_melt=float(p["t_melt"]))
        scene.chunks(float(p["checkpoint_every"]))
        valid = scene.steps + scene.melt_steps <= 20000
        if not valid:
            return  # a valid but long run: not run here
    except Exception:
        valid = False
    out = tmp_path_factory.mktemp("fuzz-shear") / "run"
    argv = ["shear", "--rate", p["rate"], "--time", p["time"], "--dt", p["dt"], "--side",
            p["side"], "--seed", p["seed"], "--checkpoint-every", p["checkpoint_every"],
            "--t-melt", p["t_melt"], "--quiet", "--out", out]
    code, stdout, err = run_main(argv, capsys)
    if valid:
        assert code == 0, (argv, err)
        attrs, series = read_results(out / "results.h5")
        assert attrs["complete"] == 1 and np.all(np.isfinite(series["Pxy"]))
        assert np.isfinite(attrs["eta"]) or float(p["rate"]) == 0.0
    else:
        assert code == 2, (argv, code, err)
        assert len(err.strip().splitlines()) == 1 and "Traceback" not in err
        assert " must be " in err or "argument" in err
        assert not out.exists()
