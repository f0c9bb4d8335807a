"""Headless Chromium (Debian's, driven by Playwright) for the browser tests: where it is,
its flags, and a page that collects its console errors (the ``browser`` fixture is in
conftest.py). Screenshots go to .artifacts/."""

import os
import shutil

from .live import ROOT, wait_for

CHROMIUM = shutil.which("chromium") or "/usr/bin/chromium"
ARTIFACTS = os.path.join(ROOT, ".artifacts")
FLAGS = [
    "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
    "--disable-background-networking", "--disable-component-update", "--disable-sync",
]  # fmt: skip


class Page:
    """A page with its console errors collected."""

    def __init__(self, browser, url, width=1366, height=900):
        self.errors = []
        self.ctx = browser.new_context(viewport={"width": width, "height": height})
        self.page = self.ctx.new_page()
        self.page.on("console", lambda m: self.errors.append(m.text) if m.type == "error" else None)
        self.page.on("pageerror", lambda e: self.errors.append(str(e)))
        self.page.goto(url)

    def js(self, expr):
        return self.page.evaluate(expr)

    def text(self, sel):
        return self.page.locator(sel).inner_text()

    def wait(self, expr, timeout=20.0, what=None):
        return wait_for(lambda: self.js(expr), timeout, every=0.1, what=what or expr)

    def shot(self, name):
        self.page.screenshot(path=os.path.join(ARTIFACTS, name), full_page=True)

    def close(self):
        self.ctx.close()
