"""``multipoint-ctrl reproduce`` (apps/paper/reproduce.py): every file of the session's ``--quick`` run and the paper's
claim in its runs."""

import json

import numpy as np
import pytest

from multipoint_ctrl.apps.paper.cases import format_fig2_table
from multipoint_ctrl.apps.paper.claims import paper_claims
from multipoint_ctrl.apps.paper.reproduce import clearance_floor, gains_text
from multipoint_ctrl.apps.paper.summaries import claims_text, ratio_text, statics_text, summary_table
from multipoint_ctrl.apps.scenarios import PAPER_Q_C, paper_obstacles
from multipoint_ctrl.drake.results import SimulationResult
from multipoint_ctrl.kinematics import robots
from multipoint_ctrl.kinematics.obstacles import EPA_TOLERANCE, ObstacleScene


@pytest.fixture(scope="module")
def reproduced(quick_reproduce):
    """``(out, paths, progress lines)`` of the session's ``reproduce --quick`` run."""
    return quick_reproduce["out"], quick_reproduce["paths"], quick_reproduce["stdout"].splitlines()


def test_reproduce_writes_everything(reproduced):
    out, paths, messages = reproduced
    for key in ("fig2", "fig_pulse", "fig_step", "sweep", "held_load", "summary", "summary_txt", "animation"):
        assert paths[key].is_file() and paths[key].stat().st_size > 0, key
    assert paths["fig_pulse"].read_bytes()[:4] == b"\x89PNG"
    html = paths["animation"].read_text()
    assert "<html" in html.lower() and "meshcat" in html.lower()
    assert any("[4/4]" in m for m in messages)  # progress was reported per run
    summary = json.loads(paths["summary"].read_text())
    assert len(summary["runs"]) == 4 and len(summary["ratios"]) == 2
    assert {c["case"] for c in summary["fig2"]} == {"under-constrained", "over-constrained", "singular"}


def test_multipoint_keeps_virtual_point_closer_than_baseline(reproduced):
    """The paper's claim (Fig. 4 vs Fig. 5), in every run of the quick sweep."""
    summary = json.loads(reproduced[1]["summary"].read_text())
    for r in summary["ratios"]:
        assert abs(r["peak_y_v1_mp"]) < abs(r["peak_y_v1_as"]), r
    runs = {(r["profile"], r["controller"]): r for r in summary["runs"]}
    # with the pulse, only the baseline's arm reaches the obstacles (clearance 35 mm at rest)
    assert runs[("pulse", "multi-point")]["min_clearance"] > 0.0
    assert runs[("pulse", "active stiffness")]["min_clearance"] < runs[("pulse", "multi-point")]["min_clearance"]
    assert summary["clearance_at_rest"] == pytest.approx(0.035, abs=1e-6)


@pytest.fixture(scope="module")
def summary(quick_reproduce) -> dict:
    return json.loads(quick_reproduce["paths"]["summary"].read_text())


def test_every_file_is_listed_under_the_output_folder(reproduced):
    out, paths, _ = reproduced
    assert set(paths) == {
        "fig2",
        "fig_pulse",
        "fig_step",
        "sweep",
        "held_load",
        "summary",
        "summary_txt",
        "animation",
        "report",
    }
    for p in paths.values():
        assert p.parent == out and p.is_file(), p  # the final folder, not the staging one
    assert sorted(p.name for p in (out / "runs").iterdir()) == [
        "pulse_active_stiffness.npz",
        "pulse_multi-point.npz",
        "step_active_stiffness.npz",
        "step_multi-point.npz",
    ]  # the reference runs: the quick sweep's every run
    marker = json.loads((out / "run_complete.json").read_text())
    assert {p.name for p in paths.values()} <= set(marker["files"])


def test_the_clearance_floor_is_a_link_box_fully_inside_an_obstacle():
    # the obstacles are 0.1 m across the link, the link's collision box 0.03 m thick (urdf/planar_6link.urdf)
    assert clearance_floor() == pytest.approx(-(0.1 / 2 + 0.03 / 2), rel=1e-15)


def test_every_runs_clearance_recomputed_from_its_saved_run(reproduced, summary):
    """Min clearance and time in collision of each row, from runs/*.npz and the scene, every 10 ms as reproduce
    samples them; and the rows' peaks are the saved runs'. Penetrations come from Coal's EPA, to within its
    tolerance: the runs that go through the boxes read the floor to that tolerance."""
    out = reproduced[0]
    scene = ObstacleScene(robots.load("planar_6link"), paper_obstacles())
    assert summary["clearance_at_rest"] == pytest.approx(scene.min_distance(PAPER_Q_C), abs=1e-15)
    assert summary["clearance_floor"] == clearance_floor()
    assert summary["obstacles"] == [repr(o) for o in paper_obstacles()]
    for row in summary["runs"]:
        res = SimulationResult.load(out / "runs" / f"{row['profile']}_{row['controller'].replace(' ', '_')}.npz")
        np.testing.assert_array_equal(row["peak_end"], np.max(np.abs(res.displacements["end"]), axis=0))
        assert res.t[2] - res.t[0] == pytest.approx(0.01, abs=1e-12)  # 5 ms samples, clearance every other one
        d = np.array([scene.min_distance(q) for q in res.q[::2]])
        assert row["min_clearance"] == pytest.approx(d.min(), abs=1e-15)
        assert row["time_in_collision"] == pytest.approx(np.count_nonzero(d < 0) * 0.01, abs=1e-9)
        assert row["min_clearance"] >= clearance_floor() - EPA_TOLERANCE
        if row["profile"] == "step":  # 20 N held: both arms go through the boxes
            assert row["min_clearance"] == pytest.approx(clearance_floor(), abs=EPA_TOLERANCE)
            assert row["time_in_collision"] > 1.0


def test_the_claims_are_computed_from_the_summary_alone(summary):
    assert summary["claims"] == paper_claims(summary)


def test_summary_txt_is_the_tables_of_summary_json(reproduced, summary, fig2_results):
    """summary.txt: the Fig. 2 table, the gains, the runs, the ratios, the statics and the claims, from the numbers
    in summary.json (JSON keeps floats exactly, so the text is the same to the character)."""
    parts = [
        format_fig2_table(list(fig2_results.values())),
        f"Obstacle experiment: {gains_text('measured')}",
        summary_table(summary["runs"]),
        ratio_text(summary["ratios"]),
        statics_text(summary["statics"]),
        claims_text(summary["claims"]),
    ]
    assert reproduced[1]["summary_txt"].read_text() == "\n\n".join(parts) + "\n"
    printed = "\n".join(reproduced[2])
    for part in parts[1:]:  # and progress printed them, under its time stamps
        assert all(line in printed for line in part.split("\n")), part


@pytest.mark.parametrize(
    ("gains", "where"),
    [("measured", "the measured configuration, at every evaluation"), ("desired", "the desired configuration q_c"),
     ("fixed", "q_c, once")],
)  # fmt: skip
def test_gains_text_says_where_the_gains_are_solved(gains, where):
    assert gains_text(gains).startswith(f"gains = {gains!r}: K_j solved at {where}")


def test_summary_json_holds_the_held_load_statics(summary):
    from multipoint_ctrl.apps.paper.held_load import held_load_statics

    held = summary["held_load"]
    again = held_load_statics()
    assert held["corrected_at_q_c"]["fold_N"] == pytest.approx(again["corrected_at_q_c"]["fold_N"], rel=1e-9)
    for law in ("paper_law", "load_aware"):
        for key in ("load_N", "compliance_y"):
            np.testing.assert_allclose(held[law][key], again[law][key], rtol=1e-9)
    assert held["closed_loop"] == again["closed_loop"]
