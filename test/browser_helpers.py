"""Test helper (not a test module): headless Chromium (Debian's, /usr/bin/chromium) through
Playwright for Python, for the synoptic page tests. Without it the tests skip with the reason, except
in CI (CI=true), where a missing browser fails them: .ci/run installs it."""
import os
import shutil

import pytest

CHROMIUM = os.environ.get("PNEUMATIC_TWINS_CHROMIUM") or shutil.which("chromium") or "/usr/bin/chromium"
ARGS = ["--no-sandbox", "--disable-gpu", "--disable-background-networking",
        "--disable-component-update", "--disable-sync", "--no-first-run"]


def _unavailable(reason):
    if os.environ.get("CI") == "true":
        pytest.fail(f"browser test cannot run in CI: {reason} (.ci/run installs chromium and "
                    "playwright)", pytrace=False)
    pytest.skip(f"browser test skipped: {reason}")


def launch():
    """(playwright, browser); the caller stops both."""
    try:
        from playwright.sync_api import sync_playwright
    except ImportError as exc:
        _unavailable(f"playwright is not installed ({exc}): pip install playwright")
    if not os.path.exists(CHROMIUM):
        _unavailable(f"no Chromium at {CHROMIUM}: apt-get install chromium")
    pw = sync_playwright().start()
    try:
        browser = pw.chromium.launch(executable_path=CHROMIUM, args=ARGS, headless=True)
    except Exception as exc:  # noqa: BLE001
        pw.stop()
        _unavailable(f"Chromium at {CHROMIUM} does not start: {str(exc).splitlines()[0]}")
    return pw, browser


class Page:
    """A page of ``browser`` that collects console errors and page errors."""

    def __init__(self, browser, url, width=1200, height=800, wait_data=True):
        self.errors = []
        self.page = browser.new_page(viewport={"width": width, "height": height})
        self.page.on("console", lambda m: self.errors.append(m.text) if m.type == "error" else None)
        self.page.on("pageerror", lambda e: self.errors.append(str(e)))
        self.page.goto(url)
        self.page.wait_for_function("window.synoptic && window.synoptic.config !== null"
                                    + (" && Object.keys(window.synoptic.series).length > 0"
                                       if wait_data else ""), timeout=20000)

    def next_frame(self):
        """Wait for two animation frames (the page has drawn what it had)."""
        self.page.evaluate("() => new Promise(r => requestAnimationFrame(() => "
                           "requestAnimationFrame(r)))")

    def seek(self, t_s):
        """Drag the slider to ``t_s`` (the input event a user's drag fires)."""
        self.page.evaluate("(t) => { const s = document.getElementById('slider'); "
                           "s.value = String(t); s.dispatchEvent(new Event('input')); }", t_s)
        self.next_frame()

    def value(self, selector, attr="data-value"):
        return self.page.get_attribute(selector, attr)

    def text(self, selector):
        return self.page.text_content(selector)

    def screenshot(self, name, tmp_path):
        """Save a PNG in tmp_path, and in docs/img when UPDATE_SCREENSHOTS=1 (the README's)."""
        path = tmp_path / name
        self.page.screenshot(path=str(path), full_page=True)
        if os.environ.get("UPDATE_SCREENSHOTS") == "1":
            dst = os.path.join(os.path.dirname(__file__), "..", "docs", "img", name)
            shutil.copyfile(path, dst)
        return path
