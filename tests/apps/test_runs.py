"""apps/runs.py: the runners' skeleton (runs in turn, the push, the output folder, the text table)."""

from __future__ import annotations

import numpy as np
import pytest

import multipoint_ctrl as mpc
from multipoint_ctrl.apps.runs import Run, disturbance, run_all, text_table, write_outputs
from multipoint_ctrl.drake import Pulse, Step


def test_text_table_widths_and_alignment():
    text = text_table(("name", "x [mm]"), [["a", "1.5"], ["long name", "-12.25"]], key="x: along the link")
    lines = text.splitlines()
    assert lines[0] == "name       x [mm]"  # each column as wide as its widest cell, two spaces apart
    assert lines[1] == "-" * len(lines[0])
    assert lines[2] == "a             1.5"  # text left, numbers right
    assert lines[3] == "long name  -12.25"
    assert lines[4] == "x: along the link"
    assert text_table(("a",), []).splitlines() == ["a", "-"]
    with pytest.raises(mpc.InputError, match=r"^rows: expected 2 cells a row, got 1"):
        text_table(("a", "b"), [["only one"]])


def test_disturbance_profiles():
    pulse = disturbance("tip", "pulse", start=0.5, pulse_duration=0.1, force=[1.0, 2.0, 0.0])
    assert isinstance(pulse.profile, Pulse) and pulse.frame == "tip"
    np.testing.assert_array_equal(pulse.force, [1.0, 2.0, 0.0])  # stored as given
    np.testing.assert_array_equal(pulse.torque, np.zeros(3))
    assert pulse.profile(0.55) == 1.0 and pulse.profile(0.65) == 0.0 and pulse.profile(0.45) == 0.0
    step = disturbance(
        "tip", "step", start=0.2, pulse_duration=0.1, force=[0, 0, 1], torque=[0, 0, 2], offset=[0.1, 0, 0]
    )
    assert isinstance(step.profile, Step) and step.profile(5.0) == 1.0 and step.profile(0.1) == 0.0
    np.testing.assert_array_equal(step.offset, [0.1, 0.0, 0.0])
    np.testing.assert_array_equal(step.torque, [0.0, 0.0, 2.0])
    with pytest.raises(mpc.InputError, match=r"^profile: expected one of 'pulse', 'step', got 'ramp'"):
        disturbance("tip", "ramp", start=0.0, pulse_duration=0.1, force=[0, 0, 0])


def test_write_outputs_moves_a_complete_run_in_and_keeps_the_old_one_on_failure(tmp_path):
    out = tmp_path / "out"

    def make(folder):
        (folder / "a.txt").write_text("first")
        return {"a": folder / "a.txt"}

    paths = write_outputs(out, "test", make)
    assert paths == {"a": out / "a.txt"} and paths["a"].read_text() == "first"

    def broken(folder):
        (folder / "a.txt").write_text("half")
        raise RuntimeError("stopped halfway")

    with pytest.raises(RuntimeError, match="halfway"):
        write_outputs(out, "test", broken)
    assert (out / "a.txt").read_text() == "first"  # the previous complete run is what the folder holds


def test_run_all_runs_each_in_turn(paper_mp, paper_q):
    push = disturbance("tip", "pulse", start=0.0, pulse_duration=0.02, force=[0.0, -1.0, 0.0])
    plan = [
        Run("still", paper_mp, paper_q, 0.05, None, mpc.ControllerConfig(), tags={"k": 1}),
        Run("pushed", paper_mp, paper_q, 0.05, push, mpc.ControllerConfig(damping=2.0), sample_dt=0.01, tags={"k": 2}),
    ]
    done = list(run_all(plan))
    assert [(c, r.label, r.tags["k"]) for c, r, _, _ in done] == [("[1/2]", "still", 1), ("[2/2]", "pushed", 2)]
    (_, _, still, wall), (_, _, pushed, _) = done[0], done[1]
    assert wall > 0.0
    assert np.max(np.abs(still.q - paper_q)) < 1e-9  # at rest at q_c, nothing moves it
    assert np.max(np.abs(pushed.q - paper_q)) > 1e-5  # the pulse moves the arm
    assert pushed.t[1] - pushed.t[0] == pytest.approx(0.01)  # the run's own logging period
