"""FrankaTick and fr3_config without a robot: the FR3's defaults, the refusals, the step against tau_J_d."""

from __future__ import annotations

import warnings

import numpy as np
import pytest

import multipoint_ctrl as mpc
from multipoint_ctrl.apps import cli
from multipoint_ctrl.apps.nodes.points_file import load_points_file
from multipoint_ctrl.errors import InputError
from multipoint_ctrl.franka import FrankaTick, fr3_config
from multipoint_ctrl.franka.tick import PERIOD, TORQUE_STEP
from multipoint_ctrl.kinematics import robots

EXAMPLE = robots.urdf_dir().parent / "examples" / "fr3_points.toml"


@pytest.fixture(scope="module")
def mp():
    return load_points_file(EXAMPLE).compliance()


def test_the_fr3_defaults():
    cfg = fr3_config()
    assert cfg.gains == "desired" and cfg.period == PERIOD and cfg.torque_limit == "urdf"
    assert cfg.torque_rate_limit == pytest.approx(TORQUE_STEP / PERIOD) and cfg.energy_tank is not None
    assert not cfg.gravity_compensation
    assert fr3_config({"damping": 3.0}).damping == 3.0


@pytest.mark.parametrize(
    "options, message",
    [
        ({"gravity_compensation": True}, "gravity_compensation: expected False on the FR3"),
        ({"period": 2e-3}, "period: expected libfranka's 0.001 s"),
        ({"torque_rate_limit": None}, "torque_rate_limit: expected a limit"),
    ],
)
def test_what_the_fr3_cannot_run_is_refused(options, message):
    with pytest.raises(InputError, match=message):
        fr3_config(options)


def test_a_gravity_term_is_refused_by_the_tick_too(mp):
    with pytest.raises(InputError, match="gravity_compensation"):
        FrankaTick(mp, robots.FR3_Q_READY, mpc.ControllerConfig(gravity_compensation=True, period=PERIOD))


def test_the_example_runs_at_1_khz_without_a_warning(mp):
    pf = load_points_file(EXAMPLE)
    assert pf.robot == "fr3"
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        tick = FrankaTick(mp, robots.FR3_Q_READY, fr3_config(pf.controller))
    assert tick.law.sampled_radius is not None and tick.law.sampled_radius < 1.0


def test_each_step_is_within_0999_n_m_of_the_applied_torque(mp, rng):
    """The law's torque is reached in steps of at most 0.999 N m from tau_J_d, whatever the tick sent before."""
    tick = FrankaTick(mp, robots.FR3_Q_READY)
    q = robots.FR3_Q_READY + 0.2 * rng.standard_normal(7)
    applied = 3.0 * rng.standard_normal(7)  # the robot's tau_J_d, not the tick's last command
    for _ in range(60):
        tau = tick(q, np.zeros(7), applied)
        assert np.abs(tau - applied).max() <= TORQUE_STEP * (1 + 1e-12)
        applied = tau
    law = -mp.solve(robots.FR3_Q_READY).K_joint @ (q - robots.FR3_Q_READY)
    np.testing.assert_allclose(tau, np.clip(law, -mp.effort_limits, mp.effort_limits), rtol=0, atol=1e-9)


def test_bad_readings_give_finite_torques(mp):
    tick = FrankaTick(mp, robots.FR3_Q_READY)
    q = robots.FR3_Q_READY + 0.01
    tau = tick(q, np.zeros(7), np.zeros(7))
    for bad_q, bad_dq, bad_tau in (
        (np.full(7, np.nan), np.zeros(7), tau),
        (q, np.full(7, np.inf), tau),
        (q, np.zeros(7), np.full(7, np.nan)),
    ):
        out = tick(bad_q, bad_dq, bad_tau)
        assert np.isfinite(out).all() and np.abs(out - tau).max() <= TORQUE_STEP + 1e-12
    assert tick.counts["fault_count"] == 2


def test_the_command_refuses_a_points_file_of_another_robot(tmp_path, capsys):
    path = tmp_path / "panda.toml"
    path.write_text(
        'robot = "panda"\n[[points]]\nname = "hand"\nframe = "panda_hand"\ncompliance = [0.002]\naxes = ["x"]\n'
    )
    assert cli.main(["franka", "--robot-ip", "127.0.0.1", "--points", str(path)]) == 2
    assert "robot: expected 'fr3' for the FR3 node, got 'panda'" in capsys.readouterr().err


def test_the_fr3_tick_takes_the_estimated_load(mp):
    from multipoint_ctrl.franka.tick import external_torque_of
    from multipoint_ctrl.kinematics.load import load_torque, loaded_gains

    tick = FrankaTick(mp, robots.FR3_Q_READY, fr3_config({"load": "estimated"}))
    W = np.zeros(mp.wrench_size)
    W[2] = -10.0  # 10 N down at the first point
    L = loaded_gains(mp, robots.FR3_Q_READY, W)
    tau_env = load_torque(mp, L.q_star, {mp.point_names[0]: W[:6]})
    # libfranka's tau_ext_hat_filtered is the torque the robot exerts: the negation of the environment's
    ext = external_torque_of(-tau_env)
    np.testing.assert_array_equal(ext, tau_env)
    tau = None
    for _ in range(200):  # the rate limit (0.999 N m a tick) lets the torque reach the law's
        tau = tick(L.q_star, np.zeros(7), tick.memory.torque.copy(), ext)
    np.testing.assert_allclose(tau + tau_env, 0.0, atol=1e-6)  # at rest at the loaded equilibrium


def test_the_fr3_node_refuses_a_port_load_before_connecting(mp):
    from multipoint_ctrl.franka.node import run_fr3

    said = []
    with pytest.raises(InputError, match="config.load: expected None or 'estimated' on the FR3 node"):
        run_fr3("192.0.2.1", mp, config=fr3_config({"load": "port"}), say=said.append)
    assert said == []  # it did not try to connect


def test_contact_points_run_in_the_tick_on_the_measured_torque(collision_panda, pressed_link6):
    from multipoint_ctrl.kinematics.contact_points import ContactPoints

    end = mpc.CompliancePoint("end", frame="panda_hand_tcp", axes="translation", compliance=[0.002] * 3)
    spec = ContactPoints(
        normal_compliance=0.002,
        tangent_compliance=0.001,
        weight=10.0,
        collision_urdf=str(robots.urdf_path("panda").with_name("panda_collision.urdf")),
        fade_ticks=20,
    )
    mp = mpc.MultiPointCompliance(collision_panda, [end, spec], null_compliance=0.01)
    q_c = robots.PANDA_Q_READY
    with pytest.raises(InputError, match="gains: expected 'measured'"):
        FrankaTick(mp, q_c)  # the FR3's default gains are solved at the desired configuration
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        tick = FrankaTick(mp, q_c, fr3_config({"gains": "measured", "energy_tank": 5.0}))
    q = q_c + 0.03
    link, p_W, _, tau_ext = pressed_link6(mp, q)
    g = collision_panda.gravity(q)
    # at rest against a push: the robot's measured torque tau_J = g(q) - tau_ext; then without tau_J,
    # the tick takes tau_J_d + g(q): the same reading when tau_J_d is what the motors add to gravity
    for k in range(120):
        tick(q, np.zeros(7), -tau_ext, tau_J=None if k % 2 else g - tau_ext)
    sensor = tick.contact_sensors[0]
    np.testing.assert_allclose(sensor.residual, tau_ext, atol=1e-6 * np.abs(tau_ext).max())
    assert sensor.estimate.located and sensor.estimate.frame == link
    assert np.linalg.norm(sensor.estimate.p_W - p_W) < 0.01
    assert sensor.source.state == "contact" and sensor.source.alpha == 1.0
