"""Data-file readers: the same numbers from CSV, text, NPZ and MAT; column selection; errors."""

import numpy as np
import pytest
import scipy.io

from flexarm.errors import DataError, ParameterError
from flexarm.ident import DataSet, load_data

RNG = np.random.default_rng(0)
TABLE = RNG.standard_normal((50, 4))          # columns: u1, u2, y1, y2


def test_csv_with_header_by_name_and_number(tmp_path):
    path = tmp_path / "run.csv"
    np.savetxt(path, TABLE, delimiter=",", header="u1,u2,y1,y2", comments="", fmt="%.17g")
    by_name = load_data(path, inputs="u1,u2", outputs=["y1", "y2"])
    by_number = load_data(path, inputs="1-2", outputs=[3, 4])
    for d in (by_name, by_number):
        assert isinstance(d, DataSet)
        np.testing.assert_array_equal(d.u, TABLE[:, :2])
        np.testing.assert_array_equal(d.y, TABLE[:, 2:])
        assert d.input_names == ("u1", "u2")
        assert d.output_names == ("y1", "y2")
        assert d.n_samples == 50


def test_whitespace_text_without_header_defaults_to_all_outputs(tmp_path):
    # The DaISy layout: tab separated, a trailing tab on each line.
    path = tmp_path / "arm.dat"
    path.write_text("".join("\t".join(f"{v:.17g}" for v in row) + "\t\n" for row in TABLE))
    d = load_data(path)
    assert d.u is None
    np.testing.assert_array_equal(d.y, TABLE)
    assert d.output_names == ("col1", "col2", "col3", "col4")
    d2 = load_data(path, inputs=1)
    np.testing.assert_array_equal(d2.u[:, 0], TABLE[:, 0])
    np.testing.assert_array_equal(d2.y, TABLE[:, 1:])


def test_npz_and_mat_variables(tmp_path):
    npz = tmp_path / "run.npz"
    np.savez(npz, u=TABLE[:, 0], y=TABLE[:, 2:])
    mat = tmp_path / "run.mat"
    scipy.io.savemat(mat, {"u": TABLE[:, :1], "y": TABLE[:, 2:].T})      # y stored signals x time
    for path in (npz, mat):
        d = load_data(path, inputs="u", outputs="y")
        np.testing.assert_array_equal(d.u[:, 0], TABLE[:, 0])
        np.testing.assert_array_equal(d.y, TABLE[:, 2:])
        assert d.output_names == ("y[1]", "y[2]")
        single = load_data(path, inputs="u", outputs="y[2]")
        np.testing.assert_array_equal(single.y[:, 0], TABLE[:, 3])


def test_the_daisy_robot_arm_file_reads_as_published(daisy, robot_arm):
    # README: 1024 rows, column 1 = u (torque), column 2 = y (acceleration).
    d = load_data(daisy / "robot_arm.dat", inputs=1, outputs=2)
    np.testing.assert_array_equal(d.u[:, 0], robot_arm[0])
    np.testing.assert_array_equal(d.y[:, 0], robot_arm[1])


@pytest.mark.parametrize(("content", "kwargs", "error", "match"), [
    ("1,2\n3,x\n", {}, DataError, "non-numeric"),
    ("1,2\n3\n", {}, DataError, "different numbers"),
    ("a,b\n1,2\n", {"inputs": "c"}, ParameterError, "no column named"),
    ("a,b\n1,2\n", {"inputs": "3"}, ParameterError, "1 to 2"),
    ("a,b\n1,2\n", {"inputs": "a", "outputs": "a"}, ParameterError, "also selected"),
    ("a,b\n1,2\n", {"inputs": "a,b"}, ParameterError, "no output"),
    ("a,b\n1,2\n", {"inputs": "a,a"}, ParameterError, "twice"),
    ("", {}, DataError, "no data"),
])
def test_bad_files_and_selections(tmp_path, content, kwargs, error, match):
    path = tmp_path / "bad.csv"
    path.write_text(content)
    with pytest.raises(error, match=match):
        load_data(path, **kwargs)


def test_missing_and_unknown_files(tmp_path):
    with pytest.raises(DataError, match="no such file"):
        load_data(tmp_path / "none.csv")
    odd = tmp_path / "data.xlsx"
    odd.write_bytes(b"\0")
    with pytest.raises(DataError, match="expected"):
        load_data(odd)
    broken = tmp_path / "data.mat"
    broken.write_bytes(b"not a mat file at all")
    with pytest.raises(DataError, match="MATLAB"):
        load_data(broken)


@pytest.mark.parametrize("header", ["t,u,y", "time (s),u,y", None])
def test_a_time_column_is_recognised_and_left_out_of_the_signals(tmp_path, header):
    # A named time column, or an unnamed first column that increases in equal steps, is the file's time.
    t = 0.02 * np.arange(50)
    path = tmp_path / "run.csv"
    np.savetxt(path, np.column_stack([t, TABLE[:, :2]]), delimiter=",", fmt="%.6f",
               header=header or "", comments="")
    d = load_data(path, inputs=2)
    np.testing.assert_allclose(d.time, t)
    assert d.dt == pytest.approx(0.02)
    assert d.y.shape == (50, 1)
    assert d.time_name == (header.split(",")[0] if header else "col1")
    np.testing.assert_allclose(d.y[:, 0], TABLE[:, 1], atol=1e-6)


def test_npz_time_variable_and_variables_named(tmp_path):
    path = tmp_path / "run.npz"
    np.savez(path, time=0.5 * np.arange(50), y=TABLE[:, 2:])
    d = load_data(path)
    assert d.dt == pytest.approx(0.5)
    assert d.variables == ("y",)
    assert d.output_names == ("y[1]", "y[2]")


def test_an_uneven_time_column_is_refused(tmp_path):
    path = tmp_path / "run.csv"
    t = np.cumsum(np.r_[0.0, np.full(49, 0.01)])
    t[20:] += 0.005
    np.savetxt(path, np.column_stack([t, TABLE[:, :1]]), delimiter=",", header="t,y", comments="")
    with pytest.raises(DataError, match="time column 't' is not uniformly sampled"):
        load_data(path)


def test_a_wrong_mat_variable_names_it_and_the_ones_available(tmp_path):
    path = tmp_path / "run.mat"
    scipy.io.savemat(path, {"data": TABLE, "meta": np.array([[1.0, 2.0]])})
    with pytest.raises(ParameterError, match=r"no variable or column named 'y' \(variables: data \(50 x 4\), "
                                             r"meta \(2 x 1\)\)"):
        load_data(path, outputs="y")
    with pytest.raises(DataError, match=r"different lengths: data\[1\] \(50 samples\).*meta \(2 samples\)"):
        load_data(path)
    assert load_data(path, outputs="data").variables == ("data",)


def test_a_column_of_text_is_named_and_left_out(tmp_path):
    path = tmp_path / "run.csv"
    path.write_text("time_s,u,y,active_controller\n" + "".join(f"{k / 10:.1f},{k % 3},{k * k},nominal\n"
                                                              for k in range(20)))
    data = load_data(path, inputs="u")
    assert data.text_columns == ("active_controller",)
    assert data.output_names == ("y",) and data.input_names == ("u",) and data.time_name == "time_s"
    np.testing.assert_array_equal(data.y[:, 0], np.arange(20.0) ** 2)
    with pytest.raises(ParameterError, match=r"'active_controller' of run\.csv hold text"):
        load_data(path, outputs="4")
