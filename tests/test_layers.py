"""The layers of DESIGN.md section 3: imports go one way, and every module says what it is for.

The library: core (numpy and scipy) <- kinematics (Pinocchio, Coal) <- drake (the only package that
imports pydrake). The applications (multipoint_ctrl.apps) sit on top: nothing in the library imports
them, and importing the library loads none of their dependencies. No import cycles between modules;
no module imports another module's underscore names.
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
REPO = PACKAGE.parent
HEAVY = ("pinocchio", "pydrake", "scipy", "matplotlib", "coal")
MODULES = sorted(PACKAGE.rglob("*.py"))
CORE = sorted((PACKAGE / "core").glob("*.py"))
#: The control layer: numpy and scipy, the core and the errors, as the core.
CONTROL = sorted((PACKAGE / "control").glob("*.py"))
#: The packages of the library; everything else under multipoint_ctrl/ (apps/) is an application.
LIBRARY = ("core", "control", "kinematics", "drake", "franka")
#: What only the applications need (the [report] and [sweep] extras, PyYAML for YAML points files).
APP_DEPENDENCIES = ("dask", "distributed", "pyarrow", "jinja2", "matplotlib", "tqdm", "yaml")


def rel(path: Path) -> str:
    return str(path.relative_to(PACKAGE))


def loaded_after(statement: str) -> dict[str, bool]:
    """Which heavy packages ``statement`` loads, in a fresh interpreter."""
    code = (
        "import json, sys\n"
        f"{statement}\n"
        f"print(json.dumps({{name: any(m == name or m.startswith(name + '.') for m in sys.modules) "
        f"for name in {HEAVY!r}}}))\n"
    )
    out = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, check=True, cwd=REPO, timeout=120
    )
    return json.loads(out.stdout.strip().splitlines()[-1])


@pytest.mark.parametrize(
    "statement",
    [
        "import multipoint_ctrl",
        "from multipoint_ctrl import solve_joint_compliance, CompliancePoint, ConstraintCase",
        "import multipoint_ctrl.core.solver",
        "import multipoint_ctrl.core.points",
    ],
)
def test_the_solver_loads_numpy_alone(statement):
    loaded = loaded_after(statement)
    assert not any(loaded.values()), (statement, loaded)


@pytest.mark.parametrize("module", [f"{p.parent.name}.{p.stem}" for p in CORE + CONTROL if p.stem != "__init__"])
def test_core_and_control_load_no_pinocchio_or_drake(module):
    loaded = loaded_after(f"import multipoint_ctrl.{module}")
    assert not loaded["pinocchio"] and not loaded["pydrake"] and not loaded["coal"], module
    assert not loaded["matplotlib"], module


def test_the_controller_config_loads_numpy_alone():
    loaded = loaded_after("from multipoint_ctrl import ControllerConfig, EnergyTank; ControllerConfig(damping=1.0)")
    assert not any(loaded.values()), loaded


@pytest.mark.parametrize(
    "statement",
    [
        "import multipoint_ctrl.kinematics.robot_model",
        "import multipoint_ctrl.kinematics.multipoint",
        "import multipoint_ctrl.kinematics.obstacle_points",
        "from multipoint_ctrl import MultiPointCompliance, RobotModel, robots",
    ],
)
def test_kinematics_layer_loads_no_drake(statement):
    loaded = loaded_after(statement)
    assert loaded["pinocchio"], statement  # the check above can see a loaded package
    assert not loaded["pydrake"], statement


def imports_of(path: Path) -> list[tuple[int, str, list[str]]]:
    """``(level, module, names)`` for every import in a file; ``level`` > 0 for relative imports;
    a module imported from a relative package (``from . import x``) appears as module ``x``. String
    arguments of ``importlib.import_module`` / ``__import__`` count too."""
    tree = ast.parse(path.read_text(), filename=str(path))
    out = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            out += [(0, a.name, []) for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            names = [a.name for a in node.names]
            if node.module:
                out.append((node.level, node.module, names))
            else:
                out += [(node.level, n, []) for n in names]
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
                out.append((1 if module.startswith(".") else 0, module.lstrip("."), []))
    return out


def test_imports_of_sees_every_form(tmp_path):
    src = tmp_path / "m.py"
    src.write_text(
        "import os, numpy as np\nfrom pydrake.systems import framework\nfrom . import errors\n"
        "from .validate import matrix, _x\nimport importlib\nimportlib.import_module('pinocchio')\n"
        "def f():\n    import scipy.linalg\n"
    )
    assert set(map(lambda t: (t[0], t[1]), imports_of(src))) == {
        (0, "os"),
        (0, "numpy"),
        (0, "pydrake.systems"),
        (1, "errors"),
        (1, "validate"),
        (0, "importlib"),
        (0, "pinocchio"),
        (0, "scipy.linalg"),
    }
    assert (1, "validate", ["matrix", "_x"]) in imports_of(src)


@pytest.mark.parametrize("path", CORE + CONTROL, ids=rel)
def test_core_and_control_import_only_numpy_scipy_stdlib_and_below(path):
    below = ("errors",) if path.parent.name == "core" else ("errors", "core")
    for level, module, _ in imports_of(path):
        top = module.split(".")[0]
        if level == 1:
            continue  # a module of the same layer
        if level == 2:
            assert top in below, f"{rel(path)}: from ..{module}"
        else:
            assert level == 0, f"{rel(path)}: from {'.' * level}{module}"
            assert top in ("numpy", "scipy") or top in sys.stdlib_module_names, f"{rel(path)}: import {module}"


def test_only_drake_package_imports_pydrake():
    offenders = []
    for path in MODULES:
        if path.relative_to(PACKAGE).parts[0] == "drake":
            continue
        offenders += [f"{rel(path)}: {m}" for _, m, _ in imports_of(path) if m.split(".")[0] == "pydrake"]
    assert PACKAGE / "core" / "solver.py" in MODULES
    assert not offenders, offenders


def test_only_franka_package_imports_pylibfranka():
    offenders = []
    for path in MODULES:
        if path.relative_to(PACKAGE).parts[0] == "franka":
            continue
        offenders += [f"{rel(path)}: {m}" for _, m, _ in imports_of(path) if m.split(".")[0] == "pylibfranka"]
    assert any(m.split(".")[0] == "pylibfranka" for _, m, _ in imports_of(PACKAGE / "franka" / "node.py"))
    assert not offenders, offenders


def test_the_franka_tick_loads_no_pylibfranka():
    code = "import sys, multipoint_ctrl.franka, multipoint_ctrl.franka.tick; print('pylibfranka' in sys.modules)"
    out = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, check=True, cwd=REPO, timeout=120
    )
    assert out.stdout.strip().splitlines()[-1] == "False"


def test_pinocchio_and_coal_only_in_kinematics():
    offenders = []
    for path in MODULES:
        if path.relative_to(PACKAGE).parts[0] == "kinematics":
            continue
        offenders += [
            f"{rel(path)}: {m}"
            for lvl, m, _ in imports_of(path)
            if not lvl and m.split(".")[0] in ("pinocchio", "coal")
        ]
    assert not offenders, offenders


def test_no_module_imports_another_modules_underscore_names():
    files = MODULES + sorted((REPO / "benchmarks").glob("*.py"))
    offenders = []
    for path in files:
        for level, module, names in imports_of(path):
            first_party = level > 0 or module.split(".")[0] == "multipoint_ctrl"
            if not first_party:
                continue
            private = [n for n in names if n.startswith("_") and not n.startswith("__")]
            if any(part.startswith("_") and not part.startswith("__") for part in module.split(".")):
                private.append(module)
            offenders += [f"{path.relative_to(REPO)}: {module}.{n}" for n in private]
    assert not offenders, offenders


@pytest.mark.parametrize("path", MODULES, ids=rel)
def test_every_module_opens_with_its_job(path):
    doc = ast.get_docstring(ast.parse(path.read_text()))
    assert doc and doc.strip().splitlines()[0].strip(), f"{rel(path)}: no opening docstring line"


def module_name(path: Path) -> str:
    parts = list(path.relative_to(PACKAGE).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(["multipoint_ctrl", *parts])


def first_party_imports(path: Path, *, top_level_only: bool = False) -> set[str]:
    """The absolute names of the first-party modules (or packages) ``path`` imports."""
    here = module_name(path).split(".")
    package = here if path.name == "__init__.py" else here[:-1]
    tree = ast.parse(path.read_text(), filename=str(path))
    nodes = tree.body if top_level_only else list(ast.walk(tree))
    out: set[str] = set()
    for node in nodes:
        if isinstance(node, ast.ImportFrom):
            if node.level:
                base = package[: len(package) - (node.level - 1)]
                target = ".".join(base + ([node.module] if node.module else []))
            elif node.module and node.module.split(".")[0] == "multipoint_ctrl":
                target = node.module
            else:
                continue
            out.add(target)
            out.update(f"{target}.{a.name}" for a in node.names)  # `from . import x` names a module
        elif isinstance(node, ast.Import):
            out.update(a.name for a in node.names if a.name.split(".")[0] == "multipoint_ctrl")
    return out


def test_first_party_imports_resolve_relative_names(tmp_path):
    assert "multipoint_ctrl.apps.report.page" in first_party_imports(PACKAGE / "apps" / "report" / "pages.py")
    assert "multipoint_ctrl.errors" in first_party_imports(PACKAGE / "core" / "validate.py")


@pytest.mark.parametrize("path", MODULES, ids=rel)
def test_the_library_imports_no_application(path):
    if path.relative_to(PACKAGE).parts[0] == "apps":
        return
    apps = sorted(m for m in first_party_imports(path) if m.startswith("multipoint_ctrl.apps"))
    assert not apps, f"{rel(path)} imports {apps}"


def test_no_import_cycles():
    """Module-level imports between the package's modules form no cycle (a function-level import is
    how an application loads a heavy dependency late, and is not part of the graph)."""
    known = {module_name(p) for p in MODULES}
    graph = {module_name(p): {m for m in first_party_imports(p, top_level_only=True) if m in known} for p in MODULES}
    for name in graph:  # a package imports its __init__ when any of its modules is imported
        graph[name] = {m for m in graph[name] if m != name and not name.startswith(m + ".")}
    seen: dict[str, int] = {}  # 1: on the stack, 2: done
    cycles: list[list[str]] = []

    def visit(node: str, stack: list[str]) -> None:
        seen[node] = 1
        for nxt in sorted(graph[node]):
            if seen.get(nxt) == 1:
                cycles.append(stack[stack.index(nxt) :] + [nxt])
            elif nxt not in seen:
                visit(nxt, [*stack, nxt])
        seen[node] = 2

    for node in sorted(graph):
        if node not in seen:
            visit(node, [node])
    assert not cycles, cycles


def test_the_library_loads_no_application_dependency():
    code = (
        "import json, sys\nimport multipoint_ctrl, multipoint_ctrl.drake\n"
        "from multipoint_ctrl import MultiPointCompliance, RobotModel, robots\n"
        "from multipoint_ctrl.drake import MultiPointComplianceController, simulate\n"
        f"print(json.dumps(sorted(n for n in {APP_DEPENDENCIES!r} "
        "if any(m == n or m.startswith(n + '.') for m in sys.modules))))\n"
    )
    out = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, check=True, cwd=REPO, timeout=120
    )
    assert json.loads(out.stdout.strip().splitlines()[-1]) == []


def test_the_application_check_sees_a_loaded_dependency():
    """The check above can fail: the report's figures do load matplotlib."""
    out = subprocess.run(
        [sys.executable, "-c", "import sys, multipoint_ctrl.apps.report.figures; print('matplotlib' in sys.modules)"],
        capture_output=True,
        text=True,
        check=True,
        cwd=REPO,
        timeout=120,
    )
    assert out.stdout.strip().splitlines()[-1] == "True"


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
        "ControllerConfig",
        "EnergyTank",
        "SampledLoopWarning",
        "UnknownOptionError",
        "impedance_torque",
        "modal_damping",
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


@pytest.mark.parametrize("name", ["experiments", "plotting", "apps", "Any", "annotations", "importlib"])
def test_the_top_level_holds_the_librarys_names_only(name):
    assert name not in multipoint_ctrl.__all__
    assert name not in dir(multipoint_ctrl) or name == "apps" and "apps" not in multipoint_ctrl.__all__
    if name != "apps":  # (the subpackage is an attribute once something imported it)
        with pytest.raises(AttributeError):
            getattr(multipoint_ctrl, name)
