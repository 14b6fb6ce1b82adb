"""MultiPointComplianceController: ports, the law against numpy, Drake's JointStiffnessController,
the desired_state port, the cache entry, the fallback and constructor validation.

As Drake tests its controllers: a context, ``FixValue`` on the inputs, ``CalcOutput`` / ``Eval``,
compared with an independent numpy evaluation of ``tau = -K_j (q - q_c) - B_j v (+ g)``.
"""

from __future__ import annotations

import logging
import sys
from concurrent.futures import ThreadPoolExecutor

import numpy as np
import pytest
from pydrake.multibody.parsing import Parser
from pydrake.multibody.plant import MultibodyPlant
from pydrake.systems.controllers import JointStiffnessController

import multipoint_ctrl as mpc
from multipoint_ctrl import ControllerConfig
from multipoint_ctrl.control.tick import TickMemory
from multipoint_ctrl.drake import MultiPointComplianceController, add_arm_plant, urdf_for_drake
from multipoint_ctrl.drake.controller import DEFAULT_DAMPING
from multipoint_ctrl.errors import InputError, MultipointCtrlError
from multipoint_ctrl.kinematics.robots import PANDA_Q_READY

LOGGER = "multipoint_ctrl.drake.controller"


def arm_plant(robot) -> MultibodyPlant:
    plant = MultibodyPlant(0.0)
    add_arm_plant(plant, robot)
    plant.Finalize()
    return plant


def evaluate(ctrl, x, x_d=None) -> tuple[np.ndarray, dict]:
    """``(actuation, status)`` in a fresh context with the inputs fixed."""
    ctx = ctrl.CreateDefaultContext()
    ctrl.get_input_port_estimated_state().FixValue(ctx, x)
    if x_d is not None:
        ctrl.get_input_port_desired_state().FixValue(ctx, x_d)
    return ctrl.get_output_port_actuation().Eval(ctx).copy(), ctrl.status(ctx)


def output(ctrl, x, x_d=None) -> np.ndarray:
    return evaluate(ctrl, x, x_d)[0]


def random_states(rng, q_c, count, dq=0.3, dv=1.0):
    return [
        np.concatenate((q_c + rng.uniform(-dq, dq, q_c.size), rng.uniform(-dv, dv, q_c.size))) for _ in range(count)
    ]


def diagonal_stiffness_mp(robot, q_c, frame, axes, d, m_dep):
    """A MultiPointCompliance whose K_j at ``q_c`` is exactly ``diag(d)``.

    One point on ``frame``, whose Jacobian involves only the first ``m_dep`` joints, so that the row
    space of J is spanned by coordinate axes and invariant under any diagonal matrix. Asking for
    ``C* = J diag(d)^-1 J^T`` (the compliance that joint stiffness ``diag(d)`` gives the point) with
    the null-space compliance ``N = diag(d)^-1`` makes eq. (16) return ``C_j = diag(d)^-1``.
    """
    probe = mpc.MultiPointCompliance(
        robot, [mpc.CompliancePoint("p", frame, axes=axes, compliance=np.ones(6 if axes == "spatial" else 3))]
    )
    J = probe.jacobian(q_c)
    assert np.allclose(J[:, m_dep:], 0.0) and np.linalg.matrix_rank(J) == J.shape[0]
    C = J @ np.diag(1.0 / d) @ J.T
    pt = mpc.CompliancePoint("p", frame, axes=axes, compliance=0.5 * (C + C.T))
    return mpc.MultiPointCompliance(robot, [pt], null_compliance=np.diag(1.0 / d))


# ---------------------------------------------------------------------------------- ports


def test_ports_and_sizes(paper_mp, paper_q):
    ctrl = MultiPointComplianceController(paper_mp, paper_q)
    assert ctrl.get_input_port_estimated_state().get_name() == "estimated_state"
    assert ctrl.get_input_port_estimated_state().size() == 12
    assert ctrl.get_output_port_actuation().get_name() == "actuation"
    assert ctrl.get_output_port_actuation().size() == 6
    assert ctrl.num_input_ports() == 1
    with pytest.raises(InputError, match="desired_state_port"):
        ctrl.get_input_port_desired_state()
    ctrl2 = MultiPointComplianceController(paper_mp, paper_q, desired_state_port=True)
    assert ctrl2.get_input_port_desired_state().get_name() == "desired_state"
    assert ctrl2.get_input_port_desired_state().size() == 12
    assert "gains='desired'" in repr(ctrl)
    assert ctrl.get_output_port_status().get_name() == "status"
    assert ctrl.get_output_port_status().size() == len(mpc.drake.STATUS_FIELDS)


def test_default_damping_is_documented_constant(paper_mp, paper_q):
    ctrl = MultiPointComplianceController(paper_mp, paper_q)
    assert DEFAULT_DAMPING == 1.0
    np.testing.assert_array_equal(ctrl.damping_matrix, np.eye(6))


def test_actuator_order_equals_q_order_for_bundled_arms(planar6, planar7, panda):
    for robot in (planar6, planar7, panda):
        plant = arm_plant(robot)
        mp = mpc.MultiPointCompliance(
            robot, [mpc.CompliancePoint("e", robot.frame_names[-1], axes="translation", compliance=[1, 1, 1])]
        )
        q_c = 0.5 * (robot.q_lower + robot.q_upper) + 0.1  # within the limits (the planar arms: +-pi)
        ctrl_map = MultiPointComplianceController(mp, q_c, plant=plant).joint_map
        assert ctrl_map.identity, robot.name
        assert plant.num_positions() == robot.nq


# ---------------------------------------------------------------------------------- the law


@pytest.mark.parametrize("gains", ["measured", "fixed", "desired"])
@pytest.mark.parametrize("damping", [None, 2.5, "vector", "matrix"])
def test_output_matches_numpy_law(paper_mp, paper_q, rng, gains, damping):
    m = 6
    if damping == "vector":
        damping = rng.uniform(0.5, 2.0, m)
        B = np.diag(damping)
    elif damping == "matrix":
        A = rng.normal(size=(m, m))
        damping = A @ A.T + 0.1 * np.eye(m)
        B = damping
    else:
        B = (1.0 if damping is None else damping) * np.eye(m)
    ctrl = MultiPointComplianceController(paper_mp, paper_q, ControllerConfig(damping=damping, gains=gains))
    K_c = paper_mp.solve(paper_q).K_joint
    for x in random_states(rng, paper_q, 4):
        q, v = x[:m], x[m:]
        K = paper_mp.solve(q).K_joint if gains == "measured" else K_c
        np.testing.assert_allclose(output(ctrl, x), -K @ (q - paper_q) - B @ v, rtol=1e-12, atol=1e-12)


@pytest.mark.parametrize("gains", ["measured", "fixed", "desired"])
def test_damping_ratio_designs_modal_damping(paper_mp, paper_q, rng, gains):
    zeta = 0.7
    ctrl = MultiPointComplianceController(paper_mp, paper_q, ControllerConfig(gains=gains, damping_ratio=zeta))
    robot = paper_mp.robot
    for x in random_states(rng, paper_q, 3):
        q, v = x[:6], x[6:]
        q_gain = q if gains == "measured" else paper_q
        K = paper_mp.solve(q_gain).K_joint
        M = robot.mass_matrix(q_gain)
        B = mpc.modal_damping(K, M, zeta)
        # independent check of the design: every mode has ratio zeta
        lam, Phi = np.linalg.eig(np.linalg.solve(M, K))
        Phi = np.real(Phi)
        Bm = Phi.T @ B @ Phi
        Mm = Phi.T @ M @ Phi
        np.testing.assert_allclose(np.diag(Bm) / (2 * np.sqrt(np.real(lam)) * np.diag(Mm)), zeta, rtol=1e-6)
        np.testing.assert_allclose(output(ctrl, x), -K @ (q - paper_q) - B @ v, rtol=1e-10, atol=1e-10)


def test_gravity_compensation_adds_pinocchio_gravity(panda, rng):
    pt = mpc.CompliancePoint("hand", "panda_hand", axes="spatial", compliance=[0.01] * 3 + [0.1] * 3)
    mp = mpc.MultiPointCompliance(panda, [pt])
    ctrl = MultiPointComplianceController(
        mp, PANDA_Q_READY, ControllerConfig(gravity_compensation=True, damping=3.0, gains="measured")
    )
    for x in random_states(rng, PANDA_Q_READY, 3, dq=0.2):
        q, v = x[:7], x[7:]
        K = mp.solve(q).K_joint
        g = panda.gravity(q)
        assert np.linalg.norm(g) > 1.0  # the Panda has real gravity torques
        np.testing.assert_allclose(output(ctrl, x), -K @ (q - PANDA_Q_READY) - 3.0 * v + g, rtol=1e-10, atol=1e-10)


# ---------------------------------------------------------------------------------- vs Drake's controller


def test_fixed_diagonal_gains_equal_joint_stiffness_controller_planar(planar6, paper_q, rng):
    d = np.array([30.0, 20.0, 12.0, 8.0, 5.0, 3.0])
    kd = np.array([1.0, 0.9, 0.8, 0.7, 0.6, 0.5])
    mp = diagonal_stiffness_mp(planar6, paper_q, "link3", "planar", d, m_dep=3)
    ctrl0 = MultiPointComplianceController(mp, paper_q, ControllerConfig(gains="fixed", damping=kd))
    np.testing.assert_allclose(ctrl0.K_equilibrium, np.diag(d), atol=1e-9 * d.max())

    plant = arm_plant(planar6)
    ctrl = MultiPointComplianceController(mp, paper_q, ControllerConfig(gains="fixed", damping=kd), plant=plant)
    jsc = JointStiffnessController(plant, np.diag(ctrl.K_equilibrium).copy(), kd)
    jctx = jsc.CreateDefaultContext()
    jsc.get_input_port_desired_state().FixValue(jctx, np.concatenate((paper_q, np.zeros(6))))
    for x in random_states(rng, paper_q, 5, dq=0.5):
        jsc.get_input_port_estimated_state().FixValue(jctx, x)
        expected = jsc.get_output_port_actuation().Eval(jctx)
        np.testing.assert_allclose(output(ctrl, x), expected, rtol=1e-9, atol=1e-9)


def test_fixed_diagonal_gains_equal_joint_stiffness_controller_panda_with_gravity(panda, rng):
    """On the Panda, Drake's controller compensates Drake's gravity, ours Pinocchio's: they agree."""
    d = np.array([300.0, 250.0, 200.0, 150.0, 100.0, 60.0, 30.0])
    mp = diagonal_stiffness_mp(panda, PANDA_Q_READY, "panda_link6", "spatial", d, m_dep=6)
    plant = arm_plant(panda)
    ctrl = MultiPointComplianceController(
        mp, PANDA_Q_READY, ControllerConfig(gains="fixed", damping=2.0, gravity_compensation=True), plant=plant
    )
    np.testing.assert_allclose(ctrl.K_equilibrium, np.diag(d), atol=1e-8 * d.max())
    jsc = JointStiffnessController(plant, np.diag(ctrl.K_equilibrium).copy(), np.full(7, 2.0))
    jctx = jsc.CreateDefaultContext()
    jsc.get_input_port_desired_state().FixValue(jctx, np.concatenate((PANDA_Q_READY, np.zeros(7))))
    # v = 0: the URDF's joint damping (0.003 N m s/rad), which Drake models and Pinocchio does not,
    # is then zero; Drake's controller would cancel it.
    for x in random_states(rng, PANDA_Q_READY, 4, dq=0.3, dv=0.0):
        jsc.get_input_port_estimated_state().FixValue(jctx, x)
        expected = jsc.get_output_port_actuation().Eval(jctx)
        np.testing.assert_allclose(output(ctrl, x), expected, rtol=1e-8, atol=1e-8)


@pytest.mark.parametrize("kwargs", [dict(gains="fixed"), dict(gains="measured", damping_ratio=0.9)])
def test_plant_joint_map_reorders_actuators(planar6, paper_mp, paper_q, rng, kwargs):
    """A plant whose actuators come in reverse joint order: the actuation follows the plant."""
    import xml.etree.ElementTree as ET

    root = ET.fromstring(urdf_for_drake(planar6))
    for tr in root.findall("transmission"):
        root.remove(tr)
    plant = MultibodyPlant(0.0)
    (inst,) = Parser(plant).AddModelsFromString(ET.tostring(root, encoding="unicode"), "urdf")
    plant.WeldFrames(plant.world_frame(), plant.GetFrameByName("base_link", inst))
    for name in reversed(planar6.joint_names):
        plant.AddJointActuator(f"{name}_motor", plant.GetJointByName(name))
    plant.Finalize()
    ctrl = MultiPointComplianceController(paper_mp, paper_q, ControllerConfig(**kwargs), plant=plant)
    assert not ctrl.joint_map.identity
    plain = MultiPointComplianceController(paper_mp, paper_q, ControllerConfig(**kwargs))
    for x in random_states(rng, paper_q, 2):
        np.testing.assert_allclose(output(ctrl, x), output(plain, x)[::-1], rtol=1e-12, atol=1e-12)


# ---------------------------------------------------------------------------------- desired state


def test_desired_state_moves_the_equilibrium(paper_mp, paper_q, rng):
    ctrl = MultiPointComplianceController(
        paper_mp, paper_q, ControllerConfig(damping=1.5, gains="measured"), desired_state_port=True
    )
    for x, xd in zip(random_states(rng, paper_q, 3), random_states(rng, paper_q, 3, dq=0.1), strict=True):
        q, v, qd, vd = x[:6], x[6:], xd[:6], xd[6:]
        K = paper_mp.solve(q).K_joint
        np.testing.assert_allclose(output(ctrl, x, xd), -K @ (q - qd) - 1.5 * (v - vd), rtol=1e-12, atol=1e-12)
        # at the desired state the torque vanishes
        np.testing.assert_allclose(output(ctrl, xd, xd), 0.0, atol=1e-12)


def test_cache_entry_depends_on_estimated_state_only(paper_mp, paper_q, monkeypatch):
    calls = []
    stiffness = paper_mp.stiffness  # the controller's per-step solve (K_joint of solve(q))

    def counting_stiffness(q):
        calls.append(np.array(q))
        return stiffness(q)

    monkeypatch.setattr(paper_mp, "stiffness", counting_stiffness)
    ctrl = MultiPointComplianceController(
        paper_mp, paper_q, ControllerConfig(gains="measured"), desired_state_port=True
    )
    calls.clear()
    ctx = ctrl.CreateDefaultContext()
    x = np.concatenate((paper_q + 0.05, np.zeros(6)))
    ctrl.get_input_port_estimated_state().FixValue(ctx, x)
    port = ctrl.get_output_port_actuation()
    for k in range(3):  # a new equilibrium each time: the output changes, the solve is cached
        ctrl.get_input_port_desired_state().FixValue(ctx, np.concatenate((paper_q + 0.01 * k, np.zeros(6))))
        port.Eval(ctx)
    assert len(calls) == 1
    ctrl.get_input_port_estimated_state().FixValue(ctx, x + 0.01)
    port.Eval(ctx)
    assert len(calls) == 2


def test_fixed_gains_without_gravity_need_no_solve(paper_mp, paper_q, monkeypatch):
    ctrl = MultiPointComplianceController(paper_mp, paper_q, ControllerConfig(gains="fixed"))

    def fail(q):
        raise AssertionError("solve called per step")

    monkeypatch.setattr(paper_mp, "solve", fail)
    monkeypatch.setattr(paper_mp, "stiffness", fail)
    x = np.concatenate((paper_q + 0.1, np.ones(6)))
    np.testing.assert_allclose(output(ctrl, x), -ctrl.K_equilibrium @ np.full(6, 0.1) - np.ones(6), rtol=1e-12)


# ---------------------------------------------------------------------------------- threads


@pytest.mark.parametrize("kwargs", [dict(), dict(damping_ratio=1.0), dict(damping_ratio=1.0, desired_state_port=True)])
def test_one_controller_two_contexts_two_threads(paper_mp, paper_q, rng, kwargs):
    """One System, two Contexts with different states, CalcOutput from two threads: the torques are
    those of a single thread (a System keeps no per-evaluation state of its own)."""
    options = dict(kwargs)
    port = options.pop("desired_state_port", False)
    ctrl = MultiPointComplianceController(paper_mp, paper_q, ControllerConfig(**options), desired_state_port=port)
    states = [random_states(rng, paper_q, 20), random_states(rng, paper_q, 20)]
    x_d = np.concatenate((paper_q, np.zeros(6)))
    desired = x_d if kwargs.get("desired_state_port") else None
    expected = [[output(ctrl, x, desired) for x in xs] for xs in states]
    repeats = 40

    def run(k: int) -> list[np.ndarray]:
        ctx = ctrl.CreateDefaultContext()
        if desired is not None:
            ctrl.get_input_port_desired_state().FixValue(ctx, desired)
        fixed = ctrl.get_input_port_estimated_state().FixValue(ctx, states[k][0])
        out = ctrl.AllocateOutput()
        got = []
        for _ in range(repeats):
            for x in states[k]:
                fixed.GetMutableData().get_mutable_value().SetFromVector(x)
                ctrl.CalcOutput(ctx, out)
                got.append(out.get_vector_data(0).CopyToVector())
        return got

    interval = sys.getswitchinterval()
    sys.setswitchinterval(1e-6)  # switch threads as often as the interpreter allows
    try:
        with ThreadPoolExecutor(max_workers=2) as pool:
            results = list(pool.map(run, (0, 1)))
    finally:
        sys.setswitchinterval(interval)
    for k in (0, 1):
        wrong = sum(not np.array_equal(tau, expected[k][i % len(states[k])]) for i, tau in enumerate(results[k]))
        assert wrong == 0, f"thread {k}: {wrong} of {len(results[k])} torques differ from the single-threaded ones"
    assert evaluate(ctrl, states[0][0], desired)[1]["fallback"] == 0.0


# ---------------------------------------------------------------------------------- fallback


def test_singular_configuration_falls_back_to_equilibrium_gains(
    planar6, paper_end_point, paper_virtual_point, paper_q, caplog
):
    """The paper's Z = 0 (no null compliance): at the straight arm J loses rank and K_j does not exist."""
    mp = mpc.MultiPointCompliance(planar6, [paper_end_point, paper_virtual_point], null_compliance=None)
    q_straight = np.zeros(6)
    sol = mp.solve(q_straight)
    assert sol.K_joint is None and sol.rank < 6
    ctrl = MultiPointComplianceController(mp, paper_q, ControllerConfig(damping=2.0, gains="measured"))
    x = np.concatenate((q_straight, np.full(6, 0.1)))
    with caplog.at_level(logging.WARNING, logger=LOGGER):
        tau, status = evaluate(ctrl, x)
        tau2, status2 = evaluate(ctrl, np.concatenate((q_straight, np.full(6, -0.1))))  # same q, new state
    assert np.isfinite(tau).all() and np.isfinite(tau2).all()
    np.testing.assert_allclose(tau, -ctrl.K_equilibrium @ (q_straight - paper_q) - 2.0 * x[6:], rtol=1e-12)
    warnings = [r for r in caplog.records if r.name == LOGGER and r.levelno == logging.WARNING]
    assert len(warnings) == 1 and "K_joint" in warnings[0].getMessage()
    assert status["fallback"] == 1.0 and status2["fallback"] == 1.0 and status["fault"] == 0.0


@pytest.mark.parametrize(
    "kwargs",
    [
        dict(damping_ratio=0.8),
        dict(damping=1.5),
        dict(damping=np.full(6, 1.5)),
        dict(damping=1.5, gravity_compensation=True),
    ],
)
@pytest.mark.parametrize("failure", ["raises", "nan", "none"])
def test_failed_solve_gives_finite_torque_and_one_warning(paper_mp, paper_q, monkeypatch, caplog, failure, kwargs):
    """Gains solved at the measured state fall back to K_j(q_c), with or without modal damping."""
    ctrl = MultiPointComplianceController(paper_mp, paper_q, ControllerConfig(gains="measured", **kwargs))
    good = paper_mp.solve(paper_q)

    class Broken:
        K_joint = None if failure == "none" else np.full((6, 6), np.nan)
        K_joint_reason = "mocked"

    def broken_solve(q):
        if failure == "raises":
            raise np.linalg.LinAlgError("mocked SVD failure")
        return Broken()

    def broken_stiffness(q):  # the controller's per-step entry point; a broken one, not finite-or-None
        sol = broken_solve(q)
        return sol.K_joint, sol.K_joint_reason

    monkeypatch.setattr(paper_mp, "solve", broken_solve)
    monkeypatch.setattr(paper_mp, "stiffness", broken_stiffness)
    with caplog.at_level(logging.WARNING, logger=LOGGER):
        for k in range(3):
            tau, status = evaluate(ctrl, np.concatenate((paper_q + 0.01 * (k + 1), np.full(6, 0.2))))
            assert np.isfinite(tau).all() and status["fallback"] == 1.0
    g = paper_mp.robot.gravity(paper_q + 0.03) if kwargs.get("gravity_compensation") else 0.0
    np.testing.assert_allclose(
        tau, -good.K_joint @ np.full(6, 0.03) - ctrl.damping_matrix @ np.full(6, 0.2) + g, rtol=1e-10
    )
    assert len([r for r in caplog.records if r.name == LOGGER]) == 1


def test_non_finite_position_without_gravity_compensation_gives_zero_torque(paper_mp, paper_q, caplog):
    ctrl = MultiPointComplianceController(paper_mp, paper_q)
    x = np.concatenate((paper_q, np.zeros(6)))
    x[2] = np.nan
    with caplog.at_level(logging.WARNING, logger=LOGGER):
        tau, status = evaluate(ctrl, x)
    np.testing.assert_array_equal(tau, np.zeros(6))
    assert status["fault"] == 1.0
    assert any("non-finite position" in r.getMessage() for r in caplog.records)


# ---------------------------------------------------------------------------------- validation


@pytest.mark.parametrize(
    "kwargs, match",
    [
        (dict(q_equilibrium=np.zeros(5)), "q_equilibrium: expected shape"),
        (dict(q_equilibrium=[np.nan] * 6), "q_equilibrium: expected finite"),
        (dict(gains="sometimes"), "gains: expected one of 'desired', 'measured', 'fixed', got 'sometimes'"),
        (dict(damping=-1.0), "damping: expected a non-negative"),
        (dict(damping=np.ones(5)), r"damping: expected shape \(6,\)"),
        (dict(damping=-np.ones(6)), "damping: expected non-negative"),
        (dict(damping=np.triu(np.ones((6, 6)))), "damping: expected a symmetric"),
        (dict(damping=-np.eye(6)), "damping: expected a symmetric positive semidefinite"),
        (dict(damping=np.ones((2, 3, 3))), "damping: expected a number, a vector .* or a square matrix"),
        (dict(damping="lots"), "damping: expected .*numbers"),
        (dict(damping=1.0, damping_ratio=0.7), "damping, damping_ratio: expected at most one"),
        (dict(damping_ratio=0.0), "damping_ratio: expected a positive"),
        (dict(gravity_compensation="yes"), "gravity_compensation: expected True or False"),
        (dict(desired_state_port=1), "desired_state_port: expected True or False"),
        (dict(plant="plant"), "plant: expected a pydrake MultibodyPlant"),
    ],
)
def test_constructor_validation(paper_mp, paper_q, kwargs, match):
    """Each bad option is refused where it can be told: by ControllerConfig (what needs no arm) or
    when the controller is built (what does: lengths, q_equilibrium, the plant)."""
    kwargs = dict(kwargs)
    q = kwargs.pop("q_equilibrium", paper_q)
    options = {k: kwargs.pop(k) for k in list(kwargs) if k in ControllerConfig.fields()}
    with pytest.raises(InputError, match=match) as info:
        MultiPointComplianceController(paper_mp, q, ControllerConfig(**options), **kwargs)
    assert isinstance(info.value, (MultipointCtrlError, ValueError))


def test_constructor_rejects_non_mp_and_unfinalized_plant(paper_mp, paper_q, planar6):
    with pytest.raises(InputError, match="mp: expected a MultiPointCompliance, got ndarray"):
        MultiPointComplianceController(np.eye(6), paper_q)
    plant = MultibodyPlant(0.0)
    add_arm_plant(plant, planar6)
    with pytest.raises(InputError, match="plant: expected a finalized"):
        MultiPointComplianceController(paper_mp, paper_q, plant=plant)


def test_constructor_needs_stiffness_at_equilibrium(planar6, paper_end_point):
    mp = mpc.MultiPointCompliance(planar6, [paper_end_point], null_compliance=None)  # Z = 0, redundant: no K_j
    with pytest.raises(InputError, match="mp, q_equilibrium: expected a joint stiffness"):
        MultiPointComplianceController(mp, np.full(6, 0.3))


# ---------------------------------------------------------------------------------- one evaluation per state


def run_short(arm, q_c, port=False):
    """0.2 s of ``arm`` from 0.05 rad off ``q_c``: ``(context, steps, derivative evaluations)``."""
    from pydrake.systems.analysis import Simulator

    simulator = Simulator(arm.diagram)
    ctx = simulator.get_mutable_context()
    if port:
        arm.diagram.GetInputPort("desired_state").FixValue(ctx, np.concatenate((q_c, np.zeros(q_c.size))))
    arm.set_state(ctx, q_c + 0.05)
    simulator.Initialize()
    simulator.AdvanceTo(0.2)
    integrator = simulator.get_integrator()
    steps, derivatives = integrator.get_num_steps_taken(), integrator.get_num_derivative_evaluations()
    assert steps > 50
    return ctx, steps, derivatives


@pytest.mark.parametrize(
    "config, port",
    [
        (ControllerConfig(gains="measured"), False),
        (ControllerConfig(gains="measured", damping_ratio=1.0, torque_limit=50.0), False),
        (ControllerConfig(gravity_compensation=True), True),
    ],
    ids=["measured", "measured_limited", "desired_state"],
)
def test_the_law_runs_once_per_state_in_a_continuous_simulation(paper_mp, paper_q, config, port):
    """The actuation, the status and the per-step update read one cache entry: over a short run the
    law is evaluated once per derivative evaluation (each at a new state), not once more per step
    for the counts, and every step is counted."""

    from multipoint_ctrl.drake.simulation import build_diagram

    arm = build_diagram(paper_mp, paper_q, controller=config, desired_state_port=port)
    law = arm.controller.law
    calls = []
    evaluate = law.evaluate

    def counting(*args, **kwargs):
        calls.append(1)
        return evaluate(*args, **kwargs)

    law.evaluate = counting  # the tick's entry point, on this controller's own law
    ctx, steps, derivatives = run_short(arm, paper_q, port)
    assert len(calls) == derivatives  # (it was derivatives + steps: the per-step update evaluated again)
    status = arm.controller.status(ctx)
    assert status["ticks"] == steps
    # the status output and a second read of the actuation come from the same entry
    before = len(calls)
    sub = arm.controller.GetMyContextFromRoot(ctx)
    arm.controller.get_output_port_status().Eval(sub)
    arm.controller.get_output_port_actuation().Eval(sub)
    arm.controller.evaluation(sub)
    assert len(calls) - before <= 1


# ---------------------------------------------------------------------------------- the affine law


def affine_bound(ctrl, q, v) -> np.ndarray:
    """The rounding bound of ``G x + c`` against ``K (q_c - q) - B v``: two sums of 2m products each."""
    K, B, m = ctrl.K_equilibrium, ctrl.damping_matrix, q.size
    scale = np.abs(K) @ (np.abs(q) + np.abs(ctrl.q_equilibrium)) + np.abs(B) @ np.abs(v)
    return 4 * (2 * m + 1) * np.finfo(float).eps * scale


@pytest.mark.parametrize(
    "config",
    [
        ControllerConfig(),
        ControllerConfig(gains="fixed", damping=[1.0, 2.0, 3.0, 0.0, 0.5, 1.5]),
        ControllerConfig(damping_ratio=0.8),
        ControllerConfig(torque_limit=[20.0, 15.0, 10.0, 5.0, 5.0, 2.0]),
    ],
    ids=["default", "fixed_vector_damping", "damping_ratio", "torque_limit"],
)
def test_affine_law_equals_the_full_law(paper_mp, paper_q, rng, config):
    """Where the law is affine in the state the actuation computes ``G x + c`` itself: it is the law's
    own evaluation to rounding, and the controller keeps no cache entry for it."""
    ctrl = MultiPointComplianceController(paper_mp, paper_q, config)
    assert ctrl.get_cache_entry_evaluation() is None
    for x in random_states(rng, paper_q, 5, dq=0.5, dv=2.0):
        q, v = x[:6], x[6:]
        expected = ctrl.law.evaluate(q, v).torque
        np.testing.assert_array_less(np.abs(output(ctrl, x) - expected), affine_bound(ctrl, q, v))


def test_affine_law_with_gravity_and_a_reordered_plant(panda, rng):
    """The affine law in the ports' layout: actuators in a shifted joint order, gravity compensated."""
    import xml.etree.ElementTree as ET

    root = ET.fromstring(urdf_for_drake(panda))
    for tr in root.findall("transmission"):
        root.remove(tr)
    plant = MultibodyPlant(0.0)
    (inst,) = Parser(plant).AddModelsFromString(ET.tostring(root, encoding="unicode"), "urdf")
    plant.WeldFrames(plant.world_frame(), plant.GetBodyByName("panda_link0", inst).body_frame())
    order = np.roll(np.arange(7), 3)  # actuator k drives joint order[k] (not its own inverse)
    for i in order:
        name = panda.joint_names[i]
        plant.AddJointActuator(f"{name}_motor", plant.GetJointByName(name))
    plant.Finalize()
    hand = mpc.CompliancePoint("hand", "panda_hand", axes="translation", compliance=[1e-3] * 3)
    mp = mpc.MultiPointCompliance(panda, [hand], null_compliance=0.1)
    ctrl = MultiPointComplianceController(mp, PANDA_Q_READY, ControllerConfig(gravity_compensation=True), plant=plant)
    assert not ctrl.joint_map.identity and ctrl.get_cache_entry_evaluation() is None
    for x in random_states(rng, PANDA_Q_READY, 4):
        q, v = x[:7], x[7:]
        expected = ctrl.law.evaluate(q, v).torque
        bound = affine_bound(ctrl, q, v) + 8 * np.finfo(float).eps * np.abs(expected)
        np.testing.assert_array_less(np.abs(output(ctrl, x) - expected[order]), bound)


@pytest.mark.parametrize("gravity", [False, True])
def test_affine_law_holds_and_counts_a_non_finite_reading(panda, rng, gravity):
    """A non-finite reading: the affine law's result is not finite, so the full law's hold stands in
    (zero, or gravity at the last finite position), and the per-step update counts the fault."""
    from pydrake.systems.analysis import Simulator

    hand = mpc.CompliancePoint("hand", "panda_hand", axes="translation", compliance=[1e-3] * 3)
    mp = mpc.MultiPointCompliance(panda, [hand], null_compliance=0.1)
    ctrl = MultiPointComplianceController(mp, PANDA_Q_READY, ControllerConfig(gravity_compensation=gravity))
    simulator = Simulator(ctrl)
    ctx = simulator.get_mutable_context()
    port = ctrl.get_input_port_estimated_state()
    good = np.concatenate((PANDA_Q_READY + 0.1, np.zeros(7)))
    port.FixValue(ctx, good)
    simulator.AdvanceTo(0.01)  # no continuous state: one step, one count, the last finite q kept
    assert ctrl.status(ctx)["ticks"] == 1 and ctrl.status(ctx)["fault_count"] == 0
    for bad_entry in (3, 10):  # a position, then a velocity
        x = good.copy()
        x[bad_entry] = np.inf if bad_entry == 3 else np.nan
        port.FixValue(ctx, x)
        tau = ctrl.get_output_port_actuation().Eval(ctx)
        assert np.isfinite(tau).all()
        if bad_entry == 3:
            hold = panda.gravity(PANDA_Q_READY + 0.1) if gravity else np.zeros(7)
            np.testing.assert_allclose(tau, hold, rtol=8 * np.finfo(float).eps, atol=0)  # g(q) at the last finite q
        else:  # the damping of that joint drops out; the rest of the law stands
            v = np.zeros(7)
            np.testing.assert_array_less(
                np.abs(tau - ctrl.law.evaluate(x[:7], x[7:]).torque), affine_bound(ctrl, x[:7], v) + 1e-12
            )
        assert ctrl.status(ctx)["fault"] == 1.0
    simulator.AdvanceTo(0.02)
    status = ctrl.status(ctx)
    assert status["ticks"] == 2 and status["fault_count"] == 1


def test_affine_law_flags_and_counts_the_torque_limit(paper_mp, paper_q):
    """The affine law's clip: flagged in the status, counted once per step, as the full law does."""
    from pydrake.systems.analysis import Simulator

    limit = np.array([20.0, 15.0, 10.0, 5.0, 5.0, 2.0])
    ctrl = MultiPointComplianceController(paper_mp, paper_q, ControllerConfig(torque_limit=limit))
    simulator = Simulator(ctrl)
    ctx = simulator.get_mutable_context()
    x = np.concatenate((paper_q + 0.3, np.zeros(6)))
    ctrl.get_input_port_estimated_state().FixValue(ctx, x)
    full = ctrl.law.evaluate(x[:6], x[6:])
    assert full.flags == mpc.drake.controller.SATURATED  # the state is beyond the limit
    tau = ctrl.get_output_port_actuation().Eval(ctx)
    np.testing.assert_array_less(np.abs(tau - full.torque), affine_bound(ctrl, x[:6], x[6:]))
    assert np.all(np.abs(tau) <= limit) and np.any(np.abs(tau) == limit)
    simulator.AdvanceTo(0.01)
    status = ctrl.status(ctx)
    assert status["torque_saturated"] == 1.0 and status["saturation_count"] == 1 and status["ticks"] == 1
    ctrl.get_input_port_estimated_state().FixValue(ctx, np.concatenate((paper_q + 1e-4, np.zeros(6))))
    simulator.AdvanceTo(0.02)
    status = ctrl.status(ctx)
    assert status["torque_saturated"] == 0.0 and status["saturation_count"] == 1 and status["ticks"] == 2


def test_affine_law_runs_once_per_evaluation_in_a_simulation(paper_mp, paper_q, monkeypatch):
    """With gravity compensation the affine law asks the model for g(q) once per derivative
    evaluation (none more per step for the counts), and every step is counted."""

    from multipoint_ctrl.drake.simulation import build_diagram

    calls = []
    gravity = paper_mp.gravity

    def counting(q):
        calls.append(1)
        return gravity(q)

    arm = build_diagram(paper_mp, paper_q, controller=ControllerConfig(gravity_compensation=True))
    assert arm.controller.get_cache_entry_evaluation() is None
    monkeypatch.setattr(paper_mp, "gravity", counting)
    ctx, steps, derivatives = run_short(arm, paper_q)
    assert len(calls) == derivatives
    assert arm.controller.status(ctx)["ticks"] == steps


def test_the_memory_is_in_named_pieces(paper_mp, paper_q):
    """Sampled: every piece in one discrete group, read through a named view, written in place by the tick."""
    ctrl = MultiPointComplianceController(paper_mp, paper_q, ControllerConfig(period=1e-3, energy_tank=0.5))
    ctx = ctrl.CreateDefaultContext()
    assert ctx.num_discrete_state_groups() == 1 and ctx.num_abstract_states() == 0
    assert ctx.get_discrete_state(0).size() == sum(TickMemory.sizes(6).values())
    ctrl.get_input_port_estimated_state().FixValue(ctx, np.concatenate((paper_q + 0.01, np.zeros(6))))
    for _ in range(3):
        ctrl.force_tick(ctx)
    memory = ctrl.memory(ctx)
    assert memory.ticks == 3 and isinstance(memory.ticks, int) and isinstance(memory.flags, int)
    assert memory.counts == dict.fromkeys(mpc.drake.STATUS_FIELDS[6:11], 0)
    assert memory.tank_level == pytest.approx(0.5) and memory.gains.shape == (6, 6)
    np.testing.assert_array_equal(memory.torque, ctrl.get_output_port_actuation().Eval(ctx))
    np.testing.assert_array_equal(memory.last_q, paper_q + 0.01)
    with pytest.raises(InputError, match="period: expected None"):
        ctrl.evaluation(ctx)


def test_the_continuous_memory_keeps_no_flags(paper_mp, paper_q):
    """Continuous: the last finite position and the counts alone; the flags are the evaluation's."""
    from pydrake.systems.analysis import Simulator

    ctrl = MultiPointComplianceController(paper_mp, paper_q, ControllerConfig(gains="measured", torque_limit=1.0))
    simulator = Simulator(ctrl)
    ctx = simulator.get_mutable_context()
    assert ctx.num_discrete_state_groups() == 1 and ctx.get_discrete_state(0).size() == 6 + 6  # last q, counts
    port = ctrl.get_input_port_estimated_state()
    port.FixValue(ctx, np.concatenate((paper_q + 0.3, np.zeros(6))))  # beyond the 1 N m limit
    simulator.AdvanceTo(0.01)
    assert ctrl.memory(ctx).flags == mpc.drake.controller.SATURATED and ctrl.memory(ctx).ticks == 1
    port.FixValue(ctx, np.concatenate((paper_q, np.zeros(6))))  # at q_c: no torque to clip
    memory = ctrl.memory(ctx)
    assert memory.flags == 0 and memory.counts["saturation_count"] == 1
    np.testing.assert_array_equal(memory.last_q, paper_q + 0.3)
    with pytest.raises(InputError, match="period: expected a period"):
        ctrl.force_tick(ctx)


def test_the_sampled_tick_updates_with_a_discrete_plant_from_the_same_state(paper_mp, paper_q):
    """The tick is a discrete update, as Drake's discrete systems are: with a discrete plant of the
    same period both update at t from the state at t, so the plant's step at t applies the torque
    held before the tick (one tick of delay, as a real 1 kHz loop has). Made an unrestricted update
    (Drake runs those first), the plant would step with the torque just computed."""
    from pydrake.multibody.plant import AddMultibodyPlantSceneGraph
    from pydrake.systems.analysis import Simulator
    from pydrake.systems.framework import DiagramBuilder

    T = 1e-3

    def velocities(controlled: bool, until: float) -> np.ndarray:
        builder = DiagramBuilder()
        plant, _ = AddMultibodyPlantSceneGraph(builder, time_step=T)
        add_arm_plant(plant, paper_mp.robot)
        plant.Finalize()
        if controlled:
            ctrl = builder.AddSystem(MultiPointComplianceController(paper_mp, paper_q, ControllerConfig(period=T)))
            builder.Connect(plant.get_state_output_port(), ctrl.get_input_port_estimated_state())
            builder.Connect(ctrl.get_output_port_actuation(), plant.get_actuation_input_port())
        simulator = Simulator(builder.Build())
        pctx = plant.GetMyMutableContextFromRoot(simulator.get_mutable_context())
        if not controlled:
            plant.get_actuation_input_port().FixValue(pctx, np.zeros(6))  # the torque held at the start
        plant.SetPositions(pctx, paper_q + 0.05)
        simulator.AdvanceTo(until)
        return np.array(plant.GetVelocities(pctx))

    # the step at t = 0 applied the zero torque held then: the arm moved as the unforced one
    held, unforced = velocities(True, 0.5 * T), velocities(False, 0.5 * T)
    # (the same step of the same plant from the same state and torque: equal to its rounding)
    np.testing.assert_allclose(
        held, unforced, rtol=0, atol=1e3 * np.finfo(float).eps * max(1.0, np.abs(unforced).max())
    )
    # the step at t = T applied the first tick's torque, -K_j (q - q_c): 0.05 rad off, not small
    assert np.abs(velocities(True, 1.5 * T) - velocities(False, 1.5 * T)).max() > 1e-3


# ---------------------------------------------------------------------- equilibria the arm cannot hold


def panda_hand_mp(panda):
    hand = mpc.CompliancePoint("hand", "panda_hand", axes="translation", compliance=[1e-3] * 3)
    return mpc.MultiPointCompliance(panda, [hand], null_compliance=0.1)


def test_an_equilibrium_outside_the_joint_limits_is_refused(panda):
    q_c = PANDA_Q_READY.copy()
    q_c[3] = panda.q_lower[3] - 0.1  # joint 4 bent past its lower limit
    with pytest.raises(mpc.JointLimitError, match=r"^q_equilibrium: .*'panda_joint4' = .* beyond its lower limit"):
        MultiPointComplianceController(panda_hand_mp(panda), q_c)
    from multipoint_ctrl.drake import simulate

    with pytest.raises(mpc.JointLimitError, match="q_equilibrium"):
        simulate(panda_hand_mp(panda), q_c, 0.01)


def test_a_start_outside_the_joint_limits_is_noticed(panda, caplog):
    from multipoint_ctrl import notices
    from multipoint_ctrl.drake import simulate

    q0 = PANDA_Q_READY.copy()
    q0[3] = panda.q_lower[3] - 0.05
    notices.forget()
    with caplog.at_level(logging.WARNING, logger="multipoint_ctrl"):
        simulate(
            panda_hand_mp(panda), PANDA_Q_READY, 0.01, q0=q0, controller=ControllerConfig(gravity_compensation=True)
        )
    lines = [r.getMessage() for r in caplog.records if getattr(r, "notice", "") == "JointLimitNotice"]
    assert len(lines) == 1 and "q0 lies outside" in lines[0] and "'panda_joint4'" in lines[0], lines
    notices.forget()


def test_a_spatial_arm_simulated_without_gravity_compensation_is_noticed(panda, paper_mp, caplog):
    from multipoint_ctrl import notices
    from multipoint_ctrl.drake import simulate

    notices.forget()
    with caplog.at_level(logging.WARNING, logger="multipoint_ctrl"):
        simulate(panda_hand_mp(panda), PANDA_Q_READY, 0.01)  # the Panda sags
        simulate(panda_hand_mp(panda), PANDA_Q_READY, 0.01, controller=ControllerConfig(gravity_compensation=True))
        simulate(paper_mp, np.array([1.2, -0.8, 1.4, -0.6, -1.2, -1.0]), 0.01)  # the paper's arm: g = 0
    lines = [r.getMessage() for r in caplog.records if getattr(r, "notice", "") == "GravityOffNotice"]
    assert len(lines) == 1 and lines[0].startswith("panda: simulated under gravity"), lines
    notices.forget()
