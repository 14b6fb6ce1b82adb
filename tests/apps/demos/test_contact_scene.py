"""The contact scene: an arm presses a link into a plate in Drake, the controller locates the contact.

A small fixed-seed run of the closed loop (Drake's contact, the controller's observer and localizer
on a noisy measured torque) scored against Drake's ContactResults, and ``demo contact`` from the
command line. The full run (75 contacts per arm) is the demo's default, quoted in docs/contact.md.
"""

from __future__ import annotations

import json

import numpy as np
import pytest

from multipoint_ctrl.apps import cli
from multipoint_ctrl.apps.demos.contact_scene import ContactSceneConfig, run_contact_scene, run_one
from multipoint_ctrl.errors import InputError

#: The median localization error [m] of the located contacts of ``ContactSceneConfig(trials=16,
#: seed=1, arms=("panda",), baseline=False)``, recorded when the scene was made
#: (``run_contact_scene(...)["arms"]["panda"]["summary"]["error_median_m"]``), again when the
#: localizer came to refine its samples at an impact's force (5.4 mm and 4 located before: 4.1 mm),
#: and when the scene came to hold on until the arm is at rest (the last located estimates come
#: from other instants of other holds: 2 of the 6 moved, 14.1 to 20.3 mm and 3.6 to 9.7 mm).
RECORDED_ERROR_MEDIAN = 0.0068
#: How many of those 16 contacts were located then.
RECORDED_LOCATED = 6
#: The median distance [m] of the compliance points standing at the end from Drake's contact (8 of
#: the 16), recorded when the standing point came to drift towards the located points rather than
#: jump to each (2.6 mm before the hold to rest).
RECORDED_POINT_ERROR_MEDIAN = 0.0016
#: How many points stood then.
RECORDED_STOOD = 8


@pytest.fixture(scope="module")
def small_run():
    return run_contact_scene(ContactSceneConfig(trials=16, seed=1, arms=("panda",), baseline=False))


def test_the_localization_error_has_not_grown_by_half(small_run):
    summary = small_run["arms"]["panda"]["summary"]
    assert summary["located"] >= RECORDED_LOCATED - 1
    assert summary["error_median_m"] <= 1.5 * RECORDED_ERROR_MEDIAN
    # where the compliance point stood, which is what the law acts at
    assert summary["point_stood"] >= RECORDED_STOOD - 1
    assert summary["point_error_median_m"] <= 1.5 * RECORDED_POINT_ERROR_MEDIAN


def test_located_contacts_are_where_drake_says_and_the_point_stands(small_run):
    rows = [r for r in small_run["arms"]["panda"]["rows"] if r["kept"]]
    located = [r for r in rows if r["status"] == "located"]
    assert located
    for r in located:
        assert r["located_link"] == r["link"]
        assert r["error_m"] == pytest.approx(np.linalg.norm(np.subtract(r["p_located_W"], r["p_true_W"])), abs=2e-4)
        assert r["error_m"] < 0.05
        assert r["point_state"] == "contact"  # (its force is scored where it stood over the whole tail)
    # where the link has fewer than 5 joints before it the estimate says so, and no point is placed
    for r in rows:
        if r["link"] in ("panda_link3", "panda_link4"):
            assert r["status"] == "unobservable" and r["point_state"] == "free"


def test_config_is_validated():
    with pytest.raises(InputError, match="arms"):
        ContactSceneConfig(arms=("ur5",))
    with pytest.raises(InputError, match="trials"):
        ContactSceneConfig(trials=0)


def test_cli_demo_contact_writes_json_and_report(tmp_path, capsys):
    out = tmp_path / "run"
    assert cli.main(["demo", "contact", "--out", str(out), "--trials", "2", "--arms", "panda"]) == 0
    assert "panda: located" in capsys.readouterr().out
    data = json.loads((out / "contact.json").read_text())
    summary = data["arms"]["panda"]["summary"]
    assert summary["trials"] == 2 and set(summary) >= {
        "error_median_m",
        "delay_p90_ms",
        "detect_delay_max_ms",
        "force_within_15pct",
        "several_points",
    }
    html = (out / "report.html").read_text()
    assert "compliance at a measured contact" in html and "unobservable" in html
    assert (out / "contact_errors.png").is_file() and (out / "contact_forces.png").is_file()


def test_a_contact_on_link_5_meets_its_compliance_at_rest_or_once_the_damping_of_the_creep_is_counted():
    """The iiwa's trial 15 of the full scene (seed 1): link 5 pressed, the point standing 1 mm from Drake's.

    Held for the arm's 0.5 s alone (``settle=False``), Drake's normal force is above what the
    compliance asks at the point (measured 1.185 times): the arm has not come to rest (0.24 rad/s
    at the end; a link-5 contact loads slow modes of the law, the end-point's soft rotation against
    the scene's damping), and the damping carries the difference. Counted (``damping_share``), the
    force is what the law asks: measured 0.954 of it. Held on until the arm is at rest (the scene's
    default: 0.4 s more, then 0.009 rad/s), the spring alone gives it: measured 1.011.
    """
    moving = run_one(ContactSceneConfig(arms=("iiwa14",), baseline=False, settle=False), "iiwa14", 15)
    assert moving["link"] == "iiwa_link_5" and moving["point_state"] == "contact"
    assert moving["settle_s"] == 0.0 and moving["tail_speed_max"] > 0.1  # measured 0.24 rad/s
    assert moving["point_error_m"] < 0.01  # measured 1.3 mm
    # the static balance at the point with the damper's share: within 5 % (measured 4.6 %) ...
    assert moving["force_ratio_with_damping"] == pytest.approx(1.0, abs=0.05)
    # ... where the spring's share alone misses the 15 % (measured 18.5 %)
    assert moving["force_ratio"] - 1.0 > 0.15
    rest = run_one(ContactSceneConfig(arms=("iiwa14",), baseline=False), "iiwa14", 15)
    assert rest["settle_s"] > 0.0 and rest["tail_speed_max"] <= 0.02  # measured 0.4 s, 0.009 rad/s
    assert rest["force_ratio"] == pytest.approx(1.0, abs=0.05)  # measured 1.011


def test_a_nearly_singular_set_of_rows_leaves_no_direction_for_the_arm_to_creep_in():
    """The iiwa's trial 37 of the full scene (seed 1): link 5 pressed near the wrist, located 7 mm off.

    The contact's 3 rows and the end-point's 6 leave ``W J`` (9 x 7) nearly singular there. The exact
    solution of eq. (11) puts a near-infinite compliance in that direction (a joint stiffness of
    0.21 N m/rad), which creeps for seconds to minutes under the joints' damping: the loop pressed
    1.73 times what the compliance asked, 0.5 s into the hold. The continuous solver
    (``SINGULAR_BAND``) gives that direction the self-motion's compliance and meets the point's
    normal compliance by the others: the force as asked (measured 1.026).
    """
    from multipoint_ctrl.apps.demos import contact_scene as cs

    exact = run_one(ContactSceneConfig(arms=("iiwa14",), baseline=False, singular_band=None), "iiwa14", 37)
    row = run_one(ContactSceneConfig(arms=("iiwa14",), baseline=False), "iiwa14", 37)
    for r in (exact, row):
        assert r["link"] == "iiwa_link_5" and r["status"] == "located" and r["point_state"] == "contact"
    assert exact["force_ratio"] > 1.4  # measured 1.73
    assert row["force_ratio"] == pytest.approx(1.0, abs=0.05)  # measured 1.026
    # the gains where the banded run ended, with the point standing where it stood
    arm = cs.contact_arm("iiwa14")
    robot = arm.load()
    pt = row["point_L"]
    point = (pt["frame"], np.array(pt["p_LP"]), np.array(pt["normal_L"]))
    q = np.array(row["q_end"])
    K_exact = cs._standing(arm, robot, q, point, cs.CONTACT_WEIGHT, None)[0]
    K_band = cs._standing(arm, robot, q, point, cs.CONTACT_WEIGHT, cs.SINGULAR_BAND)[0]
    assert np.linalg.eigvalsh(K_exact)[0] < 0.4  # measured 0.21 N m/rad
    assert np.linalg.eigvalsh(K_band)[0] > 1.0  # measured 1.19 (the end-point's soft rotation asks 2)
    # both give the point the asked normal compliance
    for band in (None, cs.SINGULAR_BAND):
        assert cs.realised_normal_compliance(arm, robot, q, point, band=band) == pytest.approx(1.0, abs=0.01)


def test_where_the_warm_start_finds_its_neighbourhood_ambiguous_the_pooled_searches_place_the_contact():
    """The iiwa's trial 19 of the full scene (seed 1): link 5, located at the impact, then held.

    Held, one residual leaves points 5 cm apart within the warm-started search's neighbourhood
    fitting as well. While that answer stood, the contact stayed "ambiguous" for 288 of the trial's
    600 ticks and at the end, its compliance point released. The sensor now runs the full search,
    judged with the pool of searches, where the warm start is "ambiguous": 35 such ticks, located
    at the end, the force as asked (measured 0.999).
    """
    row = run_one(ContactSceneConfig(arms=("iiwa14",), baseline=False), "iiwa14", 19)
    assert row["link"] == "iiwa_link_5" and row["status"] == "located" and row["point_state"] == "contact"
    assert row["statuses"].get("ambiguous", 0) <= 100  # measured 35
    assert row["error_m"] < 0.02  # measured 8 mm
    assert row["force_ratio"] == pytest.approx(1.0, abs=0.05)


def test_a_contact_on_link_5_gets_the_asked_normal_compliance_beside_the_end_points_rows():
    """The Panda's trial 67 of the full scene (seed 1): link 5 pressed, located 5 mm off.

    The contact's 3 rows and the end-point's 6 are 9 over 7 joints, and a link-5 point leaves
    joints 6-7 to the end-point: eq. (11) meets the rows as the weights ask. At the scene's weight
    (100) the normal compliance at the located point is the asked one (measured 1.000); at 10 it
    came out 0.67 of it, and the loop pressed half as hard again as the compliance asked, at rest.
    """
    from multipoint_ctrl.apps.demos import contact_scene as cs

    row = run_one(ContactSceneConfig(arms=("panda",), baseline=False), "panda", 67)
    assert row["link"] == "panda_link5" and row["status"] == "located" and row["point_state"] == "contact"
    assert row["realised_normal_compliance"] == pytest.approx(1.0, abs=0.01)
    arm = cs.contact_arm("panda")
    pt = row["point_L"]
    point = (pt["frame"], np.array(pt["p_LP"]), np.array(pt["normal_L"]))
    q = np.array(row["q_end"])
    robot = arm.load()
    assert cs.realised_normal_compliance(arm, robot, q, point) == pytest.approx(
        row["realised_normal_compliance"], abs=1e-3
    )
    assert cs.realised_normal_compliance(arm, robot, q, point, weight=10.0) < 0.8  # measured 0.67


def test_an_ambiguous_contact_is_placed_by_the_pooled_searches_in_the_closed_loop():
    """The Panda's trial 65 of the full scene (seed 1): link 7, ambiguous in one residual for 39 ms.

    The sensor's full searches judged together place it at 15 ms and hold it between searches: one
    residual's "ambiguous" from the warm-started search does not undo it. Judged one search at a
    time, 41 of the trial's ticks were "ambiguous" or "unobservable" (located at 39 ms); pooled
    without that hold, 41 "ambiguous" (the estimate went back to it after its first located ticks);
    pooled and held, 20.
    """
    row = run_one(ContactSceneConfig(arms=("panda",), baseline=False), "panda", 65)
    assert row["link"] == "panda_link7" and row["status"] == "located"
    assert row["delay_ms"] <= 20.0  # measured 15
    assert row["statuses"].get("ambiguous", 0) <= 30  # measured 20
    assert row["error_m"] < 0.02  # measured 8 mm


def test_a_trial_run_twice_in_one_process_gives_the_same_row():
    """The sensors of one arm share a localizer (built once per arm): what one trial leaves in it
    must not change the next. The iiwa's trial 66 run again after itself ended otherwise ("located"
    then "ambiguous") while the warm-started search kept its neighbourhood's centre in the shared
    localizer, not in the sensor's estimate.
    """
    config = ContactSceneConfig(arms=("iiwa14",), baseline=False, singular_band=None)
    first = run_one(config, "iiwa14", 66)
    again = run_one(config, "iiwa14", 66)
    for key in ("status", "statuses", "point_state"):
        assert again[key] == first[key], key
    for key in ("force_ratio", "error_m", "delay_ms"):  # the same computation: equal but for rounding
        assert again.get(key) == pytest.approx(first.get(key), abs=1e-9), key


def test_a_graze_before_the_press_does_not_start_the_delays_clock():
    """The Panda's trial 33 of the full scene (seed 1): link 5 grazes the plate in the first ticks
    (over 5 N, which the sensor saw: "unobservable", the best fit on link 4), leaves it for 49 ms,
    then presses it and is located at the press's first tick. Clocked from the graze the delay read
    56 ms; a contact that ends within 20 ticks of its first and is followed by 20 without 1 N of
    force is a graze, and the clock starts at the press: 0 ms. A contact that lasts, leaves and
    comes back keeps its first clock (the Panda's trial 18: link 6 from tick 67, located at 99, off
    the plate from 110 to 136): 32 ms.
    """
    row = run_one(ContactSceneConfig(arms=("panda",), baseline=False), "panda", 33)
    assert row["link"] == "panda_link5"
    assert row["delay_ms"] <= 2.0 and row["detect_delay_ms"] <= 2.0  # measured 0 and 0
    row = run_one(ContactSceneConfig(arms=("panda",), baseline=False), "panda", 18)
    assert row["link"] == "panda_link6" and row["status"] == "located"
    assert row["delay_ms"] > 20.0  # the first contact's clock: measured 32 ms (from the re-contact, 6)


def test_a_point_that_still_fits_the_torques_stays_where_it_is_under_load():
    """The Panda's trial 39 of the full scene (seed 1): link 5 pressed at 20 N.

    The estimate flickers between "located" (well-fitting points 3-5 cm apart), "ambiguous" (5-7
    cm) and "unobservable" (a point on link 4 fits as well) while the contact is held, and the
    located points scatter by 1-2 cm. A compliance point that followed each located estimate and
    was released after 20 ticks that did not locate it jumped 71 times and faded out and in under
    load three times; the gains changed with each, and the tail's force was 0.62 of what the
    compliance asked. The standing point still fits those torques as well as the best: not
    released, and drifting towards the located points' running mean rather than jumping to each,
    it stands 8 mm from Drake's contact and the force is what the compliance asks (measured 1.011).
    """
    row = run_one(ContactSceneConfig(arms=("panda",), baseline=False), "panda", 39)
    assert row["link"] == "panda_link5" and row["point_state"] == "contact"
    assert row["statuses"].get("ambiguous", 0) + row["statuses"].get("unobservable", 0) > 40  # the flicker
    assert row["point_releases"] == 0  # measured 3 without the check
    assert row["point_jumps"] <= 3  # measured 0; 71 without the checks
    assert row["point_error_m"] < 0.02  # measured 8 mm
    assert row["force_ratio"] == pytest.approx(1.0, abs=0.05)  # measured 1.011; 0.62 without the checks
