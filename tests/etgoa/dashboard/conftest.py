"""Fixtures for the dashboard tests: a headless Chromium driven by selenium, and a started dashboard.

Without a browser (Debian `chromium` + `chromium-driver`, and selenium) the browser tests skip,
except under CI (the `CI` environment variable set), where a missing browser is a failure:
CI installs it (.ci/run), so its absence there is a broken environment, not a choice.
"""
from __future__ import annotations

import os
import re
import shutil

import pytest

from tests.support.e2e import wait_for


def _missing() -> str | None:
    try:
        import selenium  # noqa: F401
    except ImportError:
        return "selenium is not installed (pip install -e '.[test]')"
    for exe in ("chromium", "chromedriver"):
        if shutil.which(exe) is None:
            return f"{exe} not on PATH (apt-get install chromium chromium-driver)"
    return None


@pytest.fixture
def browser():
    """A headless Chromium (selenium WebDriver), quit at teardown."""
    missing = _missing()
    if missing:
        if os.environ.get("CI"):
            pytest.fail(f"CI is set and the browser is missing: {missing}")
        pytest.skip(missing)
    from selenium import webdriver
    from selenium.webdriver.chrome.options import Options
    from selenium.webdriver.chrome.service import Service

    options = Options()
    options.binary_location = shutil.which("chromium")
    for arg in ("--headless=new", "--no-sandbox", "--disable-gpu", "--disable-dev-shm-usage",
                "--window-size=1400,1000", "--disable-extensions", "--no-first-run"):
        options.add_argument(arg)
    driver = webdriver.Chrome(options=options, service=Service(shutil.which("chromedriver")))
    driver.set_page_load_timeout(30)
    try:
        yield driver
    finally:
        driver.quit()


def dashboard_url(proc, timeout: float = 30) -> str:
    """The URL an `etgoa dashboard` process printed at start."""
    found = wait_for(lambda: re.search(r"etgoa dashboard: (http://\S+/)", proc.output()), timeout,
                     "the dashboard's URL line")
    return found.group(1)
