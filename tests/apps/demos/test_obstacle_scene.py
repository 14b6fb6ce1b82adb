"""The paper's planar scene with real boxes (experiments/obstacle_scene.py), on short runs.

Under a pulse at the end-point, link 3 comes closer to the boxes under active stiffness control than
under the fixed or the obstacle-driven virtual point.
"""

from __future__ import annotations

import json

import pytest

import multipoint_ctrl as mpc
from multipoint_ctrl.apps.demos.obstacle_scene import (
    ObstacleSceneConfig,
    obstacle_controllers,
    run_obstacle_scene,
)


def test_obstacle_scene_short_run():
    cfg = ObstacleSceneConfig(
        profiles=("pulse",), duration=0.35, controllers=("active stiffness", "fixed v1", "obstacle (planar rows)")
    )
    res = run_obstacle_scene(cfg)
    assert res["clearance_at_rest"] == pytest.approx(0.035, abs=1e-9)
    rows = {r["controller"]: r for r in res["runs"]}
    assert rows["active stiffness"]["min_clearance"] < rows["fixed v1"]["min_clearance"] - 0.005
    assert rows["active stiffness"]["min_clearance"] < rows["obstacle (planar rows)"]["min_clearance"] - 0.005
    assert all(r["max_dK"] >= 0 and r["max_dK_over_dq"] >= 0 for r in rows.values())
    s = res["series"]["pulse"]["fixed v1"]
    assert s["clearance"].shape == s["t"].shape and s["q"].shape == (s["t"].size, 6)
    json.dumps({k: v for k, v in res.items() if k != "series"})


def test_obstacle_scene_controllers_validation():
    with pytest.raises(mpc.InputError, match="controllers: expected names among"):
        obstacle_controllers(ObstacleSceneConfig(controllers=("nope",)))
    with pytest.raises(mpc.InputError, match="profiles: expected 'pulse' or 'step', got 'ramp'"):
        run_obstacle_scene(ObstacleSceneConfig(profiles=("ramp",), duration=0.05, controllers=("active stiffness",)))
