"""The controller on a real torque loop: no stall, sampled like continuous, limits kept, bad readings,
a plant that does not match, one System on many Contexts (drake/controller.py in closed loops)."""

from __future__ import annotations

import sys
import warnings
from concurrent.futures import ThreadPoolExecutor

import numpy as np
import pytest
from pydrake.multibody.parsing import Parser
from pydrake.multibody.plant import MultibodyPlant
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import BasicVector, DiagramBuilder, LeafSystem
from pydrake.systems.primitives import VectorLogSink

import multipoint_ctrl as mpc
from multipoint_ctrl import ControllerConfig
from multipoint_ctrl.apps.scenarios import PAPER_FORCE
from multipoint_ctrl.drake import Disturbance, MultiPointComplianceController, Pulse, Step, simulate, urdf_for_drake
from multipoint_ctrl.drake.plant import add_arm_plant
from multipoint_ctrl.errors import InputError
from multipoint_ctrl.kinematics.robots import PANDA_Q_READY


@pytest.fixture(scope="module")
def panda_mp(panda):
    hand = mpc.CompliancePoint("hand", "panda_hand", axes="spatial", compliance=[0.002] * 3 + [0.02] * 3)
    return mpc.MultiPointCompliance(panda, [hand], null_compliance=0.1)


def test_default_gains_do_not_stall_where_measured_gains_do(paper_mp, paper_q):
    """From the straight (singular) arm: K_j(q) loses stiffness along q - q_c, K_j(q_c) does not."""
    straight = np.zeros(6)
    default = simulate(paper_mp, paper_q, 100.0, q0=straight, sample_dt=0.5, controller=ControllerConfig(damping=1.0))
    measured = simulate(
        paper_mp, paper_q, 100.0, q0=straight, sample_dt=0.5, controller=ControllerConfig(damping=1.0, gains="measured")
    )
    assert default.meta["gains"] == "desired"
    assert np.abs(default.q[-1] - paper_q).max() < 1e-3
    assert np.abs(measured.q[-1] - paper_q).max() > 0.5  # the stall the default removes


@pytest.mark.parametrize("gains", ["desired", "measured"])
def test_sampled_1khz_is_close_to_continuous_on_the_paper_arm(paper_mp, paper_q, gains):
    push = Disturbance("tip", force=PAPER_FORCE, profile=Pulse(0.1, 0.1))
    runs = {
        period: simulate(
            paper_mp,
            paper_q,
            1.0,
            push,
            sample_dt=1e-3,
            controller=ControllerConfig(damping=1.0, gains=gains, period=period),
        )
        for period in (None, 1e-3)
    }
    for point in ("end", "v1"):
        cont, samp = runs[None].peak[point], runs[1e-3].peak[point]
        scale = np.abs(cont).max()
        assert np.abs(samp - cont).max() < 0.03 * scale, (point, cont, samp)
    assert runs[1e-3].meta["ticks"] == 1000  # t = 0, 1 ms, ..., 999 ms


def test_sampled_1khz_is_close_to_continuous_on_the_panda(panda_mp):
    push = Disturbance("panda_hand", force=(10.0, 0.0, 0.0), profile=Step(0.05, 0.3))
    cfg = ControllerConfig(damping=2.0, gravity_compensation=True)
    cont = simulate(panda_mp, PANDA_Q_READY, 0.6, push, sample_dt=1e-3, controller=cfg)
    samp = simulate(panda_mp, PANDA_Q_READY, 0.6, push, sample_dt=1e-3, controller=cfg.replace(period=1e-3))
    scale = np.abs(cont.displacements["hand"][:, :3]).max()
    assert scale > 5e-3  # the hand does move
    assert np.abs(samp.displacements["hand"] - cont.displacements["hand"]).max() < 0.03 * scale


def test_limits_are_never_exceeded_in_closed_loop(paper_mp, paper_q):
    limit, rate, period = 3.0, 200.0, 1e-3
    push = Disturbance("tip", force=PAPER_FORCE, profile=Pulse(0.1, 0.1))
    res = simulate(
        paper_mp,
        paper_q,
        1.0,
        push,
        sample_dt=period,
        controller=ControllerConfig(damping=1.0, period=period, torque_limit=limit, torque_rate_limit=rate),
    )
    tau = res.tau
    assert np.abs(tau).max() <= limit
    steps = np.abs(np.diff(tau, axis=0))
    assert steps.max() <= rate * period * (1.0 + 1e-12)
    assert res.meta["saturation_count"] > 0 and res.meta["rate_saturation_count"] > 0  # they did act


class VelocityFault(LeafSystem):
    """Passes a plant's state on, with joint ``joint``'s velocity NaN for ``t_on <= t < t_off``."""

    def __init__(self, n: int, index: int, t_on: float, t_off: float):
        super().__init__()
        self.index, self.window = index, (t_on, t_off)
        self.DeclareVectorInputPort("x", n)
        self.DeclareVectorOutputPort("x_faulty", n, self._calc, {self.all_sources_ticket()})

    def _calc(self, context, output: BasicVector) -> None:
        x = np.array(self.get_input_port(0).Eval(context))
        if self.window[0] <= context.get_time() < self.window[1]:
            x[self.index] = np.nan
        output.SetFromVector(x)


def test_the_sampled_loops_radius_says_where_the_closed_loop_diverges(paper_mp, paper_q):
    """The linearised sampled loop's spectral radius at q_c puts the paper arm's largest stable
    period near 10.2 ms (bench_sampling: stable at 8 ms, unstable at 16 ms). In closed loop, from
    0.01 rad off q_c: at 0.9 of it the arm settles, at 1.12 of it it does not, and the controller
    warns of the second only."""
    from multipoint_ctrl.control.sampling import largest_stable_period
    from multipoint_ctrl.errors import SampledLoopWarning

    law_B = np.eye(6)  # damping=1.0
    K = MultiPointComplianceController(paper_mp, paper_q).K_equilibrium
    T_star = largest_stable_period(K, law_B, paper_mp.robot.mass_matrix(paper_q), 0.032)
    assert 8e-3 < T_star < 16e-3
    runs = {}
    for factor in (0.9, 1.12):
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            T = factor * T_star
            res = simulate(
                paper_mp,
                paper_q,
                4.0,
                q0=paper_q + 0.01,
                sample_dt=T,
                controller=ControllerConfig(damping=1.0, period=T),
            )
        err = np.abs(res.q - paper_q).max(axis=1)
        runs[factor] = (err[-len(err) // 4 :].max(), [w for w in caught if issubclass(w.category, SampledLoopWarning)])
    assert runs[0.9][0] < 5e-3 and not runs[0.9][1]  # settled (the offset was 1e-2)
    assert runs[1.12][0] > 0.1 and "stable below about" in str(runs[1.12][1][0].message)


def test_a_rate_limited_stiff_wrist_diverges_without_a_tank_and_settles_with_one(panda):
    """Franka's 1 N m per tick against a stiff hand (2000 N/m, 200 N m/rad) on the light wrist: once
    a 10 N m twist makes the rate limit act, the held torque lags the law's, the wrist's mode gains
    energy every cycle and, without a tank, the arm winds up (joints tens of radians from q_c). With
    a tank, what the limits' deviation does on the arm is paid from it, and the gains drop where it
    cannot pay: the arm settles back to q_c."""
    hand = mpc.CompliancePoint("hand", "panda_hand", axes="spatial", compliance=[0.0005] * 3 + [0.005] * 3)
    mp = mpc.MultiPointCompliance(panda, [hand], null_compliance=0.1)
    twist = Disturbance("panda_hand", force=(80.0, 0.0, 0.0), torque=(0.0, 0.0, 10.0), profile=Step(0.05, 0.1))
    runs = {
        tank: simulate(
            mp,
            PANDA_Q_READY,
            1.5,
            twist,
            controller=ControllerConfig(
                damping=2.0,
                gravity_compensation=True,
                period=1e-3,
                torque_limit="urdf",
                torque_rate_limit=1000.0,
                energy_tank=tank,
            ),
        )
        for tank in (None, 1.0)
    }
    free, tanked = runs[None], runs[1.0]
    assert np.abs(free.q[-1] - PANDA_Q_READY).max() > 5.0  # wound up: the failure without a tank
    assert free.meta["rate_saturation_count"] > 1000  # the rate limit acted on most ticks
    assert np.abs(tanked.q[-1] - PANDA_Q_READY).max() < 0.02  # back at q_c within 1.35 s of the twist
    assert 0 < tanked.meta["tank_limited_count"] < 300 and tanked.meta["rate_saturation_count"] < 300


def test_a_nan_velocity_keeps_the_panda_hanging(panda_mp):
    """One joint's velocity reading goes NaN for half a second: gravity compensation and the spring
    stay, only that joint's damping drops; the hand stays within millimetres."""
    builder = DiagramBuilder()
    plant = builder.AddSystem(MultibodyPlant(1e-3))
    add_arm_plant(plant, panda_mp.robot)
    plant.Finalize()
    m = panda_mp.robot.nv
    ctrl = builder.AddSystem(
        MultiPointComplianceController(
            panda_mp, PANDA_Q_READY, ControllerConfig(damping=2.0, gravity_compensation=True, period=1e-3), plant=plant
        )
    )
    fault = builder.AddSystem(VelocityFault(2 * m, m + 3, 0.2, 0.7))
    builder.Connect(plant.get_state_output_port(), fault.get_input_port(0))
    builder.Connect(fault.get_output_port(0), ctrl.get_input_port_estimated_state())
    builder.Connect(ctrl.get_output_port_actuation(), plant.get_actuation_input_port())
    log = builder.AddSystem(VectorLogSink(2 * m, 1e-3))
    builder.Connect(plant.get_state_output_port(), log.get_input_port())
    diagram = builder.Build()
    sim = Simulator(diagram)
    ctx = sim.get_mutable_context()
    plant.SetPositions(plant.GetMyMutableContextFromRoot(ctx), PANDA_Q_READY)
    sim.AdvanceTo(1.0)
    qs = np.array(log.FindLog(ctx).data()).T[:, :m]
    assert np.isfinite(qs).all()
    hand = panda_mp.point_poses(PANDA_Q_READY)["hand"][1]
    drift = max(np.linalg.norm(panda_mp.point_poses(q)["hand"][1] - hand) for q in qs[::10])
    assert drift < 3e-3  # [m]
    status = ctrl.status(ctx)
    assert status["fault_count"] == pytest.approx(500, abs=2)  # every tick of the window counted


def test_a_floating_plant_is_refused(planar6, paper_mp, paper_q):
    plant = MultibodyPlant(0.0)
    Parser(plant).AddModelsFromString(urdf_for_drake(planar6), "urdf")  # the base left free
    plant.Finalize()
    with pytest.raises(InputError, match="(?i)floating|free|weld"):
        MultiPointComplianceController(paper_mp, paper_q, plant=plant)


class Ticker:
    """Ticks a sampled-mode controller in a context of its own, one state at a time."""

    def __init__(self, ctrl, x0):
        self.ctrl, self.ctx = ctrl, ctrl.CreateDefaultContext()
        self.fixed = ctrl.get_input_port_estimated_state().FixValue(self.ctx, x0)

    def __call__(self, x) -> np.ndarray:
        self.fixed.GetMutableData().get_mutable_value().SetFromVector(x)
        self.ctrl.force_tick(self.ctx)
        return np.array(self.ctrl.get_output_port_actuation().Eval(self.ctx))

    def status(self) -> dict:
        return self.ctrl.status(self.ctx)


def run_walk(ctrl, walk):
    tick = Ticker(ctrl, walk[0])
    return [tick(x) for x in walk], tick.status()


@pytest.mark.parametrize("threads", [False, True])
def test_one_controller_on_two_contexts_equals_two_controllers(paper_mp, paper_q, rng, threads):
    """Sampled mode with memory (tank, rate limit, measured gains): one System ticked in two Contexts,
    interleaved or from two threads, gives each Context what a controller of its own gives."""
    cfg = ControllerConfig(
        gains="measured", damping=0.5, period=1e-3, energy_tank=0.02, torque_limit=20.0, torque_rate_limit=2000.0
    )
    walks = []
    for _ in range(2):
        q = paper_q + np.cumsum(rng.normal(0, 0.01, (60, 6)), axis=0)
        walks.append([np.concatenate((qk, rng.normal(0, 0.3, 6))) for qk in q])
    expected = [run_walk(MultiPointComplianceController(paper_mp, paper_q, cfg), w) for w in walks]
    shared = MultiPointComplianceController(paper_mp, paper_q, cfg)
    if threads:
        interval = sys.getswitchinterval()
        sys.setswitchinterval(1e-6)  # switch threads as often as the interpreter allows
        try:
            with ThreadPoolExecutor(max_workers=2) as pool:
                got = list(pool.map(lambda w: run_walk(shared, w), walks))
        finally:
            sys.setswitchinterval(interval)
    else:  # two contexts, ticked in turn
        tickers = [Ticker(shared, w[0]) for w in walks]
        taus: list[list[np.ndarray]] = [[], []]
        for k in range(len(walks[0])):
            for i in (0, 1):
                taus[i].append(tickers[i](walks[i][k]))
        got = [(taus[i], tickers[i].status()) for i in (0, 1)]
    for (taus_i, status), (ref, ref_status) in zip(got, expected, strict=True):
        for a, b in zip(taus_i, ref, strict=True):
            np.testing.assert_array_equal(a, b)
        assert status == ref_status
    assert any(s["tank_limited_count"] + s["rate_saturation_count"] > 0 for _, s in expected)  # memory mattered
