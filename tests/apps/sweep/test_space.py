"""The scenario space of the sweeps (apps/sweep/space.py): seeded draws, the paper's setup, the arms, build."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from multipoint_ctrl import ControllerConfig
from multipoint_ctrl.apps.scenarios import PAPER_FORCE, PAPER_OBSTACLE_CLEARANCE, PAPER_Q_C
from multipoint_ctrl.apps.sweep.records import DEFAULT_DURATION
from multipoint_ctrl.apps.sweep.space import (
    ARMS_SPACE,
    FULL_RANK_SHARE,
    STIFF_ARMS,
    arm_links,
    build,
    sample_scenario,
    sample_scenarios,
)
from multipoint_ctrl.errors import InputError
from multipoint_ctrl.kinematics import robots


def test_scenarios_are_reproducible_from_their_seed_and_index():
    a = sample_scenarios("panda", 3, seed=5)
    assert a == sample_scenarios("panda", 3, seed=5)
    assert sample_scenario("panda", 5, 2) == a[2]  # scenario i does not depend on how many are drawn
    assert sample_scenarios("panda", 3, seed=6) != a
    for s in a:
        assert s.gravity_compensation and s.points[0].name == "end"


def test_paper_scenario_zero_is_the_papers_setup():
    s = sample_scenario("paper", 0, 0)
    assert s.q_c == tuple(PAPER_Q_C)
    assert np.allclose(s.force, PAPER_FORCE)
    assert s.profile == "pulse" and s.damping == 1.0 and [p.name for p in s.points] == ["end", "v1"]
    assert s.cond_J == pytest.approx(61, abs=1)  # DESIGN.md section 2


def test_spaces_draw_the_documented_arms():
    arms = sample_scenarios("arms", len(robots.ARMS), seed=1)
    assert [s.arm for s in arms] == list(ARMS_SPACE) == list(robots.ARMS)
    for s in arms:
        assert s.integrator == STIFF_ARMS.get(s.arm, "runge_kutta3")
    assert STIFF_ARMS == {"tiago_arm": "radau3"}
    n, tiago = len(ARMS_SPACE), ARMS_SPACE.index("tiago_arm")
    assert all(sample_scenario("arms", 1, i).period is None for i in (tiago, tiago + n, tiago + 2 * n))  # continuous
    with pytest.raises(ValueError, match="space"):
        sample_scenario("moon", 0, 1)


def test_tiago_sampled_at_1khz_diverges_and_the_controller_says_so():
    """Why the arms space runs TIAGo continuously: its wrist links weigh next to nothing (inertias
    ~1e-8 kg m^2), and at 1 kHz the linearised sampled loop's radius is in the hundreds: the loop
    diverges, and an error-controlled integrator crawls after it. The controller says so."""
    from multipoint_ctrl.control.tick import ComplianceLaw
    from multipoint_ctrl.errors import SampledLoopWarning

    sc = sample_scenario("arms", 1, ARMS_SPACE.index("tiago_arm"))
    assert sc.arm == "tiago_arm"
    built = build(sc)
    with pytest.warns(SampledLoopWarning, match="diverges at its set-point at 1 ms") as caught:
        law = ComplianceLaw(built.multi_point, np.array(sc.q_c), ControllerConfig(damping=sc.damping, period=1e-3))
    assert law.sampled_radius > 100.0
    assert "stable below about" in str(caught[0].message)


def test_a_sweep_of_n_is_the_scenarios_start_to_start_plus_n():
    got = sample_scenarios("paper", 2, seed=3, start=5, duration=0.4)
    assert [s.id for s in got] == ["paper-s3-000005", "paper-s3-000006"]
    assert got == [sample_scenario("paper", 3, i, duration=0.4) for i in (5, 6)]
    assert all(s.duration == 0.4 for s in got)
    assert sample_scenario("paper", 3, 5).duration == DEFAULT_DURATION
    paper = sample_scenario("paper", 0, 0, duration=0.4)  # the paper's own setup takes the duration too
    assert paper.duration == 0.4 and dataclasses.replace(paper, duration=DEFAULT_DURATION) == sample_scenario(
        "paper", 0, 0
    )


@pytest.mark.parametrize(
    ("call", "match"),
    [
        (lambda: sample_scenario("paper", -1, 0), "seed, index: expected non-negative integers"),
        (lambda: sample_scenario("paper", 0, -2), "seed, index: expected non-negative integers"),
        (lambda: sample_scenarios("paper", 0), "n: expected a positive number of scenarios, got 0"),
    ],
)
def test_what_is_refused_is_named(call, match):
    with pytest.raises(InputError, match=match):
        call()


def _planar_point(q: np.ndarray, spec) -> tuple[np.ndarray, np.ndarray]:
    """A point of the six-link arm by hand (0.2 m links, x along each): its position and its link's y axis."""
    k = int(spec.frame.removeprefix("link"))
    theta = np.cumsum(q)
    origin = sum((0.2 * np.array([np.cos(t), np.sin(t)]) for t in theta[: k - 1]), np.zeros(2))
    x, y = (
        np.array([np.cos(theta[k - 1]), np.sin(theta[k - 1])]),
        np.array([-np.sin(theta[k - 1]), np.cos(theta[k - 1])]),
    )
    return origin + spec.offset[0] * x + spec.offset[1] * y, y


@pytest.mark.parametrize("index", [0, 1, 3, 4, 7])
def test_the_boxes_stand_the_gap_from_v1_on_either_side_of_its_link(index):
    """The near face of each box is ``gap`` from the first virtual point, across its link, at q_c."""
    sc = sample_scenario("paper", 2, index)
    v1 = sc.points[1]
    p_WV, y = _planar_point(np.array(sc.q_c), v1)
    left, right = sc.obstacles
    for box, side in ((left, 1.0), (right, -1.0)):
        assert box.kind == "box"
        R = np.array(box.R_WO)
        np.testing.assert_allclose(R[:2, 1], y, atol=1e-12)  # aligned with the link
        across = (np.array(box.p_WO[:2]) - p_WV) @ y
        along = (np.array(box.p_WO[:2]) - p_WV) @ np.array([y[1], -y[0]])
        assert side * across - box.size[1] / 2 == pytest.approx(sc.gap, abs=1e-12)  # [m], rounding of 1 m lengths
        assert along == pytest.approx(0.0, abs=1e-12)
    if index == 0:  # the paper's: the middle of link 3, 50 mm
        assert (v1.frame, v1.offset, sc.gap) == ("link3", (0.1, 0.0, 0.0), PAPER_OBSTACLE_CLEARANCE)


def test_the_sphere_stands_the_gap_from_v1(panda):
    for sc in sample_scenarios("panda", 3, seed=2):
        (ball,) = sc.obstacles
        v1 = sc.points[1]
        panda.update(np.array(sc.q_c))
        R, p = panda.frame_pose(panda.frame_id(v1.frame))
        p_WV = p + R @ np.array(v1.offset)
        distance = np.linalg.norm(np.array(ball.p_WO) - p_WV) - ball.size[0]
        assert ball.kind == "sphere" and distance == pytest.approx(sc.gap, abs=1e-12)


def test_most_scenarios_have_a_full_rank_jacobian_and_cond_j_is_recorded():
    """``FULL_RANK_SHARE`` of the draws are drawn again until J has full rank at q_c, so at most the rest is
    singular (the paper arm's singular layouts: a three-row point on links 4-6, where two or fewer joints are
    left for the end-point's three rows). cond(J) is that of the stacked Jacobian, from its singular values, to
    rounding (eps times cond: below 1e-9 here)."""
    scenarios = sample_scenarios("paper", 40, seed=11)
    singular = [s for s in scenarios if s.cond_J == math.inf]
    assert len(singular) <= (1 - FULL_RANK_SHARE) * len(scenarios)
    for sc in scenarios[:10]:
        sv = np.linalg.svd(build(sc).multi_point.jacobian(np.array(sc.q_c)), compute_uv=False)
        if sc.cond_J == math.inf:
            assert sv[-1] <= 1e-12 * sv[0]
        else:
            assert sc.cond_J == pytest.approx(sv[0] / sv[-1], rel=1e-9)


def test_build_gives_both_controllers_and_the_scene_of_a_scenario(panda):
    sc = sample_scenario("panda", 2, 1)
    built = build(sc)
    assert [p.name for p in built.multi_point.points] == [p.name for p in sc.points]
    assert [p.name for p in built.baseline.points] == ["end"]  # the baseline: the end-point alone
    assert built.multi_point.null_compliance == built.baseline.null_compliance == sc.null_compliance
    assert [o.name for o in built.scene.obstacles] == ["obstacle"]
    model = built.robot.model
    assert built.moving_links and all(model.frames[model.getFrameId(n)].parentJoint > 0 for n in built.moving_links)
    assert set(built.moving_links) == {
        n for n in built.scene.links if model.frames[model.getFrameId(n)].parentJoint > 0
    }
    assert "panda_link0" not in built.moving_links  # the base does not move


def test_arm_links_follow_the_chain(planar6):
    assert arm_links(planar6, "tip") == ["link1", "link2", "link3", "link4", "link5", "link6", "tip"]
