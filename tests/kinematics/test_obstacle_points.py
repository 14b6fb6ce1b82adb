"""Obstacle-driven virtual end-points (obstacle_points.py) and their use in MultiPointCompliance.

Scenes: the six-link arm at the paper's ``q_c`` with a sphere at a chosen distance from the middle
of link 3 (the closest point on the link box's face is unique there), and the Panda with
example-robot-data's ``panda_collision.urdf`` beside a wall. Checked: the law; the rows against
finite differences of a point fixed at ``p_LP`` and against Drake; the distance gradient (the
moving closest point) against the normal row; the fade (gains at ``alpha -> 0`` are those without
the point, exactly at ``alpha = 0``); continuity along a path where points appear, tie and reach
full effect; both blends; the truthfulness of the solution; validation; the Drake controller.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

import multipoint_ctrl as mpc
from multipoint_ctrl import ControllerConfig, MultiPointCompliance, robots
from multipoint_ctrl.apps.scenarios import PAPER_Q_C, paper_obstacles
from multipoint_ctrl.core.continuous import ContinuousSolver
from multipoint_ctrl.kinematics.obstacle_points import ActivePoint, ObstaclePoints, ObstaclePointSource
from multipoint_ctrl.kinematics.obstacles import Box, ClosestPoint, ObstacleScene, Sphere

H = 1e-6
Q_C = PAPER_Q_C
HALF_THICKNESS = 0.015  # the planar links are 0.03 m boxes
RADIUS = 0.03


def link3_frame(robot, q):
    robot.update(q)
    return robot.frame_pose(robot.frame_id("link3"))


def sphere_at(robot, distance, *, along=0.1, side=1.0, name="ball", q=Q_C) -> Sphere:
    """A sphere whose distance to link 3's face (at ``along`` on the link, on side ``side`` of its y
    axis) is ``distance`` at ``q``."""
    R, p = link3_frame(robot, q)
    centre = p + R @ np.array([along, side * (HALF_THICKNESS + RADIUS + distance), 0.0])
    return Sphere(name, RADIUS, X_WO=centre)


@pytest.fixture
def end(paper_end_point):
    return paper_end_point


def obstacle_mp(planar6, end, obstacles, **kw) -> MultiPointCompliance:
    solver = kw.pop("solver", None)
    src = ObstaclePoints(obstacles, links=kw.pop("links", ["link2", "link3", "link4"]), **kw)
    return MultiPointCompliance(planar6, [end, src], solver=solver)


# ---------------------------------------------------------------------- the law


def test_law_values_and_monotonicity():
    spec = ObstaclePoints(
        [Sphere("s", 0.1)],
        activation_distance=0.1,
        full_distance=0.04,
        normal_compliance=0.01,
        far_compliance=0.2,
        weight=8.0,
        far_weight=2.0,
    )
    assert spec.fade(0.1) == 0.0 and spec.fade(0.2) == 0.0 and spec.fade(0.04) == 1.0 and spec.fade(-0.1) == 1.0
    assert spec.compliance_at(0.1) == pytest.approx(0.2) and spec.compliance_at(0.04) == pytest.approx(0.01)
    assert spec.compliance_at(0.0) == pytest.approx(0.01)
    assert spec.weight_at(0.1) == pytest.approx(2.0) and spec.weight_at(0.0) == pytest.approx(8.0)
    d = np.linspace(-0.05, 0.15, 2001)
    assert np.all(np.diff(spec.fade(d)) <= 0)  # grows as the distance shrinks
    assert np.all(np.diff(spec.compliance_at(d)) >= 0)  # stiffness grows as the distance shrinks
    assert np.all(np.diff(spec.weight_at(d)) <= 0)
    # geometric interpolation: log c is linear in the closeness
    mid = 0.07
    assert spec.compliance_at(mid) == pytest.approx(np.sqrt(0.2 * 0.01))
    # zero slope of the fade at both ends (smoothstep)
    h = 1e-7
    assert spec.fade(0.1 - h) < 1e-9 and 1.0 - spec.fade(0.04 + h) < 1e-9
    for dd in (0.02, 0.07, 0.12):  # the scalar per-step law equals the array law
        a, c, w = spec.law(dd)
        assert (a, c, w) == pytest.approx((spec.fade(dd), spec.compliance_at(dd), spec.weight_at(dd)), rel=1e-14)


def test_defaults():
    spec = ObstaclePoints([Sphere("s", 0.1)])
    assert spec.full_distance == spec.activation_distance / 2
    assert spec.far_compliance == pytest.approx(10 * spec.normal_compliance)
    assert spec.axes == "normal" and spec.rows == (1,) and spec.blend == "threshold"
    assert "ObstaclePoints('obstacles'" in repr(spec)


# ---------------------------------------------------------------------- rows of J


def fd_fixed_point_rows(robot, link, p_LP, q, R_WT, rows):
    """Central differences of the task twist rows of a point fixed at ``p_LP`` on ``link``."""
    fid = robot.frame_id(link)
    T = np.empty((6, robot.nv))
    for k in range(robot.nv):
        dq = np.zeros(robot.nv)
        dq[k] = H
        out = []
        for s in (1, -1):
            robot.update(q + s * dq)
            R, p = robot.frame_pose(fid)
            out.append((R, p + R @ p_LP))
        (Rp, pp), (Rm, pm) = out
        T[:3, k] = R_WT.T @ (pp - pm) / (2 * H)
        T[3:, k] = R_WT.T @ pin.log3(Rp @ Rm.T) / (2 * H)
    return T[list(rows)]


@pytest.mark.parametrize("axes", ["normal", "translation", "planar"])
def test_rows_vs_finite_differences_of_the_fixed_point(planar6, end, axes, rng):
    ball = sphere_at(planar6, 0.03)
    mp = obstacle_mp(planar6, end, [ball], axes=axes, activation_distance=0.1)
    src = mp.point_sources[0]
    for q in [Q_C, Q_C + rng.uniform(-0.02, 0.02, 6)]:
        pts = src.active_points(q)
        assert pts and all(isinstance(p, ActivePoint) for p in pts)
        for p in pts:
            c = p.closest
            ref = fd_fixed_point_rows(planar6, c.link, c.p_LP, q, p.R_WT, p.rows)
            np.testing.assert_allclose(p.jacobian, ref, atol=1e-8, err_msg=p.name)
            # the same rows as a static CompliancePoint at that offset and task frame
            static = MultiPointCompliance(planar6, [p.as_compliance_point()])
            np.testing.assert_allclose(p.jacobian, static.jacobian(q), atol=1e-12)
            np.testing.assert_allclose(p.R_WT[:, 1], c.normal_W, atol=1e-15)  # y along the normal


def test_distance_gradient_is_minus_the_normal_row(planar6, end, rng):
    """The moving closest point: where it is unique, d(distance)/dq = -n^T Jv_P (envelope theorem)."""
    ball = sphere_at(planar6, 0.04, along=0.13)
    scene = ObstacleScene(planar6, [ball], links=["link3"])
    mp = obstacle_mp(planar6, end, [ball], links=["link3"], activation_distance=0.1)
    src = mp.point_sources[0]
    for q in [Q_C, Q_C + rng.uniform(-0.03, 0.03, 6)]:
        (p,) = src.active_points(q)
        grad = np.empty(6)
        for k in range(6):
            dq = np.zeros(6)
            dq[k] = H
            grad[k] = (scene.min_distance(q + dq) - scene.min_distance(q - dq)) / (2 * H)
        np.testing.assert_allclose(grad, -p.jacobian[0], atol=1e-7)


def test_panda_rows_vs_drake(panda, drake_arm):
    urdf = panda.urdf_path.with_name("panda_collision.urdf")
    wall = Box("wall", size=(0.6, 0.04, 0.7), X_WO=(-0.2, -0.14, 0.55))
    spec = ObstaclePoints([wall], activation_distance=0.1, axes="translation", collision_urdf=urdf)
    src = spec.bind(panda)
    q = robots.PANDA_Q_READY + np.array([0.05, 0.02, -0.03, 0.04, 0.0, -0.02, 0.01])
    pts = src.active_points(q)
    assert {p.closest.link for p in pts} >= {"panda_link3", "panda_link4"}
    arm = drake_arm("panda")
    for p in pts:
        J6 = arm.jacobian(q, p.closest.link, p.closest.p_LP)
        np.testing.assert_allclose(p.jacobian, p.R_WT.T @ J6[:3], atol=1e-10, err_msg=p.name)


def test_links_default_skips_links_fixed_to_the_base(panda):
    urdf = panda.urdf_path.with_name("panda_collision.urdf")
    src = ObstaclePoints([Sphere("s", 0.05, X_WO=(0.5, 0.0, 0.5))], collision_urdf=urdf).bind(panda)
    assert "panda_link0" not in src.scene.links and "panda_link7" in src.scene.links
    with pytest.raises(mpc.InputError, match=r"links\[0\]: expected a link that moves, got 'panda_link0'"):
        ObstaclePoints([Sphere("s", 0.05)], links=["panda_link0"], collision_urdf=urdf).bind(panda)


# ---------------------------------------------------------------------- fading in and out


def test_gains_at_alpha_zero_are_the_gains_without_the_point(planar6, end):
    d_act = 0.1
    K0 = MultiPointCompliance(planar6, [end]).solve(Q_C).K_joint
    for distance in (d_act, d_act + 1e-9, 0.2):  # alpha = 0: no point, the same arrays to the last bit
        mp = obstacle_mp(planar6, end, [sphere_at(planar6, distance)], links=["link3"], activation_distance=d_act)
        sol = mp.solve(Q_C)
        assert mp.point_sources[0].last_points == []
        np.testing.assert_array_equal(sol.K_joint, K0)
    diffs = []
    for eps in (1e-2, 1e-3, 1e-4):
        mp = obstacle_mp(planar6, end, [sphere_at(planar6, d_act - eps)], links=["link3"], activation_distance=d_act)
        sol = mp.solve(Q_C)
        (p,) = mp.point_sources[0].last_points
        assert 0.0 < p.alpha < 0.2
        # the blend: (1 - alpha) K(without) + alpha K(with), K(with) from the same point at full weight
        K1 = MultiPointCompliance(planar6, [end, p.as_compliance_point()]).solve(Q_C).K_joint
        np.testing.assert_allclose(sol.K_joint, (1 - p.alpha) * K0 + p.alpha * K1, rtol=1e-12, atol=1e-12)
        diffs.append(np.linalg.norm(sol.K_joint - K0))
    assert diffs[1] < 0.02 * diffs[0] and diffs[2] < 0.02 * diffs[1]  # ~ alpha ~ eps^2


def test_full_effect_is_the_static_solution(planar6, end):
    balls = [sphere_at(planar6, 0.01, along=0.05, name="a"), sphere_at(planar6, 0.02, along=0.15, side=-1, name="b")]
    mp = obstacle_mp(planar6, end, balls, activation_distance=0.1, full_distance=0.05)
    sol = mp.solve(Q_C)
    pts = mp.point_sources[0].last_points
    full = [p for p in pts if p.alpha == 1.0]
    assert len(full) >= 2
    if len(full) == len(pts):
        static = MultiPointCompliance(planar6, [end] + [p.as_compliance_point() for p in pts]).solve(Q_C)
        np.testing.assert_allclose(sol.K_joint, static.K_joint, rtol=1e-10)
        assert mp.point_sources[0].last_blend.n_solves == 1


def _path_gains(mp, path, N):
    return np.array([mp.solve(path(t)).K_joint for t in np.linspace(0.0, 1.0, N)])


def test_gains_continuous_while_points_appear_tie_and_reach_full_effect(planar6, end):
    """Joint 1 turns link 3 towards two spheres at different places: both points fade in, their
    alphas cross (a tie), both reach full effect; the largest per-step change of K shrinks with the
    step. Distances along the path: a 0.129 -> 0.02 m, b 0.19 -> 0.01 m (b overtakes a)."""
    balls = [sphere_at(planar6, 0.02, along=0.03, name="a"), sphere_at(planar6, 0.01, along=0.19, name="b")]

    def path(t):
        q = Q_C.copy()
        q[0] -= 0.4 * (1.0 - t)
        return q

    for blend in ("threshold", "multilinear"):
        mp = obstacle_mp(planar6, end, balls, links=["link3"], activation_distance=0.1, full_distance=0.03, blend=blend)
        src = mp.point_sources[0]
        counts, alphas = [], []
        for t in np.linspace(0, 1, 41):
            mp.solve(path(t))
            counts.append(len(src.last_points))
            alphas.append(sorted(p.alpha for p in src.last_points))
        assert counts[0] == 0 and counts[-1] == 2 and alphas[-1] == [1.0, 1.0]
        d = np.array([[c.distance for c in src.scene.closest_points(path(t))] for t in np.linspace(0, 1, 41)])
        assert np.any(np.diff(np.sign(d[:, 0] - d[:, 1])) != 0)  # the two distances (and alphas) cross
        steps = {}
        for N in (101, 401):
            K = _path_gains(mp, path, N)
            assert np.all(np.linalg.eigvalsh(K).min(axis=1) > 0)
            steps[N] = np.max(np.linalg.norm(np.diff(K, axis=0), axis=(1, 2)))
        assert steps[401] < 0.4 * steps[101], (blend, steps)


def test_blends_agree_for_one_fading_point_and_weights_sum_to_one(planar6, end):
    balls = [sphere_at(planar6, 0.06, along=0.05, name="a"), sphere_at(planar6, 0.08, along=0.15, side=-1, name="b")]
    sols = {}
    for blend in ("threshold", "multilinear"):
        mp = obstacle_mp(planar6, end, balls[:1], links=["link3"], blend=blend)
        sols[blend] = mp.solve(Q_C).K_joint
        mp2 = obstacle_mp(planar6, end, balls, links=["link3"], blend=blend)
        mp2.solve(Q_C)
        info = mp2.point_sources[0].last_blend
        assert sum(info.weights) == pytest.approx(1.0) and all(w > 0 for w in info.weights)
        assert len(info.points) == 2 and all(0 < a < 1 for a in info.alphas)
        assert info.n_solves == (3 if blend == "threshold" else 4)
    np.testing.assert_allclose(sols["threshold"], sols["multilinear"], rtol=1e-12)


def test_multilinear_cap(planar6, end):
    balls = [sphere_at(planar6, 0.06, along=0.05, name="a"), sphere_at(planar6, 0.08, along=0.15, side=-1, name="b")]
    mp = obstacle_mp(planar6, end, balls, links=["link3"], blend="multilinear", max_fading=1)
    sol = mp.solve(Q_C)
    src = mp.point_sources[0]
    assert src.last_blend.capped and src.stats["capped"] == 1
    # the one of smaller alpha (farther, 0.08 m) has alpha < 1/2: dropped; two subsets remain
    assert src.last_blend.n_solves == 2 and len(src.last_blend.points) == 1
    assert sol.K_joint is not None


def test_solution_is_truthful(planar6, end):
    balls = [sphere_at(planar6, 0.06, along=0.05, name="a"), sphere_at(planar6, 0.03, along=0.15, side=-1, name="b")]
    mp = obstacle_mp(planar6, end, balls)
    sol = mp.solve(Q_C)
    src = mp.point_sources[0]
    used = [p for p in src.last_points if p.name in src.last_blend.points]
    J = np.vstack([mp.jacobian(Q_C)] + [p.jacobian for p in used])
    np.testing.assert_allclose(sol.K_joint @ sol.C_joint, np.eye(6), atol=1e-10)
    np.testing.assert_allclose(sol.C_achieved, J @ sol.C_joint @ J.T, atol=1e-12)
    np.testing.assert_allclose(sol.singular_values, np.linalg.svd(J, compute_uv=False), atol=1e-12)
    assert sol.C_achieved.shape == (3 + len(used), 3 + len(used)) and sol.rank == min(J.shape)
    np.testing.assert_allclose(sol.J_a @ sol.J_b, J, atol=1e-12)


def test_continuous_solver_composes(planar6, end):
    """Each subset is solved by the MultiPointCompliance's solver: the continuous one equals the exact
    one where the stacked J is well conditioned, and differs (bounded) where points on neighbouring
    links give nearly dependent rows."""
    balls = [sphere_at(planar6, 0.03, name="a")]
    exact = obstacle_mp(planar6, end, balls, links=["link3"]).solve(Q_C)
    cont = obstacle_mp(planar6, end, balls, links=["link3"], solver=ContinuousSolver()).solve(Q_C)
    assert exact.singular_values[-1] > 0.02
    np.testing.assert_allclose(cont.K_joint, exact.K_joint, rtol=1e-9)
    exact = obstacle_mp(planar6, end, balls).solve(Q_C)  # links 2-4: s_min ~ 1e-3
    cont = obstacle_mp(planar6, end, balls, solver=ContinuousSolver()).solve(Q_C)
    assert exact.singular_values[-1] < 0.005
    assert np.linalg.norm(cont.K_joint - exact.K_joint) > 1e-4 * np.linalg.norm(exact.K_joint)
    assert np.linalg.eigvalsh(cont.K_joint).min() > 0


def test_paper_scene_points(planar6, end):
    """paper_obstacles(): at q_c link 3 has a point on each side, 0.035 m from each box, normals opposite."""

    mp = MultiPointCompliance(planar6, [end, ObstaclePoints(paper_obstacles(), links=["link3"])])
    mp.solve(Q_C)
    pts = mp.point_sources[0].last_points
    assert [p.closest.obstacle for p in pts] == ["obstacle_left", "obstacle_right"]
    assert all(p.distance == pytest.approx(0.035, abs=1e-9) for p in pts)
    np.testing.assert_allclose(pts[0].closest.normal_W, -pts[1].closest.normal_W, atol=1e-9)


def test_failed_coal_queries_are_skipped(planar6, end, monkeypatch):
    mp = obstacle_mp(planar6, end, [sphere_at(planar6, 0.03)], links=["link3"])
    src = mp.point_sources[0]
    good = src.scene.closest_points(Q_C)[0]
    bad = ClosestPoint(
        good.link, good.obstacle, -1.79e308, good.p_WP * 1e307, good.p_LP, good.p_WQ, good.normal_W, good.geometry
    )
    monkeypatch.setattr(src.scene, "closest_points", lambda q: [bad])
    K0 = MultiPointCompliance(planar6, [end]).solve(Q_C).K_joint
    np.testing.assert_array_equal(mp.solve(Q_C).K_joint, K0)  # no point left: the same solve of the same rows
    assert src.stats["invalid"] == 1


@pytest.mark.parametrize("radius", [1.5, 5.0])
def test_obstacle_that_encloses_the_links_is_an_error(planar6, end, radius):
    """A sphere about the base, deeper than MAX_PENETRATION into the first links: no silent skip."""
    mp = MultiPointCompliance(planar6, [end, ObstaclePoints([Sphere("big", radius)], axes="planar")])
    with pytest.raises(
        mpc.InputError, match=r"^obstacles: expected obstacles outside the links, got link 'link1' .* 'big'"
    ):
        mp.solve(Q_C)


# ---------------------------------------------------------------------- MultiPointCompliance integration


def test_point_sources_beside_compliance_points(planar6, end, paper_virtual_point):
    src = ObstaclePoints([sphere_at(planar6, 0.03)], links=["link3"])
    mp = MultiPointCompliance(planar6, [end, src, paper_virtual_point])
    assert mp.points == (end, paper_virtual_point) and mp.point_names == ["end", "v1"]
    assert len(mp.point_sources) == 1 and isinstance(mp.point_sources[0], ObstaclePointSource)
    assert mp.jacobian(Q_C).shape == (6, 6) and mp.n_rows == 6
    sol = mp.solve(Q_C)
    assert sol.C_achieved.shape == (7, 7)
    static = MultiPointCompliance(planar6, [end, paper_virtual_point])
    np.testing.assert_allclose(mp.solve_jacobian(mp.jacobian(Q_C)).K_joint, static.solve(Q_C).K_joint, rtol=1e-12)


def test_integration_errors(planar6, end):
    src = ObstaclePoints([sphere_at(planar6, 0.03)], name="end")
    with pytest.raises(mpc.DuplicateNameError, match=r"points: expected distinct names .* \['end'\]"):
        MultiPointCompliance(planar6, [end, src])
    with pytest.raises(mpc.InputError, match=r"points\[1\]: expected a CompliancePoint or a point source .* got str"):
        MultiPointCompliance(planar6, [end, "ball"])
    with pytest.raises(mpc.InputError, match="points: expected at least one CompliancePoint"):
        MultiPointCompliance(planar6, [ObstaclePoints([sphere_at(planar6, 0.03)])])
    with pytest.raises(mpc.FrameNotFound, match=r"links\[0\]: expected one of the model's frames, got 'link9'"):
        MultiPointCompliance(planar6, [end, ObstaclePoints([sphere_at(planar6, 0.03)], links=["link9"])])
    with pytest.raises(mpc.InputError, match=r"links\[0\]: expected a link with collision geometry, got 'tip'"):
        MultiPointCompliance(planar6, [end, ObstaclePoints([sphere_at(planar6, 0.03)], links=["tip"])])


BALL = Sphere("s", 0.1)


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"obstacles": []}, "obstacles: expected at least one"),
        ({"obstacles": ["box"]}, r"obstacles\[0\]: expected a Box, Sphere or Cylinder, got str"),
        ({"links": "link3"}, "links: expected a sequence of link names or None, got 'link3'"),
        ({"links": []}, "links: expected at least one link name"),
        ({"activation_distance": 0.0}, r"activation_distance: expected a positive finite number \[m\], got 0.0"),
        ({"activation_distance": "far"}, r"activation_distance: expected a positive number \[m\], got 'far'"),
        (
            {"full_distance": 0.2},
            r"full_distance: expected a distance \[m\] in \[0, activation_distance = 0.1\), got 0.2",
        ),
        ({"full_distance": -0.01}, "full_distance: expected a distance"),
        ({"full_distance": "x"}, "full_distance: expected a number"),
        ({"normal_compliance": -1.0}, r"normal_compliance: expected a positive finite number \[m/N\], got -1.0"),
        ({"far_compliance": float("inf")}, "far_compliance: expected a positive finite number"),
        ({"weight": 0}, "weight: expected a positive finite number"),
        ({"far_weight": -2}, "far_weight: expected a positive finite number"),
        ({"axes": "spatial"}, "axes: expected one of 'normal', 'translation', 'planar', got 'spatial'"),
        ({"tangent_compliance": 0}, "tangent_compliance: expected"),
        ({"rotation_compliance": None}, "rotation_compliance: expected a positive number"),
        ({"blend": "max"}, "blend: expected one of 'threshold', 'multilinear', got 'max'"),
        ({"max_fading": 0}, r"max_fading: expected an integer in 1..10 \(2\^max_fading solves\), got 0"),
        ({"max_fading": 2.0}, "max_fading: expected an integer"),
        ({"max_fading": True}, "max_fading: expected an integer"),
        ({"name": ""}, "name: expected a non-empty string, got ''"),
        ({"meshes": "hull"}, "meshes: expected one of 'convex', 'mesh', got 'hull'"),
        (
            {"collision_urdf": "/no/such.urdf"},
            "collision_urdf: expected an existing URDF file or None, got '/no/such.urdf'",
        ),
        ({"reference": (0, 0, 0)}, r"reference: expected a non-zero 3-vector, got \[0, 0, 0\]"),
        ({"reference": (0, 1)}, r"reference: expected shape \(3,\), got \(2,\)"),
    ],
)
def test_validation(kwargs, match):
    kw = {"obstacles": [BALL], **kwargs}
    with pytest.raises(mpc.InputError, match=match):
        ObstaclePoints(**kw)


def test_source_validation(planar6):
    with pytest.raises(mpc.InputError, match="robot: expected a RobotModel, got str"):
        ObstaclePoints([BALL]).bind("planar6")
    with pytest.raises(mpc.InputError, match="spec: expected ObstaclePoints, got int"):
        ObstaclePointSource(3, planar6)


# ---------------------------------------------------------------------- Drake


def test_drake_controller_output_with_obstacle_points(planar6, end):
    from multipoint_ctrl.drake import MultiPointComplianceController

    mp = obstacle_mp(planar6, end, [sphere_at(planar6, 0.03)])
    ctrl = MultiPointComplianceController(mp, Q_C, ControllerConfig(damping=1.5, gains="measured"))
    context = ctrl.CreateDefaultContext()
    rng = np.random.default_rng(1)
    for _ in range(3):
        q, v = Q_C + rng.uniform(-0.02, 0.02, 6), rng.uniform(-0.1, 0.1, 6)
        ctrl.get_input_port_estimated_state().FixValue(context, np.concatenate((q, v)))
        tau = ctrl.get_output_port_actuation().Eval(context)
        K = mp.solve(q).K_joint
        np.testing.assert_allclose(tau, -K @ (q - Q_C) - 1.5 * v, rtol=1e-12, atol=1e-12)
    assert ctrl.status(context)["fallback_count"] == 0


def test_short_closed_loop_run(planar6, end, paper_virtual_point):
    from multipoint_ctrl.drake import Disturbance, Pulse, simulate

    mp = obstacle_mp(planar6, end, [sphere_at(planar6, 0.03)])
    res = simulate(
        mp,
        Q_C,
        0.3,
        Disturbance("tip", force=[-5, -5, 0], profile=Pulse(0.05, 0.1)),
        observe=[end, paper_virtual_point],
        time_step=1e-3,
        sample_dt=0.01,
    )
    assert np.isfinite(res.tau).all() and res.meta["fallback_count"] == 0
    assert np.max(np.abs(res.q - Q_C)) > 1e-3  # it moved
    assert mp.point_sources[0].stats["solves"] > 0
