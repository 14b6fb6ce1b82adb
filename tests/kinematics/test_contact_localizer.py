"""ContactLocalizer on synthetic contacts: tau_ext = J_P^T f + noise at known points of links 3..7
of the Panda and the xArm7, forces pushing into the surface; what it locates, how far off, and what
it refuses to locate."""

from __future__ import annotations

import math
import warnings
from pathlib import Path

import numpy as np
import pytest
from drake_box_contact import run_box_contact
from pydrake.multibody.math import SpatialForce
from pydrake.multibody.plant import ExternallyAppliedSpatialForce, MultibodyPlant
from pydrake.systems.analysis import Simulator

from multipoint_ctrl import InputError, ShapeError
from multipoint_ctrl.drake.plant import add_arm_plant
from multipoint_ctrl.kinematics import robots
from multipoint_ctrl.kinematics.contact_localizer import ContactEstimate, ContactLocalizer, ContactStatus
from multipoint_ctrl.kinematics.link_surface import sample_link_surfaces
from multipoint_ctrl.kinematics.momentum_observer import MomentumObserver
from multipoint_ctrl.kinematics.robot_model import RobotModel

PANDA_COLLISION = robots.urdf_path("panda").with_name("panda_collision.urdf")
#: The noise on tau_ext [N m], per joint: a real arm's joint torque sensing is 0.1-0.5 N m; the
#: momentum observer at K_O = 250 /s passes about a third of white sensor noise, so 0.2 N m on
#: tau_ext stands for 0.6 N m of sensor noise.
SIGMA = 0.2
FORCE = (20.0, 40.0)  # [N], the contact force's magnitude, uniform
MU_TRUE = 0.3  # the force within this friction cone around the inward normal, uniform in solid angle
ARMS = {
    "panda": {"collision_urdf": PANDA_COLLISION, "prefix": "panda_link", "contacts": 600},
    "xarm7": {"collision_urdf": None, "prefix": "link", "contacts": 1500},
}
#: What the seeded contacts below gave (errors of the "located" estimates [m], the located share of
#: contacts on links 5..7): the regression bounds are 1.25 x these, so 50 % more error fails.
MEASURED = {
    "panda": {"median": 0.0083, "p90": 0.0190, "located": 0.271},
    "xarm7": {"median": 0.0110, "p90": 0.0303, "located": 0.221},
}


@pytest.fixture(scope="module")
def arms():
    out = {}
    for name, spec in ARMS.items():
        robot = robots.load(name)
        loc = ContactLocalizer(robot, collision_urdf=spec["collision_urdf"], torque_noise=SIGMA)
        out[name] = (robot, loc)
    return out


def synthetic_contacts(robot, collision_urdf, links, count, sigma, seed):
    """``count`` contacts: a random configuration near the arm's home, a point drawn on the surface
    of a random link of ``links`` (off the localizer's grid: unthinned samples of another seed), a
    pushing force; ``tau = J_P^T f + N(0, sigma^2)`` with ``J_P`` from RobotModel.point_jacobian.

    Yields ``(q, tau, link, p_W, f_W)``.
    """
    truth = sample_link_surfaces(robot, collision_urdf=collision_urdf, links=links, seed=seed + 1, thin=False)
    rng = np.random.default_rng(seed)
    q_home = np.array(robots.ARMS[robot.name].q_home)
    frames = {link: robot.frame_id(link) for link in links}
    for _ in range(count):
        q = q_home + rng.uniform(-0.4, 0.4, robot.nq)
        link = links[rng.integers(len(links))]
        i = rng.choice(truth.of_link(link))
        robot.update(q)
        joint = truth.link_joint[truth.links.index(link)]
        X_WJ = robot.data.oMi[joint]
        p_W = X_WJ.act(truth.points_J[i])
        n_W = X_WJ.rotation @ truth.normals_J[i]
        e = np.cross(n_W, rng.normal(size=3))
        e /= np.linalg.norm(e)
        tilt = math.atan(MU_TRUE) * math.sqrt(rng.uniform())
        f_W = rng.uniform(*FORCE) * (-math.cos(tilt) * n_W + math.sin(tilt) * e)
        J_P = robot.point_jacobian(frames[link], p_W)[:3]
        yield q, J_P.T @ f_W + rng.normal(0.0, sigma, robot.nv), link, p_W, f_W


def score(name, robot, loc, count, sigma=SIGMA, seed=11):
    spec = ARMS[name]
    links = [f"{spec['prefix']}{k}" for k in range(3, 8)]
    rows = []
    for q, tau, link, p_W, _ in synthetic_contacts(robot, spec["collision_urdf"], links, count, sigma, seed):
        est = loc.locate(q, tau)
        err = float(np.linalg.norm(est.p_W - p_W)) if est.located else math.nan
        rows.append((int(link.removeprefix(spec["prefix"])), est, err))
    return rows


@pytest.fixture(scope="module")
def scores(arms):
    return {name: score(name, *arms[name], ARMS[name]["contacts"]) for name in ARMS}


@pytest.mark.parametrize("name", list(ARMS))
def test_located_contacts_are_within_2_cm_median_5_cm_p90(scores, name):
    rows = scores[name]
    located = [(k, est, err) for k, est, err in rows if est.located]
    errors = np.array([err for _, _, err in located])
    assert len(errors) >= 50
    median, p90 = float(np.median(errors)), float(np.percentile(errors, 90))
    distal = [est for k, est, _ in rows if k >= 5]
    share = sum(e.located for e in distal) / len(distal)
    print(
        f"{name}: {len(rows)} contacts on links 3..7, {len(errors)} located: error median {100 * median:.2f} cm, "
        f"p90 {100 * p90:.2f} cm, max {100 * errors.max():.2f} cm; located {share:.1%} of those on links 5..7; "
        + ", ".join(
            f"link {k}: " + "/".join(f"{sum(e.status is s for kk, e, _ in rows if kk == k)}" for s in ContactStatus)
            for k in range(3, 8)
        )
        + " (" + "/".join(s.value for s in ContactStatus) + ")"
    )  # fmt: skip
    assert median <= 0.02 and p90 <= 0.05
    m = MEASURED[name]
    assert median <= 1.25 * m["median"] and p90 <= 1.25 * m["p90"]  # 50 % more error fails
    assert share >= 0.8 * m["located"]


@pytest.mark.parametrize("name", list(ARMS))
def test_links_with_fewer_than_5_joints_before_them_are_never_located(scores, arms, name):
    """Links 3 and 4 (3 and 4 joints before them): a force at a surface point has 5 unknowns."""
    _, loc = arms[name]
    prefix = ARMS[name]["prefix"]
    assert not loc.observable(f"{prefix}3") and not loc.observable(f"{prefix}4")
    assert loc.observable(f"{prefix}5") and loc.observable(f"{prefix}7")
    near_base = [est for k, est, _ in scores[name] if k <= 4]
    assert not any(est.located for est in near_base)
    unobservable = [est for est in near_base if est.status is ContactStatus.UNOBSERVABLE]
    assert len(unobservable) > 0.5 * len(near_base)
    for est in unobservable:
        assert est.p_W is None and est.force_W is None and est.frame is not None
        assert "independent joints before it" in est.message


def test_a_clear_push_on_link_3_is_unobservable_not_a_guess(arms):
    robot, loc = arms["panda"]
    q = robots.PANDA_Q_READY
    robot.update(q)
    fid = robot.frame_id("panda_link3")
    R, p = robot.frame_pose(fid)
    p_W = p + R @ np.array([0.0, 0.0, -0.05]) + np.array([0.09, 0.0, 0.0])
    tau = robot.point_jacobian(fid, p_W)[:3].T @ np.array([-40.0, 0.0, 0.0])
    est = loc.locate(q, tau)
    assert est.status is ContactStatus.UNOBSERVABLE
    assert est.frame in ("panda_link3", "panda_link2", "panda_link1")
    assert est.p_W is None and est.force_W is None
    assert np.all(np.abs(tau[3:]) < 1e-12)  # a contact on link 3 moves no joint after it


def test_noise_alone_is_no_contact_and_a_nan_is_a_fault(arms, rng):
    robot, loc = arms["panda"]
    q = robots.PANDA_Q_READY
    assert loc.locate(q, rng.normal(0.0, SIGMA, 7)).status is ContactStatus.NO_CONTACT
    bad = np.zeros(7)
    bad[2] = math.nan
    est = loc.locate(q, bad)
    assert est.status is ContactStatus.FAULT and est.p_W is None
    assert loc.locate(bad, np.ones(7)).status is ContactStatus.FAULT


def test_a_pure_moment_is_inconsistent(arms):
    """A moment on the hand is no force at a point: no point fits."""
    robot, loc = arms["panda"]
    q = robots.PANDA_Q_READY
    robot.update(q)
    J = robot.frame_jacobian(robot.frame_id("panda_link7"))
    est = loc.locate(q, J[3:].T @ np.array([0.0, 0.0, 5.0]) + J[3:].T @ np.array([4.0, 0.0, 0.0]))
    assert est.status is ContactStatus.INCONSISTENT and est.p_W is None


def test_a_located_estimate_is_consistent(arms):
    """The point is on the link, the force pushes in, J_P^T f reproduces tau, p_LP is p_W in the link's frame."""
    robot, loc = arms["panda"]
    found = 0
    for q, tau, _link, _p, _f in synthetic_contacts(
        robot, PANDA_COLLISION, ["panda_link6", "panda_link7"], 40, 0.0, seed=5
    ):
        est = loc.locate(q, tau)
        if not est.located:
            continue
        found += 1
        robot.update(q)
        fid = robot.frame_id(est.frame)
        R, p = robot.frame_pose(fid)
        assert np.allclose(p + R @ est.p_LP, est.p_W)
        assert np.allclose(R @ est.normal_L, est.normal_W)
        assert np.allclose(loc.world_points(q)[est.sample], est.p_W)
        assert est.force_W @ est.normal_W < 0
        J_P = robot.point_jacobian(fid, est.p_W)[:3]
        assert np.linalg.norm(tau - J_P.T @ est.force_W) == pytest.approx(est.residual, abs=1e-9)
        assert est.spread <= loc.tolerance
    assert found >= 10


def test_warm_start_tracks_the_contact_and_falls_back_when_it_moves(arms):
    robot, loc = arms["panda"]
    contacts = list(synthetic_contacts(robot, PANDA_COLLISION, ["panda_link7"], 60, SIGMA, seed=21))
    located = [(q, tau, p) for q, tau, _, p, _ in contacts if loc.locate(q, tau).located]
    assert len(located) >= 4
    (q1, tau1, p1), (q2, tau2, p2) = located[0], located[1]
    first = loc.locate(q1, tau1)
    again = loc.locate(q1, tau1, near=first)
    assert again.located and again.sample == first.sample  # the same point, from the neighbourhood
    assert np.linalg.norm(p2 - p1) > 0.1  # far from the first: the neighbourhood cannot hold it
    moved = loc.locate(q2, tau2, near=first)
    assert moved.located and np.linalg.norm(moved.p_W - p2) < 0.05
    assert moved.sample == loc.locate(q2, tau2).sample


@pytest.mark.parametrize(
    ("kwargs", "error", "words"),
    [
        ({"torque_noise": 0.0}, InputError, "torque_noise: expected positive"),
        ({"torque_noise": [0.1, 0.2]}, ShapeError, "torque_noise"),
        ({"friction": -1.0}, InputError, "friction"),
        ({"tolerance": 0.0}, InputError, "tolerance"),
        ({"links": ["nowhere"]}, KeyError, r"links\[0\]"),
    ],
)
def test_validation(kwargs, error, words):
    with pytest.raises(error, match=words):
        ContactLocalizer(robots.load("panda"), collision_urdf=PANDA_COLLISION, **kwargs)


def test_inputs_of_the_wrong_shape(arms):
    _, loc = arms["panda"]
    with pytest.raises(ShapeError, match=r"tau_ext: expected shape \(7,\)"):
        loc.locate(robots.PANDA_Q_READY, np.zeros(6))
    with pytest.raises(InputError, match="robot: expected a RobotModel"):
        ContactLocalizer("panda")  # type: ignore[arg-type]


def test_warm_start_agrees_with_the_full_search_on_a_held_contact(arms):
    """The same criterion on the neighbourhood: over noise draws of one held contact, the tracked
    estimate is the full search's wherever the full search locates it."""
    robot, loc = arms["panda"]
    contacts = synthetic_contacts(robot, PANDA_COLLISION, ["panda_link7"], 60, 0.0, seed=21)
    q, tau0 = next((q, tau) for q, tau, *_ in contacts if loc.locate(q, tau).located)
    first = loc.locate(q, tau0)
    rng = np.random.default_rng(4)
    before = dict(loc.searches)
    located = same = 0
    for _ in range(40):
        tau = tau0 + rng.normal(0.0, SIGMA, 7)
        full, tracked = loc.locate(q, tau), loc.locate(q, tau, near=first)
        if full.located:
            located += 1
            same += tracked.located and tracked.sample == full.sample
        else:  # the neighbourhood may still locate it, near the held point
            assert not tracked.located or np.linalg.norm(tracked.p_W - first.p_W) < loc.track_radius
    assert loc.searches["tracked"] - before["tracked"] >= 30  # the neighbourhood decided most ticks
    assert located >= 20 and same >= 0.9 * located, (located, same)


def test_observer_then_localizer_in_a_drake_closed_loop(arms):
    """The chain the controller will run: Drake's plant pushed at a point of link 7's collision
    surface (ExternallyAppliedSpatialForce, 30 N into the surface and 8 N across), PD + gravity
    at 1 kHz, the momentum observer on q, v and the held torque, the localizer on its residual,
    warm-started tick after tick: located at the pushed point once the residual has settled."""
    robot, loc = arms["panda"]
    q0 = robots.PANDA_Q_READY.copy()
    link = "panda_link7"
    # a point of link 7 that the localizer locates from torques alone at q0
    rng = np.random.default_rng(2)
    surf = sample_link_surfaces(robot, collision_urdf=PANDA_COLLISION, links=[link], seed=9, thin=False)
    fid = robot.frame_id(link)
    robot.update(q0)
    R_WL, p_WL = robot.frame_pose(fid)
    for _ in range(100):
        i = int(rng.integers(surf.size))
        p_LQ, n_L = surf.points_J[i], surf.normals_J[i]  # link 7's frame is its joint's
        t = np.cross(n_L, rng.normal(size=3))
        F_W = R_WL @ (-30.0 * n_L + 8.0 * t / np.linalg.norm(t))
        if loc.locate(q0, robot.point_jacobian(fid, p_WL + R_WL @ p_LQ)[:3].T @ F_W).located:
            break
    plant = MultibodyPlant(0.0)
    with warnings.catch_warnings():  # the URDF's joint damping is left out (Pinocchio has none): a notice
        warnings.simplefilter("ignore")
        add_arm_plant(plant, robot, visuals=False)
    plant.Finalize()
    ctx = plant.CreateDefaultContext()
    plant.SetPositions(ctx, q0)
    body = plant.GetBodyByName(link)
    sim = Simulator(plant, ctx)
    sim.get_mutable_integrator().set_target_accuracy(1e-8)
    obs = MomentumObserver(robot, 250.0)
    push = ExternallyAppliedSpatialForce()
    push.body_index, push.p_BoBq_B, push.F_Bq_W = body.index(), p_LQ, SpatialForce(np.zeros(3), F_W)
    plant.get_applied_spatial_force_input_port().FixValue(ctx, [push])
    u, near, errors = np.zeros(7), None, []
    tracked = loc.searches["tracked"]
    for k in range(120):
        q, v = plant.GetPositions(ctx), plant.GetVelocities(ctx)
        r = obs.update(q, v, u)
        if k >= 30:  # 30 ms after the push: the residual within 1 % of J^T F
            est = loc.locate(q, r, near=near)
            assert est.located, est
            near = est
            robot.update(q)
            R, p = robot.frame_pose(fid)
            errors.append(np.linalg.norm(est.p_W - (p + R @ p_LQ)))
            assert np.linalg.norm(est.force_W - F_W) < 0.1 * np.linalg.norm(F_W)
        u = -plant.CalcGravityGeneralizedForces(ctx) + 100.0 * (q0 - q) - np.array([10, 10, 10, 10, 3, 3, 1.0]) * v
        plant.get_actuation_input_port().FixValue(ctx, u)
        sim.AdvanceTo((k + 1) * 1e-3)
    assert max(errors) < 0.01  # m: the grid's half-spacing, no torque noise here
    assert loc.searches["tracked"] - tracked >= 80  # the first tick searched everything, then the neighbourhood


def test_a_real_contact_in_drake(arms):
    """drake_box_contact: link 6 rests on a box (Drake's point contact). From the observer's residual
    the contact is located at Drake's contact point, with Drake's force, when tau_ext is trusted to
    0.01 N m; at a real arm's 0.2 N m it is "ambiguous": the force is normal to link 6's collision
    sphere, whose centre lies on joints 5 and 6's axes, so it gives them no torque and points on
    links 5 and 7 fit as well."""
    run = run_box_contact(250.0)
    (body, p_W, f_W), *others = run.contacts
    assert body == "panda_link6" and not others and np.linalg.norm(f_W) > 5.0
    q, r = run.q[-1], run.r[-1]
    exact = ContactLocalizer(run.robot, collision_urdf=PANDA_COLLISION, torque_noise=0.01).locate(q, r)
    assert exact.located and exact.frame == "panda_link6", exact
    assert np.linalg.norm(exact.p_W - p_W) < 0.01
    assert np.linalg.norm(exact.force_W - f_W) < 0.05 * np.linalg.norm(f_W)
    _, loc = arms["panda"]
    noisy = loc.locate(q, r)
    assert noisy.status is ContactStatus.AMBIGUOUS and noisy.p_W is None
    assert "panda_link5" in noisy.message and "panda_link7" in noisy.message


#: The contact scene's Panda trial 2 (seed 1): link 7 pressed into a plate, the observer's residual
#: [N m] at joint angles [rad] 10 ms after the first newton of contact (the impact: 81 N), and 26 ms
#: after, the contact held at 32 N. Residual noise 0.1 N m (0.3 N m of sensor noise per tick).
IMPACT_Q = [0.257984, -0.651948, 0.272413, -2.262215, -0.147363, 1.3899, 0.964936]
IMPACT_R = [7.9806, -22.6633, 6.4814, -2.0847, 0.474, -2.6466, 0.8493]
HELD_Q = [0.259174, -0.649515, 0.273175, -2.254776, -0.142246, 1.369706, 0.971553]
HELD_R = [1.0195, -7.4635, -0.2204, -2.7864, 0.1518, -1.7627, 0.6417]
#: Panda trial 10: link 6 pressed at 49 N, where a point 7 cm away on link 5 fits as well.
TWIN_Q = [-0.001574, -0.820611, -0.297922, -2.489951, -0.059874, 1.493308, 0.623012]
TWIN_R = [-2.6175, -5.4272, -3.9257, -9.1404, -2.9533, -0.0101, 0.0839]


@pytest.fixture(scope="module")
def scene_panda():
    """The contact scene's localizer: the Panda, its collision URDF, 0.1 N m on the residual."""
    robot = robots.load("panda")
    return robot, ContactLocalizer(robot, collision_urdf=PANDA_COLLISION, torque_noise=0.1)


def _sample_fits(loc, q, tau):
    """Every sample's chi2 and force (joint frame) for ``tau`` at ``q``; inf on links 1-2 (the after-torques' fit)."""
    q = np.asarray(q)
    tau = np.asarray(tau, dtype=float)
    loc._jacobians(loc.robot.configuration(q))
    tau_w = float(np.sum((loc._sqrt_w * tau) ** 2))
    chis, forces = [], []
    for j in loc._joints:
        sl = slice(*loc._ranges[j])
        if j in loc._after:
            chis.append(np.full(sl.stop - sl.start, np.inf))
            forces.append(np.zeros((3, sl.stop - sl.start)))
            continue
        _, coef, h = loc._joint_terms(j, tau)
        c, f = loc._pf.fit(loc._monoT[:, sl], loc._mT[:, sl], loc._nT[:, sl], coef, h, tau_w)
        chis.append(c)
        forces.append(f)
    return np.concatenate(chis), np.hstack(forces)


def _far_excess(loc, q, tau, p_W):
    """chi2 of the best sample farther than ``tolerance`` from ``p_W``, less the best sample's."""
    chi, _ = _sample_fits(loc, q, tau)
    far = np.linalg.norm(loc.world_points(q) - p_W, axis=1) > loc.tolerance
    return float(chi[far].min() - chi.min())


def test_an_impact_is_located_where_the_held_contact_is(scene_panda):
    """At 81 N the grid's error (half a spacing of lever arm) is worth ~16 in chi2; the runner-up 8 cm
    away (link 6) fits 70 worse. The grid error is a bounded offset: counted once, with its cross
    term with the noise, the impact is located, at the sample the held contact gives."""
    robot, loc = scene_panda
    held = loc.locate(HELD_Q, HELD_R)
    assert held.located and held.frame == "panda_link7", held
    impact = loc.locate(IMPACT_Q, np.array(IMPACT_R))
    assert impact.located and impact.frame == "panda_link7", impact
    assert np.linalg.norm(impact.p_LP - held.p_LP) <= loc.surfaces.spacing
    # what the band compares: the runner-up's excess beyond it, yet within margin x scale
    scale = loc._grid_scale(impact.force_W)
    excess = _far_excess(loc, IMPACT_Q, np.array(IMPACT_R), impact.p_W)
    assert loc._band(scale) < excess < loc.margin * scale


def test_two_points_that_fit_as_well_stay_ambiguous(scene_panda):
    """Link 6 against link 5, 7 cm apart, within 3 in chi2 of each other: ambiguous, naming both."""
    _, loc = scene_panda
    est = loc.locate(TWIN_Q, TWIN_R)
    assert est.status is ContactStatus.AMBIGUOUS and est.p_W is None, est
    assert "panda_link5" in est.message and "panda_link6" in est.message


def test_a_standing_point_fits_where_its_chi2_is_within_the_band_of_the_best(scene_panda):
    """standing_force: the fit at one given point, judged against the estimate's best as the search judges samples.

    On the twin contact (ambiguous: link 6 pressed, a point 7 cm away on link 5 fitting as well)
    the best samples of both links still fit; a sample whose chi2 lies beyond the band does not.
    At a point given exactly, the force is the least-squares one (Pinocchio's point Jacobian).
    """
    robot, loc = scene_panda
    est = loc.locate(TWIN_Q, TWIN_R)
    assert est.status is ContactStatus.AMBIGUOUS
    chi, f = _sample_fits(loc, TWIN_Q, TWIN_R)
    robot.update(np.asarray(TWIN_Q))
    on_link = {name: np.flatnonzero(loc.link_of == loc.links.index(name)) for name in ("panda_link5", "panda_link6")}

    def standing(s):
        link = loc.links[int(loc.link_of[s])]
        R, p = robot.frame_pose(robot.frame_id(link))
        p_W = loc.world_points(TWIN_Q)[s]
        n_W = robot.data.oMi[int(loc._joint_of[s])].rotation @ loc.normals_J[s]
        return link, R.T @ (p_W - p), R.T @ n_W

    for name, idx in on_link.items():
        s = int(idx[np.argmin(chi[idx])])
        link, p_LP, n_L = standing(s)
        force = loc.standing_force(TWIN_Q, TWIN_R, est, link, p_LP, n_L)
        assert force == pytest.approx(float(np.linalg.norm(f[:, s])), rel=1e-9), name  # the sample's own fit
        assert chi[s] <= est.chi2 + loc._band(loc._grid_scale(f[:, s]))
    # a link-6 sample beyond the band: no
    idx = on_link["panda_link6"]
    bands = np.array([loc._band(loc._grid_scale(f[:, s])) for s in idx])
    beyond = idx[chi[idx] > est.chi2 + bands]
    s = int(beyond[np.argmin(chi[beyond])])
    assert loc.standing_force(TWIN_Q, TWIN_R, est, *standing(s)) is None
    # the exact point of a synthetic contact: the force that made the torques
    q = np.asarray(HELD_Q)
    robot.update(q)
    fid = robot.frame_id("panda_link7")
    R, p = robot.frame_pose(fid)
    p_LP, n_L = np.array([0.0, 0.06, 0.05]), np.array([0.0, 1.0, 0.0])
    f_W = -25.0 * (R @ n_L)
    tau = robot.point_jacobian(fid, p + R @ p_LP)[:3].T @ f_W
    located = loc.locate(q, tau)
    # (the fit's ridge, 1e-12 of the weights' sum against G's ~1e-2 of it, moves it by ~1e-10)
    assert loc.standing_force(q, tau, located, "panda_link7", p_LP, n_L) == pytest.approx(25.0, rel=1e-7)
    # a pull (the force out of the surface) is no pushing fit there: projected onto the cone, it fits far worse
    assert loc.standing_force(q, -tau, located, "panda_link7", p_LP, n_L) is None
    # links torques cannot place a contact on, no finite fit, non-finite input; unknown names raise
    assert loc.standing_force(q, tau, located, "panda_link3", [0.0, 0.0, 0.0], [0.0, 1.0, 0.0]) is None
    assert loc.standing_force(q, tau, ContactEstimate(ContactStatus.NO_CONTACT), "panda_link7", p_LP, n_L) is None
    assert loc.standing_force(q, np.full(7, np.nan), located, "panda_link7", p_LP, n_L) is None
    with pytest.raises(InputError, match="frame: expected one of the candidate links"):
        loc.standing_force(q, tau, located, "elbow", p_LP, n_L)
    with pytest.raises(ShapeError, match="p_LP"):
        loc.standing_force(q, tau, located, "panda_link7", [0.0, 0.0], n_L)


def test_the_band_is_the_margin_without_force_and_counts_the_grid_error_once(scene_panda):
    _, loc = scene_panda
    assert loc._band(1.0) == pytest.approx(loc.margin, rel=1e-12)
    for g in (0.01, 1.0, 50.0, 1e4):
        band = loc._band(1.0 + g)
        assert band == pytest.approx(loc.margin + g + 2.0 * math.sqrt(loc.margin * g), rel=1e-12)
        assert band >= loc.margin + g  # never narrower than noise and grid error apart


def test_a_force_rising_as_the_observer_residual_is_located_within_the_ticks_it_needs(scene_panda):
    """A step in contact force reaches the residual as ``s_k = 1 - (1 - a)^k`` (backward Euler,
    ``a = T K_O / (1 + T K_O)`` = 0.2 at 1 kHz, 250 /s). The runner-up's excess grows as ``s^2 D``,
    the band as ``(sqrt(m) + s sqrt(G))^2``: located from ``s* = sqrt(m) / (sqrt(D) - sqrt(G))``,
    tick ``N = log(1 - s*) / log(1 - a)`` (about 5 here). Noise of 0.1 N m moves ``D`` by about
    ``2 sqrt(D)`` either way; the bound is twice ``N``."""
    _, loc = scene_panda
    tau = np.array(HELD_R)
    held = loc.locate(HELD_Q, tau)
    D = _far_excess(loc, HELD_Q, tau, held.p_W)
    G = loc._grid_scale(held.force_W) - 1.0
    s_star = math.sqrt(loc.margin) / (math.sqrt(D) - math.sqrt(G))
    assert 0.0 < s_star < 1.0
    a = 1e-3 * 250.0 / (1.0 + 1e-3 * 250.0)
    N = math.log(1.0 - s_star) / math.log(1.0 - a)
    rng = np.random.default_rng(3)
    firsts = []
    for _ in range(20):
        rising = ((1.0 - (1.0 - a) ** k) * tau + rng.normal(0.0, 0.1, 7) for k in range(1, 60))
        k = next((k for k, r in enumerate(rising, start=1) if loc.locate(HELD_Q, r).located), None)
        assert k is not None
        firsts.append(k)
    assert max(firsts) <= 2.0 * N
    assert abs(float(np.median(firsts)) - N) <= 2.0


def test_an_impact_of_800_n_is_located_at_once_not_called_ambiguous_by_the_sample_grid():
    """A replayed impact (the contact scene's iiwa, seed 1, trial 21: link 6 struck, the force
    passing 800 N within 4 ticks): the observer's residual and q over its first 11 ticks.

    At that force, half a spacing of lever arm is worth ``|f| h / 2`` = 4 N m of torque, 40 times the
    noise: on the 1 cm grid alone a point 6 cm away on link 5 fits within that error for 47 ticks
    ("ambiguous"); refined about the best samples, it is located from the first tick of the impact.
    """
    data = np.load(Path(__file__).with_name("iiwa14_impact.npz"))
    arm = robots.urdf_dir() / "iiwa14_cylinder_collision.urdf"
    robot = RobotModel.from_urdf(
        arm, [robots.example_robot_data_root()], name="iiwa14", joints=robots.ARMS["iiwa14"].joints
    )
    # the scene's residual noise: 0.3 N m per tick of sensor noise through the observer at 250 /s
    loc = ContactLocalizer(robot, collision_urdf=arm, torque_noise=0.3 * math.sqrt(0.25 / 2.25))
    near, statuses = None, []
    for q, tau in zip(data["q"][1:], data["tau_ext"][1:], strict=True):
        est = loc.locate(q, tau, near=near)
        statuses.append(est.status.value)
        if est.located:
            near = est
            assert est.frame == "iiwa_link_6"
            # within the scene's error median target of Drake's contact point (measured 9 mm)
            assert np.linalg.norm(est.p_W - data["p_contact_end_W"]) < 0.02
    assert statuses[0] == "located", statuses
    assert statuses.count("located") >= 8, statuses  # 8 of the 10 ticks (2 ambiguous as the force climbs)


def test_the_spread_and_the_link_names_are_those_of_the_world_points(arms, rng):
    """The full search's spread (measured in each joint's frame) and link names (a count per link)
    against the world positions of the samples and a set of their names."""
    for robot, loc in (arms[name][:2] for name in arms):
        q = robot.neutral() + rng.uniform(-0.5, 0.5, robot.nv)
        p_W = loc.world_points(q)  # (and the kinematics at q)
        for _ in range(5):
            idx = np.sort(rng.choice(loc.size, size=int(rng.integers(1, loc.size)), replace=False))
            best = int(rng.choice(idx))
            brute = float(np.sqrt(np.max(np.sum((p_W[idx] - p_W[best]) ** 2, axis=1))))
            assert abs(loc._spread(idx, best) - brute) <= 1e-12 * max(1.0, brute)
            assert loc._names(loc.link_of[idx]) == sorted({loc.links[k] for k in loc.link_of[idx]})


def test_pooled_searches_place_a_contact_one_residual_leaves_ambiguous():
    """The Panda's trial 65 of the contact scene (seed 1): link 7 pressed into the plate, 40 ticks
    of the observer's residual from the first one above the noise (``panda_ambiguous_contact.npz``).

    One residual at a time, a point 5-7 cm away fits within the noise for 35 ticks ("ambiguous", then
    "unobservable" while a link-4 point fits as well). The same full searches judged together
    (``SearchEvidence``, the observer's pole 0.8 as the correlation of consecutive ticks) place the
    contact on link 7 at the 15th, 3 cm from where Drake's contact ends (the contact still settling:
    the scene's last estimate of this trial is 8 mm off).
    """
    from multipoint_ctrl.kinematics.contact_evidence import SearchEvidence

    data = np.load(Path(__file__).with_name("panda_ambiguous_contact.npz"))
    urdf = robots.urdf_path("panda").with_name("panda_collision.urdf")
    robot = RobotModel.from_urdf(
        urdf, [robots.example_robot_data_root()], name="panda", joints=robots.ARMS["panda"].joints
    )
    loc = ContactLocalizer(robot, collision_urdf=urdf, torque_noise=0.3 * math.sqrt(0.25 / 2.25))
    alone = [loc.locate(q, tau).status.value for q, tau in zip(data["q"], data["tau_ext"], strict=True)]
    assert "located" not in alone[:35], alone
    pool = SearchEvidence(1.0 / 1.25, 16)
    pooled = []
    for q, tau in zip(data["q"][:20], data["tau_ext"][:20], strict=True):
        est = loc.locate(q, tau, evidence=pool)
        pooled.append(est.status.value)
        if est.status.value == "inconsistent":
            pool.reset()  # as the sensor does: not one point force (the impact's first ticks)
        if est.located:
            assert est.frame == "panda_link7"
            assert np.linalg.norm(est.p_W - data["p_contact_end_W"]) < 0.035
    assert "located" in pooled[:15], pooled


@pytest.mark.parametrize("budget", [97, 4000])
def test_a_full_search_spread_over_calls_is_the_one_call_search(arms, budget):
    """``begin_search`` then ``advance`` with a budget of samples per call gives ``locate``'s estimate
    for the search's own q and tau_ext, though other searches run at other configurations in between
    (the localizer's kinematics move), and no call fits more samples than its budget."""
    robot, loc = arms["panda"]
    links = [f"panda_link{k}" for k in range(3, 8)]
    contacts = list(synthetic_contacts(robot, PANDA_COLLISION, links, 6, SIGMA, seed=31))
    fitted = sum(b - a for _, a, b in loc._work)
    for (q, tau, *_), (q_other, tau_other, *_) in zip(contacts, contacts[1:] + contacts[:1], strict=True):
        expected = loc.locate(q, tau)
        search = loc.begin_search(q, tau)
        assert not isinstance(search, ContactEstimate)
        calls, est = 0, None
        while est is None:
            before = (search.next, search.offset)
            est = loc.advance(search, budget)
            calls += 1
            done = sum(b - a for _, a, b in loc._work[: search.next]) + search.offset
            assert done - (sum(b - a for _, a, b in loc._work[: before[0]]) + before[1]) <= budget
            loc.locate(q_other, tau_other)  # another search between the calls
        assert calls == loc.search_calls(budget) == -(-fitted // budget)
        assert est.status == expected.status and est.sample == expected.sample
        assert est.chi2 == pytest.approx(expected.chi2, rel=1e-12, abs=1e-12)
        if expected.located:
            np.testing.assert_allclose(est.p_W, expected.p_W, atol=1e-12)
            np.testing.assert_allclose(est.force_W, expected.force_W, rtol=1e-9, atol=1e-9)
    with pytest.raises(InputError, match="search"):
        loc.advance(search, budget)  # finished
    fresh = loc.begin_search(*contacts[0][:2])
    with pytest.raises(InputError, match="budget"):
        loc.advance(fresh, 0)
