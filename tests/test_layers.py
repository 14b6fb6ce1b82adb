"""The layers of DESIGN.md section 3: imports go one way.

numpy maths (compliance, _validate, errors, points) <- Pinocchio kinematics (kinematics, controller,
robots) <- Drake systems (drake/, the only package that imports pydrake).
"""

from __future__ import annotations

import ast
import json
import subprocess
import sys
from pathlib import Path

import pytest

import multipoint_ctrl

PACKAGE = Path(multipoint_ctrl.__file__).resolve().parent
NUMPY_LAYER = ["core/solver.py", "core/validate.py", "errors.py", "core/points.py"]
HEAVY = ("pinocchio", "pydrake", "scipy", "matplotlib")


def loaded_after(statement: str) -> dict[str, bool]:
    """Which heavy packages ``statement`` loads, in a fresh interpreter."""
    code = (
        "import json, sys\n"
        f"{statement}\n"
        f"print(json.dumps({{name: any(m == name or m.startswith(name + '.') for m in sys.modules) "
        f"for name in {HEAVY!r}}}))\n"
    )
    out = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, check=True, cwd=PACKAGE.parent, timeout=120
    )
    return json.loads(out.stdout.strip().splitlines()[-1])


@pytest.mark.parametrize(
    "statement",
    [
        "import multipoint_ctrl.core.solver",
        "import multipoint_ctrl",
        "from multipoint_ctrl import solve_joint_compliance, CompliancePoint, ConstraintCase",
        "import multipoint_ctrl.core.points",
    ],
)
def test_numpy_layer_loads_no_pinocchio_or_drake(statement):
    loaded = loaded_after(statement)
    assert not loaded["pinocchio"], statement
    assert not loaded["pydrake"], statement
    assert not loaded["scipy"], statement  # the solver is numpy only
    assert not loaded["matplotlib"], statement


@pytest.mark.parametrize(
    "statement",
    [
        "import multipoint_ctrl.kinematics.robot_model",
        "import multipoint_ctrl.kinematics.multipoint",
        "import multipoint_ctrl.kinematics.robots",
        "from multipoint_ctrl import MultiPointCompliance, RobotModel, robots",
    ],
)
def test_kinematics_layer_loads_no_drake(statement):
    loaded = loaded_after(statement)
    assert loaded["pinocchio"], statement  # the check above can see a loaded package
    assert not loaded["pydrake"], statement


def imports_of(path: Path) -> list[tuple[int, str]]:
    """``(level, module)`` for every import in a file; ``level`` > 0 for relative imports; names
    imported from a relative package (``from . import x``) appear as ``x``. String arguments of
    ``importlib.import_module`` / ``__import__`` count too."""
    tree = ast.parse(path.read_text(), filename=str(path))
    out = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            out += [(0, a.name) for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            if node.module:
                out.append((node.level, node.module))
            else:
                out += [(node.level, a.name) for a in node.names]
        elif (
            isinstance(node, ast.Call)
            and node.args
            and isinstance(node.args[0], ast.Constant)
            and isinstance(node.args[0].value, str)
        ):
            fn = node.func
            name = fn.attr if isinstance(fn, ast.Attribute) else getattr(fn, "id", "")
            if name in ("import_module", "__import__"):
                module = node.args[0].value
                out.append((1 if module.startswith(".") else 0, module.lstrip(".")))
    return out


def test_imports_of_sees_every_form(tmp_path):
    src = tmp_path / "m.py"
    src.write_text(
        "import os, numpy as np\nfrom pydrake.systems import framework\nfrom . import errors\n"
        "from ._validate import matrix\nimport importlib\nimportlib.import_module('pinocchio')\n"
        "def f():\n    import scipy.linalg\n"
    )
    assert set(imports_of(src)) == {
        (0, "os"),
        (0, "numpy"),
        (0, "pydrake.systems"),
        (1, "errors"),
        (1, "_validate"),
        (0, "importlib"),
        (0, "pinocchio"),
        (0, "scipy.linalg"),
    }


@pytest.mark.parametrize("filename", NUMPY_LAYER)
def test_numpy_layer_imports_only_numpy_stdlib_and_own_modules(filename):
    allowed_own = {"errors", "validate", "core"}
    for level, module in imports_of(PACKAGE / filename):
        top = module.split(".")[0]
        if level:
            assert level <= 2 and top in allowed_own, f"{filename}: from {'.' * level}{module}"
        else:
            assert top == "numpy" or top in sys.stdlib_module_names, f"{filename}: import {module}"


def test_compliance_imports_only_errors_and_validate():
    own = {m.split(".")[0] for level, m in imports_of(PACKAGE / "core/solver.py") if level}
    assert own <= {"errors", "validate"}


def test_only_drake_package_imports_pydrake():
    files = sorted(PACKAGE.rglob("*.py"))
    assert PACKAGE / "core/solver.py" in files
    offenders = []
    for path in files:
        rel = path.relative_to(PACKAGE)
        if rel.parts[0] == "drake":
            continue
        for _, module in imports_of(path):
            if module.split(".")[0] == "pydrake":
                offenders.append(f"{rel}: {module}")
    assert not offenders, offenders


def test_pinocchio_only_in_kinematics_layer():
    for path in sorted(PACKAGE.rglob("*.py")):
        rel = path.relative_to(PACKAGE)
        if str(rel) in NUMPY_LAYER:
            modules = {m.split(".")[0] for level, m in imports_of(path) if not level}
            assert "pinocchio" not in modules, rel


def test_public_api_names():
    """DESIGN.md section 4: these names are fixed."""
    for name in (
        "solve_joint_compliance",
        "ComplianceSolution",
        "ConstraintCase",
        "CompliancePoint",
        "RobotModel",
        "MultiPointCompliance",
        "robots",
        "MultipointCtrlError",
    ):
        assert name in multipoint_ctrl.__all__
        assert getattr(multipoint_ctrl, name) is not None
    assert {c.value for c in multipoint_ctrl.ConstraintCase} == {
        "under-constrained",
        "over-constrained",
        "square",
        "singular",
    }
    fields = multipoint_ctrl.ComplianceSolution.__dataclass_fields__
    for name in ("C_joint", "K_joint", "rank", "case", "C_achieved", "cost"):
        assert name in fields
    with pytest.raises(AttributeError):
        multipoint_ctrl.not_a_name  # noqa: B018
