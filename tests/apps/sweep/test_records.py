"""The records of a sweep's scenarios (apps/sweep/records.py): Scenario, PointSpec, ObstacleSpec and their JSON."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from multipoint_ctrl.apps.sweep.records import (
    DEFAULT_DURATION,
    ObstacleSpec,
    PointSpec,
    Scenario,
    as_matrix3,
    as_tuple,
)
from multipoint_ctrl.apps.sweep.space import sample_scenarios
from multipoint_ctrl.errors import InputError
from multipoint_ctrl.kinematics.obstacles import Box, Sphere

C, S = math.cos(0.3), math.sin(0.3)
R_Z = ((C, -S, 0.0), (S, C, 0.0), (0.0, 0.0, 1.0))  # 0.3 rad about z


def _scenario(**changes) -> Scenario:
    """A hand-made scenario with every kind of field: a singular J (cond inf), row indices, both obstacles."""
    fields = dict(
        id="hand-s0-000001", space="paper", seed=0, index=1, arm="planar_6link",
        q_c=(1.2, -0.8, 1.4, -0.6, -1.2, -1.0), cond_J=math.inf,
        points=(PointSpec("end", "tip", (0.0, 0.0, 0.0), "planar", (0.05, 0.01, 0.01)),
                PointSpec("v1", "link3", (0.1, 0.0, 0.0), (1,), (0.004,), weight=2.5, R_WT=R_Z)),
        null_compliance=0.1, gap=0.05,
        obstacles=(ObstacleSpec("wall", "box", (0.1, 0.2, 0.3), R_Z, (0.5, 0.1, 0.0)),
                   ObstacleSpec("ball", "sphere", (0.04,), ((1.0, 0.0, 0.0), (0.0, 1.0, 0.0), (0.0, 0.0, 1.0)),
                                (0.2, 0.3, 0.0))),
        disturbance_point="v1", force_direction=(0.6, -0.8, 0.0), force_magnitude=12.5, profile="step",
        damping=0.7, gains="fixed", period=None, gravity_compensation=False,
    )  # fmt: skip
    fields.update(changes)
    return Scenario(**fields)


def test_drawn_scenarios_round_trip_through_json():
    for s in sample_scenarios("panda", 3, seed=5):
        assert Scenario.from_json(s.to_json()) == s


def test_a_hand_made_scenario_round_trips_with_its_tuples_none_and_infinity():
    sc = _scenario()
    text = sc.to_json()
    d = json.loads(text)  # one JSON object (Python reads Infinity back)
    assert d["cond_J"] == math.inf and d["period"] is None and d["points"][1]["axes"] == [1]
    back = Scenario.from_json(text)
    assert back == sc and hash(back) == hash(sc)  # tuples again, not lists: frozen and hashable
    assert back.points[1].axes == (1,) and back.points[0].R_WT is None and back.points[1].R_WT == R_Z
    assert back.obstacles[0].R_WO == R_Z and isinstance(back.obstacles[1].size, tuple)
    assert (back.duration, back.integrator) == (DEFAULT_DURATION, "runge_kutta3")
    sampled = _scenario(period=1e-3, cond_J=61.0, duration=0.4, integrator="radau3")
    assert Scenario.from_json(sampled.to_json()) == sampled


def test_the_force_is_its_magnitude_along_its_direction():
    np.testing.assert_allclose(_scenario().force, [7.5, -10.0, 0.0], rtol=1e-15)


def test_a_point_spec_gives_its_compliance_point():
    end, v1 = _scenario().points
    p = v1.point()
    assert (p.name, p.frame, p.rows) == ("v1", "link3", (1,))
    np.testing.assert_array_equal(p.offset, [0.1, 0.0, 0.0])
    np.testing.assert_array_equal(p.compliance, [[0.004]])
    np.testing.assert_array_equal(p.weight, [2.5])
    np.testing.assert_allclose(p.task_frame, R_Z, atol=1e-15)
    q = end.point()
    assert q.task_frame == "world" and q.rows == (0, 1, 5)  # planar: vx, vy, wz
    np.testing.assert_array_equal(q.compliance, np.diag([0.05, 0.01, 0.01]))
    np.testing.assert_array_equal(q.weight, [1.0, 1.0, 1.0])


def test_an_obstacle_spec_gives_its_box_or_sphere():
    wall, ball = (o.obstacle() for o in _scenario().obstacles)
    assert isinstance(wall, Box) and wall.name == "wall"
    np.testing.assert_array_equal(wall.size, [0.1, 0.2, 0.3])
    np.testing.assert_allclose(wall.R_WO, R_Z, atol=1e-15)
    np.testing.assert_array_equal(wall.p_WO, [0.5, 0.1, 0.0])
    assert isinstance(ball, Sphere) and ball.radius == 0.04
    np.testing.assert_array_equal(ball.p_WO, [0.2, 0.3, 0.0])
    cone = ObstacleSpec("cone", "cone", (0.1,), R_Z, (0.0, 0.0, 0.0))
    with pytest.raises(InputError, match="kind: expected 'box' or 'sphere', got 'cone'"):
        cone.obstacle()


def test_arrays_become_tuples_of_floats():
    assert as_tuple(np.array([[1, 2], [3, 4]])) == (1.0, 2.0, 3.0, 4.0)
    assert all(type(x) is float for x in as_tuple(np.arange(3)))
    R = np.array(R_Z)
    assert as_matrix3(R) == R_Z
    assert isinstance(as_matrix3(R)[0], tuple) and hash(as_matrix3(R)) == hash(R_Z)  # a record's field: hashable
