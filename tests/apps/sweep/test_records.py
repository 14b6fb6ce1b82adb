"""The records of a sweep's scenarios (apps/sweep/records.py): Scenario, PointSpec, ObstacleSpec and their JSON."""

from __future__ import annotations

from multipoint_ctrl.apps.sweep.records import Scenario
from multipoint_ctrl.apps.sweep.space import sample_scenarios


def test_drawn_scenarios_round_trip_through_json():
    for s in sample_scenarios("panda", 3, seed=5):
        assert Scenario.from_json(s.to_json()) == s
