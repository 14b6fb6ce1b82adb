"""ContactSensor: observer, localizer and hysteresis in one tick; its refusals and its faults.

The closed loops (the Drake controller, FrankaTick, the scene in Drake) are tested where they live;
here the sensor alone, fed the readings of an arm held at rest against a push.
"""

from __future__ import annotations

import numpy as np
import pytest

from multipoint_ctrl import CompliancePoint, ControllerConfig, MultiPointCompliance
from multipoint_ctrl.errors import InputError
from multipoint_ctrl.kinematics import robots
from multipoint_ctrl.kinematics.contact_points import ContactPoints
from multipoint_ctrl.kinematics.contact_sensing import ContactSensor, contact_sensors, require_tank, shared_localizer


@pytest.fixture(scope="module")
def mp(collision_panda):
    end = CompliancePoint("end", frame="panda_hand_tcp", axes="translation", compliance=[0.002] * 3)
    spec = ContactPoints(
        torque_noise=0.1,
        collision_urdf=str(robots.urdf_path("panda").with_name("panda_collision.urdf")),
        fade_ticks=10,
        release_ticks=5,
    )
    return MultiPointCompliance(collision_panda, [end, spec], null_compliance=0.01)


def test_sensors_need_a_period_and_a_tank(mp):
    with pytest.raises(InputError, match="period: expected a control period"):
        contact_sensors(mp, None)
    assert contact_sensors(MultiPointCompliance(mp.base_robot, list(mp.points)), None) == []
    with pytest.raises(InputError, match="gains: expected 'measured'"):
        require_tank(ControllerConfig(period=1e-3, energy_tank=1.0))
    with pytest.raises(InputError, match="energy_tank: expected an energy tank"):
        require_tank(ControllerConfig(gains="measured", period=1e-3))
    require_tank(ControllerConfig(gains="measured", period=1e-3, energy_tank=1.0))
    with pytest.raises(InputError, match="source: expected a ContactPointSource"):
        ContactSensor(mp.static, 1e-3)


def test_one_localizer_per_arm_and_setting(mp):
    source = mp.point_sources[0]
    assert shared_localizer(source.robot, source.spec) is shared_localizer(source.robot, source.spec)
    other = ContactPoints(torque_noise=0.2, collision_urdf=source.spec.collision_urdf)
    assert shared_localizer(source.robot, other) is not shared_localizer(source.robot, source.spec)


def test_contact_appears_and_goes_and_a_fault_never_raises(mp, pressed_link6):
    (sensor,) = contact_sensors(mp, 1e-3)
    q = robots.PANDA_Q_READY + 0.03
    link, p_W, _, tau_ext = pressed_link6(mp, q)
    g = mp.robot.gravity(q)
    v = np.zeros(7)
    statuses = [sensor.tick(q, v, g - tau_ext).status.value for _ in range(100)]
    assert statuses[0] == "no_contact"  # the first reading sets p(0)
    assert sensor.estimate.located and sensor.source.state == "contact" and sensor.source.alpha == 1.0
    assert sensor.statuses["located"] >= 80
    for _ in range(30):  # the push is gone: released after release_ticks, faded out after fade_ticks
        sensor.tick(q, v, g)
    assert sensor.estimate.status.value == "no_contact" and sensor.source.state == "free"
    bad = q.copy()
    bad[2] = np.nan
    est = sensor.tick(bad, v, g)
    assert est.status.value == "fault" and sensor.observer.fault_count == 1
    sensor.reset()
    assert sensor.statuses == {} and not sensor.observer.started and sensor.source.state == "free"


def link3_push(collision_panda, **spec_fields):
    """A sensor of ``ContactPoints(**spec_fields)`` on the Panda, and a 30 N push on link 3 (fewer than
    5 joints before it: never located): ``(sensor, q, v, u)``, ``u`` the joint torque that holds ``q``
    against gravity and the push."""
    end = CompliancePoint("end", frame="panda_hand_tcp", axes="translation", compliance=[0.002] * 3)
    urdf = str(robots.urdf_path("panda").with_name("panda_collision.urdf"))
    spec = ContactPoints(torque_noise=0.1, collision_urdf=urdf, **spec_fields)
    mp = MultiPointCompliance(collision_panda, [end, spec], null_compliance=0.01)
    (sensor,) = contact_sensors(mp, 1e-3)
    loc = sensor.localizer
    q = robots.PANDA_Q_READY + 0.03
    robot = mp.robot
    robot.update(q)
    fid = robot.frame_id("panda_link3")
    k = int(np.flatnonzero(loc.link_of == loc.links.index("panda_link3"))[10])
    X = robot.data.oMi[robot.model.frames[fid].parentJoint]
    p_W = loc.world_points(q)[k]
    tau_ext = robot.point_jacobian(fid, p_W)[:3].T @ (-30.0 * (X.rotation @ loc.normals_J[k]))
    return sensor, q, np.zeros(7), robot.gravity(q) - tau_ext


@pytest.mark.parametrize("interval", [1, 5])
def test_an_unlocated_contact_costs_a_full_search_every_search_interval_ticks(collision_panda, interval):
    """A push on link 3 (fewer than 5 joints before it: never located) held for 60 ticks: a full
    search on the first tick above the noise and then one every ``search_interval`` ticks, the
    estimate between them the held one (the cheap path has nothing to track)."""
    sensor, q, v, u = link3_push(collision_panda, search_interval=interval)
    loc = sensor.localizer
    before = loc.searches["full"]
    statuses = [sensor.tick(q, v, u).status.value for _ in range(60)]
    detected = [s for s in statuses if s != "no_contact"]
    assert len(detected) >= 50 and "located" not in detected
    assert statuses[-1] == "unobservable" and sensor.estimate.p_W is None
    assert loc.searches["full"] - before == -(-len(detected) // interval)  # ceil(detected / interval)
    # the cheap path alone: nothing to track from, so no estimate
    assert loc.track(q, sensor.residual) is None
    with pytest.raises(InputError, match="search_interval"):
        ContactPoints(search_interval=0)


@pytest.mark.parametrize("budget", [2000, 6000])
def test_a_search_budget_spreads_each_full_search_over_ticks(collision_panda, budget):
    """The link-3 push of the test above, with ``search_budget``: no tick fits more than the budget
    (the localizer's position in its work list before and after each tick), a full search begins
    every ``ceil(samples / budget) + search_interval - 1`` ticks, and the answer is the same
    ("unobservable", never a point) as without a budget."""
    sensor, q, v, u = link3_push(collision_panda, search_budget=budget)
    spec = sensor.source.spec
    loc = sensor.localizer
    calls = loc.search_calls(budget)
    fitted = sum(b - a for _, a, b in loc._work)
    assert calls == -(-fitted // budget) >= 2

    def position() -> int:
        s = sensor._pending
        return 0 if s is None else sum(b - a for _, a, b in loc._work[: s.next]) + s.offset

    statuses, begun = [], []
    for t in range(60):
        was, full = position(), loc.searches["full"]
        statuses.append(sensor.tick(q, v, u).status.value)
        now = position()
        assert (now - was if now >= was else fitted - was + now) <= budget or now == 0  # at most one budget a tick
        if loc.searches["full"] > full:
            begun.append(t)
    assert "located" not in statuses and statuses.count("unobservable") >= 45
    assert statuses[-1] == "unobservable" and sensor.estimate.p_W is None
    # a search's ticks, then the interval's wait, then the next search
    assert len(begun) >= 7 and set(np.diff(begun)) == {calls + spec.search_interval - 1}
    with pytest.raises(InputError, match="search_budget"):
        ContactPoints(search_budget=0)
