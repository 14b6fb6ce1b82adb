"""Run folders (experiments/output.py): a run reaches its folder whole, with its marker last, or not at all."""

from __future__ import annotations

import json

import pytest

from multipoint_ctrl.apps.output import MARKER, check_out_dir, run_files, staged_output
from multipoint_ctrl.errors import InputError


def write(folder, files):
    for name, text in files.items():
        (folder / name).parent.mkdir(parents=True, exist_ok=True)
        (folder / name).write_text(text)


def test_a_finished_run_replaces_the_previous_one(tmp_path):
    with staged_output(tmp_path, "first") as stage:
        write(stage, {"a.json": "1", "old_only.png": "x", "runs/r1.npz": "r"})
    (tmp_path / "mine.txt").write_text("not a run's file")
    with staged_output(tmp_path, "second") as stage:
        assert stage.parent == tmp_path and stage.name.startswith(".")
        write(stage, {"a.json": "2", "b.html": "page"})
        assert (tmp_path / "a.json").read_text() == "1"  # nothing moves before the run is complete
    assert {p.name for p in tmp_path.iterdir()} == {MARKER, "a.json", "b.html", "mine.txt"}  # runs/ went too
    assert (tmp_path / "a.json").read_text() == "2"
    marker = json.loads((tmp_path / MARKER).read_text())
    assert marker["complete"] is True and marker["command"] == "second"
    assert run_files(tmp_path) == ["a.json", "b.html"]


def test_an_interrupted_run_leaves_the_folder_as_it_was(tmp_path):
    with staged_output(tmp_path, "first") as stage:
        write(stage, {"a.json": "1"})
    before = {p.name: p.read_text() for p in tmp_path.iterdir()}
    with pytest.raises(KeyboardInterrupt), staged_output(tmp_path, "second") as stage:
        write(stage, {"a.json": "2", "c.json": "3"})
        raise KeyboardInterrupt
    assert {p.name: p.read_text() for p in tmp_path.iterdir()} == before


def test_no_complete_run_without_a_marker(tmp_path):
    assert run_files(tmp_path) is None
    (tmp_path / MARKER).write_text("{broken")
    assert run_files(tmp_path) is None


@pytest.mark.parametrize("name", ["", "  "])
def test_an_empty_folder_name_is_refused(name):
    with pytest.raises(InputError, match="out_dir: expected a folder name"):
        check_out_dir(name)
