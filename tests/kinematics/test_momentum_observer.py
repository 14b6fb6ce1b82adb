"""MomentumObserver: against Drake's external generalized force in a closed loop, against the
integration error on a free arm, and its validation and fault handling."""

from __future__ import annotations

import math
import warnings

import numpy as np
import pinocchio as pin
import pytest
from drake_box_contact import run_box_contact
from pydrake.multibody.math import SpatialForce
from pydrake.multibody.plant import ExternallyAppliedSpatialForce, MultibodyPlant
from pydrake.multibody.tree import JacobianWrtVariable
from pydrake.systems.analysis import Simulator

from multipoint_ctrl import InputError, ShapeError
from multipoint_ctrl.drake.plant import JointMap, add_arm_plant
from multipoint_ctrl.kinematics import robots
from multipoint_ctrl.kinematics.momentum_observer import MomentumObserver

T = 1e-3  # 1 kHz
#: 5 % within 20 ms: continuous time needs e^{-20 ms K} <= 0.05, K >= 3 / 0.02 = 150 /s; the
#: backward-Euler observer at 1 kHz needs (1 + T K)^{-20} <= 0.05, K >= 162 /s. 250 /s leaves room
#: for the arm's motion during the step: (1 + 0.25)^{-20} = 1.2 %.
GAIN = 250.0
PANDA_KP = np.full(7, 100.0)
PANDA_KD = np.array([10.0, 10.0, 10.0, 10.0, 3.0, 3.0, 1.0])
WAVE = 2 * np.pi * np.array([0.7, 1.1, 1.3, 0.9, 1.7, 2.1, 2.3])  # [rad/s], set-point motion


@pytest.fixture(scope="module")
def panda() -> object:
    return robots.load("panda")


# ------------------------------------------------------------------ against Drake, closed loop
def run_drake_step(robot, body_name, p_BQ, F_W, t_on=0.3, t_end=0.6):
    """A continuous Drake plant of the same URDF, held by PD + gravity at 1 kHz (zero-order hold), a
    moving set-point, and a force ``F_W`` [N] at ``p_BQ`` [m] on ``body_name`` from ``t_on`` [s].

    Returns times, the observer's r and the truth J_Q^T F (Drake's Jacobian), each per tick.
    """
    plant = MultibodyPlant(0.0)
    with warnings.catch_warnings():  # the URDF's joint damping is left out (Pinocchio has none): a notice
        warnings.simplefilter("ignore")
        add_arm_plant(plant, robot, visuals=False)
    plant.Finalize()
    assert JointMap.from_plant(plant, robot).identity
    ctx = plant.CreateDefaultContext()
    q0 = robots.PANDA_Q_READY.copy()
    plant.SetPositions(ctx, q0)
    body = plant.GetBodyByName(body_name)
    sim = Simulator(plant, ctx)
    sim.get_mutable_integrator().set_target_accuracy(1e-9)
    obs = MomentumObserver(robot, GAIN, period=T)

    def applied(force):
        f = ExternallyAppliedSpatialForce()
        f.body_index, f.p_BoBq_B, f.F_Bq_W = body.index(), p_BQ, SpatialForce(np.zeros(3), force)
        return [f]

    u, F_prev = np.zeros(7), np.zeros(3)
    ts, rs, truths = [], [], []
    for k in range(round(t_end / T)):
        q, v = plant.GetPositions(ctx), plant.GetVelocities(ctx)
        r = obs.update(q, v, u)  # u: the torque held over the period that ends now
        J = plant.CalcJacobianTranslationalVelocity(
            ctx, JacobianWrtVariable.kV, body.body_frame(), p_BQ, plant.world_frame(), plant.world_frame()
        )
        ts.append(k * T)
        rs.append(r)
        truths.append(J.T @ F_prev)  # the force applied over the period that ends now
        q_set = q0 + 0.1 * np.sin(WAVE * k * T)
        u = -plant.CalcGravityGeneralizedForces(ctx) + PANDA_KP * (q_set - q) - PANDA_KD * v
        F_prev = F_W if k * T >= t_on - 1e-12 else np.zeros(3)
        plant.get_actuation_input_port().FixValue(ctx, u)
        plant.get_applied_spatial_force_input_port().FixValue(ctx, applied(F_prev))
        sim.AdvanceTo((k + 1) * T)
    return np.array(ts), np.array(rs), np.array(truths)


@pytest.mark.parametrize(
    ("body_name", "p_BQ", "F_W"),
    [("panda_link5", (0.0, 0.05, -0.1), (10.0, -15.0, 20.0)), ("panda_link7", (0.05, 0.0, 0.05), (-12.0, 8.0, 0.0))],
)
def test_residual_tracks_a_step_of_external_force_within_20_ms(panda, body_name, p_BQ, F_W):
    t_on = 0.3
    ts, r, truth = run_drake_step(panda, body_name, np.array(p_BQ), np.array(F_W), t_on=t_on)
    err = np.abs(r - truth).max(axis=1)
    size = np.abs(truth[ts > t_on]).max()
    assert size > 1.0  # N m: a step worth tracking
    before = (ts > 0.01) & (ts <= t_on)
    assert np.abs(r[before]).max() < 1e-3 * size  # no force: r ~ 0 while the arm moves
    settled = np.nonzero(err > 0.05 * size)[0]
    delay = ts[settled[-1]] + T - t_on  # from the step to the last tick outside 5 %
    print(f"{body_name}: step {size:.3g} N m, 5 % after {1e3 * delay:.0f} ms, err after 20 ms "
          f"{err[ts >= t_on + 0.02].max() / size:.2%}")  # fmt: skip
    assert delay <= 0.020
    # the first-order response: e^{-K t} of the step, the discrete (1 + T K)^{-n}
    n = round(0.02 / T)
    assert err[ts >= t_on + 0.02].max() <= 0.05 * size
    assert err[ts >= t_on + 0.02].max() <= 1.5 * (1 + T * GAIN) ** -n * size


def test_residual_is_drakes_generalized_contact_force_through_the_observers_filter():
    """Real contact (drake_box_contact: Drake's discrete plant, the Panda's collision geometry
    striking a box, bouncing and resting on it). The residual is Drake's generalized contact force
    on the arm passed through the observer's own discrete first-order filter,
    ``r_k = (r_{k-1} + T K tau_c,k) / (1 + T K)``, impacts included; that filter tracks a step to
    1.2 % in 20 ms."""
    run = run_box_contact(GAIN)
    r, truth = run.r, run.tau_c
    ref, x = np.zeros_like(truth), np.zeros(7)
    for k in range(1, len(truth)):
        x = (x + T * GAIN * truth[k]) / (1 + T * GAIN)
        ref[k] = x
    first = int(np.argmax(np.abs(truth).max(axis=1) > 0))
    assert 0.3 / T < first < 1.0 / T and np.abs(truth).max() > 10.0  # N m: it strikes, late enough
    assert np.abs(r[:first]).max() < 1e-3  # no contact: r ~ 0 while the arm turns
    err = np.abs(r - ref).max()
    print(f"contact from {first * T:.3f} s, peak {np.abs(truth).max():.3g} N m: |r - filtered| <= {err:.2g} N m")
    assert err <= 1e-3 * np.abs(ref).max()
    assert np.abs(r[-1] - truth[-1]).max() <= 0.01 * np.abs(truth[-1]).max()  # at rest on the box


# ------------------------------------------------------------------ free arm: C^T v - g
def simulate_free(robot, ticks, sub=10):
    """The arm without external force under PD + gravity (zero-order hold at 1 kHz) tracking a
    set-point wave, integrated by RK4 on Pinocchio's ABA (``sub`` steps a tick).

    Returns r per tick, and per tick the largest |beta''| [N m/s^2] inside the period (beta =
    C^T v - g from second differences at the RK4 sub-steps; the held torque makes beta' jump at the
    ticks, so differences across ticks would not bound the trapezoid's error).
    """
    model, data = robot.model, robot.model.createData()
    h = T / sub
    q, v = robots.PANDA_Q_READY.copy(), np.zeros(robot.nv)
    obs = MomentumObserver(robot, GAIN, period=T)
    kp, kd = np.array([200, 200, 200, 200, 50, 50, 20.0]), np.array([20, 20, 20, 20, 3, 3, 1.0])
    tau = np.zeros(robot.nv)
    rs, b2, cc = [], [], []

    def beta(q, v):
        C = pin.computeCoriolisMatrix(model, data, q, v)
        cc.append(np.abs((C.T - C) @ v))
        return C.T @ v - pin.computeGeneralizedGravity(model, data, q)

    def rhs(q, v):
        return v, pin.aba(model, data, q, v, tau)

    for k in range(ticks):
        rs.append(obs.update(q, v, tau))
        q_set = robots.PANDA_Q_READY + 0.5 * np.sin(WAVE * k * T)
        tau = pin.computeGeneralizedGravity(model, data, q) + kp * (q_set - q) - kd * v
        betas = [beta(q, v)]
        for _ in range(sub):
            k1 = rhs(q, v)
            k2 = rhs(q + h / 2 * k1[0], v + h / 2 * k1[1])
            k3 = rhs(q + h / 2 * k2[0], v + h / 2 * k2[1])
            k4 = rhs(q + h * k3[0], v + h * k3[1])
            q = q + h / 6 * (k1[0] + 2 * k2[0] + 2 * k3[0] + k4[0])
            v = v + h / 6 * (k1[1] + 2 * k2[1] + 2 * k3[1] + k4[1])
            betas.append(beta(q, v))
        b2.append(np.abs(np.diff(betas, 2, axis=0)).max(axis=0) / h**2)
    return np.array(rs), np.array(b2), np.array(cc), v


def test_free_arm_residual_stays_within_the_trapezoid_error(panda):
    """No external force: r is the observer's integration error alone. The trapezoid on beta errs by
    ``T^3 / 12 |beta''|`` a tick; r low-passes that error rate with unit DC gain, so
    ``|r| <= T^2 / 12 max |beta''|``, up to how well the sub-steps sample beta''."""
    r, b2, cc, v = simulate_free(panda, 1500)
    assert np.abs(v).max() > 0.5  # rad/s: the arm moves
    bound = T**2 / 12 * b2.max(axis=0)
    assert np.all(np.abs(r).max(axis=0) <= 1.5 * bound + 1e-9), (np.abs(r).max(axis=0), bound)
    # the bound is tight enough to see a wrong C term: (C^T - C) v is far above it
    assert cc.max() > 20 * bound.max()


def test_mass_matrix_derivative_is_c_plus_c_transpose(panda, rng):
    """The identity the observer rests on, M' = C + C^T, by central differences of Pinocchio's CRBA."""
    model, data = panda.model, panda.model.createData()
    for _ in range(5):
        q = robots.PANDA_Q_READY + rng.uniform(-0.5, 0.5, 7)
        v = rng.uniform(-1.0, 1.0, 7)
        h = 1e-6

        def M(x):
            m = pin.crba(model, data, x)
            return np.triu(m) + np.triu(m, 1).T

        dM = (M(q + h * v) - M(q - h * v)) / (2 * h)
        C = pin.computeCoriolisMatrix(model, data, q, v)
        assert np.allclose(dM, C + C.T, atol=1e-7)


# ------------------------------------------------------------------ behaviour and validation
def test_first_reading_sets_p0_and_constant_external_torque_converges(panda):
    """At rest with tau = g - tau_ext held: r -> tau_ext as 1 - (1 + T K)^{-n} (the discrete step)."""
    obs = MomentumObserver(panda, GAIN)
    q, v = robots.PANDA_Q_READY, np.zeros(7)
    tau_ext = np.array([1.0, -2.0, 0.5, 1.5, -0.3, 0.2, 0.1])
    tau = panda.gravity(q) - tau_ext  # the arm stays at rest: tau + tau_ext = g
    assert np.array_equal(obs.update(q, v, tau), np.zeros(7))
    for n in range(1, 21):
        r = obs.update(q, v, tau)
        assert np.allclose(r, (1 - (1 + T * GAIN) ** -n) * tau_ext, atol=1e-9)
    obs.reset()
    assert not obs.started and np.array_equal(obs.update(q, v, tau), np.zeros(7))


def test_per_joint_gain(panda):
    gain = np.linspace(100.0, 400.0, 7)
    obs = MomentumObserver(panda, gain)
    q, v, tau_ext = robots.PANDA_Q_READY, np.zeros(7), np.ones(7)
    obs.update(q, v, panda.gravity(q) - tau_ext)
    r = obs.update(q, v, panda.gravity(q) - tau_ext)
    assert np.allclose(r, T * gain / (1 + T * gain))


def test_non_finite_reading_holds_the_estimate_and_says_so(panda):
    obs = MomentumObserver(panda, GAIN)
    q, v = robots.PANDA_Q_READY, np.zeros(7)
    tau = panda.gravity(q) - np.ones(7)
    for _ in range(10):
        r = obs.update(q, v, tau)
    bad_v = v.copy()
    bad_v[3] = math.nan
    held = obs.update(q, bad_v, tau)
    assert np.array_equal(held, r) and np.all(np.isfinite(held))
    assert obs.fault is not None and "v" in obs.fault and "1 NaN" in obs.fault
    assert obs.fault_count == 1
    bad_tau = tau.copy()
    bad_tau[0] = math.inf
    assert np.all(np.isfinite(obs.update(q, v, bad_tau)))
    assert "tau" in obs.fault and obs.fault_count == 2
    for _ in range(200):  # finite again: the gap is integrated, r recovers tau_ext
        r = obs.update(q, v, tau)
    assert obs.fault is None
    assert np.allclose(r, np.ones(7), atol=1e-6)


@pytest.mark.parametrize(
    ("kwargs", "error", "words"),
    [
        ({"gain": -1.0}, InputError, "gain: expected positive"),
        ({"gain": [1.0, 2.0]}, ShapeError, "gain: expected shape () or (7,)"),
        ({"gain": math.nan}, InputError, "gain"),
        ({"gain": "fast"}, InputError, "gain: expected an array of numbers"),
        ({"gain": 100.0, "period": 0.0}, InputError, "period: expected a positive"),
    ],
)
def test_validation(panda, kwargs, error, words):
    with pytest.raises(error, match=words.replace("(", r"\(").replace(")", r"\)")):
        MomentumObserver(panda, **kwargs)


def test_robot_must_be_a_robot_model():
    with pytest.raises(InputError, match="robot: expected a RobotModel, got str"):
        MomentumObserver("panda", 100.0)  # type: ignore[arg-type]


def test_misshapen_reading_is_an_error(panda):
    obs = MomentumObserver(panda, GAIN)
    with pytest.raises(ShapeError, match=r"v: expected shape \(7,\), got \(6,\)"):
        obs.update(robots.PANDA_Q_READY, np.zeros(6), np.zeros(7))


def test_momentum_is_mass_matrix_times_velocity(panda, rng):
    obs = MomentumObserver(panda, GAIN)
    for _ in range(3):
        q = robots.PANDA_Q_READY + rng.uniform(-0.5, 0.5, 7)
        v = rng.uniform(-1.0, 1.0, 7)
        assert np.allclose(obs.momentum(q, v), panda.mass_matrix(q) @ v, atol=1e-12)
