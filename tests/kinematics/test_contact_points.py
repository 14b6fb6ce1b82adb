"""ContactPoints: a compliance point at the located contact, with hysteresis and a fade, solved by
MultiPointCompliance to the compliance asked in the contact's normal/tangent frame."""

from __future__ import annotations

import numpy as np
import pytest

import multipoint_ctrl as mpc
from multipoint_ctrl import InputError
from multipoint_ctrl.kinematics import robots
from multipoint_ctrl.kinematics.contact_estimate import ContactEstimate, ContactStatus
from multipoint_ctrl.kinematics.contact_localizer import ContactLocalizer
from multipoint_ctrl.kinematics.contact_points import ContactPoints, ContactPointSource

PANDA_COLLISION = robots.urdf_path("panda").with_name("panda_collision.urdf")
P_LP = np.array([0.0, 0.09, -0.05])  # on panda_link5's collision cylinder
N_L = np.array([0.0, 1.0, 0.0])


@pytest.fixture(scope="module")
def panda():
    return robots.load("panda")


def located(force=10.0, frame="panda_link5", p_LP=P_LP, normal_L=N_L):
    return ContactEstimate(
        ContactStatus.LOCATED,
        frame=frame,
        p_W=np.zeros(3),
        p_LP=np.asarray(p_LP, dtype=float),
        normal_W=np.asarray(normal_L, dtype=float),
        normal_L=np.asarray(normal_L, dtype=float),
        force_W=np.array([0.0, 0.0, -force]),
        residual=0.1,
        chi2=1.0,
        spread=0.01,
    )


NONE = ContactEstimate(ContactStatus.NO_CONTACT)
AMBIGUOUS = ContactEstimate(ContactStatus.AMBIGUOUS, spread=0.2)


def test_contact_needs_consecutive_pressing_estimates_and_fades_in(panda):
    src = ContactPoints(contact_ticks=3, fade_ticks=10).bind(panda)
    assert isinstance(src, ContactPointSource) and src.state == "free"
    for est in (located(), located(), NONE, located(), located()):  # a gap restarts the count
        src.observe(est)
        assert src.state == "free" and src.alpha == 0.0
        assert src.active_points(robots.PANDA_Q_READY) == []
    src.observe(located(1.0))  # too weak to count
    src.observe(located())
    assert src.state == "free"
    for _ in range(2):
        src.observe(located())
    assert src.state == "contact" and src.alpha == pytest.approx(0.1)
    for k in range(2, 12):
        src.observe(located())
        assert src.alpha == pytest.approx(min(1.0, 0.1 * k))
    (rows,) = src.active_points(robots.PANDA_Q_READY)
    assert rows.alpha == 1.0 and rows.frame == "panda_link5" and rows.name == "contact:panda_link5"


def test_release_needs_consecutive_weak_estimates_and_fades_out(panda):
    src = ContactPoints(contact_ticks=1, release_ticks=5, fade_ticks=4).bind(panda)
    for _ in range(4):
        src.observe(located())
    assert src.alpha == 1.0
    for est in (NONE, AMBIGUOUS, located(1.0), NONE):  # four weak: not yet
        src.observe(est)
        assert src.state == "contact"
    src.observe(located(3.0))  # between release and contact force: the state holds, the count restarts
    for _ in range(4):
        src.observe(NONE)
    assert src.state == "contact"
    src.observe(NONE)
    assert src.state == "releasing"
    alphas = []
    for _ in range(4):
        src.observe(NONE)
        alphas.append(src.alpha)
    assert alphas == pytest.approx([0.75, 0.5, 0.25, 0.0])
    assert src.state == "free" and src.frame is None and src.active_points(robots.PANDA_Q_READY) == []


def test_a_point_that_still_fits_is_neither_released_nor_moved(panda):
    """An estimate that does not locate the contact holds the point where the point still fits the torques."""
    src = ContactPoints(contact_ticks=1, release_ticks=5, fade_ticks=4, release_force=2.0).bind(panda)
    for _ in range(4):
        src.observe(located())
    unobservable = ContactEstimate(ContactStatus.UNOBSERVABLE, frame="panda_link4", spread=0.3)
    for est in [AMBIGUOUS, unobservable] * 10:  # far longer than release_ticks
        src.observe(est, standing_force=12.0)
        assert src.state == "contact" and src.alpha == 1.0 and np.allclose(src.p_LP, P_LP)
    for _ in range(4):  # the point still fits, but with a force below release_force: weak
        src.observe(AMBIGUOUS, standing_force=1.0)
    assert src.state == "contact"
    src.observe(AMBIGUOUS, standing_force=1.0)
    assert src.state == "releasing"
    # without the check (or where the point does not fit) the same estimates release it
    src = ContactPoints(contact_ticks=1, release_ticks=5, fade_ticks=4).bind(panda)
    for _ in range(4):
        src.observe(located())
    for _ in range(5):
        src.observe(AMBIGUOUS, standing_force=None)
    assert src.state == "releasing"
    for bad in (-1.0, float("nan"), float("inf"), "12"):
        with pytest.raises(InputError, match="standing_force"):
            src.observe(AMBIGUOUS, standing_force=bad)  # type: ignore[arg-type]


def test_a_point_that_still_fits_drifts_towards_the_located_points_on_its_link(panda):
    """A located estimate nearby moves the point there only where the point standing no longer fits; else a drift."""
    src = ContactPoints(contact_ticks=2).bind(panda)
    for _ in range(2):
        src.observe(located())
    moved = P_LP + np.array([0.0, 0.0, 0.015])
    turned = np.array([0.0, 0.8, 0.6])
    src.observe(located(p_LP=moved, normal_L=turned), standing_force=10.0)  # it fits as well: a 1/50 drift
    assert np.allclose(src.p_LP, P_LP + (moved - P_LP) / 50)
    n = N_L + (turned - N_L) / 50
    assert np.allclose(src.normal_L, n / np.linalg.norm(n))
    for _ in range(400):  # the running mean of a steady estimate: there, geometrically
        src.observe(located(p_LP=moved, normal_L=turned), standing_force=10.0)
    k = 1.0 / 50
    assert np.linalg.norm(src.p_LP - moved) == pytest.approx(0.015 * (1.0 - k) ** 401, rel=1e-6)
    # the normal, renormalized after each blend, by the angle to the target: tan t' = (1-k) sin t / ((1-k) cos t + k)
    angle = np.arccos(N_L @ turned)
    for _ in range(401):
        angle = np.arctan2((1.0 - k) * np.sin(angle), (1.0 - k) * np.cos(angle) + k)
    got = np.arctan2(np.linalg.norm(np.cross(src.normal_L, turned)), src.normal_L @ turned)
    assert got == pytest.approx(angle, rel=1e-6)
    src.observe(located(p_LP=P_LP), standing_force=None)  # it no longer fits: the point jumps there
    assert np.allclose(src.p_LP, P_LP)
    other = {"frame": "panda_link6", "p_LP": [0.0, 0.0, 0.09], "normal_L": [0.0, 0.0, 1.0]}
    for _ in range(2):  # another link: the standing point's fit does not hold it there
        src.observe(located(**other), standing_force=10.0)
    assert src.frame == "panda_link6" and np.allclose(src.p_LP, [0.0, 0.0, 0.09])


def test_the_point_follows_the_contact_and_moves_link_only_after_a_while(panda):
    src = ContactPoints(contact_ticks=2).bind(panda)
    for _ in range(2):
        src.observe(located())
    moved = P_LP + np.array([0.0, 0.0, 0.02])
    src.observe(located(p_LP=moved))
    assert np.allclose(src.p_LP, moved)
    src.observe(located(frame="panda_link6", p_LP=[0.0, 0.0, 0.09], normal_L=[0.0, 0.0, 1.0]))
    assert src.frame == "panda_link5"  # one estimate elsewhere: stay
    src.observe(located(frame="panda_link6", p_LP=[0.0, 0.0, 0.09], normal_L=[0.0, 0.0, 1.0]))
    assert src.frame == "panda_link6" and np.allclose(src.p_LP, [0.0, 0.0, 0.09])


def test_rows_are_the_contact_points_jacobian_in_its_normal_frame(panda, rng):
    src = ContactPoints(contact_ticks=1, fade_ticks=1).bind(panda)
    src.observe(located())
    q = robots.PANDA_Q_READY + rng.uniform(-0.3, 0.3, 7)
    (rows,) = src.active_points(q)
    panda.update(q)
    fid = panda.frame_id("panda_link5")
    R_WL, p_WL = panda.frame_pose(fid)
    p_WP = p_WL + R_WL @ P_LP
    assert np.allclose(rows.p_WP, p_WP)
    assert np.allclose(rows.R_WT[:, 1], R_WL @ N_L)  # y along the outward normal, moving with the link
    assert np.allclose(rows.R_WT.T @ rows.R_WT, np.eye(3))
    assert np.allclose(rows.jacobian, rows.R_WT.T @ panda.point_jacobian(fid, p_WP)[:3])
    assert np.allclose(np.diag(rows.compliance), [0.001, 0.01, 0.001])


def test_multipoint_compliance_gives_the_contact_the_compliance_asked(panda):
    """The hand's translation (3 rows) and the contact point (3 rows): 6 rows on 7 joints, so the
    contact's block of J C_j J^T is the asked diag(c_t, c_n, c_t) in its own frame, and a force at
    the contact does not move the hand (the cross block is zero)."""
    end = mpc.CompliancePoint("end", frame="panda_hand_tcp", axes="translation", compliance=[0.002] * 3)
    spec = ContactPoints(normal_compliance=0.02, tangent_compliance=0.002, contact_ticks=1, fade_ticks=1)
    mp = mpc.MultiPointCompliance(panda, [end, spec], null_compliance=0.5)
    (src,) = mp.point_sources
    q = robots.PANDA_Q_READY
    assert np.allclose(
        mp.solve(q).C_joint, mpc.MultiPointCompliance(panda, [end], null_compliance=0.5).solve(q).C_joint
    )
    src.observe(located())
    sol = mp.solve(q)
    (rows,) = src.active_points(q)
    J_e = mp.jacobian(q)
    C = sol.C_joint
    assert np.allclose(rows.jacobian @ C @ rows.jacobian.T, np.diag([0.002, 0.02, 0.002]), atol=1e-9)
    assert np.allclose(J_e @ C @ J_e.T, 0.002 * np.eye(3), atol=1e-9)
    assert np.allclose(J_e @ C @ rows.jacobian.T, 0.0, atol=1e-9)


def test_from_the_localizer(panda):
    """A located estimate of the localizer places the point where it was located."""
    loc = ContactLocalizer(panda, collision_urdf=PANDA_COLLISION, torque_noise=0.05)
    q = robots.PANDA_Q_READY
    panda.update(q)
    fid = panda.frame_id("panda_link7")
    idx = np.flatnonzero(loc.link_of == loc.links.index("panda_link7"))
    rng = np.random.default_rng(3)
    for _ in range(50):
        s = int(rng.choice(idx))
        R, p = panda.frame_pose(fid)
        p_W, n_W = p + R @ loc.points_J[s], R @ loc.normals_J[s]  # link 7's frame is its joint's
        est = loc.locate(q, panda.point_jacobian(fid, p_W)[:3].T @ (-20.0 * n_W + 5.0 * np.cross(n_W, [0, 0, 1.0])))
        if est.located:
            break
    assert est.located
    src = ContactPoints(contact_ticks=1, fade_ticks=1).bind(panda)
    src.observe(est)
    (rows,) = src.active_points(q)
    assert rows.frame == est.frame and np.allclose(rows.p_WP, est.p_W)
    assert np.allclose(rows.R_WT[:, 1], est.normal_W)


@pytest.mark.parametrize(
    ("kwargs", "words"),
    [
        ({"normal_compliance": 0.0}, "normal_compliance"),
        ({"release_force": 6.0}, "release_force: expected a force below contact_force"),
        ({"contact_ticks": 0}, "contact_ticks: expected a positive integer"),
        ({"fade_ticks": 1.5}, "fade_ticks"),
        ({"follow_ticks": 0}, "follow_ticks: expected a positive integer"),
        ({"reference": (0, 0, 0)}, "reference"),
        ({"name": ""}, "name"),
    ],
)
def test_validation(kwargs, words):
    with pytest.raises(InputError, match=words):
        ContactPoints(**kwargs)


def test_observe_takes_an_estimate(panda):
    src = ContactPoints().bind(panda)
    with pytest.raises(InputError, match="estimate: expected a ContactEstimate"):
        src.observe("contact")  # type: ignore[arg-type]
    with pytest.raises(KeyError, match="estimate.frame"):
        ContactPoints(contact_ticks=1).bind(panda).observe(located(frame="elbow"))
