"""The scenario space of the sweeps (apps/sweep/space.py): seeded draws, the paper's setup, the arms, build."""

from __future__ import annotations

import numpy as np
import pytest

from multipoint_ctrl.apps.scenarios import PAPER_FORCE, PAPER_Q_C
from multipoint_ctrl.apps.sweep.space import (
    ARMS_SPACE,
    STIFF_ARMS,
    build,
    sample_scenario,
    sample_scenarios,
)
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
    arms = sample_scenarios("arms", 10, seed=1)
    assert [s.arm for s in arms] == list(ARMS_SPACE) == list(robots.ARMS)
    for s in arms:
        assert s.integrator == STIFF_ARMS.get(s.arm, "runge_kutta3")
    assert STIFF_ARMS == {"tiago_arm": "radau3"}
    assert all(sample_scenario("arms", 1, i).period is None for i in (9, 19, 29))  # TIAGo: continuous
    with pytest.raises(ValueError, match="space"):
        sample_scenario("moon", 0, 1)


def test_tiago_sampled_at_1khz_diverges_and_the_controller_says_so():
    """Why the arms space runs TIAGo continuously: its wrist links weigh next to nothing (inertias
    ~1e-8 kg m^2), and at 1 kHz the linearised sampled loop's radius is in the hundreds: the loop
    diverges, and an error-controlled integrator crawls after it. The controller says so."""
    from multipoint_ctrl.errors import SampledLoopWarning
    from multipoint_ctrl.kinematics.control_law import ComplianceLaw

    sc = sample_scenario("arms", 1, 9)
    assert sc.arm == "tiago_arm"
    built = build(sc)
    with pytest.warns(SampledLoopWarning, match="diverges at its set-point at 1 ms") as caught:
        law = ComplianceLaw(built.multi_point, np.array(sc.q_c), damping=sc.damping, period=1e-3)
    assert law.sampled_radius > 100.0
    assert "stable below about" in str(caught[0].message)
