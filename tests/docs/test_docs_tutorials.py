"""The tutorials of the docs site run as their pages show them, and print what the pages say they print
(the FR3 tutorial, which needs franka-sim, is tested in tests/franka/test_fr3_tutorial.py).

Every tutorial is a script (``docs/tutorials/*.py``, ``*.sh``, or one of ``examples/``) that a page
includes with pymdownx.snippets, so the page shows the file itself. A page quotes a script's output
under a marker ``<!-- output: PATH -->``; the quote must match a fresh run: each quoted line a line of
the output, in order, with the same words and every number within 2 % (the closed loops are
deterministic; the margin covers another BLAS), round-off values (below 1e-12) only as round-off, and
wall-clock times left out.
"""

from __future__ import annotations

import json
import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
DOCS = ROOT / "docs"
TUTORIALS = DOCS / "tutorials"
NUMBER = re.compile(r"[-+]?\d+(?:\.\d+)?(?:e[-+]?\d+)?")
WALL_TIME = re.compile(r"\(?[\d.]+ s wall time\)?")
ROUND_OFF = 1e-12


def number(pattern: str, text: str) -> float:
    m = re.search(pattern, text)
    assert m, (pattern, text)
    return float(m.group(1))


def quoted_outputs() -> list[tuple[str, str, str]]:
    """``(page, script, quoted text)`` for every output a page quotes."""
    found = []
    for page in sorted(DOCS.rglob("*.md")):
        for script, text in re.findall(r"<!-- output: (\S+) -->\n```text\n(.*?)```", page.read_text(), re.S):
            found.append((page.relative_to(ROOT).as_posix(), script, text))
    return found


def test_every_tutorial_script_is_on_a_page_and_tested():
    scripts = {p.name for p in TUTORIALS.iterdir() if p.suffix in (".py", ".sh")}
    assert scripts == {"first_points.py", "own_arm.py", "panda_lcm.sh", "sweep_cluster.sh", "fr3_sim.sh"}
    pages = "".join(p.read_text() for p in DOCS.rglob("*.md"))
    for name in scripts:
        assert f'--8<-- "docs/tutorials/{name}"' in pages, name


@pytest.mark.parametrize(("page", "script", "quoted"), quoted_outputs(), ids=lambda x: x if "/" in str(x) else "")
def test_a_page_quotes_what_its_script_prints(script_output, page, script, quoted):
    """Each quoted line is a line of the fresh output, in the same order (a page may leave lines out)."""
    fresh = [WALL_TIME.sub("", line).rstrip() for line in script_output(script).strip().splitlines()]
    start = 0
    for q in (WALL_TIME.sub("", line).rstrip() for line in quoted.strip().splitlines()):
        words = NUMBER.sub("#", q)
        k = next((k for k in range(start, len(fresh)) if NUMBER.sub("#", fresh[k]) == words), None)
        assert k is not None, (page, q, fresh[start:])
        f, start = fresh[k], k + 1
        for a, b in zip(NUMBER.findall(q), NUMBER.findall(f), strict=True):
            a_, b_ = float(a), float(b)
            if abs(a_) < ROUND_OFF:
                assert abs(b_) < ROUND_OFF, (page, q, f)
            else:
                assert b_ == pytest.approx(a_, rel=0.02), (page, q, f)


def test_first_points(script_output):
    out = script_output("docs/tutorials/first_points.py")
    assert "tip" in out.splitlines()[0] and "link3" in out.splitlines()[0]  # robot.frame_names
    assert "case square, rank 6, 6 rows x 6 joints" in out
    assert number(r"max \|J C_j J\^T - C\*\| = ([\d.e+-]+)", out) < ROUND_OFF
    y_multi = number(r"multi-point ([\d.]+) mm", out)
    y_alone = number(r"end-point alone ([\d.]+) mm", out)
    # the reproduce table at B_j = I: 12.2 mm against 47-48 mm (there over 12 s, here the same peak in 2 s)
    assert 10.0 < y_multi < 15.0 and 40.0 < y_alone < 55.0
    assert number(r"ratio ([\d.]+)", out) == pytest.approx(y_multi / y_alone, abs=0.01) and y_multi / y_alone < 0.35


def test_own_arm(script_output):
    out = script_output("docs/tutorials/own_arm.py")
    assert "ur5_robot: 6 joints" in out and "forearm_link" in out and "tool0" in out
    assert "case under-constrained, rank 5" in out
    assert number(r"max \|J C_j J\^T - C\*\| = ([\d.e+-]+)", out) < ROUND_OFF
    rows = dict(
        (m.group(1), (float(m.group(2)), float(m.group(3)), float(m.group(4))))
        for m in re.finditer(
            r"^(multi-point|hand alone)\s+hand x moved ([\d.-]+) mm \(C\* F = ([\d.]+) mm\), "
            r"forearm moved ([\d.]+) mm$",
            out,
            re.M,
        )  # fmt: skip
    )
    (mp_hand, cf, mp_forearm), (as_hand, _, as_forearm) = rows["multi-point"], rows["hand alone"]
    assert cf == pytest.approx(2.0)  # 0.002 m/N x 1 N
    # the held 1 N moves the arm 2 mm: linear to a few per cent (the multi-point arm's geometry changes more)
    assert mp_hand == pytest.approx(cf, rel=0.04) and as_hand == pytest.approx(cf, rel=0.01)
    assert mp_forearm < 0.03 * as_forearm  # the virtual point stays; without it the forearm moves


def test_panda_lcm(script_output):
    out = script_output("docs/tutorials/panda_lcm.sh")
    statuses = number(r"(\d+) commands for \d+ statuses", out)
    assert statuses == number(r"\d+ commands for (\d+) statuses", out) > 700
    assert "each answering its status's utime: True; refused by the driver's checks: 0" in out
    assert number(r"showing none: (\d+)", out) == 0
    assert number(r"largest torque step between commands ([\d.]+) N m", out) <= 1.0
    assert number(r"push: hand moved ([\d.]+) mm", out) > 1.0
    assert "flagged status_stopped = 1" in out


def test_sweep_on_a_cluster(script_output, tmp_path_factory):
    out_dir = tmp_path_factory.mktemp("sweep_cluster")
    out = script_output("docs/tutorials/sweep_cluster.sh", str(out_dir))
    assert re.search(r"scheduler at tcp://127\.0\.0\.1:\d+", out), out
    assert re.search(r"4 runs in [\d.]+ s on 1 workers \(0 failed\)", out), out
    summary = json.loads((out_dir / "sweep" / "summary.json").read_text())
    assert "4 valid runs" in out and (out_dir / "sweep" / "report.html").is_file(), summary.keys()
