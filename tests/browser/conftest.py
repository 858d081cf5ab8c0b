"""A real headless Chromium (Debian's ``chromium`` + ``chromium-driver``, driven by selenium) for the page tests.

The tests skip, saying why, only where Chromium or its driver is not installed (``.ci/apt-packages`` installs
both on the CI machine; ``apt-get install chromium chromium-driver`` here) or selenium is missing (the
``[browser]`` extra). Where ``DSD_BENCH_BROWSER_REQUIRED=1`` (``.ci/run`` sets it) a missing browser fails them
instead. Screenshots go to ``$DSD_BENCH_SCREENSHOTS`` (default ``ci-output/screenshots`` in the checkout).
"""

from __future__ import annotations

import os
import shutil

import pytest


def _unavailable(reason: str):
    if os.environ.get("DSD_BENCH_BROWSER_REQUIRED") == "1":
        pytest.fail(f"{reason}; DSD_BENCH_BROWSER_REQUIRED=1 says this machine must have it")
    pytest.skip(reason)


def _binaries() -> tuple[str, str]:
    browser = shutil.which(os.environ.get("DSD_BENCH_CHROMIUM") or "chromium") or next(
        (p for p in map(shutil.which, ("chromium-browser", "google-chrome")) if p), None)
    driver = shutil.which(os.environ.get("DSD_BENCH_CHROMEDRIVER") or "chromedriver")
    if browser is None or driver is None:
        _unavailable(f"headless Chromium is not installed (chromium: {browser}, chromedriver: {driver}); "
                     "install Debian's packages: apt-get install chromium chromium-driver (.ci/apt-packages)")
    return browser, driver


@pytest.fixture(scope="session")
def chromium():
    """One headless Chromium for the session, with its console and network logs on."""
    try:
        from selenium import webdriver
        from selenium.webdriver.chrome.service import Service
    except ImportError as exc:
        _unavailable(f"selenium is not installed ({exc}); pip install 'dsd-bench[browser]'")
    browser, driver_path = _binaries()
    options = webdriver.ChromeOptions()
    options.binary_location = browser
    for arg in ("--headless=new", "--no-sandbox", "--disable-gpu", "--disable-dev-shm-usage", "--hide-scrollbars",
                "--mute-audio", "--autoplay-policy=no-user-gesture-required", "--no-first-run"):
        options.add_argument(arg)
    options.set_capability("goog:loggingPrefs", {"browser": "ALL", "performance": "ALL"})
    driver = webdriver.Chrome(service=Service(driver_path), options=options)
    driver.set_page_load_timeout(60)
    driver.set_script_timeout(60)
    yield driver
    driver.quit()
