"""What a URDF says before any library parses it (kinematics/urdf.py): root link, joints, mimic
joints, damping, meshes and the package folders that resolve them. Small URDFs written here, and
example-robot-data's Panda."""

from __future__ import annotations

from pathlib import Path

import pytest

from multipoint_ctrl.errors import InputError
from multipoint_ctrl.kinematics import robots
from multipoint_ctrl.kinematics.urdf import (
    UrdfJoint,
    find_package_dirs,
    joints,
    mesh_uris,
    parse_urdf,
    resolve_mesh,
    root_link,
)

ARM = """<robot name="arm">
  <link name="base"><visual><geometry><mesh filename="package://kit/meshes/base.stl"/></geometry></visual></link>
  <link name="a"><collision><geometry><mesh filename="meshes/a.stl"/></geometry></collision></link>
  <link name="b"><visual><geometry><box size="1 1 1"/></geometry></visual></link>
  <link name="c"/>
  <joint name="j1" type="revolute"><parent link="base"/><child link="a"/>
    <dynamics damping="0.5" friction="0.1"/></joint>
  <joint name="j2" type="continuous"><parent link="a"/><child link="b"/><dynamics damping="2"/></joint>
  <joint name="j3" type="prismatic"><parent link="b"/><child link="c"/><mimic joint="j2" multiplier="2"/>
    <dynamics damping="" friction="lots"/></joint>
</robot>
"""


def test_parse_text_and_file(tmp_path):
    root = parse_urdf(ARM, text=True)
    assert root.tag == "robot" and root.get("name") == "arm"
    path = tmp_path / "arm.urdf"
    path.write_text(ARM)
    assert parse_urdf(path).get("name") == "arm"
    assert parse_urdf(str(path)).get("name") == "arm"


def test_parse_errors_say_what_was_expected(tmp_path):
    with pytest.raises(
        InputError, match=r"^path: expected a URDF file \(XML with a <robot> root element\), got URDF text"
    ):
        parse_urdf("<robot>", text=True)
    with pytest.raises(InputError, match=r"got <sdf> in URDF text"):
        parse_urdf("<sdf/>", text=True)
    binary = tmp_path / "arm.urdf"
    binary.write_bytes(b"\xff\xfe\x00<robot/>")
    with pytest.raises(InputError, match="path: expected a URDF file"):
        parse_urdf(binary)
    other = tmp_path / "model.xml"
    other.write_text("<model/>")
    with pytest.raises(InputError, match=rf"got <model> in '{other}'"):
        parse_urdf(other)


def test_root_link():
    assert root_link(parse_urdf(ARM, text=True)) == "base"
    two = ARM.replace('<link name="c"/>', '<link name="c"/><link name="loose"/>')
    with pytest.raises(
        InputError, match=r"urdf_path: expected a URDF with exactly one root link, got \['base', 'loose'\]"
    ):
        root_link(parse_urdf(two, text=True))
    cycle = (
        '<robot name="r"><link name="a"/>'
        '<joint name="j" type="fixed"><parent link="a"/><child link="a"/></joint></robot>'
    )
    with pytest.raises(InputError, match=r"got \[\]"):
        root_link(parse_urdf(cycle, text=True))


def test_joints_types_mimic_damping_friction():
    out = joints(parse_urdf(ARM, text=True))
    assert list(out) == ["j1", "j2", "j3"]  # file order
    assert out["j1"] == UrdfJoint("j1", "revolute", None, 0.5, 0.1)
    assert out["j2"] == UrdfJoint("j2", "continuous", None, 2.0, 0.0)  # friction absent: 0
    assert out["j3"] == UrdfJoint("j3", "prismatic", "j2", 0.0, 0.0)  # empty or unreadable numbers: 0


def test_mesh_uris_visual_and_collision():
    assert mesh_uris(parse_urdf(ARM, text=True)) == ["package://kit/meshes/base.stl", "meshes/a.stl"]


@pytest.fixture
def tree(tmp_path) -> Path:
    """share/kit/meshes/base.stl, other/kit/meshes/base.stl, share/kit/urdf/arm.urdf and its meshes/a.stl."""
    for top in ("share", "other"):
        d = tmp_path / top / "kit" / "meshes"
        d.mkdir(parents=True)
        (d / "base.stl").write_text(top)
    urdf_dir = tmp_path / "share" / "kit" / "urdf"
    (urdf_dir / "meshes").mkdir(parents=True)
    (urdf_dir / "meshes" / "a.stl").write_text("a")
    (urdf_dir / "arm.urdf").write_text(ARM)
    return tmp_path


def test_resolve_mesh(tree):
    urdf_dir = tree / "share" / "kit" / "urdf"
    uri = "package://kit/meshes/base.stl"
    assert resolve_mesh(uri, urdf_dir, [tree / "share"]) == tree / "share" / "kit" / "meshes" / "base.stl"
    # the first folder that holds it wins (Pinocchio's rule)
    assert resolve_mesh(uri, urdf_dir, [tree / "other", tree / "share"]).read_text() == "other"
    assert resolve_mesh(uri, urdf_dir, [tree / "empty", str(tree / "share")]).read_text() == "share"
    assert resolve_mesh(uri, urdf_dir, []) is None
    assert resolve_mesh("package://kit/meshes/none.stl", urdf_dir, [tree / "share"]) is None
    # plain and file:// names are paths relative to the URDF's folder, or absolute
    assert resolve_mesh("meshes/a.stl", urdf_dir, []) == urdf_dir / "meshes" / "a.stl"
    assert resolve_mesh("file://meshes/a.stl", urdf_dir, []) == urdf_dir / "meshes" / "a.stl"
    absolute = str(urdf_dir / "meshes" / "a.stl")
    assert resolve_mesh("file://" + absolute, tree, []) == Path(absolute)
    assert resolve_mesh(absolute, tree, []) == Path(absolute)
    assert resolve_mesh("meshes/b.stl", urdf_dir, []) is None
    assert resolve_mesh("meshes", urdf_dir, []) is None  # a folder is not a mesh


def test_find_package_dirs(tree):
    path = tree / "share" / "kit" / "urdf" / "arm.urdf"
    root = parse_urdf(path)
    # the nearest folder above the URDF that holds kit/
    assert find_package_dirs(path, root, []) == [str(tree / "share")]
    # folders given first, kept; nothing added where one of them holds the package
    assert find_package_dirs(path, root, [tree / "other"]) == [str(tree / "other")]
    assert find_package_dirs(path, root, [tree / "nothing"]) == [str(tree / "nothing"), str(tree / "share")]
    lonely = tree / "lonely.urdf"
    lonely.write_text(ARM)
    assert find_package_dirs(lonely, parse_urdf(lonely), []) == []  # no kit/ above it: nothing to add


def test_the_pandas_urdf():
    path = robots.urdf_path("panda")
    root = parse_urdf(path)
    assert root_link(root) == "panda_link0"
    js = joints(root)
    assert [j.name for j in js.values() if j.type == "revolute"] == [f"panda_joint{k}" for k in range(1, 8)]
    assert js["panda_finger_joint2"].mimic == "panda_finger_joint1"
    uris = mesh_uris(root)
    assert uris and all(u.startswith("package://example-robot-data/") for u in uris)
    dirs = find_package_dirs(path, root, [])
    assert dirs == [str(robots.example_robot_data_root())]
    assert all(resolve_mesh(u, path.parent, dirs) is not None for u in uris)
