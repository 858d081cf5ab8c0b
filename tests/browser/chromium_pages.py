"""Helpers of the page tests: the session's headless Chromium (the ``chromium`` fixture), opening a page from disk in
it, reading its console and its requests, screenshots, and the scripts that ask the page's videos whether they
decode.

A real headless Chromium (Debian's ``chromium`` + ``chromium-driver``, driven by selenium) for the page tests.

The tests skip, saying why, only where Chromium or its driver is not installed (``.ci/apt-packages`` installs
both on the CI machine; ``apt-get install chromium chromium-driver`` here) or selenium is missing (the
``[browser]`` extra). Where ``DSD_BENCH_BROWSER_REQUIRED=1`` (``.ci/run`` sets it) a missing browser fails them
instead. Screenshots go to ``$DSD_BENCH_SCREENSHOTS`` (default ``ci-output/screenshots`` in the checkout).

(The fixture lives here, not in a ``conftest.py``: two ``conftest`` modules outside packages, ``tests/`` and
``tests/browser/``, collide when the whole suite is collected.)
"""

from __future__ import annotations

import json
import os
import shutil
import time
from dataclasses import dataclass, field
from pathlib import Path
from urllib.parse import unquote, urlparse

import pytest

ROOT = Path(__file__).resolve().parents[2]
SCREENSHOTS = Path(os.environ.get("DSD_BENCH_SCREENSHOTS") or ROOT / "ci-output" / "screenshots")
WIDTHS = {"desktop": 1280, "phone": 390}


@dataclass
class Loaded:
    """What a page did while it loaded: its console messages (level, text) and every URL it asked for."""

    url: str
    console: list = field(default_factory=list)
    requests: list = field(default_factory=list)

    def errors(self) -> list:
        return [text for level, text in self.console if level in ("SEVERE", "ERROR")]

    def outside(self, allowed: Path) -> list:
        """The requested URLs that are not ``data:`` and not a file under ``allowed``."""
        out = []
        for url in self.requests:
            parsed = urlparse(url)
            if parsed.scheme == "data":
                continue
            path = Path(unquote(parsed.path)).resolve() if parsed.scheme == "file" else None
            if path is None or not path.is_relative_to(allowed.resolve()):
                out.append(url)
        return out


def load(driver, page: Path, width: int = WIDTHS["desktop"]) -> Loaded:
    """Open ``page`` from disk at ``width`` px, wait for it to load, and return its console and requests."""
    driver.get_log("browser")
    driver.get_log("performance")   # drop what earlier pages left
    driver.set_window_size(width, 900)
    url = page.resolve().as_uri()
    driver.get(url)
    deadline = time.time() + 30
    while driver.execute_script("return document.readyState") != "complete" and time.time() < deadline:
        time.sleep(0.05)
    time.sleep(0.3)
    loaded = Loaded(url)
    loaded.console = [(e["level"], e["message"]) for e in driver.get_log("browser")]
    for entry in driver.get_log("performance"):
        message = json.loads(entry["message"])["message"]
        if message["method"] == "Network.requestWillBeSent":
            loaded.requests.append(message["params"]["request"]["url"])
    return loaded


def screenshot(driver, name: str, width: int) -> Path:
    """Save the whole page (up to 6000 px tall) as ``<name>-<width>.png`` under :data:`SCREENSHOTS`."""
    SCREENSHOTS.mkdir(parents=True, exist_ok=True)
    height = int(driver.execute_script("return document.documentElement.scrollHeight"))
    driver.set_window_size(width, max(600, min(height, 6000)))
    time.sleep(0.3)
    out = SCREENSHOTS / f"{name}-{width}.png"
    driver.save_screenshot(str(out))
    return out


VIDEO_STATE = """
const done = arguments[arguments.length - 1];
const videos = Array.from(document.querySelectorAll('video'));
Promise.all(videos.map(v => new Promise(resolve => {
  const report = () => resolve({src: v.currentSrc || (v.querySelector('source') || {}).src, ready: v.readyState,
                                width: v.videoWidth, height: v.videoHeight, duration: v.duration,
                                error: v.error ? v.error.code : null});
  if (v.readyState >= 2 || v.error) { report(); return; }
  v.addEventListener('loadeddata', report, {once: true});
  v.addEventListener('error', report, {once: true});
  (v.querySelector('source') || v).addEventListener('error', report, {once: true});
  setTimeout(report, 20000);
  v.preload = 'auto'; v.load();
}))).then(done);
"""

PLAY_FIRST = """
const done = arguments[arguments.length - 1];
const v = document.querySelector('video');
v.muted = true;
v.play().then(() => setTimeout(() => { v.pause(); done(v.currentTime); }, 400)).catch(e => done(String(e)));
"""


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
