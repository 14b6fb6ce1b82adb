"""report.html of ``reproduce`` and of the demos, opened in headless Chromium (Debian's package, driven by Playwright).

The page must load with no console error and no network request, show every figure and the
labelled animation, and its claims table must match ``summary.json``. Without Chromium the browser
tests skip with the install command on a developer's machine, and fail in CI (``CI`` set).
"""

from __future__ import annotations

import json
import shutil
import tempfile
from pathlib import Path

import pytest
from chromium_harness import CHROMIUM, FLAGS, need_browser

from multipoint_ctrl.apps import cli
from multipoint_ctrl.apps.report.page import Figure, Report, Table, render_report

#: what a page that opens offline may ask for: itself, and data it carries
OFFLINE_SCHEMES = ("data:", "blob:", "about:")


class Page:
    """A page loaded in a fresh Chromium, with what it logged and asked for."""

    def __init__(self, playwright, path: Path, wait_ms: int = 2500):
        self.console: list[tuple[str, str]] = []
        self.errors: list[str] = []
        self.requests: list[str] = []
        self._profile = tempfile.mkdtemp(prefix="chromium-profile-")  # a fresh --user-data-dir
        self.context = playwright.chromium.launch_persistent_context(
            self._profile,
            executable_path=CHROMIUM,
            headless=True,
            args=FLAGS,
            viewport={"width": 1280, "height": 900},
        )
        self.context.on("request", lambda r: self.requests.append(r.url))
        self.page = self.context.new_page()
        self.page.on("console", lambda m: self.console.append((m.type, m.text)))
        self.page.on("pageerror", lambda e: self.errors.append(str(e)))
        self.url = path.resolve().as_uri()
        self.page.goto(self.url)
        self.page.wait_for_timeout(wait_ms)

    def close(self) -> None:
        self.context.close()
        shutil.rmtree(self._profile, ignore_errors=True)

    def network(self) -> list[str]:
        return [u for u in self.requests if u != self.url and not u.startswith(OFFLINE_SCHEMES)]

    def figures(self) -> list[dict]:
        return self.page.evaluate(
            """() => [...document.querySelectorAll('figure')].map(f => {
                const img = f.querySelector('img'); const r = img.getBoundingClientRect();
                return {id: f.id, complete: img.complete, w: img.naturalWidth, h: img.naturalHeight,
                        shown_w: r.width, src: img.src.slice(0, 22)};
            })"""
        )

    def frame(self):
        """The animation's frame (the iframe's document)."""
        return next(f for f in self.page.frames if f.parent_frame is not None)

    def scroll_to_animation(self, wait_ms: int = 300) -> None:
        """Scroll the page as a reader does, until the animation is in view."""
        self.page.locator("#animation-frame").scroll_into_view_if_needed()
        self.page.wait_for_timeout(wait_ms)

    def clock(self) -> dict:
        """The animation's banner clock: the time it shows [s], how many times it started and ended, how long
        it last held its end [ms] (the page's own clock: the hold does not depend on the test's pace)."""
        return self.frame().evaluate(
            "() => { const c = document.getElementById('mpc-time'); return {time: Number(c.dataset.time), "
            "plays: Number(c.dataset.plays), ends: Number(c.dataset.ends), held: Number(c.dataset.held || 0)}; }"
        )

    def labels(self) -> list[dict]:
        """Each 3-D label's text, display and box in the frame [px]."""
        return self.frame().evaluate(
            """() => [...document.querySelectorAll('.mpc-label')].map(d => {
                const r = d.getBoundingClientRect();
                return {text: d.textContent, display: d.style.display, left: r.left, right: r.right,
                        top: r.top, bottom: r.bottom}; })"""
        )

    def animation(self) -> dict:
        self.scroll_to_animation()
        frame = self.frame()
        first = frame.evaluate("() => Number(document.getElementById('mpc-time').dataset.time)")
        self.page.wait_for_timeout(800)
        return frame.evaluate(
            """(first) => { const c = document.querySelector('canvas');
                return {canvas: c ? [c.width, c.height] : null,
                        labels: [...document.querySelectorAll('.mpc-label')].map(d => [d.textContent, d.style.display]),
                        run: document.getElementById('mpc-run').textContent,
                        first: first, time: Number(document.getElementById('mpc-time').dataset.time)}; }""",
            first,
        )


def _overlapping(labels: list[dict]) -> list[tuple[str, str]]:
    shown = [x for x in labels if x["display"] == "block"]
    return [
        (a["text"], b["text"])
        for i, a in enumerate(shown)
        for b in shown[i + 1 :]
        if a["left"] < b["right"] and b["left"] < a["right"] and a["top"] < b["bottom"] and b["top"] < a["bottom"]
    ]


@pytest.fixture(scope="module")
def playwright():
    """One Playwright driver for the module (the sync API allows one per thread)."""
    need_browser()
    from playwright.sync_api import sync_playwright

    with sync_playwright() as pw:
        yield pw


@pytest.fixture(scope="module")
def quick_run(quick_reproduce):
    """The folder of the session's ``multipoint-ctrl reproduce --quick`` run."""
    return quick_reproduce["out"]


@pytest.fixture(scope="module")
def quick_page(playwright, quick_run):
    page = Page(playwright, quick_run / "report.html")
    yield page
    page.close()


def test_the_page_is_self_contained(quick_run):
    html = (quick_run / "report.html").read_text()
    assert "<script src=" not in html and "<link " not in html  # nothing fetched
    assert html.count('src="data:image/png;base64,') == 4  # the four figures, inlined
    assert "srcdoc=" in html and "multipoint-ctrl reproduce --quick --out" in html
    marker = json.loads((quick_run / "run_complete.json").read_text())
    assert marker["complete"] is True and "report.html" in marker["files"]


def test_the_page_loads_without_errors_or_network(quick_page):
    errors = [text for kind, text in quick_page.console if kind == "error"]
    assert not errors and not quick_page.errors, (errors, quick_page.errors)
    assert quick_page.network() == []


def test_every_figure_appears(quick_page):
    figures = quick_page.figures()
    assert [f["id"] for f in figures] == ["figure-pulse", "figure-step", "figure-sweep", "figure-held-load"]
    for f in figures:
        assert f["complete"] and f["w"] > 500 and f["h"] > 300 and f["shown_w"] > 500, f


def test_the_animation_appears_labelled_and_plays(quick_page):
    anim = quick_page.animation()
    assert anim["canvas"] and min(anim["canvas"]) > 100
    assert [text for text, _ in anim["labels"]] == ["multi-point", "active stiffness"]
    assert all(display == "block" for _, display in anim["labels"])  # both arms are in view
    assert "pulse 0.1 s" in anim["run"] and "B_j = 1 I" in anim["run"]
    assert anim["time"] > anim["first"] >= 0.0  # the time readout runs with the animation


def test_the_claims_table_matches_summary_json(quick_run, quick_page):
    claims = json.loads((quick_run / "summary.json").read_text())["claims"]
    shown = quick_page.page.evaluate(
        """() => [...document.querySelectorAll('#table-claims tr[data-claim-id]')].map(r => ({
            id: r.dataset.claimId, claim: r.querySelector('.claim').textContent,
            measured: r.querySelector('.measured').textContent, verdict: r.querySelector('.verdict').textContent}))"""
    )
    assert shown == [{k: c[k] for k in ("id", "claim", "measured", "verdict")} for c in claims]
    assert {c["verdict"] for c in claims} <= {"confirmed", "partly", "not confirmed"}


def test_every_table_header_with_a_quantity_has_its_unit(quick_page):
    headers = quick_page.page.evaluate(
        "() => [...document.querySelectorAll('#table-runs th, #table-statics th, #table-fig2 th')]"
        ".map(h => h.textContent)"
    )
    quantities = [h for h in headers if any(w in h for w in ("peak", "clearance", "compliance", "cost", "B_j", "|"))]
    assert quantities and all("[" in h and h.endswith("]") for h in quantities), quantities


def test_render_report_rejects_a_figure_that_is_not_png(tmp_path):
    bad = tmp_path / "fig.png"
    bad.write_text("not a png")
    report = Report("t", "s", "cmd", figures=[Figure("x", bad, "c")], tables=[Table("t", "c", ["a [m]"], [["1"]])])
    with pytest.raises(ValueError, match="figures: expected PNG files"):
        render_report(report, tmp_path / "r.html")


@pytest.mark.parametrize("demo", ["panda", "obstacle-scene"])
def test_demo_reports_open_in_the_browser(demo, playwright, tmp_path, monkeypatch):
    """Each demo's page, from short runs: no error, no network, its figures and its labelled animation."""
    import multipoint_ctrl.apps.demos.obstacle_scene as scene
    import multipoint_ctrl.apps.demos.panda_demo as panda

    panda_config, scene_config = panda.PandaDemoConfig, scene.ObstacleSceneConfig
    monkeypatch.setattr(
        panda,
        "PandaDemoConfig",
        lambda **kw: panda_config(**{"duration": 0.3, "controllers": ("active stiffness",)} | kw),
    )
    monkeypatch.setattr(
        scene,
        "ObstacleSceneConfig",
        lambda **kw: scene_config(**{"duration": 0.3, "controllers": ("active stiffness", "fixed v1")} | kw),
    )
    args = ["demo", demo, "--out", str(tmp_path)] + (["--profile", "pulse"] if demo == "obstacle-scene" else [])
    assert cli.main(args) == 0
    page = Page(playwright, tmp_path / "report.html", wait_ms=1500)
    try:
        assert not [t for k, t in page.console if k == "error"] and not page.errors
        assert page.network() == []
        figures = page.figures()
        assert figures and all(f["complete"] and f["w"] > 300 for f in figures), figures
        anim = page.animation()
        labels = [text for text, _ in anim["labels"]]
        assert labels == (["active stiffness"] if demo == "panda" else ["active stiffness", "fixed v1"])
        assert anim["canvas"] and anim["time"] >= anim["first"]
    finally:
        page.close()


@pytest.fixture(scope="module")
def panda_out(tmp_path_factory):
    """The folder of the Panda demo, all three controllers, from 0.4 s runs."""
    from multipoint_ctrl.apps.demos.panda_demo import PandaDemoConfig, panda_demo

    out = tmp_path_factory.mktemp("panda")
    panda_demo(out, PandaDemoConfig(duration=0.4))
    return out


@pytest.fixture
def panda_page(playwright, panda_out):
    page = Page(playwright, panda_out / "report.html", wait_ms=1000)
    yield page
    page.close()


def test_the_panda_animations_labels_do_not_overlap(panda_page):
    panda_page.scroll_to_animation(wait_ms=500)
    labels = panda_page.labels()
    assert [x["text"] for x in labels] == [
        "active stiffness",
        "multi-point (fixed elbow)",
        "multi-point (obstacle-driven)",
    ]
    assert all(x["display"] == "block" and x["right"] - x["left"] > 50 for x in labels), labels
    assert _overlapping(labels) == [], labels


def test_the_panda_animation_starts_when_scrolled_into_view_and_plays_again(panda_page):
    from multipoint_ctrl.drake.animation import HOLD_AT_END

    below = panda_page.page.evaluate(
        "() => document.getElementById('animation-frame').getBoundingClientRect().top > window.innerHeight"
    )
    assert below  # the reader has not reached it yet
    panda_page.page.wait_for_timeout(1000)
    assert panda_page.clock() == {"time": 0.0, "plays": 0, "ends": 0, "held": 0.0}  # out of view: it waits
    panda_page.scroll_to_animation(wait_ms=0)
    seen = []
    for _ in range(int((0.4 + HOLD_AT_END + 3.0) / 0.1)):  # the run, the hold at its end, the page's own pace
        panda_page.page.wait_for_timeout(100)
        seen.append(panda_page.clock())
        if seen[-1]["plays"] >= 2:
            break
    last = seen[-1]
    assert last["plays"] == 2 and last["ends"] == 1, seen  # it started when seen, ran to its end, played again
    assert last["held"] >= HOLD_AT_END * 1e3, seen  # after holding its last frame
