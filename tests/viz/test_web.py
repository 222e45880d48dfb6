"""`adamorph view --web` in a real browser: headless Chromium shows the human and the robots.

Runs the CLI as a subprocess (as a user would), opens the printed URL with Chromium through
chromedriver (Debian packages ``chromium`` and ``chromium-driver``, see .ci/apt-packages.txt) and
polls screenshots until the 3-D view holds both skeleton-orange human pixels and robot pixels.
The last screenshot is kept at ``out/ci/view_web.png`` for the README / CI artifacts.
"""

from __future__ import annotations

import shutil
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import pytest

from tests.viz.conftest import VizFiles

ARTIFACT = Path(__file__).resolve().parents[2] / "out" / "ci" / "view_web.png"
CHROME_FLAGS = ("--headless=new", "--no-sandbox", "--enable-unsafe-swiftshader", "--use-angle=swiftshader",
                "--disable-background-networking", "--disable-component-update", "--disable-sync",
                "--no-first-run", "--disable-dev-shm-usage",
                "--window-size=960,600")  # SwiftShader fills every pixel on the CPU: 1280x800 took 2x longer under load
SERVE = ("import sys; from adamorph_cli.main import cli; from adamorph_cli.view_cmd import view\n"
         "'view' in cli.commands or cli.add_command(view)\ncli(sys.argv[1:])")
TIMEOUT_S = 240  # generous: slow CI machines have needed ~100 s before the first full frame
MIN_HUMAN_PIXELS, MIN_ROBOT_PIXELS = 150, 3000  # at 960x600 the framed scene gives ~470 and ~5,700


def _free_port() -> int:
    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        return sock.getsockname()[1]


def _find(*names: str) -> str | None:
    return next((p for p in map(shutil.which, names) if p), None)


def _analyse(png: bytes) -> tuple[int, int]:
    """(human pixels, robot pixels) inside the 3-D view (left 3/5 of the window, below the top bar)."""
    import io

    from PIL import Image

    image = np.asarray(Image.open(io.BytesIO(png)).convert("RGB")).astype(int)
    height, width = image.shape[:2]
    view = image[int(0.08 * height): int(0.9 * height), : int(0.58 * width)]
    flat = view.reshape(-1, 3)
    colors, counts = np.unique(flat // 8, axis=0, return_counts=True)
    background = colors[np.argmax(counts)] * 8 + 4
    differs = np.abs(flat - background).max(axis=1) > 48
    r, g, b = flat.T
    human = (r > 190) & (g > 70) & (g < 180) & (b < 90)  # HUMAN_COLOR (255, 128, 0), lit or not
    return int(human.sum()), int((differs & ~human).sum())


def _screenshot(browser) -> bytes | None:
    """A screenshot, or None while the renderer is too busy to answer.

    On a slow CI machine Chromium's renderer can stay inside the viewer's wasm start-up (compiled
    under SwiftShader) for longer than chromedriver's fixed 10 s renderer timeout; that is a busy
    page, not a failure, so the caller polls again until its own deadline.
    """
    from selenium.common.exceptions import TimeoutException

    try:
        return browser.get_screenshot_as_png()
    except TimeoutException:
        return None


@pytest.mark.slow  # 33-100 s on 2 cores, nearly all of it Chromium compiling the viewer's wasm under SwiftShader
def test_view_web_in_headless_chromium(viz_files: VizFiles, tmp_path: Path) -> None:
    chromium, driver = _find("chromium", "chromium-browser", "google-chrome"), _find("chromedriver")
    if not chromium or not driver:
        pytest.skip("chromium / chromedriver not installed (apt-get install chromium chromium-driver)")
    webdriver = pytest.importorskip("selenium.webdriver")
    from selenium.webdriver.chrome.service import Service

    web_port, grpc_port = _free_port(), _free_port()
    server = subprocess.Popen(
        [sys.executable, "-c", SERVE, "view", str(viz_files.robots_h5), "--web", "--web-port", str(web_port),
         "--grpc-port", str(grpc_port), "--serve-seconds", str(TIMEOUT_S + 30),
         "--no-surface"],  # the orange skeleton is what the pixel check looks for (a surface hides it)
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, cwd=Path(__file__).resolve().parents[2])
    browser = None
    try:
        url = None
        deadline = time.monotonic() + 60
        while url is None and time.monotonic() < deadline:
            line = server.stdout.readline()
            if not line:
                break
            if line.startswith("web viewer: "):
                url = line.split(": ", 1)[1].strip()
        assert url, f"no URL printed; stderr: {server.stderr.read() if server.poll() is not None else ''}"
        assert url.startswith(f"http://127.0.0.1:{web_port}/")
        options = webdriver.ChromeOptions()
        options.binary_location = chromium
        for flag in (*CHROME_FLAGS, f"--user-data-dir={tempfile.mkdtemp(dir=tmp_path)}"):
            options.add_argument(flag)
        browser = webdriver.Chrome(service=Service(driver), options=options)
        browser.set_page_load_timeout(TIMEOUT_S)
        browser.get(url + "&renderer=webgl")
        human = robot = 0
        png = b""
        shots = busy = 0
        start = time.monotonic()
        while time.monotonic() < start + TIMEOUT_S:
            time.sleep(2.0)
            shot = _screenshot(browser)
            if shot is None:
                busy += 1
                continue
            png, shots = shot, shots + 1
            human, robot = _analyse(png)
            if human > MIN_HUMAN_PIXELS and robot > MIN_ROBOT_PIXELS:
                time.sleep(1.0)  # let the rest of the meshes land before the artifact shot
                png = _screenshot(browser) or png
                break
        ARTIFACT.parent.mkdir(parents=True, exist_ok=True)
        ARTIFACT.write_bytes(png)
        # Enough to tell a slow machine from a broken page when CI is the only place it fails.
        where = (f"after {time.monotonic() - start:.0f} s: {shots} screenshots, {busy} renderer timeouts, "
                 f"last {human} human / {robot} robot pixels; {browser.capabilities.get('browserVersion')}; "
                 f"see {ARTIFACT}")
        assert shots, f"the page never answered a screenshot {where}"
        assert human > MIN_HUMAN_PIXELS, f"no human pixels in the 3-D view {where}"
        assert robot > MIN_ROBOT_PIXELS, f"no robot pixels in the 3-D view {where}"
    finally:
        if browser is not None:
            browser.quit()
        server.terminate()
        try:
            server.wait(timeout=10)
        except subprocess.TimeoutExpired:
            server.kill()
