"""Offline Meshcat animations (drake/animation.py): the label overlay inserted into a page, the
checks on the trajectories, and one short page written from the six-link arm."""

from __future__ import annotations

import json
import re

import numpy as np
import pytest

from multipoint_ctrl.drake.animation import label_page, write_animation_html
from multipoint_ctrl.errors import InputError
from multipoint_ctrl.kinematics import robots

PAGE = "<html><body><div>viewer</div></body></html>"


def anchors_of(html: str) -> list[dict]:
    data = re.search(r"const anchors = (\[.*?\]);", html).group(1)
    return json.loads(data.replace("<\\/", "</"))


def test_label_page_inserts_the_overlay_before_the_last_body_end():
    page = "<html><body>a</body><script>'</body>'</script></body></html>"  # the last </body> is the page's
    out = label_page(page, [{"text": "multi-point", "p": (0, 1.4, 0.9)}], "pulse 0.1 s")
    assert out.startswith(page[: page.rfind("</body>")]) and out.endswith("</body></html>")
    assert 'id="mpc-banner"' in out and '<b id="mpc-run">pulse 0.1 s</b>' in out
    assert anchors_of(out) == [{"text": "multi-point", "p": [0.0, 1.4, 0.9]}]


def test_label_page_escapes_what_it_inserts():
    out = label_page(PAGE, [{"text": "</script><b>x", "p": [0, 0, 0]}], "<i>run</i> & co")
    assert "&lt;i&gt;run&lt;/i&gt; &amp; co" in out and "<i>run</i>" not in out
    # a label cannot close the script: "</" is written "<\/" in the JSON
    script = out[out.index("<script>") : out.index("</script>", out.index("<script>"))]
    assert "</" not in script.replace("<\\/", "")
    assert anchors_of(out)[0]["text"] == "</script><b>x"


def test_label_page_needs_a_body():
    with pytest.raises(InputError, match="page: expected an HTML page with </body>, got none"):
        label_page("<html></html>", [])


def test_trajectory_checks():
    urdf = robots.urdf_path("planar_6link")
    t = np.linspace(0.0, 0.1, 3)
    with pytest.raises(InputError, match=r"trajectories: expected at least one \(t, q\) pair, got none"):
        write_animation_html("x.html", urdf, {})
    with pytest.raises(InputError, match="urdf_path, urdf_text: expected a URDF file or text, got neither"):
        write_animation_html("x.html", None, {"a": (t, np.zeros((3, 6)))})
    with pytest.raises(
        InputError, match=r"trajectories\['b'\]: expected t \(N,\) and q \(N, 6\), got \(3,\) and \(3, 5\)"
    ):
        write_animation_html("x.html", urdf, {"a": (t, np.zeros((3, 6))), "b": (t, np.zeros((3, 5)))})
    with pytest.raises(InputError, match=r"got \(3,\) and \(2, 6\)"):
        write_animation_html("x.html", urdf, {"a": (t, np.zeros((2, 6)))})


def test_a_short_page_of_two_copies(tmp_path):
    urdf = robots.urdf_path("planar_6link")
    t = np.array([0.0, 0.2])
    q = np.array([np.zeros(6), np.full(6, 0.3)])
    path = write_animation_html(
        tmp_path / "out" / "anim.html",
        urdf,
        {"multi-point": (t, q), "active stiffness": (t, -q)},
        frame_rate=10.0,
        spacing=(0.0, 1.5, 0.0),
        label_offset=(0.0, 0.0, 1.0),
        run_name="a test run",
    )
    assert path == tmp_path / "out" / "anim.html" and path.is_file()
    html = path.read_text()
    assert html.rstrip().endswith("</html>") and '<b id="mpc-run">a test run</b>' in html
    # the k-th copy's label sits at k * spacing + label_offset
    assert anchors_of(html) == [
        {"text": "multi-point", "p": [0.0, 0.0, 1.0]},
        {"text": "active stiffness", "p": [0.0, 1.5, 1.0]},
    ]
    assert not re.search(r"""<script[^>]*\ssrc=["']?https?:""", html)  # offline: the viewer is inlined
