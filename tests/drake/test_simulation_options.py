"""simulate's integrator, step and wall-clock options, and the diagrams it leaves behind after a run."""

from __future__ import annotations

import gc

import numpy as np
import pytest

import multipoint_ctrl as mpc
from multipoint_ctrl import ControllerConfig
from multipoint_ctrl.apps.scenarios import PAPER_Q_C
from multipoint_ctrl.drake import Disturbance, Pulse, simulate
from multipoint_ctrl.drake.simulation import INTEGRATORS, WallTimeExceeded
from multipoint_ctrl.errors import InputError
from multipoint_ctrl.kinematics import robots

DURATION = 0.3  # [s]: a 20 N pulse on the paper arm's end-point from 0.05 s to 0.1 s, and its decay


@pytest.fixture(scope="module")
def mp() -> mpc.MultiPointCompliance:
    end = mpc.CompliancePoint("end", "tip", axes="planar", compliance=[0.05, 0.01, 0.01])
    v1 = mpc.CompliancePoint("v1", "link3", offset=(0.1, 0.0, 0.0), axes="planar", compliance=[0.05, 0.01, 0.01])
    return mpc.MultiPointCompliance(robots.load("planar_6link"), [end, v1])


@pytest.fixture(scope="module")
def pulse(mp) -> Disturbance:
    return Disturbance.at_point(mp, "end", [-20.0, 0.0, 0.0], profile=Pulse(0.05, 0.05))


@pytest.fixture(scope="module")
def reference(mp, pulse):
    """The run on the default integrator (RK3) at a target accuracy of 1e-6."""
    return simulate(mp, PAPER_Q_C, DURATION, pulse, accuracy=1e-6, controller=ControllerConfig(gains="fixed"))


def test_unknown_integrator_and_a_fixed_step_without_its_step_are_refused(mp):
    with pytest.raises(InputError, match=r"integrator: expected one of .*radau3.*, got 'rk45'"):
        simulate(mp, PAPER_Q_C, 0.01, integrator="rk45")
    with pytest.raises(InputError, match="max_step: expected a step .* 'runge_kutta2', got None"):
        simulate(mp, PAPER_Q_C, 0.01, integrator="runge_kutta2")
    with pytest.raises(InputError, match="max_step"):
        simulate(mp, PAPER_Q_C, 0.01, max_step=-1e-3)
    with pytest.raises(InputError, match="wall_time_limit"):
        simulate(mp, PAPER_Q_C, 0.01, wall_time_limit=0.0)
    assert {"runge_kutta3", "implicit_euler", "radau3"} <= set(INTEGRATORS)


@pytest.mark.parametrize(
    "integrator, options, rel, atol",
    [
        # third order, error-controlled at the default target accuracy (1e-4 per step); measured 2e-5, 4e-6 rad
        ("radau3", {}, 1e-3, 1e-4),
        # first order: 5 % off at the default accuracy; at 1e-5, measured 0.12 % and 8e-5 rad
        ("implicit_euler", {"accuracy": 1e-5}, 5e-3, 1e-3),
        # second order, fixed 0.1 ms steps; measured 0.03 % and 7e-5 rad
        ("runge_kutta2", {"max_step": 1e-4}, 2e-3, 1e-3),
    ],
)
def test_other_integrators_give_the_same_motion(mp, pulse, reference, integrator, options, rel, atol):
    res = simulate(
        mp, PAPER_Q_C, DURATION, pulse, integrator=integrator, controller=ControllerConfig(gains="fixed"), **options
    )
    assert res.meta["integrator"] == integrator
    assert not np.array_equal(res.q, reference.q)  # another integrator ran
    for name in ("end", "v1"):
        assert res.peak[name] == pytest.approx(reference.peak[name], rel=rel)
    assert np.allclose(res.q, reference.q, rtol=0.0, atol=atol)


def test_a_run_over_its_wall_clock_limit_stops_with_a_clear_error(mp, pulse):
    with pytest.raises(WallTimeExceeded, match=r"wall_time_limit: expected the run to end within 0.001 s .* of 5 s"):
        simulate(
            mp,
            PAPER_Q_C,
            5.0,
            pulse,
            wall_time_limit=1e-3,
            sample_dt=1e-3,
            controller=ControllerConfig(gains="measured"),
        )


def _diagrams() -> int:
    gc.collect()
    return sum(type(o).__name__ == "Diagram" for o in gc.get_objects())


def test_runs_leave_no_diagram_behind(mp, pulse):
    """pydrake keeps Python systems alive for good (their callbacks refer back to them through C++);
    simulate empties them after the run, so a loop of runs does not keep every diagram."""
    simulate(mp, PAPER_Q_C, 0.02, pulse)
    before = _diagrams()
    for _ in range(3):
        simulate(mp, PAPER_Q_C, 0.02, pulse)
    assert _diagrams() == before
