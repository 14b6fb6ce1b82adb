"""SimulationResult (drake/results.py): peak and final displacements, the wide CSV table, and the
.npz and .csv files it saves and loads, on a result built by hand (no simulation here)."""

from __future__ import annotations

import csv
import subprocess
import sys

import numpy as np
import pytest

from multipoint_ctrl.drake.results import SimulationResult

N = 5


def make_result(rng, N=N) -> SimulationResult:
    m = 3
    return SimulationResult(
        t=np.linspace(0.0, 0.4, N),
        q=rng.standard_normal((N, m)),
        v=rng.standard_normal((N, m)),
        tau=rng.standard_normal((N, m)),
        force=rng.standard_normal((N, 3)),
        torque=rng.standard_normal((N, 3)),
        displacements={"end": rng.standard_normal((N, 3)), "v1": rng.standard_normal((N, 2))},
        point_positions={"end": rng.standard_normal((N, 3)), "v1": rng.standard_normal((N, 3))},
        row_names={"end": ("x", "y", "rz"), "v1": ("x", "y")},
        q_equilibrium=np.array([0.1, -0.2, 0.3]),
        joint_names=("j1", "j2", "j3"),
        meta={"gains": "fixed", "damping": 1.0, "nested": [1, 2]},
    )


def test_peak_final_and_length(rng):
    res = make_result(rng)
    assert len(res) == N and res.point_names == ["end", "v1"]
    for name, d in res.displacements.items():
        # the largest |entry| of each column: a selection, exact
        np.testing.assert_array_equal(res.peak[name], [max(abs(d[k, j]) for k in range(N)) for j in range(d.shape[1])])
        np.testing.assert_array_equal(res.final[name], d[-1])
    res.final["end"][0] = 1e9  # a copy
    assert res.displacements["end"][-1, 0] != 1e9


def test_csv_columns(rng):
    res = make_result(rng)
    header, table = res.csv_columns()
    assert header == [
        "t",
        *("q_j1", "q_j2", "q_j3", "v_j1", "v_j2", "v_j3", "tau_j1", "tau_j2", "tau_j3"),
        *("force_x", "force_y", "force_z", "torque_x", "torque_y", "torque_z"),
        *("end_dx", "end_dy", "end_drz", "end_px", "end_py", "end_pz"),
        *("v1_dx", "v1_dy", "v1_px", "v1_py", "v1_pz"),
    ]
    assert table.shape == (N, len(header))
    col = {h: table[:, k] for k, h in enumerate(header)}
    # columns are the arrays copied side by side: exact
    np.testing.assert_array_equal(col["t"], res.t)
    np.testing.assert_array_equal(col["tau_j2"], res.tau[:, 1])
    np.testing.assert_array_equal(col["torque_z"], res.torque[:, 2])
    np.testing.assert_array_equal(col["end_drz"], res.displacements["end"][:, 2])
    np.testing.assert_array_equal(col["v1_py"], res.point_positions["v1"][:, 1])


def assert_same(a: SimulationResult, b: SimulationResult) -> None:
    # written and read back in binary (.npz): the stored doubles, exact
    for name in ("t", "q", "v", "tau", "force", "torque", "q_equilibrium"):
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name))
    assert list(a.displacements) == list(b.displacements)
    for k in a.displacements:
        np.testing.assert_array_equal(a.displacements[k], b.displacements[k])
        np.testing.assert_array_equal(a.point_positions[k], b.point_positions[k])
    assert a.row_names == b.row_names and a.joint_names == b.joint_names and a.meta == b.meta


@pytest.mark.parametrize("suffix, written", [(".npz", ["r.npz"]), (".csv", ["r.csv"]), ("", ["r.npz", "r.csv"])])
def test_save_by_suffix(tmp_path, rng, suffix, written):
    res = make_result(rng)
    paths = res.save(tmp_path / "sub" / f"r{suffix}")  # the folder is made
    assert [p.name for p in paths] == written and all(p.is_file() for p in paths)


def test_npz_round_trip_is_exact(tmp_path, rng):
    res = make_result(rng)
    (path,) = res.save(tmp_path / "r.npz")
    back = SimulationResult.load(path)
    assert_same(res, back)
    assert isinstance(back.joint_names[0], str) and isinstance(back.row_names["end"][0], str)


def test_npz_loads_without_pydrake(tmp_path, rng):
    """The module says: no pydrake here, a result loads and plots without Drake."""
    (path,) = make_result(rng).save(tmp_path / "r.npz")
    code = (
        "import sys; from multipoint_ctrl.drake.results import SimulationResult; "
        f"r = SimulationResult.load({str(path)!r}); "
        "assert len(r) == 5; assert not any(m.startswith('pydrake') for m in sys.modules), 'pydrake loaded'"
    )
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr


def test_csv_values_round_trip_exactly(tmp_path, rng):
    """Values are written with repr(float): the shortest text that reads back to the same double."""
    res = make_result(rng)
    (path,) = res.save(tmp_path / "r.csv")
    with path.open() as fh:
        rows = list(csv.reader(fh))
    header, table = res.csv_columns()
    assert rows[0] == header and len(rows) == N + 1
    np.testing.assert_array_equal(np.array(rows[1:], dtype=float), table)


def test_repr(rng):
    res = make_result(rng)
    text = repr(res)
    assert text.startswith("SimulationResult(N=5, t=0-0.4 s, m=3, peak={end: [")


def test_repr_of_an_empty_result(rng):
    empty = make_result(rng, N=0)
    assert "N=0, t=empty" in repr(empty)
