"""The Drake controller with ContactPoints: the observer and localizer in its tick, the point's gains paid by the tank.

Ticks are forced (``force_tick``) on a context whose inputs are fixed: the
arm at rest at ``q`` (``v = 0``) with a measured joint torque ``g(q) - J_P^T f``, i.e. the torque of
an arm held still by its motors against a force ``f`` at a surface point ``P``. The momentum
observer's residual then tends to ``J_P^T f``; the localizer finds ``P``; the point appears, and
the tank's books are checked against ``1/2 e^T (K_end - K_start) e`` computed here.
"""

from __future__ import annotations

import numpy as np
import pytest

from multipoint_ctrl import CompliancePoint, ControllerConfig, MultiPointCompliance
from multipoint_ctrl.control.tank import EnergyTank
from multipoint_ctrl.drake import MultiPointComplianceController
from multipoint_ctrl.errors import InputError
from multipoint_ctrl.kinematics import robots
from multipoint_ctrl.kinematics.contact_points import ContactPoints
from multipoint_ctrl.kinematics.obstacles import normal_task_frame
from multipoint_ctrl.kinematics.robot_model import RobotModel

PANDA_COLLISION = robots.urdf_path("panda").with_name("panda_collision.urdf")
T = 1e-3
C_N, C_T = 0.002, 0.001  # [m/N] the contact point's compliance (normal, tangents)
FORCE = 20.0  # [N]


@pytest.fixture(scope="module")
def robot(collision_panda) -> RobotModel:
    return collision_panda


def contact_mp(robot: RobotModel, weight: float = 10.0) -> MultiPointCompliance:
    end = CompliancePoint("end", frame="panda_hand_tcp", axes="translation", compliance=[0.002] * 3)
    spec = ContactPoints(
        normal_compliance=C_N,
        tangent_compliance=C_T,
        weight=weight,
        torque_noise=0.1,
        collision_urdf=str(PANDA_COLLISION),
        contact_ticks=3,
        fade_ticks=20,
    )
    return MultiPointCompliance(robot, [end, spec], null_compliance=0.01)


def config(tank) -> ControllerConfig:
    return ControllerConfig(gains="measured", damping=2.0, period=T, energy_tank=tank, gravity_compensation=True)


def test_contact_points_need_a_sampled_loop_measured_gains_and_a_tank(robot):
    mp = contact_mp(robot)
    q_c = robots.PANDA_Q_READY
    with pytest.raises(InputError, match="period"):
        MultiPointComplianceController(mp, q_c, ControllerConfig(gains="measured", energy_tank=1.0))
    with pytest.raises(InputError, match="gains: expected 'measured'"):
        MultiPointComplianceController(mp, q_c, ControllerConfig(period=T, energy_tank=1.0))
    with pytest.raises(InputError, match="energy_tank"):
        MultiPointComplianceController(mp, q_c, ControllerConfig(gains="measured", period=T))
    end = CompliancePoint("end", frame="panda_hand_tcp", axes="translation", compliance=[0.002] * 3)
    plain = MultiPointCompliance(robot, [end])
    ctrl = MultiPointComplianceController(plain, q_c, ControllerConfig(period=T))
    assert ctrl.contact_sensors == [] and ctrl.num_input_ports() == 1
    with pytest.raises(InputError, match="measured_torque"):
        ctrl.get_input_port_measured_torque()


def run_ticks(ctrl, q, tau_meas, ticks):
    ctx = ctrl.CreateDefaultContext()
    m = q.size
    ctrl.get_input_port_estimated_state().FixValue(ctx, np.concatenate([q, np.zeros(m)]))
    ctrl.get_input_port_measured_torque().FixValue(ctx, tau_meas)
    for _ in range(ticks):
        ctrl.force_tick(ctx)
    return ctx


def test_the_tick_locates_the_contact_and_the_tank_pays_for_the_point(robot, pressed_link6):
    q_c = robots.PANDA_Q_READY
    q = q_c + np.array([0.05, -0.04, 0.03, 0.05, -0.04, 0.05, 0.02])  # off the set-point: gain changes cost energy
    mp = contact_mp(robot)
    link, p_W, n_W, tau_ext = pressed_link6(mp, q)
    level0 = 5.0
    ctrl = MultiPointComplianceController(mp, q_c, config(EnergyTank(capacity=50.0, initial=level0)))
    g = robot.gravity(q)
    ctx = run_ticks(ctrl, q, g - tau_ext, 150)
    sensor = ctrl.contact_sensors[0]
    # the observer's residual is tau_ext through its first-order filter: 1 - (1 + T K_O)^-150 of it
    np.testing.assert_allclose(sensor.residual, tau_ext, atol=1e-6 * np.abs(tau_ext).max() + 1e-9)
    est = sensor.estimate
    assert est.located and est.frame == link
    assert np.linalg.norm(est.p_W - p_W) < 0.01
    src = sensor.source
    assert src.state == "contact" and src.alpha == 1.0
    memory = ctrl.memory(ctx)
    K_end, _ = mp.stiffness(q)
    np.testing.assert_allclose(memory.gains, K_end, rtol=1e-9, atol=1e-9)
    # the point's compliance is met at the located point, in its normal frame (eq. 14-16 at q)
    robot.update(q)
    J_c = robot.point_jacobian(robot.frame_id(link), est.p_W)[:3]
    R_WT = normal_task_frame(est.normal_W, np.array([0.0, 0.0, 1.0]))
    C_pt = R_WT.T @ J_c @ np.linalg.inv(memory.gains) @ J_c.T @ R_WT
    np.testing.assert_allclose(np.diag(C_pt), [C_T, C_N, C_T], rtol=0.02)
    # the books: no motion (v = 0, nothing dissipated), so the tank paid exactly the spring energy the
    # gains added, from K(q_c) (the first tick's gains in use) to K(q) with the point
    e = q - q_c
    K_c = ctrl.K_equilibrium
    assert memory.tank_level == pytest.approx(level0 - 0.5 * e @ (K_end - K_c) @ e, rel=1e-9, abs=1e-12)


def test_an_empty_tank_keeps_the_point_out_of_the_gains(robot, pressed_link6):
    q_c = robots.PANDA_Q_READY
    q = q_c + np.array([0.05, -0.04, 0.03, 0.05, -0.04, 0.05, 0.02])
    mp = contact_mp(robot)
    _, _, _, tau_ext = pressed_link6(mp, q)
    ctrl = MultiPointComplianceController(mp, q_c, config(EnergyTank(capacity=1.0, initial=0.0)))
    ctx = run_ticks(ctrl, q, robot.gravity(q) - tau_ext, 100)
    src = ctrl.contact_sensors[0].source
    assert src.state == "contact" and src.alpha > 0.5  # the point is there ...
    memory = ctrl.memory(ctx)
    K_end, _ = mp.stiffness(q)
    e = q - q_c
    # ... but only what the tank could pay reached the gains: the spring energy did not grow
    assert 0.5 * e @ memory.gains @ e <= 0.5 * e @ ctrl.K_equilibrium @ e + 1e-12
    assert not np.allclose(memory.gains, K_end)
    assert ctrl.status(ctx)["tank_limited_count"] > 0


def test_with_a_desired_state_port_the_point_still_reaches_the_gains(robot, pressed_link6):
    # the measured gains are then a cache entry of the state alone: a still arm (the same state every
    # tick) must not keep the gains of the tick before the point appeared
    q_c = robots.PANDA_Q_READY
    q = q_c + np.array([0.05, -0.04, 0.03, 0.05, -0.04, 0.05, 0.02])
    mp = contact_mp(robot)
    _, _, _, tau_ext = pressed_link6(mp, q)
    ctrl = MultiPointComplianceController(
        mp, q_c, config(EnergyTank(capacity=50.0, initial=5.0)), desired_state_port=True
    )
    ctx = ctrl.CreateDefaultContext()
    ctrl.get_input_port_desired_state().FixValue(ctx, np.concatenate([q_c, np.zeros(7)]))
    ctrl.get_input_port_estimated_state().FixValue(ctx, np.concatenate([q, np.zeros(7)]))
    ctrl.get_input_port_measured_torque().FixValue(ctx, robot.gravity(q) - tau_ext)
    for _ in range(150):
        ctrl.force_tick(ctx)
    assert ctrl.contact_sensors[0].source.alpha == 1.0
    K_end, _ = mp.stiffness(q)
    np.testing.assert_allclose(ctrl.memory(ctx).gains, K_end, rtol=1e-9, atol=1e-9)
