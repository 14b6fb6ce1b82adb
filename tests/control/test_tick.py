"""The control tick (control/tick.py): gains modes, bad readings, limits, the tank, the memory."""

from __future__ import annotations

import numpy as np
import pytest

from multipoint_ctrl import ControllerConfig
from multipoint_ctrl.control.tick import (
    FAULT_DESIRED,
    FAULT_POSITION,
    FAULT_VELOCITY,
    RATE_SATURATED,
    SATURATED,
    STATUS_FIELDS,
    TANK_LIMITED,
    ComplianceLaw,
    status_dict,
)
from multipoint_ctrl.errors import InputError
from multipoint_ctrl.kinematics.robots import PANDA_Q_READY


@pytest.fixture(scope="module")
def panda_mp(panda):
    import multipoint_ctrl as mpc

    hand = mpc.CompliancePoint("hand", "panda_hand", axes="spatial", compliance=[0.002] * 3 + [0.02] * 3)
    return mpc.MultiPointCompliance(panda, [hand], null_compliance=0.1)


def test_gains_modes(paper_mp, paper_q, rng):
    q, v = paper_q + rng.uniform(-0.2, 0.2, 6), rng.uniform(-1, 1, 6)
    q_d = paper_q + rng.uniform(-0.1, 0.1, 6)
    K_q, K_d, K_c = (paper_mp.solve(x).K_joint for x in (q, q_d, paper_q))
    for gains, K in (("desired", K_d), ("measured", K_q), ("fixed", K_c)):
        law = ComplianceLaw(paper_mp, paper_q, ControllerConfig(gains=gains, damping=1.5))
        tau, flags = law.evaluate(q, v, q_d)
        np.testing.assert_allclose(tau, -K @ (q - q_d) - 1.5 * v, rtol=1e-10, atol=1e-12)
        assert flags == 0
        # the default set-point: desired gains are K_j(q_c), as fixed ones
        tau_c, _ = law.evaluate(q, v, law.q_c)
        K0 = K_q if gains == "measured" else K_c
        np.testing.assert_allclose(tau_c, -K0 @ (q - paper_q) - 1.5 * v, rtol=1e-10, atol=1e-12)


def test_every_step_is_refused_with_its_new_name():
    with pytest.raises(InputError, match="gains: expected one of .*got 'every_step'.*\"measured\""):
        ControllerConfig(gains="every_step")


def test_non_finite_velocity_drops_that_joints_damping_only(panda_mp):
    law = ComplianceLaw(panda_mp, PANDA_Q_READY, ControllerConfig(damping=2.0, gravity_compensation=True))
    q, v = PANDA_Q_READY + 0.05, np.full(7, 0.3)
    v_bad = v.copy()
    v_bad[3] = np.nan
    tau, flags = law.evaluate(q, v_bad, law.q_c)
    v_ref = v.copy()
    v_ref[3] = 0.0
    expected = -law.K_c @ (q - PANDA_Q_READY) - 2.0 * v_ref + panda_mp.robot.gravity(q)
    np.testing.assert_allclose(tau, expected, rtol=1e-12)
    assert flags == FAULT_VELOCITY


def test_non_finite_position_keeps_gravity_at_the_last_finite_position(panda_mp):
    law = ComplianceLaw(panda_mp, PANDA_Q_READY, ControllerConfig(gravity_compensation=True))
    memory = law.initial_memory()
    q_good = PANDA_Q_READY + 0.1
    law.record(memory, 0, q_good)  # the last finite reading
    q_bad = q_good.copy()
    q_bad[1] = np.inf
    evaluation = law.evaluate(q_bad, np.zeros(7), law.q_c)
    assert evaluation.torque is None and evaluation.flags == FAULT_POSITION  # the caller holds
    tau, flags = law.hold(memory, evaluation.flags)
    np.testing.assert_allclose(tau, panda_mp.robot.gravity(q_good), rtol=1e-14)
    assert flags == FAULT_POSITION
    # sampled mode holds the last torque it computed from a finite state
    sampled = ComplianceLaw(panda_mp, PANDA_Q_READY, ControllerConfig(gravity_compensation=True, period=1e-3))
    memory = sampled.initial_memory()
    tau_good, _ = sampled.tick(q_good, np.zeros(7), sampled.q_c, None, memory)
    tau_held, flags = sampled.tick(q_bad, np.zeros(7), sampled.q_c, None, memory)
    np.testing.assert_array_equal(tau_held, tau_good)
    assert flags == FAULT_POSITION
    assert status_dict(sampled.status(memory))["fault_count"] == 1.0


def test_non_finite_desired_state_holds(paper_mp, paper_q):
    law = ComplianceLaw(paper_mp, paper_q)
    q_d = paper_q.copy()
    q_d[0] = np.nan
    evaluation = law.evaluate(paper_q + 0.1, np.zeros(6), q_d)
    assert evaluation.torque is None  # the caller holds
    tau, flags = law.hold(law.initial_memory(), evaluation.flags)
    np.testing.assert_array_equal(tau, np.zeros(6))  # no gravity compensation on the planar arm
    assert flags == FAULT_DESIRED


def test_limits_in_a_tick(paper_mp, paper_q):
    law = ComplianceLaw(paper_mp, paper_q, ControllerConfig(period=1e-3, torque_limit=2.0, torque_rate_limit=500.0))
    memory = law.initial_memory()
    previous = np.zeros(6)
    for _ in range(10):  # a large deflection: the rate limit ramps the torque, then the limit holds it
        tau, flags = law.tick(paper_q + 0.5, np.zeros(6), law.q_c, None, memory)
        assert np.all(np.abs(tau) <= 2.0) and np.all(np.abs(tau - previous) <= 0.5 + 1e-15)
        assert flags & (SATURATED | RATE_SATURATED)
        previous = tau
    s = status_dict(law.status(memory))
    assert s["ticks"] == 10 and s["saturation_count"] + s["rate_saturation_count"] >= 10


def test_urdf_torque_limits(panda_mp):
    law = ComplianceLaw(panda_mp, PANDA_Q_READY, ControllerConfig(torque_limit="urdf"))
    np.testing.assert_array_equal(law.torque_limit, panda_mp.robot.model.effortLimit)
    assert law.torque_limit[0] == pytest.approx(87.0)


def test_status_layout(paper_mp, paper_q):
    law = ComplianceLaw(paper_mp, paper_q, ControllerConfig(period=1e-3, energy_tank=0.5))
    s = law.status(law.initial_memory())
    assert s.shape == (len(STATUS_FIELDS),)
    d = status_dict(s)
    assert d["tank_energy"] == 0.5 and d["ticks"] == 0.0 and d["fault"] == 0.0


@pytest.mark.parametrize(
    "kwargs, match",
    [
        (dict(gains="sometimes"), "gains: expected one of 'desired', 'measured', 'fixed'"),
        (dict(torque_rate_limit=100.0), "period: expected a control period"),
        (dict(energy_tank=1.0), "period: expected a control period"),
        (dict(period=0.0), "period: expected a positive"),
        (dict(torque_limit=-1.0), "torque_limit: expected positive finite limits"),
        (dict(torque_limit=np.ones(3)), r"torque_limit: expected shape \(6,\)"),
        (dict(torque_limit="effort"), 'torque_limit: expected None, "urdf" or per-joint limits'),
        (dict(period=1e-3, torque_rate_limit="urdf"), "torque_rate_limit: expected None or per-joint limits"),
        (dict(period=1e-3, energy_tank="full"), "energy_tank: expected None, an energy"),
    ],
)
def test_law_validation(paper_mp, paper_q, kwargs, match):
    with pytest.raises(InputError, match=match):
        ComplianceLaw(paper_mp, paper_q, ControllerConfig(**kwargs))


def driven_loops(law, loops, omega, r, direction):
    """Tick ``law`` along ``loops`` closed circles in joints 3 and 4 (a prescribed motion): the
    energy books of the run. ``W`` is the controller's work on the arm, ``sum tau_k . dq_k``; it
    splits exactly into ``G`` (what the gain changes put in: ``1/2 e^T (K_k - K_{k-1}) e``),
    ``-dH`` (the spring energy, ``1/2 e^T K e``, from start to end), ``Z`` (the work a spring held
    over a tick does beyond the continuous one: ``1/2 dq^T K_k dq``) and the damping's work."""
    T = law.period
    n = int(round(loops * 2 * np.pi / omega / T))
    t = np.arange(n + 1) * T
    q = np.tile(law.q_c, (n + 1, 1))
    v = np.zeros_like(q)
    q[:, 2] += r * (np.cos(omega * t) - 1.0)
    q[:, 3] += direction * r * np.sin(omega * t)
    v[:, 2] = -r * omega * np.sin(omega * t)
    v[:, 3] = direction * r * omega * np.cos(omega * t)
    memory = law.initial_memory()
    books = dict(W=0.0, G=0.0, Z=0.0, damping=0.0, filled=0.0)
    K_prev = law.K_c
    H0 = 0.0
    for k in range(n):
        tau, _ = law.tick(q[k], v[k], law.q_c, None, memory)
        K = memory.gains.copy() if law.tank is not None else law.gains_at(q[k])[0]
        e, dq = q[k] - law.q_c, q[k + 1] - q[k]
        books["W"] += float(tau @ dq)
        books["G"] += 0.5 * float(e @ (K - K_prev) @ e)
        books["Z"] += 0.5 * float(dq @ K @ dq)
        books["damping"] += -law.b * float(v[k] @ dq)
        books["filled"] += T * law.b * float(v[k] @ v[k])
        K_prev = K
    e_end = q[n] - law.q_c
    books["dH"] = 0.5 * float(e_end @ K_prev @ e_end) - H0
    books["status"] = status_dict(law.status(memory))
    return books


def test_the_tank_bounds_what_gain_changes_supply_over_50_driven_loops(paper_mp, paper_q):
    """Measured gains along closed joint loops supply net energy (the field is not conservative);
    the tank caps what they supply at its initial level plus what the damping dissipated."""
    loops, omega, r, b, E0 = 50, 2 * np.pi, 0.3, 0.05, 0.5
    runs = {}
    for label, kwargs in (("measured", {}), ("tank", dict(energy_tank=E0))):
        law = ComplianceLaw(paper_mp, paper_q, ControllerConfig(gains="measured", damping=b, period=1e-3, **kwargs))
        runs[label] = driven_loops(law, loops, omega, r, direction=-1)
    for books in runs.values():  # the books balance: W = G - dH + Z + damping, to round-off
        parts = books["G"] - books["dH"] + books["Z"] + books["damping"]
        assert books["W"] == pytest.approx(parts, rel=1e-9, abs=1e-9)
    free, tank = runs["measured"], runs["tank"]
    assert free["G"] > 10.0  # joules the gain changes put in over the 50 loops, without a tank
    assert tank["status"]["tank_limited_count"] > 0  # the tank acted
    assert tank["G"] <= E0 + tank["filled"] + 1e-9
    # the controller's net work, the sampling's excess Z separated: at most the initial energy, up to
    # the difference between the fill (dissipation at the sampled velocity) and the damper's work
    net = tank["W"] - tank["Z"] + tank["dH"]
    assert net <= E0 + abs(tank["filled"] + tank["damping"]) + 1e-9
    assert free["W"] - free["Z"] + free["dH"] > E0 + 10.0


def test_the_tank_level_follows_its_books_tick_by_tick(paper_mp, paper_q):
    """The level the law keeps equals the tank's rule recomputed here from the gains it applied:
    fill ``T b |v|^2`` up to capacity, then pay ``1/2 e^T (K_asked - K_used) e`` or empty."""
    cap, b, T = 0.05, 0.05, 1e-3
    law = ComplianceLaw(paper_mp, paper_q, ControllerConfig(gains="measured", damping=b, period=T, energy_tank=cap))
    memory = law.initial_memory()
    level, K_used = cap, law.K_c
    t = np.arange(3000) * T
    limited = 0
    for k, tk in enumerate(t):
        q = law.q_c.copy()
        q[2] += 0.3 * (np.cos(2 * np.pi * tk) - 1.0)
        q[3] += 0.3 * np.sin(2 * np.pi * tk)
        v = np.zeros(6)
        v[2], v[3] = -0.6 * np.pi * np.sin(2 * np.pi * tk), 0.6 * np.pi * np.cos(2 * np.pi * tk)
        tau, _ = law.tick(q, v, law.q_c, None, memory)
        K_asked = law.gains_at(q)[0]
        e = q - law.q_c
        level = min(cap, level + T * b * float(v @ v))
        cost = 0.5 * float(e @ (K_asked - K_used) @ e)
        if cost <= level:
            level, K_used = min(cap, level - cost), K_asked
        else:
            K_used, level, limited = K_used + level / cost * (K_asked - K_used), 0.0, limited + 1
        status = status_dict(law.status(memory))
        assert status["ticks"] == k + 1
        assert status["tank_energy"] == pytest.approx(level, abs=1e-12)
        np.testing.assert_allclose(memory.gains, K_used, rtol=1e-12, atol=1e-9)
        np.testing.assert_allclose(tau, -K_used @ e - b * v, rtol=1e-12, atol=1e-10)  # the gains it paid for
    assert 0 < limited == status_dict(law.status(memory))["tank_limited_count"]


def test_the_tank_pays_what_a_limit_deviation_does_and_drops_the_gains_beyond(paper_mp, paper_q):
    """A rate-limited tick holds a torque away from the law's; at the next tick the tank pays the
    work of that deviation over the motion since, ``(tau - tau_law) . dq``, and where it cannot,
    the gains in use drop by GAIN_DROP (which releases spring energy into the tank)."""
    from multipoint_ctrl.control.tick import GAIN_DROP, TANK_LIMITED
    from multipoint_ctrl.errors import SampledLoopWarning

    E0 = 0.01
    with pytest.warns(SampledLoopWarning, match="at any period: some mode has no damping"):  # (no fill)
        law = ComplianceLaw(
            paper_mp, paper_q, ControllerConfig(damping=0.0, period=1e-3, torque_rate_limit=500.0, energy_tank=E0)
        )
    memory = law.initial_memory()
    q1 = law.q_c + 0.3
    tau1, flags = law.tick(q1, np.zeros(6), law.q_c, None, memory)
    assert flags & RATE_SATURATED
    deviation = tau1 - (-law.K_c @ (q1 - law.q_c))
    dq = 1e-6 * np.sign(deviation)  # a motion the deviation pushes: it does positive work
    q2 = q1 + dq
    law.tick(q2, np.zeros(6), law.q_c, None, memory)
    level2 = status_dict(law.status(memory))["tank_energy"]
    assert level2 == pytest.approx(E0 - float(deviation @ dq), rel=1e-12)
    assert 0.0 < level2 < E0
    np.testing.assert_array_equal(memory.gains, law.K_c)  # paid: the gains stay
    deviation2 = memory.deviation.copy()
    q3 = q2 + 50 * dq  # more work than the tank holds
    assert float(deviation2 @ (q3 - q2)) > level2
    _, flags = law.tick(q3, np.zeros(6), law.q_c, None, memory)
    assert flags & TANK_LIMITED
    np.testing.assert_allclose(memory.gains, GAIN_DROP * law.K_c, rtol=1e-15)
    e = q3 - law.q_c
    released = 0.5 * (1.0 - GAIN_DROP) * float(e @ law.K_c @ e)  # the drop's spring energy
    assert status_dict(law.status(memory))["tank_energy"] == pytest.approx(min(E0, released), rel=1e-12)


def test_a_tick_never_leaves_the_torque_limit_under_gravity(panda):
    import multipoint_ctrl as mpc
    from multipoint_ctrl.control.tick import ComplianceLaw
    from multipoint_ctrl.kinematics.robots import PANDA_Q_READY

    hand = mpc.CompliancePoint("hand", "panda_hand", axes="translation", compliance=[0.002] * 3)
    mp = mpc.MultiPointCompliance(panda, [hand], null_compliance=0.1)
    law = ComplianceLaw(
        mp,
        PANDA_Q_READY,
        ControllerConfig(gravity_compensation=True, period=1e-3, torque_limit=5.0, torque_rate_limit=1000.0),
    )
    assert np.abs(panda.gravity(PANDA_Q_READY)).max() > 5.0  # gravity alone is beyond the limit
    memory = law.initial_memory()
    for _ in range(3):
        tau, _ = law.tick(PANDA_Q_READY, np.zeros(7), law.q_c, None, memory)
        assert np.abs(tau).max() <= 5.0


def test_the_memory_is_named_and_counts_in_integers(paper_mp, paper_q):
    law = ComplianceLaw(paper_mp, paper_q, ControllerConfig(period=1e-3, torque_limit=1.0, energy_tank=0.3))
    memory = law.initial_memory()
    assert memory.events.dtype == np.int64 and memory.gains_at_equilibrium
    assert (memory.ticks, memory.flags, memory.tank_level) == (0, 0, 0.3)
    for _ in range(2):
        law.tick(paper_q + 0.3, np.zeros(6), None, None, memory)  # beyond the 1 N m limit
    assert memory.ticks == 2 and memory.flags == SATURATED
    assert memory.counts["saturation_count"] == 2 and isinstance(memory.counts["saturation_count"], int)
    np.testing.assert_array_equal(memory.last_q, paper_q + 0.3)
    assert np.abs(memory.torque).max() == 1.0 and np.abs(memory.deviation).max() > 0.0
    copy = memory.copy()
    law.tick(paper_q, np.zeros(6), None, None, memory)
    assert copy.ticks == 2 and memory.ticks == 3  # a copy of its own
    assert "ticks=3" in repr(memory)


# ------------------------------------------------------------------ the load-aware law
def end_load(newtons):
    W = np.zeros(12)
    W[1] = -newtons  # the end-point, -y
    return W


def test_the_load_aware_law_holds_its_loaded_equilibrium_with_tangent_stiffness_k_paper(paper_mp, paper_q):
    from multipoint_ctrl.kinematics.load import geometric_stiffness, load_torque, loaded_gains

    W = end_load(10.0)
    F = {"end": W[:6]}
    law = ComplianceLaw(paper_mp, paper_q, ControllerConfig(load="port", damping=1.0))
    L = loaded_gains(paper_mp, paper_q, W)

    def net(q):  # the controller's torque plus the load's, at rest
        return law.evaluate(q, np.zeros(6), load=W).torque + load_torque(paper_mp, q, F)

    np.testing.assert_allclose(net(L.q_star), 0.0, atol=1e-10)  # the closed loop's statics
    # the tangent stiffness -d(net)/dq by central differences, against K_paper(q*) (Pinocchio's solve)
    h = 1e-6
    Kt = -np.column_stack([(net(L.q_star + h * e) - net(L.q_star - h * e)) / (2 * h) for e in np.eye(6)])
    K_paper = paper_mp.solve(L.q_star).K_joint
    # error: h^2/6 |net'''| + eps |net| / h, about 1e-8 N m/rad at these torques
    np.testing.assert_allclose(Kt, K_paper, atol=1e-6 * np.abs(K_paper).max())
    # without the correction's own term the tangent is not K_paper: the check sees K_g
    assert np.abs(geometric_stiffness(paper_mp, L.q_star, F)).max() > 1e3 * 1e-6 * np.abs(K_paper).max()
    # no load: the paper's law at q_c
    q = paper_q + 0.05
    np.testing.assert_allclose(
        law.evaluate(q, np.zeros(6), load=np.zeros(12)).torque, -law.K_c @ (q - paper_q), rtol=1e-9, atol=1e-12
    )


def test_a_bad_load_input_keeps_the_field_in_use_and_the_torque_finite(paper_mp, paper_q):
    from multipoint_ctrl.control.tick import FAULT_LOAD

    law = ComplianceLaw(paper_mp, paper_q, ControllerConfig(load="port", period=1e-3))
    memory = law.initial_memory()
    q, v = paper_q + 0.01, np.zeros(6)
    good = law.tick(q, v, None, None, memory, load=end_load(5.0)).torque.copy()
    for bad in (np.full(12, np.nan), np.r_[np.inf, np.zeros(11)]):
        tau, flags = law.tick(q, v, None, None, memory, load=bad)
        assert flags & FAULT_LOAD and np.isfinite(tau).all()
        np.testing.assert_array_equal(tau, good)
    tau, flags = law.evaluate(q, v, load=np.full(12, np.nan))  # continuously: the unloaded law
    assert flags & FAULT_LOAD
    np.testing.assert_allclose(tau, -law.K_c @ (q - paper_q), rtol=1e-12)
    assert status_dict(law.status(memory))["fault_count"] == 2


def test_the_tank_pays_for_a_load_that_goes_and_refills_when_it_comes(paper_mp, paper_q):
    from multipoint_ctrl.kinematics.load import loaded_gains

    W = end_load(5.0)
    L = loaded_gains(paper_mp, paper_q, W)
    K_c = paper_mp.solve(paper_q).K_joint
    e = L.q_star - paper_q
    release = 0.5 * e @ K_c @ e  # the unloaded spring at q*, against the loaded field's zero there
    assert release > 0.05
    for cap in (2 * release, 0.5 * release):
        law = ComplianceLaw(paper_mp, paper_q, ControllerConfig(load="port", period=1e-3, energy_tank=cap, damping=1.0))
        memory = law.initial_memory()
        # the load comes at q_c, at rest: V_loaded(q_c) = 1/2 e^T K e - b^T e < 0, it costs nothing
        law.tick(paper_q.copy(), np.zeros(6), None, None, memory, load=W)
        assert memory.tank_level == cap
        np.testing.assert_allclose(memory.reference, L.q_star, atol=1e-12)
        # at q*, the load goes
        tau, flags = law.tick(L.q_star.copy(), np.zeros(6), None, None, memory, load=np.zeros(12))
        if cap > release:
            assert not flags & TANK_LIMITED
            assert memory.tank_level == pytest.approx(cap - release, rel=1e-9)
            np.testing.assert_allclose(tau, -K_c @ e, rtol=1e-9)
        else:  # part of the way, paid by all the tank held
            assert flags & TANK_LIMITED and memory.tank_level <= 1e-9 * cap
            s = (memory.reference - L.q_star) @ (paper_q - L.q_star) / (e @ e)
            assert 0.0 < s < 1.0
            np.testing.assert_allclose(memory.reference, L.q_star + s * (paper_q - L.q_star), atol=1e-12)
            K_s, r_s, b_s = memory.gains, memory.reference, memory.bias
            paid = 0.5 * (L.q_star - r_s) @ K_s @ (L.q_star - r_s) + b_s @ (L.q_star - r_s)
            assert paid == pytest.approx(cap, rel=1e-6)


def test_the_estimated_load_maps_the_external_torque_to_the_points(paper_mp, paper_q):
    from multipoint_ctrl.kinematics.load import load_torque, loaded_gains

    W = end_load(10.0)
    L = loaded_gains(paper_mp, paper_q, W)
    law = ComplianceLaw(paper_mp, paper_q, ControllerConfig(load="estimated", period=1e-3, energy_tank=1.0))
    memory = law.initial_memory()
    tau_ext = load_torque(paper_mp, L.q_star, {"end": W[:6]})
    tau, _ = law.tick(L.q_star.copy(), np.zeros(6), None, None, memory, load=tau_ext)
    np.testing.assert_allclose(tau + tau_ext, 0.0, atol=1e-6)  # at rest at the loaded equilibrium
    np.testing.assert_allclose(memory.reference, L.q_star, atol=1e-7)
