"""Obstacle specs (kinematics/shapes.py): poses in every form, validation, and the Coal geometry
each spec gives, checked against closed-form distances (full box sides, cylinder axis along z)."""

from __future__ import annotations

import dataclasses

import coal
import numpy as np
import pinocchio as pin
import pytest

from multipoint_ctrl.errors import DuplicateNameError, InputError, NotFiniteError, ShapeError
from multipoint_ctrl.kinematics import obstacles
from multipoint_ctrl.kinematics.shapes import (
    Box,
    Cylinder,
    Obstacle,
    Sphere,
    check_obstacles,
    parse_pose,
    positive_length,
)

EPS = np.finfo(float).eps


def rotation(seed: int) -> np.ndarray:
    """A generic rotation (seeded; exp of a random rotation vector)."""
    return pin.exp3(np.random.default_rng(seed).uniform(-np.pi, np.pi, 3))


# ---------------------------------------------------------------------- obstacle specs


class TestSpecs:
    def test_pose_forms_agree(self):
        R = rotation(4)
        p = np.array([0.1, -0.2, 0.3])
        X = np.eye(4)
        X[:3, :3], X[:3, 3] = R, p
        forms = [X, (R, p), [R, p], pin.SE3(R, p)]
        boxes = [Box("b", size=(0.1, 0.2, 0.3), X_WO=f) for f in forms]
        for b in boxes:
            np.testing.assert_allclose(b.X_WO, X, atol=1e-15)
            np.testing.assert_allclose(b.R_WO.T @ b.R_WO, np.eye(3), atol=1e-15)
        only_p = Sphere("s", 0.1, X_WO=p)
        # exact: the SVD of I has Householder reflectors tau = 0 and no rotations, so U V^T = I to the bit
        np.testing.assert_array_equal(only_p.R_WO, np.eye(3))
        np.testing.assert_array_equal(only_p.p_WO, p)

    def test_rotation_is_projected_to_an_exact_rotation(self):
        R = rotation(5) + 1e-8  # within the 1e-6 tolerance, not exactly orthonormal
        b = Box("b", size=(1, 1, 1), X_WO=(R, (0, 0, 0)))
        assert np.max(np.abs(b.R_WO.T @ b.R_WO - np.eye(3))) < 1e-14
        assert np.linalg.det(b.R_WO) == pytest.approx(1.0, abs=1e-14)
        np.testing.assert_allclose(b.R_WO, R, atol=1e-7)

    def test_frozen_readonly_and_repr(self):
        b = Box("wall", size=(0.1, 0.2, 0.3), X_WO=(1.0, 2.0, 3.0))
        with pytest.raises(dataclasses.FrozenInstanceError):
            b.name = "other"
        with pytest.raises(ValueError):
            b.size[0] = 1.0
        with pytest.raises(ValueError):
            b.X_WO[0, 3] = 1.0
        assert repr(b) == "Box('wall', size=(0.1, 0.2, 0.3), p_WO=(1, 2, 3))"
        assert repr(Sphere("s", 0.5)) == "Sphere('s', radius=0.5, p_WO=(0, 0, 0))"
        c = Cylinder("c", 0.1, 0.4, X_WO=(rotation(1), (0, 0, 0)))
        assert repr(c).startswith("Cylinder('c', radius=0.1, length=0.4, p_WO=(0, 0, 0), R_WO=[[")

    @pytest.mark.parametrize(
        "kwargs, error, match",
        [
            (dict(name="", size=(1, 1, 1)), InputError, "name: expected a non-empty string"),
            (dict(name=3, size=(1, 1, 1)), InputError, "name: expected a non-empty string, got 3"),
            (
                dict(name="b", size=(1, 0, 1)),
                InputError,
                r"size: expected three positive side lengths .* got \[1.0, 0.0, 1.0\]",
            ),
            (dict(name="b", size=(1, -1, 1)), InputError, "size: expected three positive"),
            (dict(name="b", size=(1, 1)), ShapeError, r"size: expected shape \(3,\), got \(2,\)"),
            (dict(name="b", size=(1, np.nan, 1)), NotFiniteError, "size: expected finite values"),
            (dict(name="b", size="abc"), InputError, "size: expected an array of numbers"),
            (dict(name="b", size=(1, 1, 1), X_WO=(0, 0)), InputError, r"X_WO\[0\] \(R_WO\): expected shape \(3, 3\)"),
            (
                dict(name="b", size=(1, 1, 1), X_WO=(0, 0, 0, 0)),
                ShapeError,
                r"X_WO: expected shape \(4, 4\) \(homogeneous\), \(3,\) \(position\) or a pair",
            ),
            (dict(name="b", size=(1, 1, 1), X_WO=(np.inf, 0, 0)), NotFiniteError, "X_WO: expected finite values"),
            (
                dict(name="b", size=(1, 1, 1), X_WO=(np.diag([1.0, 1.0, -1.0]), (0, 0, 0))),
                InputError,
                r"X_WO\[0\] \(R_WO\): expected a rotation matrix .* det R = -1",
            ),
            (
                dict(name="b", size=(1, 1, 1), X_WO=(2 * np.eye(3), (0, 0, 0))),
                InputError,
                r"X_WO\[0\] \(R_WO\): expected a rotation matrix \(R\^T R = I, det R = \+1\), "
                r"got max \|R\^T R - I\| = 3",
            ),
            (
                dict(name="b", size=(1, 1, 1), X_WO=(np.eye(3), (0, 0))),
                ShapeError,
                r"X_WO\[1\] \(p_WO\): expected shape \(3,\)",
            ),
            (
                dict(name="b", size=(1, 1, 1), X_WO=np.ones((4, 4))),
                InputError,
                r"X_WO: expected a homogeneous matrix with last row \[0, 0, 0, 1\]",
            ),
            (
                dict(name="b", size=(1, 1, 1), X_WO=np.diag([1.0, 1.0, -1.0, 1.0])),
                InputError,
                "X_WO rotation block: expected a rotation",
            ),
            (
                dict(name="b", size=(1, 1, 1), X_WO=np.full((4, 4), np.nan)),
                NotFiniteError,
                "X_WO: expected finite values",
            ),
        ],
    )
    def test_box_validation(self, kwargs, error, match):
        with pytest.raises(error, match=match):
            Box(**kwargs)

    @pytest.mark.parametrize(
        "cls, kwargs, error, match",
        [
            (
                Sphere,
                dict(name="s", radius=0.0),
                InputError,
                r"radius: expected a positive finite number, got 0.0 \[m\]",
            ),
            (Sphere, dict(name="s", radius=-1), InputError, "radius: expected a positive finite number"),
            (Sphere, dict(name="s", radius=np.inf), InputError, "radius: expected a positive finite number, got inf"),
            (Sphere, dict(name="s", radius="big"), InputError, "radius: expected a positive number, got 'big'"),
            (Sphere, dict(name=None, radius=1.0), InputError, "name: expected a non-empty string, got None"),
            (Cylinder, dict(name="c", radius=0.1, length=0.0), InputError, "length: expected a positive finite number"),
            (
                Cylinder,
                dict(name="c", radius=-0.1, length=1.0),
                InputError,
                "radius: expected a positive finite number",
            ),
            (
                Cylinder,
                dict(name="c", radius=0.1, length=np.nan),
                InputError,
                "length: expected a positive finite number, got nan",
            ),
            (
                Cylinder,
                dict(name="c", radius=0.1, length=1.0, X_WO=np.eye(3)),
                ShapeError,
                r"X_WO: expected shape \(4, 4\)",
            ),
        ],
    )
    def test_sphere_cylinder_validation(self, cls, kwargs, error, match):
        with pytest.raises(error, match=match):
            cls(**kwargs)


# ---------------------------------------------------------------------- poses


def test_parse_pose_returns_a_new_homogeneous_matrix():
    R, p = rotation(6), np.array([0.3, 0.2, 0.1])
    X = np.eye(4)
    X[:3, :3], X[:3, 3] = R, p
    out = parse_pose(X)
    assert out is not X and out.shape == (4, 4)
    # the rotation block is the nearest rotation (an SVD) of an already orthonormal R: a few rounding steps
    np.testing.assert_allclose(out, X, rtol=0, atol=10 * EPS)
    np.testing.assert_array_equal(out[3], [0.0, 0.0, 0.0, 1.0])  # set, not computed
    np.testing.assert_array_equal(out[:3, 3], p)  # copied


def test_parse_pose_last_row_tolerance():
    X = np.eye(4)
    X[3, 3] = 1.0 + 1e-13  # within 1e-12 of [0, 0, 0, 1]
    assert parse_pose(X)[3, 3] == 1.0
    X[3, 0] = 1e-11
    with pytest.raises(InputError, match=r"X_WO: expected a homogeneous matrix with last row \[0, 0, 0, 1\]"):
        parse_pose(X)


def test_parse_pose_names_the_argument():
    with pytest.raises(ShapeError, match=r"^pose: expected shape \(4, 4\)"):
        parse_pose(np.zeros(2), "pose")
    with pytest.raises(InputError, match=r"^X_C\[0\] \(R_WO\): expected a rotation matrix"):
        parse_pose((np.ones((3, 3)), (0, 0, 0)), "X_C")


def test_pose_property_is_the_same_transform():
    R, p = rotation(7), (0.1, 0.2, 0.3)
    c = Cylinder("c", 0.1, 0.3, X_WO=(R, p))
    X = c.pose
    assert isinstance(X, pin.SE3)
    np.testing.assert_array_equal(X.homogeneous, c.X_WO)  # the stored matrix, copied into an SE3
    # the pose round-trips through the SE3 form
    np.testing.assert_allclose(Cylinder("d", 0.1, 0.3, X_WO=X).X_WO, c.X_WO, rtol=0, atol=10 * EPS)


def test_positive_length_says_the_unit():
    assert positive_length(0.25, "radius") == 0.25
    with pytest.raises(InputError, match=r"^radius: expected a positive finite number, got -1.0 \[m\]$"):
        positive_length(-1.0, "radius")


# ---------------------------------------------------------------------- the list of obstacles


def test_check_obstacles():
    a, b = Sphere("a", 0.1), Box("b", (1, 1, 1))
    assert check_obstacles(a) == (a,)
    assert check_obstacles([a, b]) == (a, b) and check_obstacles((b, a)) == (b, a)
    assert check_obstacles([]) == ()
    with pytest.raises(InputError, match=r"scene: expected a sequence of Box, Sphere or Cylinder, got str"):
        check_obstacles("ab", "scene")
    with pytest.raises(InputError, match=r"obstacles\[1\]: expected a Box, Sphere or Cylinder, got dict"):
        check_obstacles([a, {}])
    with pytest.raises(
        DuplicateNameError, match=r"obstacles: expected distinct obstacle names, got duplicates \['a'\]"
    ):
        check_obstacles([a, Box("a", (1, 1, 1))])


def test_specs_are_importable_from_kinematics_obstacles():
    for name in ("Box", "Sphere", "Cylinder", "Obstacle"):
        assert getattr(obstacles, name) is globals()[name]


def test_obstacles_compare_by_identity():
    """``eq=False``: arrays inside would make ``==`` ambiguous; two equal specs are two obstacles."""
    assert Sphere("s", 0.1) != Sphere("s", 0.1)
    s = Sphere("s", 0.1)
    assert s == s and len({s, Sphere("s", 0.1)}) == 2


# ---------------------------------------------------------------------- Coal geometry


def test_coal_geometry_sizes():
    box = Box("b", (0.2, 0.4, 0.6)).coal_geometry()
    assert isinstance(box, coal.Box)
    np.testing.assert_array_equal(box.halfSide, [0.1, 0.2, 0.3])  # halving is exact
    cyl = Cylinder("c", 0.1, 0.4).coal_geometry()
    assert isinstance(cyl, coal.Cylinder) and (cyl.radius, cyl.halfLength) == (0.1, 0.2)
    sph = Sphere("s", 0.3).coal_geometry()
    assert isinstance(sph, coal.Sphere) and sph.radius == 0.3


def closed_form_distance(o: Obstacle, p: np.ndarray, r: float) -> float:
    """Distance from a ball (centre p, radius r) outside the obstacle to it, by hand."""
    x = o.R_WO.T @ (p - o.p_WO)
    if isinstance(o, Box):
        return float(np.linalg.norm(np.maximum(np.abs(x) - o.size / 2, 0.0))) - r
    if isinstance(o, Cylinder):
        radial = max(np.hypot(x[0], x[1]) - o.radius, 0.0)
        axial = max(abs(x[2]) - o.length / 2, 0.0)
        return float(np.hypot(radial, axial)) - r
    return float(np.linalg.norm(x)) - o.radius - r


def test_coal_distances_match_the_specs_conventions(rng):
    """Coal, given each spec's geometry at its pose, against closed-form distances: full box sides in
    O's axes, the cylinder's axis along O's z. Coal's sphere-box, sphere-cylinder and sphere-sphere
    are closed-form too; both sides round a few times at the scale of |p - p_WO| (~1 m)."""
    R, p0 = rotation(8), np.array([0.1, -0.2, 0.3])
    specs = [Box("b", (0.2, 0.4, 0.6), (R, p0)), Cylinder("c", 0.1, 0.4, (R, p0)), Sphere("s", 0.15, (R, p0))]
    r = 0.01
    for o in specs:
        X = o.pose
        geometry = o.coal_geometry()
        for _ in range(20):
            u = rng.normal(size=3)
            p = p0 + rng.uniform(0.5, 1.0) * u / np.linalg.norm(u)  # outside: every half-diagonal < 0.4 m
            request, result = coal.DistanceRequest(), coal.DistanceResult()
            d = coal.distance(
                geometry,
                coal.Transform3s(X.rotation, X.translation),
                coal.Sphere(r),
                coal.Transform3s(np.eye(3), p),
                request,
                result,
            )
            assert d == pytest.approx(closed_form_distance(o, p, r), abs=16 * EPS), (o, p)
