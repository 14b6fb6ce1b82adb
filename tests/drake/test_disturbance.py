"""drake/disturbance.py: a callable profile is checked at every evaluation, not only at t = 0."""

from __future__ import annotations

import math

import numpy as np
import pytest

import multipoint_ctrl as mpc
from multipoint_ctrl.drake import Disturbance, simulate


def late_nan(t: float) -> float:
    return 1.0 if t < 0.05 else math.nan


@pytest.mark.parametrize(
    "profile, match",
    [
        (late_nan, r"^profile: expected a finite scale, got nan at t = 0\.0[5-9]"),
        (lambda t: 1.0 if t < 0.05 else "1", r"^profile\(t = 0\.0[5-9].* s\): expected a finite scale \(a number\)"),
        (lambda t: 1.0 if t < 0.05 else 1 / 0, r"^profile: expected a callable .* at t = 0\.0[5-9].*ZeroDivisionError"),
    ],
)
def test_profile_that_turns_bad_later_names_the_time(paper_mp, paper_q, profile, match):
    d = Disturbance("tip", force=[1.0, 0.0, 0.0], profile=profile)
    assert d.scale(0.0) == 1.0
    with pytest.raises(mpc.InputError, match=match):
        simulate(paper_mp, paper_q, 0.1, disturbance=d)


def test_profile_numbers_of_any_real_type(paper_mp):
    for value in (1, np.float32(0.5), np.array(0.25), np.int64(2)):
        assert Disturbance("tip", profile=lambda t, v=value: v).scale(0.3) == float(value)
    with pytest.raises(mpc.InputError, match=r"^profile\(t = 0\.0 s\): expected a finite scale"):
        Disturbance("tip", profile=lambda t: True)


def test_external_torque_is_the_joint_torque_of_the_applied_force(paper_mp, paper_q, rng):
    # Drake's generalized force of the disturbance against Pinocchio's J^T F at the same point
    from pydrake.multibody.plant import MultibodyPlant

    from multipoint_ctrl.drake.disturbance import DisturbanceSource, ExternalTorque
    from multipoint_ctrl.drake.plant import JointMap, add_arm_plant
    from multipoint_ctrl.kinematics.load import load_torque

    plant = MultibodyPlant(0.0)
    instance = add_arm_plant(plant, paper_mp.robot)
    plant.Finalize()
    force, torque = rng.normal(size=3) * 10, rng.normal(size=3)
    d = Disturbance.at_point(paper_mp, "end", force, torque)
    source = DisturbanceSource(plant, d, instance)
    truth = ExternalTorque(plant, JointMap.from_plant(plant, paper_mp.robot))
    q = paper_q + rng.uniform(-0.3, 0.3, 6)
    ctx, src_ctx = truth.CreateDefaultContext(), source.CreateDefaultContext()
    truth.get_input_port_state().FixValue(ctx, np.r_[q, np.zeros(6)])
    truth.get_input_port_spatial_forces().FixValue(ctx, source.get_output_port_spatial_forces().Eval(src_ctx))
    W = np.r_[d.R_WT @ d.force, d.R_WT @ d.torque]
    expected = load_torque(paper_mp, q, {"end": W})
    np.testing.assert_allclose(truth.get_output_port().Eval(ctx), expected, rtol=1e-10, atol=1e-12)
