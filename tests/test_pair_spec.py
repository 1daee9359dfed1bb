import numpy as np
import pytest

from pyspam.errors import ParameterError
from pyspam.kernels import Lucy
from pyspam.lammps_engine import LammpsSession
from pyspam.pair_spec import TableSpec, table_error


def lammps_table_error(tmp_path, spec):
    """Load the table into real LAMMPS and compare its pair_write against the analytic Lucy."""
    spec.write(tmp_path / "t.table")
    with LammpsSession(tmp_path) as s:
        s.commands(["units lj", "dimension 2", "atom_style atomic",
                    "region b block 0 20 0 20 -0.5 0.5", "create_box 1 b", "mass 1 1.0",
                    f"pair_style table {spec.style} {spec.n}", f"pair_coeff 1 1 t.table LUCY {spec.kernel.h}",
                    f"pair_write 1 1 {2 * spec.n} r {spec.r_inner} {spec.kernel.h * (1 - 1e-9)} pw.txt LUCY"])
    return table_error(spec, tmp_path / "pw.txt")


def test_file_layout(tmp_path):
    spec = TableSpec(Lucy(6.0), n=101)
    spec.write(tmp_path / "t.table")
    lines = (tmp_path / "t.table").read_text().splitlines()
    assert "LUCY" in lines and f"N 101 RSQ {spec.r_inner:.17g} 6" in lines
    rows = np.loadtxt(tmp_path / "t.table", skiprows=5)
    assert rows.shape == (101, 4)
    np.testing.assert_allclose(np.diff(rows[:, 1] ** 2), 36 / 100 * np.ones(100), rtol=1e-9)
    assert rows[0, 1] > 0 and rows[-1, 1] == 6.0 and rows[-1, 2] == 0.0


def test_file_rows_are_savetxt_at_full_precision(tmp_path):
    """The rows are np.savetxt's at %.17g (what runs before the faster writer had), and read
    back to the very doubles of the exact potential."""
    import io

    spec = TableSpec(Lucy(2.5, dim=3), m=0.3, D=1.7, n=777)
    spec.write(tmp_path / "t.table")
    r, e, f = spec.r, spec.energy(spec.r), spec.force(spec.r)
    want = io.StringIO()
    np.savetxt(want, np.column_stack([np.arange(1, spec.n + 1), r, e, f]),
               fmt=["%d", "%.17g", "%.17g", "%.17g"])
    body = (tmp_path / "t.table").read_text().split("\n\n", 2)[2]
    assert body == want.getvalue()
    rows = np.loadtxt(tmp_path / "t.table", skiprows=5)
    assert np.array_equal(rows[:, 1:], np.column_stack([r, e, f]))


def test_default_table_error_bound(tmp_path):
    """The default table (linear, 20000 points in r^2) is within 2e-4 of F_max in force and 1e-6 of
    phi(0) in energy everywhere in (r_inner, h): the bound the runs report."""
    err = lammps_table_error(tmp_path, TableSpec(Lucy(6.0)))
    assert err["table_force_error"] < 2e-4
    assert err["table_energy_error"] < 1e-6
    assert err["table_error_r_min"] == pytest.approx(TableSpec(Lucy(6.0)).r_inner)


def test_error_falls_with_size(tmp_path):
    """Linear interpolation: force error ~ 1/n (measured, not assumed)."""
    (tmp_path / "a").mkdir(), (tmp_path / "b").mkdir()
    e1 = lammps_table_error(tmp_path / "a", TableSpec(Lucy(6.0), n=2000))["table_force_error"]
    e2 = lammps_table_error(tmp_path / "b", TableSpec(Lucy(6.0), n=20000))["table_force_error"]
    assert 5 < e1 / e2 < 20


@pytest.mark.parametrize("kw, name", [({"style": "cubic"}, "table style"), ({"n": 1}, "table size"),
                                      ({"r_inner": 0.0}, "table inner point")])
def test_bad_spec(kw, name):
    with pytest.raises(ParameterError, match=f"^{name} must be"):
        TableSpec(Lucy(6.0), **kw)


@pytest.mark.parametrize("dim", [2, 3])
def test_the_check_of_its_own_is_the_runs_check(tmp_path, dim):
    """TableSpec.check (an empty box in a LAMMPS instance of its own: what the analysis process
    runs beside the MD) measures the numbers the run's own pair_write gives, in 2D and 3D."""
    from pyspam.lammps_engine import lammps_forces

    spec = TableSpec(Lucy(6.0, dim=dim), n=3001)
    side = 13.0
    x = np.random.default_rng(dim).uniform(0.0, side, (40, dim))
    lammps_forces(tmp_path, x, np.zeros(dim), np.full(dim, side), spec)  # its pair_write
    in_run = spec.measured_error(tmp_path)
    assert "\npair_write" in (tmp_path / "in.lammps").read_text()
    alone = spec.check(tmp_path)
    assert alone == in_run and alone["table_error_points"] == 6002


def test_a_run_without_the_check_leaves_it_out(tmp_path):
    from pyspam.lammps_session import setup_commands

    spec = TableSpec(Lucy(6.0), n=101)
    x = np.array([[1.0, 1.0], [2.0, 1.5]])
    with_check = setup_commands(tmp_path, x, np.zeros_like(x), np.zeros(2), np.full(2, 13.0), spec)
    without = setup_commands(tmp_path, x, np.zeros_like(x), np.zeros(2), np.full(2, 13.0), spec,
                             check=False)
    added = [ln for ln in with_check if ln not in without and not ln.startswith("#")]
    assert len(added) == 1 and added[0].startswith("pair_write")
    assert any(ln.startswith("pair_style") for ln in without)
