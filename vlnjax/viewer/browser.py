"""Headless Chromium through WebDriver (the ``selenium`` client and Debian's ``chromium-driver``): the browser tests
and ``python -m experiments.viewer --screenshot`` drive the page with it.

``missing()`` says what is not installed (None when everything is), naming the install command; ``start()`` opens a
headless browser with its console log readable (``driver.get_log("browser")``). The driver binary is given
explicitly, so Selenium never tries to download one (no network access).
"""

from __future__ import annotations

import shutil
import time

INSTALL = ("apt-get update && apt-get install -y --no-install-recommends chromium chromium-driver "
           "(and pip install selenium, in the test extras: pip install -e \".[test]\")")
BROWSERS = ("chromium", "chromium-browser", "google-chrome", "google-chrome-stable")
DRIVERS = ("chromedriver",)


def _which(names) -> str | None:
    for n in names:
        p = shutil.which(n) or (shutil.which(n, path="/usr/lib/chromium") if n == "chromedriver" else None)
        if p:
            return p
    return None


def missing() -> str | None:
    """None when selenium, a Chromium binary and chromedriver are all there; else what is missing + how to install."""
    lack = []
    try:
        import selenium  # noqa: F401
    except ImportError:
        lack.append("the selenium Python package")
    if _which(BROWSERS) is None:
        lack.append("a Chromium binary")
    if _which(DRIVERS) is None:
        lack.append("chromedriver")
    if not lack:
        return None
    return f"headless browser tests need {', '.join(lack)}: {INSTALL}"


def start(width: int = 1600, height: int = 1000):
    """A headless Chromium WebDriver session (the caller quits it)."""
    from selenium import webdriver
    from selenium.webdriver.chrome.options import Options
    from selenium.webdriver.chrome.service import Service

    why = missing()
    if why:
        raise RuntimeError(why)
    opts = Options()
    for a in ("--headless=new", "--no-sandbox", "--disable-gpu", "--disable-dev-shm-usage", "--disable-extensions",
              "--no-first-run", "--no-default-browser-check", "--disable-background-networking",
              "--disable-component-update", "--disable-sync", "--hide-scrollbars", f"--window-size={width},{height}"):
        opts.add_argument(a)
    opts.binary_location = _which(BROWSERS)
    opts.set_capability("goog:loggingPrefs", {"browser": "ALL"})
    return webdriver.Chrome(service=Service(_which(DRIVERS)), options=opts)


def wait_for(driver, script: str, timeout: float = 60.0, poll: float = 0.05):
    """Poll ``return <script>`` until it is truthy; returns its value (TimeoutError after ``timeout`` s)."""
    end = time.time() + timeout
    while True:
        v = driver.execute_script("return " + script)
        if v:
            return v
        if time.time() > end:
            raise TimeoutError(f"the page did not reach `{script}` within {timeout:.0f} s")
        time.sleep(poll)


def wait_views(driver, timeout: float = 60.0) -> None:
    """Until the page is ready and the first-person view shows the current pose (``#fpv[data-ready]`` set)."""
    wait_for(driver, "document.body.dataset.ready === '1'", timeout)
    wait_for(driver, "(() => { const i = document.getElementById('fpv'); return i.dataset.ready && "
                     "i.dataset.ready === i.dataset.key && i.complete && i.naturalWidth > 0; })()", timeout)
