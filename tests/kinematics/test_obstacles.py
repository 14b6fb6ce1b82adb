"""ObstacleScene (kinematics/obstacles.py): Coal closest points against Drake and exact references.

The obstacle specs are tested in test_shapes.py, their registration in Drake in
tests/drake/test_drake_obstacles.py.

Closest points and signed distances of :class:`ObstacleScene` (Coal through Pinocchio) are compared
with Drake's ``QueryObject.ComputeSignedDistancePairwiseClosestPoints`` on the same scene (the same
URDF in a MultibodyPlant + SceneGraph, the obstacles registered with ``register_obstacles``), and
with exact references where Drake is not reliable.

Tolerances, from the numerics:

- box-box, box-sphere: Coal solves them exactly up to its GJK/EPA tolerance (1e-9, set by
  ``ObstacleScene``), which terminates exactly on polytopes; Drake documents ~4e-15 (box-box,
  FCL) and ~3e-15 (box-sphere, its own code). Observed differences ~1e-11: tolerance ``TOL = 1e-8``.
- box-cylinder: both libraries run GJK on a curved support function. Drake documents a worst error
  of 6e-6 m, and a distance error ``delta`` moves a witness point along the curved surface by about
  ``sqrt(2 r delta)`` (~2e-4 m for r = 0.03 m, delta = 1e-6 m): distances to ``CYL_TOL = 1e-5``,
  ours no larger than Drake's (both GJK bounds are from above), normals to the bound this implies
  (``cylinder_normal_tol``: Drake's cylinder normals are off by up to ~1e-2); the
  witness points are checked for consistency on our side (on the surfaces, ``Q - P = d n``).
- Witness points are compared only where they are unique. Boxes aligned with the plane of a planar
  arm touch the links along segments or faces (any z in the link's thickness is a witness); there
  ``Q - P`` is still unique (it is the minimum-norm point of the Minkowski difference), so we
  compare that and the distance.
- Drake's box-box distance is wrong when the boxes have parallel edges, as the paper's boxes and
  the planar links do (FCL's libccd GJK, cf. flexible-collision-library/fcl#508): up to 2.4 cm in
  ~30 % of the separated pairs we tried, while generically rotated boxes agree to 1e-11. The
  paper's boxes are therefore checked against an exact reference (a bounded linear least-squares
  problem for separated boxes, the separating-axis theorem for overlapping ones), not Drake.
"""

from __future__ import annotations

import dataclasses
import itertools

import coal
import numpy as np
import pinocchio as pin
import pytest
from scipy.optimize import lsq_linear

import multipoint_ctrl as mpc
from multipoint_ctrl.apps.scenarios import PAPER_Q_C, paper_obstacles
from multipoint_ctrl.errors import DuplicateNameError, FrameNotFound, InputError, NotFiniteError, ShapeError
from multipoint_ctrl.kinematics import robots
from multipoint_ctrl.kinematics.obstacles import (
    EPA_TOLERANCE,
    Box,
    ClosestPoint,
    Cylinder,
    ObstacleScene,
    Sphere,
    normal_task_frame,
)

TOL = 1e-8  # box-box, box-sphere [m] (see module docstring)
CYL_TOL = 1e-5  # box-cylinder distance [m]
ANALYTIC_TOL = 1e-10  # Coal's GJK against closed-form distances [m]


def cylinder_normal_tol(cylinder, distance: float) -> float:
    """Bound on the normal difference for a cylinder pair: a distance error of ``CYL_TOL`` moves a
    witness point along the curved surface by up to ``sqrt(2 r CYL_TOL)``, which turns the normal
    by that over the distance (x2 margin): e.g. 3e-2 at r = 0.03 m, d = 0.05 m."""
    return 2.0 * np.sqrt(2.0 * cylinder.radius * CYL_TOL) / distance


LINK_HALF = np.array([0.1, 0.015, 0.015])  # half-extents of the planar links' collision boxes [m]
LINK_CENTRE = np.array([0.1, 0.0, 0.0])  # centre of that box in the link frame [m]


def rotation(seed: int) -> np.ndarray:
    """A generic rotation (seeded; exp of a random rotation vector)."""
    return pin.exp3(np.random.default_rng(seed).uniform(-np.pi, np.pi, 3))


def generic_obstacles() -> list:
    """Boxes, spheres and a cylinder around the six-link arm near q_c, generically oriented."""
    return [
        Box("tilted_box", size=(0.08, 0.05, 0.12), X_WO=(rotation(1), (0.25, 0.30, 0.01))),
        Box("slab", size=(0.30, 0.04, 0.20), X_WO=(rotation(2), (0.45, 0.15, -0.02))),
        Sphere("ball", 0.05, X_WO=(0.30, 0.32, 0.02)),
        Sphere("ball_high", 0.04, X_WO=(0.05, 0.45, 0.05)),
        Cylinder("pipe", 0.03, 0.40, X_WO=(rotation(3), (0.0, 0.45, 0.0))),
    ]


def configurations(count_near: int = 5, count_random: int = 3, seed: int = 7) -> list[np.ndarray]:
    rng = np.random.default_rng(seed)
    near = [PAPER_Q_C + rng.uniform(-0.4, 0.4, 6) for _ in range(count_near)]
    far = [rng.uniform(-np.pi, np.pi, 6) for _ in range(count_random)]
    return [PAPER_Q_C.copy(), *near, *far]


# ---------------------------------------------------------------------- Drake scene (independent)


class DrakeScene:
    """A MultibodyPlant + SceneGraph of a URDF (base welded) with obstacles registered by us."""

    def __init__(self, urdf, base: str, obstacles, joint_names, package_map=None):
        from pydrake.multibody.parsing import Parser
        from pydrake.multibody.plant import AddMultibodyPlantSceneGraph
        from pydrake.systems.framework import DiagramBuilder

        from multipoint_ctrl.drake.obstacles import register_obstacles

        builder = DiagramBuilder()
        self.plant, self.scene_graph = AddMultibodyPlantSceneGraph(builder, 0.0)
        parser = Parser(self.plant)
        if package_map:
            parser.package_map().Add(*package_map)
        parser.AddModels(str(urdf))
        self.plant.WeldFrames(self.plant.world_frame(), self.plant.GetFrameByName(base))
        self.ids = register_obstacles(self.plant, None, obstacles)
        self.plant.Finalize()
        self.diagram = builder.Build()
        self.context = self.diagram.CreateDefaultContext()
        self.plant_context = self.plant.GetMyContextFromRoot(self.context)
        self.sg_context = self.scene_graph.GetMyContextFromRoot(self.context)
        self.obstacle_of = {v["collision"]: name for name, v in self.ids.items()}
        self.q_index = np.array([self.plant.GetJointByName(j).position_start() for j in joint_names])

    def set_q(self, q) -> None:
        full = np.zeros(self.plant.num_positions())
        full[self.q_index] = q
        self.plant.SetPositions(self.plant_context, full)

    def closest(self, q) -> dict:
        """``{(link, obstacle): (distance, p_WP, p_WQ, normal link->obstacle)}``, min over a link's geometries."""
        self.set_q(q)
        query = self.scene_graph.get_query_output_port().Eval(self.sg_context)
        inspector = query.inspector()
        out = {}
        for r in query.ComputeSignedDistancePairwiseClosestPoints():
            a, b, p_A, p_B, n_BA = r.id_A, r.id_B, r.p_ACa, r.p_BCb, r.nhat_BA_W
            if a in self.obstacle_of:
                a, b, p_A, p_B, n_BA = b, a, p_B, p_A, -n_BA
            if b not in self.obstacle_of or a in self.obstacle_of:
                continue  # link-link pairs
            link = self.plant.GetBodyFromFrameId(inspector.GetFrameId(a)).name()
            key = (link, self.obstacle_of[b])
            if key not in out or r.distance < out[key][0]:
                # nhat_BA_W points out of B (the obstacle) towards A: ours is its opposite.
                out[key] = (r.distance, query.GetPoseInWorld(a) @ p_A, query.GetPoseInWorld(b) @ p_B, -n_BA)
        return out

    def body_pose(self, q, body: str):
        self.set_q(q)
        return self.plant.EvalBodyPoseInWorld(self.plant_context, self.plant.GetBodyByName(body))


@pytest.fixture(scope="module")
def generic_scene(planar6):
    return ObstacleScene(planar6, generic_obstacles())


@pytest.fixture(scope="module")
def generic_drake(planar6):
    return DrakeScene(planar6.urdf_path, "base_link", generic_obstacles(), planar6.joint_names)


# ---------------------------------------------------------------------- exact references


def box_box_distance(X_WA, half_A, X_WB, half_B) -> float:
    """Exact distance of two separated boxes: min |p_A - p_B| over both boxes, a bounded linear
    least-squares problem in the box coordinates (solved exactly by BVLS)."""
    A = np.hstack([X_WA[:3, :3], -X_WB[:3, :3]])
    b = X_WA[:3, 3] - X_WB[:3, 3]
    bounds = (-np.r_[half_A, half_B], np.r_[half_A, half_B])
    res = lsq_linear(A, -b, bounds=bounds, method="bvls", tol=1e-15)
    return float(np.linalg.norm(A @ res.x + b))


def box_box_penetration(X_WA, half_A, X_WB, half_B) -> float:
    """Exact penetration depth of two overlapping boxes (separating-axis theorem: the minimum
    overlap over the 15 candidate axes, the face normals of their Minkowski difference)."""
    RA, RB = X_WA[:3, :3], X_WB[:3, :3]
    axes = [RA[:, i] for i in range(3)] + [RB[:, i] for i in range(3)]
    axes += [np.cross(RA[:, i], RB[:, j]) for i, j in itertools.product(range(3), range(3))]
    d = X_WB[:3, 3] - X_WA[:3, 3]
    depth = np.inf
    for a in axes:
        n = np.linalg.norm(a)
        if n < 1e-9:
            continue
        a = a / n
        overlap = np.abs(RA.T @ a) @ half_A + np.abs(RB.T @ a) @ half_B - abs(a @ d)
        depth = min(depth, overlap)
    return float(depth)


def link_pose(robot, q, link):
    robot.update(q)
    R, p = robot.frame_pose(robot.frame_id(link))
    X = np.eye(4)
    X[:3, :3], X[:3, 3] = R, p
    return X


def link_box_pose(X_WL):
    X = X_WL.copy()
    X[:3, 3] = X_WL[:3, 3] + X_WL[:3, :3] @ LINK_CENTRE
    return X


def on_box_surface(p_W, X_WO, half, tol=1e-9) -> bool:
    x = np.abs(X_WO[:3, :3].T @ (p_W - X_WO[:3, 3]))
    return bool(np.all(x <= half + tol) and np.any(np.abs(x - half) <= tol))


def on_cylinder_surface(p_W, obstacle: Cylinder, tol=1e-9) -> bool:
    x = obstacle.R_WO.T @ (p_W - obstacle.p_WO)
    rho, z = np.hypot(x[0], x[1]), abs(x[2])
    inside = rho <= obstacle.radius + tol and z <= obstacle.length / 2 + tol
    return bool(inside and (abs(rho - obstacle.radius) <= tol or abs(z - obstacle.length / 2) <= tol))


# ---------------------------------------------------------------------- task frame


class TestNormalTaskFrame:
    def test_axes(self, rng):
        for _ in range(20):
            n = rng.normal(size=3)
            R = normal_task_frame(n)
            np.testing.assert_allclose(R.T @ R, np.eye(3), atol=1e-14)
            assert np.linalg.det(R) == pytest.approx(1.0, abs=1e-14)
            np.testing.assert_allclose(R[:, 1], n / np.linalg.norm(n), atol=1e-15)
            # z is the part of world z orthogonal to n: in the plane of (n, e_z), on e_z's side
            assert R[:, 2] @ np.array([0, 0, 1.0]) > 0
            assert abs(np.cross(n, [0, 0, 1.0]) @ R[:, 2]) < 1e-14

    def test_planar_normal_gives_world_z_and_the_link_direction(self):
        angle = PAPER_Q_C[:3].sum()
        u = np.array([np.cos(angle), np.sin(angle), 0.0])  # along link 3
        y = np.array([-np.sin(angle), np.cos(angle), 0.0])  # across it
        R = normal_task_frame(y)
        np.testing.assert_allclose(R, np.column_stack([u, y, [0, 0, 1.0]]), atol=1e-15)

    def test_continuous_away_from_the_reference(self, rng):
        n = np.array([0.3, -0.5, 0.2])
        for _ in range(10):
            dn = 1e-7 * rng.normal(size=3)
            assert np.max(np.abs(normal_task_frame(n + dn) - normal_task_frame(n))) < 1e-5

    def test_parallel_to_reference_falls_back(self):
        for n in ([0, 0, 1.0], [0, 0, -2.0], [1e-9, 0, 1.0]):
            R = normal_task_frame(n)
            np.testing.assert_allclose(R.T @ R, np.eye(3), atol=1e-14)
            np.testing.assert_allclose(R[:, 1], np.asarray(n) / np.linalg.norm(n), atol=1e-15)
        R = normal_task_frame([1.0, 0, 0], reference=[1.0, 0, 0])
        np.testing.assert_allclose(R.T @ R, np.eye(3), atol=1e-14)

    def test_reference(self):
        R = normal_task_frame([0, 0, 1.0], reference=[1.0, 0, 0])
        np.testing.assert_allclose(R, np.column_stack([[0, 1, 0], [0, 0, 1], [1, 0, 0]]), atol=1e-15)

    @pytest.mark.parametrize(
        "normal, reference, error, match",
        [
            ((0, 0, 0), (0, 0, 1), InputError, r"normal: expected a non-zero 3-vector"),
            ((1, 0), (0, 0, 1), ShapeError, r"normal: expected shape \(3,\), got \(2,\)"),
            ((np.nan, 0, 1), (0, 0, 1), NotFiniteError, "normal: expected finite values"),
            ((1, 0, 0), (0, 0, 0), InputError, "reference: expected a non-zero 3-vector"),
            ((1, 0, 0), (0, 1), ShapeError, "reference: expected shape"),
        ],
    )
    def test_validation(self, normal, reference, error, match):
        with pytest.raises(error, match=match):
            normal_task_frame(normal, reference)


# ---------------------------------------------------------------------- the paper's scene


class TestSceneOnPaperBoxes:
    """ObstacleScene on the paper's two boxes around link 3 (their placement: tests/experiments/test_scenarios.py)."""

    def test_link3_is_closest_at_q_c(self, planar6):
        scene = ObstacleScene(planar6, paper_obstacles())
        cps = scene.closest_points(PAPER_Q_C)
        for name, side in (("obstacle_left", 1.0), ("obstacle_right", -1.0)):
            mine = [c for c in cps if c.obstacle == name]
            best = min(mine, key=lambda c: c.distance)
            assert best.link == "link3"
            assert best.distance == pytest.approx(0.05 - 0.015, abs=ANALYTIC_TOL)
            # the point is on link 3's face towards the box, within the box's extent along the link
            assert best.p_LP[1] == pytest.approx(side * 0.015, abs=ANALYTIC_TOL)
            assert 0.05 - ANALYTIC_TOL <= best.p_LP[0] <= 0.15 + ANALYTIC_TOL
            assert abs(best.p_LP[2]) <= 0.015 + ANALYTIC_TOL
            R_WL = link_pose(planar6.copy(), PAPER_Q_C, "link3")[:3, :3]
            np.testing.assert_allclose(best.normal_W, side * R_WL[:, 1], atol=ANALYTIC_TOL)
            # the task frame: y towards the obstacle, z = world z, x along (or against) link 3
            R_WT = best.task_frame()
            np.testing.assert_allclose(R_WT[:, 1], side * R_WL[:, 1], atol=ANALYTIC_TOL)
            np.testing.assert_allclose(R_WT[:, 2], [0, 0, 1], atol=ANALYTIC_TOL)
            np.testing.assert_allclose(R_WT[:, 0], side * R_WL[:, 0], atol=ANALYTIC_TOL)
        assert scene.min_distance(PAPER_Q_C) == pytest.approx(0.035, abs=ANALYTIC_TOL)
        assert scene.closest(PAPER_Q_C).link == "link3"

    def test_against_exact_reference(self, planar6):
        """The paper's boxes (parallel edges: Drake's FCL box-box is unreliable here, see the module
        docstring) against the exact box-box distance and penetration depth."""
        boxes = paper_obstacles()
        scene = ObstacleScene(planar6, boxes)
        robot = planar6.copy()
        by_name = {b.name: b for b in boxes}
        separated = overlapping = 0
        for q in configurations(count_near=8, count_random=8, seed=11):
            for c in scene.closest_points(q):
                X_WB = link_box_pose(link_pose(robot, q, c.link))
                o = by_name[c.obstacle]
                if c.distance > 1e-9:
                    exact = box_box_distance(X_WB, LINK_HALF, o.X_WO, o.size / 2)
                    separated += 1
                else:
                    exact = -box_box_penetration(X_WB, LINK_HALF, o.X_WO, o.size / 2)
                    overlapping += 1
                assert c.distance == pytest.approx(exact, abs=TOL), (c, q)
                assert on_box_surface(c.p_WP, X_WB, LINK_HALF), c
                assert on_box_surface(c.p_WQ, o.X_WO, o.size / 2), c
                np.testing.assert_allclose(c.p_WQ - c.p_WP, c.distance * c.normal_W, atol=1e-12)
        assert separated > 50 and overlapping > 3  # both branches exercised


# ---------------------------------------------------------------------- against Drake


def _assert_matches_drake(scene, drake, q, by_name):
    ours = scene.closest_points(q)
    theirs = drake.closest(q)
    assert {(c.link, c.obstacle) for c in ours} == set(theirs)
    for c in ours:
        d, p_WP, p_WQ, n = theirs[(c.link, c.obstacle)]
        o = by_name[c.obstacle]
        assert np.sign(c.distance) == np.sign(d) or min(abs(c.distance), abs(d)) < CYL_TOL
        np.testing.assert_allclose(np.linalg.norm(c.normal_W), 1.0, atol=1e-12)
        np.testing.assert_allclose(c.p_WQ - c.p_WP, c.distance * c.normal_W, atol=1e-12)
        if isinstance(o, Cylinder):
            assert c.distance == pytest.approx(d, abs=CYL_TOL), c
            if c.distance > 0:  # GJK bounds a separation from above; ours has the tighter tolerance
                assert c.distance <= d + 1e-9, c
            # a penetration comes from EPA, run at EPA_TOLERANCE (1e-6): no ordering, CYL_TOL above
            if c.distance > 0.01:
                np.testing.assert_allclose(c.normal_W, n, atol=cylinder_normal_tol(o, c.distance))
            # EPA's witness points (penetration) lie on the surface to its tolerance only
            assert on_cylinder_surface(c.p_WQ, o, tol=1e-9 if c.distance > 0 else EPA_TOLERANCE), c
        else:
            assert c.distance == pytest.approx(d, abs=TOL), c
            np.testing.assert_allclose(c.normal_W, n, atol=TOL)
            np.testing.assert_allclose(c.p_WP, p_WP, atol=TOL)  # unique: generic boxes, spheres
            np.testing.assert_allclose(c.p_WQ, p_WQ, atol=TOL)
        # the link-frame point is the world point seen from the link's (Drake) body frame
        X_WL = drake.body_pose(q, c.link)
        np.testing.assert_allclose(X_WL.multiply(c.p_LP), c.p_WP, atol=1e-12)
        assert on_box_surface(c.p_LP, link_box_pose(np.eye(4)), LINK_HALF)
    return ours


def test_closest_points_match_drake(generic_scene, generic_drake):
    by_name = {o.name: o for o in generic_scene.obstacles}
    kinds = set()
    for q in configurations():
        for c in _assert_matches_drake(generic_scene, generic_drake, q, by_name):
            kinds.add((type(by_name[c.obstacle]).__name__, c.distance > 0))
    # separated pairs of every shape, and overlapping boxes and spheres, were compared
    assert {("Box", True), ("Sphere", True), ("Cylinder", True), ("Box", False), ("Sphere", False)} <= kinds


def test_panda_collision_urdf_matches_drake(panda):
    """The Panda with example-robot-data's panda_collision.urdf (spheres and cylinders; Drake cannot
    use the STL meshes of panda.urdf) against Drake, fingers at 0 in both."""
    urdf = panda.urdf_path.with_name("panda_collision.urdf")
    obstacles = [
        Sphere("ball", 0.06, X_WO=(0.45, 0.1, 0.45)),
        Box("wall", size=(0.05, 0.8, 0.8), X_WO=(pin.exp3(np.array([0.1, -0.2, 0.3])), (0.55, 0.0, 0.4))),
    ]
    scene = ObstacleScene(panda, obstacles, collision_urdf=urdf)
    assert "panda_link0" in scene.links and "panda_leftfinger" in scene.links
    drake = DrakeScene(
        urdf,
        "panda_link0",
        obstacles,
        panda.joint_names,
        package_map=("example-robot-data", str(robots.example_robot_data_root() / "example-robot-data")),
    )
    rng = np.random.default_rng(3)
    for q in [robots.PANDA_Q_READY] + [robots.PANDA_Q_READY + rng.uniform(-0.6, 0.6, 7) for _ in range(3)]:
        ours = {(c.link, c.obstacle): c for c in scene.closest_points(q)}
        theirs = drake.closest(q)
        # Drake reports no pair between two anchored geometries: panda_link0 is welded to the world
        assert set(ours) - set(theirs) == {("panda_link0", o.name) for o in obstacles}
        for key, (d, p_WP, _p_WQ, n) in theirs.items():
            c = ours[key]
            geometry = scene.geometry_model.geometryObjects[scene.geometry_model.getGeometryId(c.geometry)]
            cylinder = isinstance(geometry.geometry, coal.Cylinder)
            tol = CYL_TOL if cylinder else TOL
            assert c.distance == pytest.approx(d, abs=tol), c
            if not cylinder:
                np.testing.assert_allclose(c.p_WP, p_WP, atol=TOL)
                np.testing.assert_allclose(c.normal_W, n, atol=TOL)
            X_WL = drake.body_pose(q, c.link)
            np.testing.assert_allclose(X_WL.multiply(c.p_LP), c.p_WP, atol=1e-12)


# ---------------------------------------------------------------------- the scene itself


class TestScene:
    def test_pairs_links_and_order(self, planar6):
        obstacles = generic_obstacles()
        scene = ObstacleScene(planar6, obstacles)
        assert scene.links == ("link1", "link2", "link3", "link4", "link5", "link6")
        assert scene.available_links == scene.links
        assert scene.pairs == [(ln, o.name) for ln in scene.links for o in obstacles]
        cps = scene.closest_points(PAPER_Q_C)
        assert [(c.link, c.obstacle) for c in cps] == scene.pairs
        assert all(c.geometry == f"{c.link}_0" for c in cps)
        sub = ObstacleScene(planar6, obstacles[:2], links=["link4", "link2"])
        assert sub.pairs == [("link4", "tilted_box"), ("link4", "slab"), ("link2", "tilted_box"), ("link2", "slab")]
        by_pair = {(c.link, c.obstacle): c for c in cps}
        for c in sub.closest_points(PAPER_Q_C):
            assert c.distance == by_pair[(c.link, c.obstacle)].distance

    def test_link_point_maps_to_world_point(self, generic_scene, planar6):
        robot = planar6.copy()
        for q in configurations(2, 2):
            for c in generic_scene.closest_points(q):
                X = link_pose(robot, q, c.link)
                np.testing.assert_allclose(X[:3, :3] @ c.p_LP + X[:3, 3], c.p_WP, atol=1e-14)

    def test_separating_direction(self, generic_scene):
        """Moving the link along -normal (here: the obstacle along +normal) increases the distance."""
        for c in generic_scene.closest_points(PAPER_Q_C):
            if c.distance <= 0:
                continue
            # Q - P = d n and, for a separated pair, d = |Q - P|
            assert np.linalg.norm(c.p_WQ - c.p_WP) == pytest.approx(c.distance, abs=1e-12)
            assert (c.p_WQ - c.p_WP) @ c.normal_W > 0

    def test_results_cached_per_q_and_readonly(self, planar6):
        scene = ObstacleScene(planar6, generic_obstacles())
        a = scene.closest_points(PAPER_Q_C)
        b = scene.closest_points(PAPER_Q_C.copy())
        assert all(x is y for x, y in zip(a, b, strict=True))
        c = scene.closest_points(PAPER_Q_C + 0.1)
        assert all(x is not y for x, y in zip(a, c, strict=True))
        with pytest.raises(ValueError):
            a[0].p_WP[0] = 1.0
        with pytest.raises(dataclasses.FrozenInstanceError):
            a[0].distance = 1.0
        assert isinstance(a[0], ClosestPoint) and "ClosestPoint(link='link1'" in repr(a[0])

    def test_min_distance_and_closest(self, generic_scene):
        for q in configurations(3, 3):
            cps = generic_scene.closest_points(q)
            assert generic_scene.min_distance(q) == min(c.distance for c in cps)
            assert generic_scene.closest(q).distance == generic_scene.min_distance(q)

    def test_no_obstacles(self, planar6):
        scene = ObstacleScene(planar6, [])
        assert scene.closest_points(PAPER_Q_C) == []
        assert scene.min_distance(PAPER_Q_C) == np.inf
        assert scene.closest(PAPER_Q_C) is None

    def test_single_obstacle_and_robot_not_shared(self, planar6):
        scene = ObstacleScene(planar6, Sphere("s", 0.1, X_WO=(1.0, 0, 0)))
        assert scene.robot is not planar6
        assert len(scene.closest_points(np.zeros(6))) == 6
        # fully stretched along x: link6 ends at 1.2, the sphere spans 0.9..1.1 -> overlap
        assert scene.min_distance(np.zeros(6)) < 0

    @pytest.mark.parametrize(
        "make, error, match",
        [
            (lambda r: ObstacleScene("robot", []), InputError, "robot: expected a RobotModel, got str"),
            (
                lambda r: ObstacleScene(r, [1]),
                InputError,
                r"obstacles\[0\]: expected a Box, Sphere or Cylinder, got int",
            ),
            (
                lambda r: ObstacleScene(r, "box"),
                InputError,
                "obstacles: expected a sequence of Box, Sphere or Cylinder, got str",
            ),
            (lambda r: ObstacleScene(r, 3.0), InputError, "obstacles: expected a sequence"),
            (
                lambda r: ObstacleScene(r, [Sphere("s", 1), Box("s", (1, 1, 1))]),
                DuplicateNameError,
                r"obstacles: expected distinct obstacle names, got duplicates \['s'\]",
            ),
            (
                lambda r: ObstacleScene(r, [Sphere("link3_0", 1)]),
                DuplicateNameError,
                r"obstacles: expected names distinct from the robot's geometry names, got \['link3_0'\]",
            ),
            (
                lambda r: ObstacleScene(r, [], links=["link9"]),
                FrameNotFound,
                r"links\[0\]: expected one of the model's frames, got 'link9'",
            ),
            (
                lambda r: ObstacleScene(r, [], links=["base_link"]),
                InputError,
                r"links\[0\]: expected a link with collision geometry, got 'base_link'; "
                r"links with collision geometry: link1, link2",
            ),
            (
                lambda r: ObstacleScene(r, [], links=["tip"]),
                InputError,
                r"links\[0\]: expected a link with collision geometry",
            ),
            (
                lambda r: ObstacleScene(r, [], links="link3"),
                InputError,
                "links: expected a sequence of link names, got 'link3'",
            ),
            (
                lambda r: ObstacleScene(r, [], links=["link3", "link3"]),
                DuplicateNameError,
                r"links: expected distinct link names, got duplicates \['link3'\]",
            ),
            (
                lambda r: ObstacleScene(r, [], meshes="hull"),
                InputError,
                "meshes: expected one of 'convex', 'mesh', got 'hull'",
            ),
            (
                lambda r: ObstacleScene(r, [], collision_urdf="/nonexistent.urdf"),
                InputError,
                "collision_urdf: expected an existing URDF file, got '/nonexistent.urdf'",
            ),
            (
                lambda r: ObstacleScene(mpc.RobotModel(r.model), []),
                InputError,
                r"robot: expected a RobotModel loaded from a URDF \(robot.urdf_path set\) or a collision_urdf",
            ),
            (
                lambda r: ObstacleScene(r, [], collision_urdf=robots.urdf_path("planar_7link")),
                InputError,
                "collision_urdf: expected a URDF whose collision geometry Pinocchio can load onto the robot's model",
            ),
        ],
    )
    def test_validation(self, planar6, make, error, match):
        with pytest.raises(error, match=match):
            make(planar6)

    @pytest.mark.parametrize(
        "q, error, match",
        [
            (np.zeros(5), ShapeError, r"q: expected shape \(6,\), got \(5,\)"),
            (np.full(6, np.nan), NotFiniteError, "q: expected finite values, got 6 NaN"),
            ("abc", InputError, "q: expected an array of numbers"),
        ],
    )
    def test_q_validation(self, generic_scene, q, error, match):
        with pytest.raises(error, match=match):
            generic_scene.closest_points(q)
        with pytest.raises(error, match=match):
            generic_scene.min_distance(q)


class TestPandaGeometry:
    """What Coal makes of example-robot-data's Panda collision geometry (fingers locked)."""

    OBSTACLES = [Box("wall", size=(0.1, 1.0, 1.0), X_WO=(0.5, 0.0, 0.5))]

    def test_meshes_and_primitives_load(self, panda):
        meshes = ObstacleScene(panda, self.OBSTACLES)  # panda.urdf: STL meshes -> convex hulls
        raw = ObstacleScene(panda, self.OBSTACLES, meshes="mesh")
        prims = ObstacleScene(panda, self.OBSTACLES, collision_urdf=panda.urdf_path.with_name("panda_collision.urdf"))
        links = (
            "panda_link0",
            "panda_link1",
            "panda_link2",
            "panda_link3",
            "panda_link4",
            "panda_link5",
            "panda_link6",
            "panda_link7",
            "panda_hand",
            "panda_leftfinger",
            "panda_rightfinger",
        )
        for scene in (meshes, raw, prims):
            assert scene.links == links
        q = robots.PANDA_Q_READY
        dm = {c.link: c.distance for c in meshes.closest_points(q)}
        dr = {c.link: c.distance for c in raw.closest_points(q)}
        dp = {c.link: c.distance for c in prims.closest_points(q)}
        for ln in links:
            if dr[ln] > 0:
                assert dm[ln] <= dr[ln] + 1e-9  # the hull contains the mesh
            assert dp[ln] > -0.2 and dm[ln] > -0.2
        # the primitives (spheres of radius 0.09 m over the links) are more conservative
        assert min(dp.values()) < min(dm.values())

    def test_points_on_locked_finger_links(self, panda):
        scene = ObstacleScene(
            panda, [Sphere("s", 0.05, X_WO=(0.45, 0.0, 0.4))], links=["panda_leftfinger", "panda_hand"]
        )
        robot = panda.copy()
        for c in scene.closest_points(robots.PANDA_Q_READY):
            X = link_pose(robot, robots.PANDA_Q_READY, c.link)
            np.testing.assert_allclose(X[:3, :3] @ c.p_LP + X[:3, 3], c.p_WP, atol=1e-13)
            # a virtual end-point can be placed there
            mpc.CompliancePoint(
                f"v_{c.link}",
                frame=c.link,
                offset=c.p_LP,
                axes="translation",
                compliance=[0.01] * 3,
                task_frame=c.task_frame(),
            )
