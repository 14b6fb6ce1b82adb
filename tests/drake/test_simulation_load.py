"""The load-aware controller in Drake: the point_wrenches and external_torque inputs, simulate's wiring, bad inputs.

The closed loop's statics are measured in Drake's dynamics (the plant, its applied spatial force,
its integrator) against the quasi-static prediction: under the port's load ``F`` the arm settles at
the loaded equilibrium ``q*`` of :func:`~multipoint_ctrl.kinematics.load.loaded_gains`, and the
points' motion under ``F +- dF`` is ``C* dF``.
"""

from __future__ import annotations

import numpy as np
import pytest

import multipoint_ctrl as mpc
from multipoint_ctrl import ControllerConfig
from multipoint_ctrl.apps.scenarios import PAPER_Q_C, paper_points
from multipoint_ctrl.drake import Disturbance, MultiPointComplianceController, simulate
from multipoint_ctrl.errors import InputError, ShapeError
from multipoint_ctrl.kinematics import robots
from multipoint_ctrl.kinematics.load import loaded_gains

#: [s]: critically damped (damping_ratio=1), the slowest mode of the loaded arm decays within this
#: to far below the integrator's accuracy; the test checks the velocity to be sure.
SETTLE = 25.0


@pytest.fixture(scope="module")
def mp():
    return mpc.MultiPointCompliance(robots.load("planar_6link"), paper_points())


def stacked(newtons):
    W = np.zeros(12)
    W[1] = -newtons
    return W


def test_the_controller_takes_the_point_wrenches_and_stays_finite(mp):
    ctrl = MultiPointComplianceController(mp, PAPER_Q_C, ControllerConfig(load="port"))
    assert ctrl.get_input_port_point_wrenches().size() == 12
    assert ctrl.point_wrench_names()[:7] == ["end.fx", "end.fy", "end.fz", "end.tx", "end.ty", "end.tz", "v1.fx"]
    ctx = ctrl.CreateDefaultContext()
    q = np.array(PAPER_Q_C) + 0.02
    ctrl.get_input_port_estimated_state().FixValue(ctx, np.r_[q, np.zeros(6)])
    W = stacked(5.0)
    ctrl.get_input_port_point_wrenches().FixValue(ctx, W)
    L = loaded_gains(mp, PAPER_Q_C, W)
    tau = ctrl.get_output_port_actuation().Eval(ctx)
    np.testing.assert_allclose(tau, -L.K @ (q - L.q_star) - L.bias, rtol=1e-10, atol=1e-12)
    ctrl.get_input_port_point_wrenches().FixValue(ctx, np.full(12, np.nan))
    tau = ctrl.get_output_port_actuation().Eval(ctx)
    assert np.isfinite(tau).all()
    assert ctrl.status(ctx)["fault"] == 1.0
    with pytest.raises(InputError, match="config.load: expected 'port'"):
        MultiPointComplianceController(mp, PAPER_Q_C).get_input_port_point_wrenches()


@pytest.mark.parametrize(
    "wrenches, error, match",
    [
        ({"hand": [0, -5.0, 0, 0, 0, 0]}, InputError, "point_wrenches: expected names of the static points"),
        ({"end": [0, -5.0, 0]}, ShapeError, r"point_wrenches\['end'\]"),
        ({"end": [0, np.nan, 0, 0, 0, 0]}, InputError, r"point_wrenches\['end'\].*finite"),
        (np.zeros(6), ShapeError, "point_wrenches"),
    ],
)
def test_simulate_checks_the_point_wrenches(mp, wrenches, error, match):
    with pytest.raises(error, match=match):
        simulate(mp, PAPER_Q_C, 0.01, controller=ControllerConfig(load="port"), point_wrenches=wrenches)


def test_simulate_asks_for_the_wrenches_of_a_port_and_refuses_them_without(mp):
    with pytest.raises(InputError, match="point_wrenches: expected the held wrenches"):
        simulate(mp, PAPER_Q_C, 0.01, controller=ControllerConfig(load="port"))
    with pytest.raises(InputError, match="point_wrenches: expected None unless"):
        simulate(mp, PAPER_Q_C, 0.01, point_wrenches={"end": np.zeros(6)})


def settled(mp, cfg, newtons_port, newtons_arm, q0, **kwargs):
    d = Disturbance.at_point(mp, "end", [0.0, -newtons_arm, 0.0])
    res = simulate(mp, PAPER_Q_C, SETTLE, d, controller=cfg, q0=q0, sample_dt=0.5, accuracy=1e-8, **kwargs)
    assert np.abs(res.v[-1]).max() < 1e-7  # settled
    assert np.isfinite(res.tau).all()
    return res


def test_closed_loop_tangent_compliance_is_c_star_under_5_n(mp):
    F, dF = 5.0, 0.1
    cfg = ControllerConfig(load="port", damping_ratio=1.0)
    L = loaded_gains(mp, PAPER_Q_C, stacked(F))
    port = {"end": stacked(F)[:6]}
    at = settled(mp, cfg, F, F, L.q_star, point_wrenches=port)
    np.testing.assert_allclose(at.q[-1], L.q_star, atol=1e-6)  # Drake settles where the law says
    plus = settled(mp, cfg, F, F + dF, L.q_star, point_wrenches=port)
    minus = settled(mp, cfg, F, F - dF, L.q_star, point_wrenches=port)
    # displacements from q_c in the points' task frames; their difference over 2 dF is the tangent
    col = np.concatenate([(plus.final[p] - minus.final[p]) / (-2 * dF) for p in mp.point_names])
    expected = mp.C_des[:, 1]  # the column of fy: 0.01 m/N along y at the end-point, 0 elsewhere
    # central difference: O(dF^2) = 4e-6 relative; the integrator at 1e-8 and the settling below that
    err = np.abs(col - expected).max() / 0.01
    print(f"Drake, 5 N: tangent column {np.round(col, 6)}, off C* by {err:.2e} of 0.01 m/N")
    assert err < 1e-3
    # the end-point's secant motion under F is C* F (the loaded path), the virtual point's nothing
    np.testing.assert_allclose(at.final["end"], [0.0, -0.01 * F, 0.0], atol=1e-5)
    np.testing.assert_allclose(at.final["v1"], 0.0, atol=1e-5)


def test_estimated_settles_at_the_secant_compliance_c_star_and_does_not_buckle(mp):
    # the estimate follows the whole load: the arm goes to the loaded equilibrium of F itself
    F = 10.0
    cfg = ControllerConfig(load="estimated", damping_ratio=1.0, period=1e-3, energy_tank=1.0)
    d = Disturbance.at_point(mp, "end", [0.0, -F, 0.0])
    res = simulate(mp, PAPER_Q_C, 15.0, d, controller=cfg, sample_dt=0.5)
    assert np.abs(res.v[-1]).max() < 1e-5 and np.isfinite(res.tau).all()
    np.testing.assert_allclose(res.final["end"], [0.0, -0.01 * F, 0.0], atol=1e-3)
    np.testing.assert_allclose(res.final["v1"], 0.0, atol=1e-3)
