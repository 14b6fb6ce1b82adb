"""The distribution: one version, the wheel ships every module, the URDFs, the command and the licence."""

import ast
import email
import importlib.metadata
import re
import subprocess
import sys
import tomllib
import zipfile
from pathlib import Path

import pytest

import multipoint_ctrl

ROOT = Path(__file__).resolve().parents[1]


def pyproject():
    with open(ROOT / "pyproject.toml", "rb") as f:
        return tomllib.load(f)


@pytest.fixture(scope="module")
def wheel(tmp_path_factory):
    out = tmp_path_factory.mktemp("wheel")
    proc = subprocess.run(
        [sys.executable, "-m", "pip", "wheel", "--no-deps", "-q", "-w", str(out), str(ROOT)],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert proc.returncode == 0, proc.stderr[-2000:]
    (whl,) = out.glob("multipoint_ctrl-*.whl")
    return whl


def wheel_metadata(whl):
    z = zipfile.ZipFile(whl)
    (name,) = [n for n in z.namelist() if n.endswith(".dist-info/METADATA")]
    return email.message_from_bytes(z.read(name))


def test_version_is_the_distributions():
    assert multipoint_ctrl.__version__ == importlib.metadata.version("multipoint_ctrl")


def test_installed_version_is_pyprojects():
    """The installed metadata is not stale: pyproject.toml is the one place the version is written."""
    assert multipoint_ctrl.__version__ == pyproject()["project"]["version"], "re-run `pip install -e .`"


def test_wheel_holds_the_urdfs_and_the_packages(wheel):
    names = set(zipfile.ZipFile(wheel).namelist())
    for f in (
        "multipoint_ctrl/urdf/planar_6link.urdf",
        "multipoint_ctrl/urdf/planar_7link.urdf",
        "multipoint_ctrl/urdf/fr3.urdf",
        "multipoint_ctrl/urdf/fr3/LICENSE",
        "multipoint_ctrl/urdf/fr3/NOTICE",
        "multipoint_ctrl/urdf/fr3/fr3.xml",
        "multipoint_ctrl/urdf/fr3/meshes/link0_coll.stl",
        "multipoint_ctrl/urdf/fr3/meshes/hand_coll.stl",
        "multipoint_ctrl/core/solver.py",
        "multipoint_ctrl/kinematics/multipoint.py",
        "multipoint_ctrl/drake/controller.py",
        "multipoint_ctrl/apps/paper/experiment.py",
        "multipoint_ctrl/apps/report/templates/report.html.j2",
        "multipoint_ctrl/py.typed",
        "multipoint_ctrl/urdf/drake_models/package.xml",
        "multipoint_ctrl/urdf/drake_models/iiwa_description/urdf/iiwa14_no_collision.urdf",
        "multipoint_ctrl/urdf/drake_models/iiwa_description/meshes/iiwa14/visual/link_7.bin",
        "multipoint_ctrl/urdf/drake_models/wsg_50_description/sdf/schunk_wsg_50_with_tip.sdf",
        "multipoint_ctrl/urdf/drake_models/wsg_50_description/LICENSE",
    ):
        assert f in names, f
    entry = next(n for n in names if n.endswith("entry_points.txt"))
    assert "multipoint-ctrl = multipoint_ctrl.apps.cli:main" in zipfile.ZipFile(wheel).read(entry).decode()


def test_wheel_holds_every_module(wheel):
    """A subpackage missing from [tool.setuptools] packages would be left out of the wheel silently."""
    names = set(zipfile.ZipFile(wheel).namelist())
    source = {p.relative_to(ROOT).as_posix() for p in (ROOT / "multipoint_ctrl").rglob("*.py")}
    assert source, ROOT
    assert source <= names, sorted(source - names)


def test_wheel_metadata_version_license_and_dependencies(wheel):
    meta = wheel_metadata(wheel)
    assert meta["Version"] == pyproject()["project"]["version"] == multipoint_ctrl.__version__
    assert meta["License-Expression"] == "BSD-3-Clause"
    assert meta.get_all("License-File") == ["LICENSE"]
    names = set(zipfile.ZipFile(wheel).namelist())
    (licence,) = [n for n in names if n.endswith(".dist-info/licenses/LICENSE")]
    assert "BSD 3-Clause License" in zipfile.ZipFile(wheel).read(licence).decode()
    required = {re.split(r"[ ;<>=!~\[]", r, maxsplit=1)[0] for r in meta.get_all("Requires-Dist")}
    assert {"numpy", "scipy", "matplotlib", "pin", "coal", "drake", "example-robot-data"} <= required


# the cmeel wheels (pin, coal) install their modules where packages_distributions() does not look
CMEEL_DISTRIBUTIONS = {"pinocchio": "pin", "coal": "coal"}


def third_party_imports(paths, *, top_level_only: bool = False) -> set[str]:
    imported = set()
    for path in paths:
        tree = ast.parse(path.read_text(), str(path))
        for node in tree.body if top_level_only else ast.walk(tree):
            if isinstance(node, ast.Import):
                imported |= {a.name.split(".")[0] for a in node.names}
            elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
                imported.add(node.module.split(".")[0])
    return imported - set(sys.stdlib_module_names) - {"multipoint_ctrl", "__future__"}


def distribution_of(module: str) -> str | None:
    return CMEEL_DISTRIBUTIONS.get(module) or importlib.metadata.packages_distributions().get(module, [None])[0]


def names(requirements) -> set[str]:
    return {re.split(r"[ ;<>=!~\[]", d, maxsplit=1)[0].lower() for d in requirements}


def test_every_direct_import_is_declared():
    """The library imports only its [project] dependencies at module level; an optional backend (inside a
    function, as drake/lcm_iiwa_station.py loads manipulation) and an application may import an extra's."""
    project = pyproject()["project"]
    base = names(project["dependencies"])
    extras = set().union(*(names(v) for v in project["optional-dependencies"].values()))
    package = ROOT / "multipoint_ctrl"
    apps = sorted((package / "apps").rglob("*.py"))
    franka = sorted((package / "franka").rglob("*.py"))  # the library's one package on an extra, [franka], at its top
    library = sorted(set(package.rglob("*.py")) - set(apps) - set(franka))
    third_party = third_party_imports(library, top_level_only=True)
    assert {"numpy", "pinocchio", "pydrake", "coal"} <= third_party, third_party
    for module in sorted(third_party):
        dist = distribution_of(module)
        assert dist and dist.lower() in base, (
            f"{module} (distribution {dist}) is imported by the library but not a dependency"
        )
    optional = third_party_imports(library) - third_party
    assert "manipulation" in optional, optional
    for module in sorted(optional):
        dist = distribution_of(module)
        assert dist and dist.lower() in base | extras, f"{module} (distribution {dist}) is imported but in no extra"
    for module in sorted(third_party_imports(franka) - third_party):
        assert distribution_of(module) in names(project["optional-dependencies"]["franka"]), module
    app_modules = third_party_imports(apps)
    assert {"matplotlib", "dask", "jinja2"} <= app_modules, app_modules
    for module in sorted(app_modules):
        dist = distribution_of(module)
        if module == "yaml":  # PyYAML, for YAML points files: Drake requires it
            assert "pyyaml" in names(importlib.metadata.requires("drake") or []), "drake no longer requires PyYAML"
            continue
        assert dist and dist.lower() in base | extras, f"{module} (distribution {dist}) is imported but in no extra"


def test_the_base_dependencies_are_the_librarys():
    assert names(pyproject()["project"]["dependencies"]) == {
        "numpy",
        "scipy",
        "pin",
        "coal",
        "drake",
        "example-robot-data",
    }


def test_installed_layout_finds_the_urdfs(wheel, tmp_path, monkeypatch):
    """robots.urdf_dir() looks inside the package first, as it is laid out in the wheel."""
    zipfile.ZipFile(wheel).extractall(tmp_path)
    code = (
        "import multipoint_ctrl.kinematics.robots as r, pathlib, sys; d = r.urdf_dir(); "
        "assert pathlib.Path(sys.argv[1]) in d.parents, d; print(d); "
        "assert r.load('fr3').package_dirs == [str(d)]  # the FR3's meshes found in the package"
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


def test_the_docs_extra_pins_the_versions_installed_and_test_brings_it():
    """[docs] pins the site's tools at the versions the strict build was tested with; [test] (the quick start's
    install, whose tests build the site) brings it, and [dev] (CI's install) brings [test]."""
    extras = pyproject()["project"]["optional-dependencies"]
    pinned = {}
    for requirement in extras["docs"]:
        name, version = re.fullmatch(r"([\w.-]+)(?:\[\w+\])?==([\w.]+)", requirement).groups()
        pinned[name.lower()] = version
    assert {"mkdocs", "mkdocs-material", "mkdocstrings", "mkdocstrings-python"} <= set(pinned), pinned
    for name, version in pinned.items():
        assert importlib.metadata.version(name) == version, f"{name}: installed {importlib.metadata.version(name)}"
    assert any(re.fullmatch(r"multipoint_ctrl\[[\w,]*\bdocs\b[\w,]*\]", d) for d in extras["test"]), extras["test"]
    assert any(re.fullmatch(r"multipoint_ctrl\[[\w,]*\btest\b[\w,]*\]", d) for d in extras["dev"]), extras["dev"]
