"""The closed loop in Drake: plant building, disturbances, simulate / SimulationResult, the statics
of multi-point control and of its active-stiffness baseline, and Drake-vs-Pinocchio displacements.

Short Simulator runs only where the dynamics are the point. The statics runs are shared (module
scope): a held 0.5 N end-point force on the paper's six-link arm, critically damped (modal), settled.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from pydrake.multibody.plant import MultibodyPlant

import multipoint_ctrl as mpc
from multipoint_ctrl import ControllerConfig
from multipoint_ctrl.apps.scenarios import PAPER_Q_C, rot_z
from multipoint_ctrl.drake import (
    Disturbance,
    DisturbanceSource,
    MultiPointComplianceController,
    PointObserver,
    Pulse,
    SimulationResult,
    Step,
    active_stiffness,
    add_arm_plant,
    build_diagram,
    drake_frame,
    simulate,
)
from multipoint_ctrl.errors import FrameNotFound, InputError, UnknownOptionError
from multipoint_ctrl.kinematics import robots
from multipoint_ctrl.kinematics.robots import PANDA_Q_READY

C_END = np.diag([0.05, 0.01, 0.01])
F_HELD = 0.5 * np.array([-1.0, -1.0, 0.0]) / np.sqrt(2.0)  # 0.5 N, the paper's direction
SETTLE = 4.0  # [s]: the slowest mode (2.1 rad/s), critically damped, is within 0.3 % by then


def paper_mp() -> mpc.MultiPointCompliance:
    end = mpc.CompliancePoint("end", "tip", axes="planar", compliance=[0.05, 0.01, 0.01])
    v1 = mpc.CompliancePoint(
        "v1",
        "link3",
        offset=(0.1, 0.0, 0.0),
        axes="planar",
        compliance=[0.05, 0.01, 0.01],
        task_frame=rot_z(PAPER_Q_C[:3].sum()),
    )
    return mpc.MultiPointCompliance(robots.load("planar_6link"), [end, v1])


def plant_of(robot) -> MultibodyPlant:
    plant = MultibodyPlant(0.0)
    inst = add_arm_plant(plant, robot)
    plant.Finalize()
    return plant, inst


# ---------------------------------------------------------------------------------- profiles, disturbance


def test_profiles():
    s = Step(0.2, 0.5)
    assert [s(t) for t in (0.0, 0.2, 0.49, 0.5, 1.0)] == [0, 1, 1, 0, 0]
    assert s.breakpoints == (0.2, 0.5)
    held = Step(0.1, None)
    assert held.t_off == math.inf and held(1e6) == 1.0 and held.breakpoints == (0.1,)
    p = Pulse(0.1, 0.05)
    assert [p(t) for t in (0.099, 0.1, 0.149, 0.151)] == [0, 1, 1, 0]
    assert p.t_off == pytest.approx(0.15)
    with pytest.raises(InputError, match="t_off: expected a time after t_on"):
        Step(0.5, 0.2)
    with pytest.raises(InputError, match="t_on: expected a non-negative finite time"):
        Step(-1.0)
    with pytest.raises(InputError, match="duration: expected a positive"):
        Pulse(0.0, 0.0)


def test_disturbance_wrench_in_task_frame():
    R = rot_z(0.7)
    d = Disturbance("tip", (0.01, 0, 0), force=[1.0, 2.0, 0.0], torque=[0, 0, 0.5], R_WT=R, profile=Step(1.0))
    np.testing.assert_allclose(d.wrench_W(0.5), 0.0)
    np.testing.assert_allclose(d.wrench_W(1.5), np.concatenate((R @ [0, 0, 0.5], R @ [1.0, 2.0, 0.0])))
    ramp = Disturbance("tip", force=[1, 0, 0], profile=lambda t: min(t, 1.0))
    np.testing.assert_allclose(ramp.wrench_W(0.25)[3:], [0.25, 0, 0])
    assert ramp.breakpoints == ()


@pytest.mark.parametrize(
    "kwargs, match",
    [
        (dict(frame=""), "frame: expected a frame name"),
        (dict(frame="tip", force=[1, 2]), r"force: expected shape \(3,\)"),
        (dict(frame="tip", offset=[0, np.inf, 0]), "offset: expected finite"),
        (dict(frame="tip", R_WT=2 * np.eye(3)), "R_WT: expected a rotation matrix"),
        (dict(frame="tip", profile=3.0), "profile: expected Step, Pulse or a callable"),
        (dict(frame="tip", profile=lambda t: float("nan")), "profile: expected a finite scale"),
        (dict(frame="tip", profile=lambda t: 1 / 0), "profile: expected a callable t -> scale"),
    ],
)
def test_disturbance_validation(kwargs, match):
    with pytest.raises(InputError, match=match):
        Disturbance(**kwargs)


def test_disturbance_at_point_uses_the_point_task_frame():
    mp = paper_mp()
    d = Disturbance.at_point(mp, "v1", [0, 1, 0])
    np.testing.assert_allclose(d.R_WT, rot_z(PAPER_Q_C[:3].sum()))
    assert d.frame == "link3" and np.allclose(d.offset, [0.1, 0, 0])
    assert np.allclose(Disturbance.at_point(mp, "end", [1, 0, 0]).R_WT, np.eye(3))
    local = mpc.MultiPointCompliance(
        robots.load("planar_6link"),
        [mpc.CompliancePoint("e", "tip", axes="planar", compliance=[1, 1, 1], task_frame="local")],
    )
    with pytest.raises(InputError, match="q: expected the configuration"):
        Disturbance.at_point(local, "e", [1, 0, 0])
    np.testing.assert_allclose(
        Disturbance.at_point(local, "e", [1, 0, 0], q=PAPER_Q_C).R_WT, rot_z(PAPER_Q_C.sum()), atol=1e-12
    )


def test_disturbance_source_output(planar6):
    plant, inst = plant_of(planar6)
    d = Disturbance(
        "link3", (0.1, 0.0, 0.0), force=[0, 2.0, 0], torque=[0, 0, 0.3], R_WT=rot_z(0.5), profile=Pulse(0.1, 0.2)
    )
    src = DisturbanceSource(plant, d, inst)
    ctx = src.CreateDefaultContext()
    for t, s in ((0.0, 0.0), (0.15, 1.0), (0.31, 0.0)):
        ctx.SetTime(t)
        (f,) = src.get_output_port_spatial_forces().Eval(ctx)
        assert f.body_index == plant.GetBodyByName("link3").index()
        np.testing.assert_allclose(f.p_BoBq_B, [0.1, 0, 0])
        np.testing.assert_allclose(f.F_Bq_W.translational(), s * rot_z(0.5) @ [0, 2.0, 0], atol=1e-15)
        np.testing.assert_allclose(f.F_Bq_W.rotational(), [0, 0, s * 0.3], atol=1e-15)
        np.testing.assert_allclose(src.get_output_port_wrench().Eval(ctx), d.wrench_W(t))
    # a joint frame (Pinocchio's "joint3") is its child link's frame; unknown frames list Drake's
    assert drake_frame(plant, "joint3", inst).body().name() == "link3"
    with pytest.raises(FrameNotFound, match="disturbance.frame: expected one of"):
        DisturbanceSource(plant, Disturbance("link9"), inst)


def test_short_pulse_is_not_stepped_over():
    """A 5 ms pulse between 0.05 s samples still reaches the arm (the source declares its jumps)."""
    mp = paper_mp()
    d = Disturbance.at_point(mp, "end", [-20.0, 0.0, 0.0], profile=Pulse(0.112, 0.005))
    res = simulate(mp, PAPER_Q_C, 0.3, d, sample_dt=0.05, controller=ControllerConfig(gains="fixed"))
    assert np.all(res.force == 0.0)  # no sample falls in the pulse ...
    assert res.peak["end"][0] > 1e-3  # ... but the arm got the impulse of 0.1 N s


# ---------------------------------------------------------------------------------- plant and diagram


def test_build_diagram_planar(planar6):
    mp = paper_mp()
    arm = build_diagram(
        mp,
        PAPER_Q_C,
        disturbance=Disturbance("tip", force=[1, 0, 0]),
        sample_dt=0.01,
        desired_state_port=True,
        controller=ControllerConfig(gains="fixed"),
    )
    assert arm.plant.time_step() == 0.0 and arm.plant.num_positions() == 6
    assert arm.plant.num_actuated_dofs() == 6 and arm.joint_map.identity
    assert set(arm.loggers) == {"state", "actuation", "wrench"}
    assert arm.diagram.HasInputPort("desired_state")
    assert arm.plant.GetFrameByName("base_link").body().index() in {
        b.index() for b in arm.plant.GetBodiesWeldedTo(arm.plant.world_body())
    }
    with pytest.raises(InputError, match="time_step: expected a non-negative"):
        build_diagram(mp, PAPER_Q_C, time_step=-1.0)
    with pytest.raises(InputError, match="build_diagram: .*unknown keyword 'plant'"):  # it makes the plant
        build_diagram(mp, PAPER_Q_C, plant=arm.plant)


def test_panda_plant_welds_fingers_and_adds_actuators(panda):
    plant, inst = plant_of(panda)
    assert plant.num_positions() == 7 and plant.num_actuated_dofs() == 7  # the URDF has no transmissions
    assert plant.GetJointByName("panda_finger_joint1").num_positions() == 0
    assert plant.num_collision_geometries() == 0  # the .stl collision meshes are left out


def test_panda_holds_still_with_gravity_compensation(panda):
    """Pinocchio's g(q) cancels Drake's gravity in the loop: the arm stays at q_c."""
    mp = mpc.MultiPointCompliance(
        panda, [mpc.CompliancePoint("hand", "panda_hand", axes="spatial", compliance=[0.01] * 3 + [0.1] * 3)]
    )
    res = simulate(
        mp, PANDA_Q_READY, 0.3, sample_dt=0.05, controller=ControllerConfig(gravity_compensation=True, damping=5.0)
    )
    assert np.abs(res.q - PANDA_Q_READY).max() < 1e-5
    assert res.q.shape == (7, 7) and res.tau.shape == (7, 7)


def test_discrete_plant_runs():
    mp = paper_mp()
    d = Disturbance.at_point(mp, "end", F_HELD)
    res = simulate(mp, PAPER_Q_C, 0.2, d, time_step=1e-3, sample_dt=0.01, controller=ControllerConfig(gains="fixed"))
    assert len(res) == 21 and np.isfinite(res.q).all() and res.peak["end"][0] > 0


# ---------------------------------------------------------------------------------- results


def test_result_fields_save_and_load(tmp_path):
    mp = paper_mp()
    d = Disturbance.at_point(mp, "end", [-2.0, 0.0, 0.0], profile=Step(0.02, 0.12))
    res = simulate(mp, PAPER_Q_C, 0.2, d, sample_dt=0.01, controller=ControllerConfig(gains="fixed"))
    N = 21
    np.testing.assert_allclose(res.t, np.linspace(0.0, 0.2, N), atol=1e-12)
    assert res.q.shape == res.v.shape == res.tau.shape == (N, 6)
    assert res.force.shape == res.torque.shape == (N, 3)
    assert res.point_names == ["end", "v1"] and res.row_names["v1"] == ("x", "y", "rz")
    assert res.displacements["end"].shape == (N, 3) and res.point_positions["v1"].shape == (N, 3)
    np.testing.assert_allclose(res.force[(res.t >= 0.02) & (res.t < 0.12)], [[-2.0, 0, 0]] * 10)
    assert np.all(res.force[res.t >= 0.125] == 0)
    np.testing.assert_allclose(res.peak["end"], np.abs(res.displacements["end"]).max(axis=0))
    np.testing.assert_allclose(res.final["v1"], res.displacements["v1"][-1])
    np.testing.assert_allclose(res.q[0], PAPER_Q_C)
    # tau is the controller's law on the logged state (fixed gains, B = I)
    K = mp.solve(PAPER_Q_C).K_joint
    np.testing.assert_allclose(res.tau, -(res.q - PAPER_Q_C) @ K.T - res.v, rtol=1e-9, atol=1e-9)
    # the world positions: v1 at q_c is the middle of link 3
    th = np.cumsum(PAPER_Q_C)
    p_v1 = 0.2 * np.array([np.cos(th[:2]).sum(), np.sin(th[:2]).sum()]) + 0.1 * np.array([np.cos(th[2]), np.sin(th[2])])
    np.testing.assert_allclose(res.point_positions["v1"][0], [*p_v1, 0.0], atol=1e-12)
    assert res.meta["gains"] == "fixed" and res.meta["disturbance_profile"] == "Step"

    written = res.save(tmp_path / "run")
    assert [p.name for p in written] == ["run.npz", "run.csv"]
    back = SimulationResult.load(tmp_path / "run.npz")
    for name in ("t", "q", "v", "tau", "force", "torque", "q_equilibrium"):
        np.testing.assert_array_equal(getattr(back, name), getattr(res, name))
    for k in res.point_names:
        np.testing.assert_array_equal(back.displacements[k], res.displacements[k])
        np.testing.assert_array_equal(back.point_positions[k], res.point_positions[k])
    assert back.row_names == res.row_names and back.meta == res.meta and back.joint_names == res.joint_names
    table = np.genfromtxt(tmp_path / "run.csv", delimiter=",", names=True)
    assert table.shape == (N,)
    np.testing.assert_allclose(table["v1_dy"], res.displacements["v1"][:, 1], rtol=1e-15)
    np.testing.assert_allclose(table["tau_joint3"], res.tau[:, 2], rtol=1e-15)


def test_simulate_validation():
    mp = paper_mp()
    with pytest.raises(InputError, match="duration: expected a positive"):
        simulate(mp, PAPER_Q_C, 0.0)
    with pytest.raises(InputError, match="sample_dt: expected a positive"):
        simulate(mp, PAPER_Q_C, 0.1, sample_dt=-1)
    with pytest.raises(InputError, match="observe\\[0\\]: expected a CompliancePoint"):
        simulate(mp, PAPER_Q_C, 0.1, observe=["end"])
    with pytest.raises(InputError, match="simulate: .*unknown keyword 'desired_state_port'"):  # build_diagram has it
        simulate(mp, PAPER_Q_C, 0.1, desired_state_port=True)
    with pytest.raises(InputError, match="disturbance: expected a Disturbance"):
        simulate(mp, PAPER_Q_C, 0.1, disturbance=[1, 0, 0])
    with pytest.raises(InputError, match=r"q0: expected shape \(6,\)"):
        simulate(mp, PAPER_Q_C, 0.1, q0=np.zeros(3))


# ---------------------------------------------------------------------------------- baseline


def test_active_stiffness_is_the_end_point_alone():
    mp = paper_mp()
    base = active_stiffness(mp)
    assert base.point_names == ["end"] and base.points[0] is mp.points[0]
    assert base.null_compliance == mp.null_compliance
    # Salisbury's J^T K_e J, plus 1/n on the self-motion
    J0 = base.jacobian(PAPER_Q_C)
    sol = base.solve(PAPER_Q_C)
    P = np.linalg.pinv(J0) @ J0
    expected = J0.T @ np.linalg.inv(C_END) @ J0 + (np.eye(6) - P) / base.null_compliance
    np.testing.assert_allclose(sol.K_joint, expected, rtol=1e-8, atol=1e-8)
    assert active_stiffness(mp, null_compliance=0.5).null_compliance == 0.5
    with pytest.raises(InputError, match="name: expected one of the points"):
        active_stiffness(mp, "v9")
    # the baseline is built on the arm without the point frames, with the same joints
    assert mp.base_robot.nq == 6 and "mpc:end" not in mp.base_robot.frame_names
    assert not any(f.startswith("mpc:") for f in mp.base_robot.frame_names)
    assert mp.base_robot.joint_names == mp.robot.joint_names
    assert [f for f in base.robot.frame_names if f.startswith("mpc:")] == ["mpc:end"]
    # its K_j is that of the end-point alone on a freshly loaded arm
    fresh = mpc.MultiPointCompliance(robots.load("planar_6link"), [mp.points[0]], null_compliance=mp.null_compliance)
    for q in (PAPER_Q_C, PAPER_Q_C + 0.1):
        np.testing.assert_array_equal(base.solve(q).K_joint, fresh.solve(q).K_joint)
    # multipoint_ctrl.drake re-exports it
    assert active_stiffness is mpc.active_stiffness


def test_active_stiffness_of_panda():
    r = robots.load("panda")
    hand = mpc.CompliancePoint("hand", "panda_hand", axes="translation", compliance=[1, 1, 1])
    elbow = mpc.CompliancePoint("elbow", "panda_link4", axes="translation", compliance=[1, 1, 1])
    mp = mpc.MultiPointCompliance(r, [hand, elbow])
    base = active_stiffness(mp)
    assert base.robot.nq == 7 and base.robot.locked_joints == r.locked_joints
    assert base.point_names == ["hand"] and base.robot.joint_names == r.joint_names
    assert not any(f.startswith("mpc:") for f in mp.base_robot.frame_names)
    fresh = mpc.MultiPointCompliance(robots.load("panda"), [hand], null_compliance=mp.null_compliance)
    np.testing.assert_array_equal(base.solve(PANDA_Q_READY).K_joint, fresh.solve(PANDA_Q_READY).K_joint)


# ---------------------------------------------------------------------------------- statics (dynamics matter)


@pytest.fixture(scope="module")
def statics_runs():
    """Held +-0.5 N at the end-point, settled, for multi-point control and its baseline.

    Both controllers log both points (the baseline observes the full ``mp``). The measured
    compliance is the secant ``(d(+F) - d(-F)) / 2``, which cancels the quadratic geometric term:
    at 0.5 N joints 4-6 turn by up to 0.18 rad and a one-sided displacement differs from
    ``C*_e F`` by ~5 % from the geometry alone.
    """
    mp = paper_mp()
    base = active_stiffness(mp)
    runs = {}
    for label, ctrl in (("multi-point", mp), ("active stiffness", base)):
        for sign in (1, -1):
            d = Disturbance.at_point(mp, "end", sign * F_HELD)
            runs[label, sign] = simulate(
                ctrl,
                PAPER_Q_C,
                SETTLE,
                d,
                observe=mp,
                sample_dt=0.02,
                controller=ControllerConfig(damping_ratio=1.0, gains="measured"),
            )
    return mp, base, runs


def secant(runs, label, point):
    return (runs[label, 1].final[point] - runs[label, -1].final[point]) / 2.0


def test_runs_are_settled(statics_runs):
    _, _, runs = statics_runs
    for res in runs.values():
        assert np.abs(res.v[-1]).max() < 2e-3
        np.testing.assert_allclose(res.force[-1], res.meta["disturbance_force_T"], rtol=1e-12)


def test_multi_point_statics_end_compliance_and_still_virtual_point(statics_runs):
    mp, _, runs = statics_runs
    d_end = secant(runs, "multi-point", "end")
    expected = C_END @ F_HELD
    assert np.linalg.norm(d_end - expected) < 0.03 * np.linalg.norm(expected)
    assert abs(d_end[2]) < 0.03 * np.linalg.norm(expected) / 0.2  # no rotation (0.2 m: a link length)
    for sign in (1, -1):  # one-sided too: the virtual point does not move
        res = runs["multi-point", sign]
        assert np.linalg.norm(res.final["v1"][:2]) < 0.03 * np.linalg.norm(res.final["end"][:2])
        assert abs(res.final["v1"][2]) < 0.03 * np.linalg.norm(res.final["end"][:2]) / 0.2


def test_baseline_statics_virtual_point_moves_as_predicted(statics_runs):
    mp, base, runs = statics_runs
    J = mp.jacobian(PAPER_Q_C)
    C = J @ base.solve(PAPER_Q_C).C_joint @ J.T
    pred_v1 = C[3:, :3] @ F_HELD
    d_v1 = secant(runs, "active stiffness", "v1")
    assert np.linalg.norm(d_v1 - pred_v1) < 0.03 * np.linalg.norm(pred_v1)
    # the baseline meets C*_e as well; the virtual point is what differs
    d_end = secant(runs, "active stiffness", "end")
    assert np.linalg.norm(d_end - C_END @ F_HELD) < 0.03 * np.linalg.norm(C_END @ F_HELD)
    assert np.linalg.norm(d_v1[:2]) > 0.3 * np.linalg.norm(d_end[:2])


def test_drake_displacements_match_pinocchio(statics_runs):
    """Every logged displacement (Drake's CalcRelativeTransform) against mp.point_displacements."""
    mp, _, runs = statics_runs
    for res in runs.values():
        for k in range(0, len(res), 10):
            ref = mp.point_displacements(res.q[k], PAPER_Q_C)
            for name in ("end", "v1"):
                np.testing.assert_allclose(res.displacements[name][k], ref[name], atol=1e-12)
        # and positions agree with Pinocchio's frames
        poses = mp.point_poses(res.q[-1])
        for name in ("end", "v1"):
            np.testing.assert_allclose(res.point_positions[name][-1], poses[name][1], atol=1e-12)


def test_point_observer_local_and_callable_task_frames(planar6, rng):
    pts = [
        mpc.CompliancePoint(
            "a", "link4", offset=(0.05, 0.01, 0), axes="spatial", compliance=np.ones(6), task_frame="local"
        ),
        mpc.CompliancePoint("b", "joint5", axes=[0, 1, 5], compliance=[1, 1, 1], task_frame=lambda q: rot_z(q[0])),
    ]
    mp = mpc.MultiPointCompliance(planar6, pts)
    plant, inst = plant_of(planar6)
    from multipoint_ctrl.drake import JointMap

    obs = PointObserver(plant, pts, PAPER_Q_C, JointMap.from_plant(plant, planar6), inst)
    for _ in range(3):
        q = PAPER_Q_C + rng.uniform(-0.5, 0.5, 6)
        got = obs.displacements(q)
        ref = mp.point_displacements(q, PAPER_Q_C)
        for name in ("a", "b"):
            np.testing.assert_allclose(got[name], ref[name], atol=1e-12)


def test_build_diagram_passes_visuals_and_joint_damping_on(panda):
    from pydrake.geometry import Role

    hand = mpc.CompliancePoint("hand", "panda_hand", axes="translation", compliance=[0.002] * 3)
    mp = mpc.MultiPointCompliance(panda, [hand], null_compliance=0.1)
    kept = build_diagram(mp, PANDA_Q_READY, joint_damping="urdf")
    bare = build_diagram(mp, PANDA_Q_READY, visuals=False, joint_damping="zero")

    def damping(arm):
        return [arm.plant.GetJointByName(j).default_damping() for j in panda.joint_names]

    assert damping(kept) == pytest.approx([0.003] * 7) and damping(bare) == [0.0] * 7

    def illustration(arm):
        inspector = arm.scene_graph.model_inspector()
        return sum(len(inspector.GetGeometries(f, Role.kIllustration)) for f in inspector.GetAllFrameIds())

    assert illustration(kept) > 0 and illustration(bare) == 0


@pytest.mark.parametrize(
    "call",
    [
        lambda mp: simulate(mp, PAPER_Q_C, 1.0, dampng=1.0),
        lambda mp: build_diagram(mp, PAPER_Q_C, dampng=1.0),
        lambda mp: MultiPointComplianceController(mp, PAPER_Q_C, dampng=1.0),
    ],
    ids=["simulate", "build_diagram", "controller"],
)
def test_a_misspelt_option_names_the_closest_and_where_it_goes(call):
    with pytest.raises(
        UnknownOptionError,
        match=r"unknown keyword 'dampng'; did you mean the ControllerConfig field "
        r"'damping'\? pass (controller|config)=ControllerConfig\(damping=\.\.\.\)",
    ) as info:
        call(paper_mp())
    assert isinstance(info.value, TypeError) and info.value.closest == "damping"


def test_a_controller_option_passed_alone_says_to_put_it_in_the_config():
    mp = paper_mp()
    with pytest.raises(
        UnknownOptionError,
        match=r"simulate: expected controller options in one object, got "
        r"damping=\.\.\.; 'damping' is a ControllerConfig field: pass controller=ControllerConfig",
    ):
        simulate(mp, PAPER_Q_C, 1.0, damping=1.0)
    with pytest.raises(UnknownOptionError, match=r"'gains' is a ControllerConfig field: pass config=ControllerConfig"):
        MultiPointComplianceController(mp, PAPER_Q_C, gains="fixed")
    with pytest.raises(UnknownOptionError, match="did you mean 'sample_dt'"):
        simulate(mp, PAPER_Q_C, 1.0, sampl_dt=0.01)
    with pytest.raises(InputError, match=r"config: expected a ControllerConfig or None, got 2.0 \(float\)"):
        MultiPointComplianceController(mp, PAPER_Q_C, 2.0)  # the former positional damping
