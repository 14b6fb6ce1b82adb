"""The docs site in a real browser: Debian's Chromium (driven by Playwright) opens every page from a local server.

Every page must load with no console error, no failed request and no request off the machine; every
link within the site must lead to a page that exists, and to a heading that exists on it; and the
search box must find ``ControllerConfig`` in the API reference. Links out of the site (Pinocchio's,
Drake's pages) are not followed: the machine has no network, and the site must not need one. Without
Chromium the test skips with the install command on a developer's machine, and fails in CI (``CI`` set).
"""

from __future__ import annotations

import functools
import http.server
import shutil
import tempfile
import threading
from html.parser import HTMLParser
from pathlib import Path
from urllib.parse import unquote, urlsplit

import pytest
from chromium_harness import CHROMIUM, FLAGS, need_browser


@pytest.fixture(scope="module")
def browser():
    """A headless Chromium with a fresh profile, for the module."""
    need_browser()
    from playwright.sync_api import sync_playwright

    profile = tempfile.mkdtemp(prefix="chromium-profile-")
    with sync_playwright() as pw:
        context = pw.chromium.launch_persistent_context(
            profile, executable_path=CHROMIUM, headless=True, args=FLAGS, viewport={"width": 1280, "height": 900}
        )
        yield context
        context.close()
    shutil.rmtree(profile, ignore_errors=True)


class _Quiet(http.server.SimpleHTTPRequestHandler):
    def log_message(self, *args):  # the test reports what failed; the server need not print each request
        pass


@pytest.fixture(scope="module")
def server(site):
    """The built site on a local HTTP server (127.0.0.1, a free port): its base URL."""
    httpd = http.server.ThreadingHTTPServer(("127.0.0.1", 0), functools.partial(_Quiet, directory=str(site)))
    thread = threading.Thread(target=httpd.serve_forever, daemon=True)
    thread.start()
    yield f"http://127.0.0.1:{httpd.server_address[1]}/"
    httpd.shutdown()
    httpd.server_close()


class _Ids(HTMLParser):
    def __init__(self) -> None:
        super().__init__()
        self.ids: set[str] = set()

    def handle_starttag(self, tag, attrs):
        self.ids.update(v for k, v in attrs if k in ("id", "name") and v)


@functools.cache
def ids_of(path: Path) -> frozenset[str]:
    parser = _Ids()
    parser.feed(path.read_text(encoding="utf-8"))
    return frozenset(parser.ids)


def test_every_page_opens_without_errors_and_its_links_hold(browser, server, site):
    pages = sorted(p.relative_to(site).as_posix() for p in site.rglob("*.html") if p.name != "404.html")
    assert "index.html" in pages and "reference/control.html" in pages and len(pages) >= 20
    page = browser.new_page()
    problems: list[str] = []
    current = {"url": ""}
    page.on("console", lambda m: m.type == "error" and problems.append(f"{current['url']}: console: {m.text}"))
    page.on("pageerror", lambda e: problems.append(f"{current['url']}: error: {e}"))
    # a request the next navigation cuts off (the favicon, the search worker on a slow machine) is aborted,
    # not failed: an asset that is missing answers 404, which the response handler below reports
    page.on(
        "requestfailed",
        lambda r: r.failure == "net::ERR_ABORTED" or problems.append(f"{current['url']}: failed: {r.url} {r.failure}"),
    )
    page.on("response", lambda r: r.status >= 400 and problems.append(f"{current['url']}: {r.status}: {r.url}"))
    outside: list[str] = []
    page.on("request", lambda r: r.url.startswith((server, "data:", "blob:", "about:")) or outside.append(r.url))
    links: dict[str, set[str]] = {}
    for name in pages:
        current["url"] = server + name
        page.goto(server + name, wait_until="networkidle")  # and what it loads after
        links[name] = set(page.eval_on_selector_all("a[href]", "as => as.map(a => a.href)"))
    page.close()
    assert not problems, problems
    assert not outside, outside
    broken = []
    for name, hrefs in links.items():
        for href in hrefs:
            if not href.startswith(server):
                assert urlsplit(href).scheme in ("http", "https", "mailto"), (name, href)  # out of the site
                continue
            url = urlsplit(href)
            target = site / unquote(url.path[len(urlsplit(server).path) :])
            if target.is_dir():
                target = target / "index.html"
            if not target.is_file():
                broken.append(f"{name} -> {href}")
            elif url.fragment and target.suffix == ".html" and unquote(url.fragment) not in ids_of(target):
                broken.append(f"{name} -> {href} (no such heading)")
    assert not broken, broken
    assert sum(len(h) for h in links.values()) > 500  # the navigation alone links every page from every page


def test_search_finds_controller_config(browser, server):
    page = browser.new_page()
    errors: list[str] = []
    page.on("pageerror", lambda e: errors.append(str(e)))
    page.goto(server + "index.html", wait_until="load")
    page.fill("input.md-search__input", "ControllerConfig")
    page.wait_for_selector(".md-search-result__item", timeout=20_000)
    results = page.eval_on_selector_all(
        ".md-search-result__item a", "as => as.map(a => [a.href, a.textContent.replace(/\\s+/g, ' ')])"
    )
    page.close()
    assert not errors, errors
    # material adds the query to each result's address (control.html?h=controllerconfig#...): compare without it
    hits = {(urlsplit(href).path, urlsplit(href).fragment) for href, text in results if "ControllerConfig" in text}
    assert ("/reference/control.html", "multipoint_ctrl.control.config.ControllerConfig") in hits, results
