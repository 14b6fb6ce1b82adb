"""The simulated Panda station (drake/lcm_station.py) in pieces: its checks, the driver before any
command, the external torque ``J^T F`` against Pinocchio's Jacobian, and the state handles.

The node and the station together on the bus are tested in tests/drake/test_lcm.py.
"""

from __future__ import annotations

import numpy as np
import pytest
from drake import lcmt_panda_command
from pydrake.common.value import AbstractValue
from pydrake.lcm import DrakeLcm
from pydrake.multibody.math import SpatialForce
from pydrake.multibody.plant import ExternallyAppliedSpatialForce

from multipoint_ctrl.drake.lcm_station import DRIVER_DAMPING, simulated_panda_station
from multipoint_ctrl.errors import InputError
from multipoint_ctrl.kinematics.robots import PANDA_Q_READY

EPS = np.finfo(float).eps


@pytest.fixture(scope="module")
def station(panda):
    return simulated_panda_station(DrakeLcm("memq://"), panda)


@pytest.mark.parametrize(
    "kwargs, match",
    [
        (dict(time_step=0.0), "time_step: expected a positive"),
        (dict(expire_sec=-0.1), "expire_sec: expected a positive"),
        (dict(damping=(1.0, 2.0)), r"damping: expected shape \(7,\), got \(2,\)"),
        (dict(q0=np.zeros(6)), r"q0: expected shape \(7,\), got \(6,\)"),
        (dict(low_pass_freq=0.0), "low_pass_freq: expected a positive"),
        (dict(on_invalid="ignore"), "on_invalid: expected 'exit' or 'hold', got 'ignore'"),
        (dict(control_mode="velocity"), "control_mode: expected 'torque' or 'status_only', got 'velocity'"),
        (dict(utime_start=-1), "utime_start: expected a whole number of microseconds >= 0, got -1"),
    ],
)
def test_station_checks_its_arguments(panda, kwargs, match):
    with pytest.raises(InputError, match=match):
        simulated_panda_station(DrakeLcm("memq://"), panda, **kwargs)


def test_station_refuses_another_arm(planar6):
    with pytest.raises(InputError, match="robot: expected the Panda's 7 joints, got 6"):
        simulated_panda_station(DrakeLcm("memq://"), planar6)


def test_before_any_command_the_driver_holds_with_gravity_and_damping(station, panda):
    driver = station.driver
    ctx = driver.CreateDefaultContext()
    v = np.linspace(-0.03, 0.03, 7)  # the filtered damping within the rate limit's 1 N m
    driver.GetInputPort("state").FixValue(ctx, np.concatenate([PANDA_Q_READY, v]))
    driver.GetInputPort("lcmt_panda_command").FixValue(ctx, AbstractValue.Make(lcmt_panda_command()))
    np.testing.assert_array_equal(driver.GetOutputPort("torque_commanded").Eval(ctx), np.zeros(7))  # tau_J_d
    # Drake's gravity (the station's own) against Pinocchio's, on the same URDF: a few rounding steps of |g|;
    # the damping through libfranka's 30 Hz filter against tau_J_d = 0
    g = panda.gravity(PANDA_Q_READY)
    measured = np.asarray(driver.GetOutputPort("torque_measured").Eval(ctx))
    tol = 100 * 7 * EPS * np.abs(g).max()
    alpha = 1e-3 / (1e-3 + 1.0 / (2.0 * np.pi * 30.0))
    np.testing.assert_allclose(measured, g - alpha * np.asarray(DRIVER_DAMPING) * v, rtol=0, atol=tol)


def test_state_handles_round_trip(station):
    ctx = station.diagram.CreateDefaultContext()
    q = PANDA_Q_READY + 0.1
    station.set_state(ctx, q, np.ones(7))
    np.testing.assert_array_equal(station.q(ctx), q)  # stored and read back
    plant_ctx = station.plant.GetMyContextFromRoot(ctx)
    v_of_joints = station.joint_map.v_index - station.plant.num_positions()  # state index -> velocity index
    np.testing.assert_array_equal(np.asarray(station.plant.GetVelocities(plant_ctx))[v_of_joints], np.ones(7))
    station.set_state(ctx, q)
    assert not np.asarray(station.plant.GetVelocities(plant_ctx)).any()  # v defaults to zero
    np.testing.assert_array_equal(station.q0, PANDA_Q_READY)
    with pytest.raises(InputError, match=r"q: expected shape \(7,\)"):
        station.set_state(ctx, np.zeros(3))


def test_external_torque_is_J_transpose_F(station, panda, rng):
    """A force and moment on a point of link 5: ``torque_external`` (Drake's convention; the status
    carries its negation) against ``J^T [f; m]`` with Pinocchio's Jacobian of an operational frame there."""
    plant = station.plant
    ctx = station.diagram.CreateDefaultContext()
    q = PANDA_Q_READY + rng.uniform(-0.3, 0.3, 7)
    station.set_state(ctx, q)
    p_BQ = np.array([0.02, -0.03, 0.05])
    f, m = np.array([3.0, -1.0, 2.0]), np.array([0.2, 0.1, -0.3])
    push = ExternallyAppliedSpatialForce()
    push.body_index = plant.GetBodyByName("panda_link5").index()
    push.p_BoBq_B = p_BQ
    push.F_Bq_W = SpatialForce(m, f)
    station.diagram.GetInputPort("applied_spatial_force").FixValue(ctx, [push])
    external = station.diagram.GetSubsystemByName("external_torque")
    tau = np.asarray(external.GetOutputPort("torque_external").Eval(external.GetMyContextFromRoot(ctx)))
    robot = panda.copy()
    fid = robot.add_point_frame("push", "panda_link5", p_BQ)
    robot.update(q)
    J = robot.frame_jacobian(fid)  # [v; w], LOCAL_WORLD_ALIGNED
    ref = J[:3].T @ f + J[3:].T @ m
    # two libraries, one chain of 5 transforms (|J| ~ 1 m): a few rounding steps of |J| |F| per term
    tol = 100 * EPS * np.abs(J).max() * (np.abs(f).sum() + np.abs(m).sum())
    np.testing.assert_allclose(tau, ref, rtol=0, atol=tol)
    # and the forces pass on to the plant unchanged
    forces = external.GetOutputPort("spatial_forces").Eval(external.GetMyContextFromRoot(ctx))
    assert len(forces) == 1 and forces[0].body_index == push.body_index
