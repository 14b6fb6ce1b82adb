"""The wheel ships what a non-editable install needs: the bundled URDFs and the command."""

import subprocess
import sys
import zipfile

import pytest


@pytest.fixture(scope="module")
def wheel(tmp_path_factory):
    from pathlib import Path

    root = Path(__file__).resolve().parents[1]
    out = tmp_path_factory.mktemp("wheel")
    proc = subprocess.run(
        [sys.executable, "-m", "pip", "wheel", "--no-deps", "-q", "-w", str(out), str(root)],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert proc.returncode == 0, proc.stderr[-2000:]
    (whl,) = out.glob("multipoint_ctrl-*.whl")
    return whl


def test_wheel_holds_the_urdfs_and_the_packages(wheel):
    names = set(zipfile.ZipFile(wheel).namelist())
    for f in (
        "multipoint_ctrl/urdf/planar_6link.urdf",
        "multipoint_ctrl/urdf/planar_7link.urdf",
        "multipoint_ctrl/drake/controller.py",
        "multipoint_ctrl/experiments/paper.py",
        "multipoint_ctrl/py.typed",
    ):
        assert f in names, f
    entry = next(n for n in names if n.endswith("entry_points.txt"))
    assert "multipoint-ctrl = multipoint_ctrl.cli:main" in zipfile.ZipFile(wheel).read(entry).decode()


def test_installed_layout_finds_the_urdfs(wheel, tmp_path, monkeypatch):
    """robots.urdf_dir() looks inside the package first, as it is laid out in the wheel."""
    zipfile.ZipFile(wheel).extractall(tmp_path)
    code = (
        "import multipoint_ctrl.kinematics.robots as r, pathlib, sys; d = r.urdf_dir(); "
        "assert pathlib.Path(sys.argv[1]) in d.parents, d; print(d)"
    )
    proc = subprocess.run(
        [sys.executable, "-c", code, str(tmp_path)],
        capture_output=True,
        text=True,
        env={"PYTHONPATH": str(tmp_path), "PATH": "/usr/bin:/bin"},
        cwd=tmp_path,
        timeout=120,
    )
    assert proc.returncode == 0, proc.stderr[-2000:]
