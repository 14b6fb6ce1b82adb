"""Debian's Chromium for the browser tests (the report's pages, the docs site): where it is, how it starts, and
what a test does without it (skips and prints the install command; fails where CI is set)."""

from __future__ import annotations

import os
import shutil
from pathlib import Path

import pytest

CHROMIUM = shutil.which("chromium") or "/usr/bin/chromium"
INSTALL = "apt-get update && apt-get install -y chromium chromium-driver; pip install -e '.[test]'"
#: headless, and none of the background connections a closed network refuses
FLAGS = [
    "--headless",
    "--no-sandbox",
    "--disable-gpu",
    "--disable-quic",
    "--no-first-run",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
]


def need_browser() -> None:
    """Skip (or, under CI, fail) the calling test where Chromium or playwright is missing."""
    missing = [] if Path(CHROMIUM).is_file() else [f"Chromium ({CHROMIUM})"]
    try:
        import playwright.sync_api  # noqa: F401
    except ImportError:
        missing.append("the Python package playwright")
    if missing:
        msg = f"{' and '.join(missing)} missing: install with `{INSTALL}`"
        if os.environ.get("CI"):
            pytest.fail(f"CI must run the browser tests: {msg}")
        pytest.skip(msg)
