"""CompliancePoint (points.py): the validated spec of one controlled point."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

import multipoint_ctrl as mpc
from multipoint_ctrl import CompliancePoint
from multipoint_ctrl.apps.scenarios import rot_z
from multipoint_ctrl.core.points import AXES, MAX_OFFSET, check_rotation, parse_axes


def point(**kwargs) -> CompliancePoint:
    args = dict(name="v1", frame="link3", offset=(0.1, 0.0, 0.0), axes="planar", compliance=[0.05, 0.01, 0.01])
    args.update(kwargs)
    return CompliancePoint(**args)


def _raises(argument: str, **kwargs):
    with pytest.raises(mpc.InputError) as info:
        point(**kwargs)
    assert isinstance(info.value, mpc.MultipointCtrlError) and isinstance(info.value, ValueError)
    assert str(info.value).startswith(argument), str(info.value)
    return info.value


# ---------------------------------------------------------------------- axes


@pytest.mark.parametrize(
    "axes, rows",
    [
        ("planar", (0, 1, 5)),
        ("spatial", (0, 1, 2, 3, 4, 5)),
        ("translation", (0, 1, 2)),
        ("rotation", (3, 4, 5)),
        ((0, 2, 4), (0, 2, 4)),
        ([5, 0], (5, 0)),
        (np.array([1, 3]), (1, 3)),
    ],
)
def test_axes_rows(axes, rows):
    n = len(rows)
    p = point(axes=axes, compliance=np.full(n, 0.02))
    assert p.rows == rows
    assert p.n_rows == n
    assert p.row_names == tuple(("x", "y", "z", "rx", "ry", "rz")[r] for r in rows)
    assert parse_axes(axes) == rows


def test_named_axes_table():
    # (vx, vy, vz, wx, wy, wz): planar is x, y and the rotation about z
    assert AXES["planar"] == (0, 1, 5)
    assert set(AXES) == {"planar", "spatial", "translation", "rotation"}


@pytest.mark.parametrize(
    "axes, rows",
    [(["y"], (1,)), ("y", (1,)), (("x", "y", "rz"), (0, 1, 5)), (["rx", 2], (3, 2)), (np.array(["z", "ry"]), (2, 4))],
)
def test_axes_by_row_name(axes, rows):
    """Row names (x, y, z, rx, ry, rz) as the points file takes them, alone or mixed with indices."""
    p = point(axes=axes, compliance=np.full(len(rows), 0.02))
    assert p.rows == rows
    assert parse_axes(axes) == rows


@pytest.mark.parametrize(
    "axes",
    [
        "plane",
        "xyz",
        "",
        (),
        (0, 6),
        (-1, 2),
        (0, 0),
        (0.5, 1),
        ("x", "w"),
        ("x", "x"),
        ("y", 1),
        None,
        3,
        (True, False),
        [np.True_, np.False_],
        np.array([True, False]),
    ],
)
def test_bad_axes(axes):
    _raises("axes", axes=axes, compliance=[0.05, 0.01, 0.01][: max(1, len(axes) if hasattr(axes, "__len__") else 3)])


def test_boolean_axes_are_refused_with_their_meaning():
    """``(True, False)`` would read as rows 1 and 0 (y, x): the message says booleans are no rows."""
    err = _raises("axes", axes=(True, False), compliance=[0.05, 0.01])
    assert "boolean" in str(err)


# ---------------------------------------------------------------------- compliance


def test_compliance_vector_becomes_diagonal_matrix():
    p = point(compliance=[0.05, 0.01, 0.02])
    np.testing.assert_array_equal(p.compliance, np.diag([0.05, 0.01, 0.02]))


def test_compliance_matrix_kept():
    C = np.array([[0.05, 0.01, 0.0], [0.01, 0.02, 0.0], [0.0, 0.0, 0.01]])
    np.testing.assert_array_equal(point(compliance=C).compliance, C)


@pytest.mark.parametrize(
    "compliance", [[0.05, 0.01], [0.05, 0.01, 0.01, 0.01], np.eye(2), np.eye(4), np.ones((3, 3, 1))]
)
def test_compliance_size_mismatch(compliance):
    err = _raises("compliance", compliance=compliance)
    assert isinstance(err, mpc.ShapeError)


@pytest.mark.parametrize("compliance", [[0.05, 0.0, 0.01], [0.05, -0.01, 0.01]])
def test_compliance_not_positive(compliance):
    _raises("compliance", compliance=compliance)


def test_compliance_matrix_not_spd():
    indefinite = np.array([[0.05, 0.1, 0.0], [0.1, 0.01, 0.0], [0.0, 0.0, 0.01]])
    err = _raises("compliance", compliance=indefinite)
    assert isinstance(err, mpc.NotPositiveDefiniteError) and err.min_eigenvalue < 0
    semidefinite = np.diag([0.05, 0.0, 0.01])  # a matrix must be definite too
    assert isinstance(_raises("compliance", compliance=semidefinite), mpc.NotPositiveDefiniteError)
    nonsym = np.diag([0.05, 0.01, 0.01])
    nonsym[0, 1] = 0.001
    assert isinstance(_raises("compliance", compliance=nonsym), mpc.NotSymmetricError)


@pytest.mark.parametrize("compliance", [None, "stiff", [0.05, np.nan, 0.01], [0.05, np.inf, 0.01]])
def test_compliance_missing_or_not_finite(compliance):
    _raises("compliance", compliance=compliance)


# ---------------------------------------------------------------------- weight


def test_weight_scalar_and_per_row():
    np.testing.assert_array_equal(point(weight=2.0).weight, [2.0, 2.0, 2.0])
    np.testing.assert_array_equal(point(weight=[1.0, 2.0, 3.0]).weight, [1.0, 2.0, 3.0])


@pytest.mark.parametrize("weight", [0.0, -1.0, [1.0, 0.0, 1.0], [1.0, -2.0, 1.0], np.nan])
def test_weight_not_positive(weight):
    _raises("weight", weight=weight)


def test_weight_wrong_size():
    assert isinstance(_raises("weight", weight=[1.0, 2.0]), mpc.ShapeError)


# ---------------------------------------------------------------------- offset


@pytest.mark.parametrize("offset", [(1e300, 0.0, 0.0), (0.0, -150.0, 0.0), (80.0, 80.0, 0.0)])
def test_offset_no_arm_could_have_is_refused(offset):
    """A point more than MAX_OFFSET (100 m) from its frame: a unit slip (mm as m) or garbage, refused."""
    err = _raises("offset", offset=offset)
    assert "100 m" in str(err)


def test_offset_up_to_the_bound_is_taken():
    assert point(offset=(0.0, 0.0, MAX_OFFSET)).offset[2] == MAX_OFFSET


# ---------------------------------------------------------------------- task frame


def test_task_frame_forms():
    assert point().task_frame == "world"
    assert point(task_frame="local").task_frame == "local"
    R = rot_z(0.7)
    np.testing.assert_array_equal(point(task_frame=R).task_frame, R)
    fn = lambda q: rot_z(q[0])  # noqa: E731
    assert point(task_frame=fn).task_frame is fn


@pytest.mark.parametrize(
    "R",
    [
        np.diag([1.0, 1.0, -1.0]),  # a reflection: orthonormal, det -1
        2.0 * np.eye(3),
        rot_z(0.3) + 1e-3,
        np.eye(2),
        np.full((3, 3), np.nan),
    ],
)
def test_task_frame_not_a_rotation(R):
    _raises("task_frame", task_frame=R)


@pytest.mark.parametrize("tf", ["World", "base", ""])
def test_task_frame_unknown_string(tf):
    _raises("task_frame", task_frame=tf)


def test_check_rotation():
    R = rot_z(1.1)
    np.testing.assert_array_equal(check_rotation(R, "R"), R)
    with pytest.raises(mpc.InputError, match="^R_WT"):
        check_rotation(-R, "R_WT")  # det -1


# ---------------------------------------------------------------------- name, frame, offset


@pytest.mark.parametrize(
    "kwargs, argument",
    [
        ({"name": ""}, "name"),
        ({"name": 3}, "name"),
        ({"frame": ""}, "frame"),
        ({"frame": None}, "frame"),
        ({"offset": (0.1, 0.0)}, "offset"),
        ({"offset": (0.1, np.nan, 0.0)}, "offset"),
    ],
)
def test_bad_name_frame_offset(kwargs, argument):
    _raises(argument, **kwargs)


# ---------------------------------------------------------------------- frozen, readable


def test_frozen_and_read_only():
    p = point()
    with pytest.raises(dataclasses.FrozenInstanceError):
        p.frame = "link4"
    with pytest.raises(ValueError):
        p.compliance[0, 0] = 1.0
    with pytest.raises(ValueError):
        p.offset[0] = 1.0


def test_inputs_copied():
    offset = np.array([0.1, 0.0, 0.0])
    comp = np.array([0.05, 0.01, 0.01])
    p = point(offset=offset, compliance=comp)
    offset[0] = 9.0
    comp[0] = 9.0
    assert p.offset[0] == 0.1 and p.compliance[0, 0] == 0.05


def test_repr_readable():
    text = repr(point(weight=2.0, task_frame="local"))
    for part in ("'v1'", "frame='link3'", "x/y/rz", "0.05", "weight=2.0", "task_frame=local"):
        assert part in text, text
    assert "callable" in repr(point(task_frame=lambda q: np.eye(3)))


# ---------------------------------------------------------------------- type coercion and scale


@pytest.mark.parametrize(
    "kwargs, argument",
    [
        (dict(compliance=np.array([0.05, 0.01, 0.01]) + 1e-3j), "compliance"),
        (dict(compliance=["0.05", "0.01", "0.01"]), "compliance"),
        (dict(compliance=[True, True, True]), "compliance"),
        (dict(compliance=[0.05, 0.01, 0.01], weight="2"), "weight"),
        (dict(compliance=[0.05, 0.01, 0.01], weight=True), "weight"),
        (dict(compliance=[0.05, 0.01, 0.01], offset=[0.1, 0, 0j]), "offset"),
        (dict(compliance=[0.05, 0.01, 0.01], offset=["0.1", "0", "0"]), "offset"),
    ],
)
def test_numbers_only(kwargs, argument):
    """Complex numbers, strings (numeric ones too) and booleans are not numbers."""
    with pytest.raises(mpc.InputError, match=rf"^{argument}: expected an array of numbers \(int or float\), got"):
        CompliancePoint("p", "tip", axes="planar", **kwargs)


def test_integers_are_numbers():
    p = CompliancePoint("p", "tip", axes="planar", compliance=[1, 2, 3], weight=2, offset=[0, 0, 1])
    np.testing.assert_array_equal(np.diagonal(p.compliance), [1.0, 2.0, 3.0])
    assert p.compliance.dtype == np.float64 and p.weight.tolist() == [2.0, 2.0, 2.0]


def test_symmetry_is_judged_at_the_matrix_scale():
    """A 1e-10 compliance whose off-diagonal entries differ by half its size is not symmetric."""
    C = 1e-10 * np.array([[1.0, 0.5], [0.0, 1.0]])
    with pytest.raises(mpc.NotSymmetricError, match="^compliance"):
        CompliancePoint("p", "tip", axes=[0, 1], compliance=C)
    S = 1e-10 * np.array([[1.0, 0.5], [0.5, 1.0]])
    S[0, 1] += 1e-12 * 1e-10  # round-off at the matrix's own scale passes
    CompliancePoint("p", "tip", axes=[0, 1], compliance=S)
