"""Helpers of the page tests: open a page from disk in the session's Chromium, read its console and its requests,
take screenshots, and the scripts that ask the page's videos whether they decode."""

from __future__ import annotations

import json
import os
import time
from dataclasses import dataclass, field
from pathlib import Path
from urllib.parse import unquote, urlparse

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
