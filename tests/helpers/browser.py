"""Helpers of the browser tests: Debian's Chromium driven by Playwright, the real service on
free loopback ports, screenshots kept in ``artifacts/``, and the render checks.

The render check counts pixels of the PUMA 600's link colours (orange, yellow, green, blue) in
a crop of the 3D view, so a blank page or viser's "WebGL unavailable" page fails it; motion is
two screenshots of that crop, apart in time, that differ.
"""

from __future__ import annotations

import asyncio
import io
import os
import socket
import subprocess
import sys
import tempfile
import time
from contextlib import asynccontextmanager, contextmanager
from pathlib import Path

import httpx
import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[2]
ARTIFACTS = ROOT / "artifacts"
CHROMIUM = "/usr/bin/chromium"
# Software WebGL (SwiftShader) and no attempts at the closed network: see the browser-testing notes.
CHROMIUM_ARGS = ["--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
                 "--disable-background-networking", "--disable-component-update", "--disable-sync",
                 "--use-gl=angle", "--use-angle=swiftshader", "--enable-unsafe-swiftshader"]
VIEWPORT = {"width": 1280, "height": 800}
# The 3D view without viser's notifications (top left), axes gizmo (bottom left), control panel
# (right) and the playback bar of a recording (bottom).
VIEW_CROP = (330, 60, 860, 750)  # left, top, right, bottom


def free_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@contextmanager
def chromium():
    """A headless Chromium (Debian's, never a downloaded one); the tests skip without it."""
    if not Path(CHROMIUM).exists():
        pytest.skip(f"{CHROMIUM} is missing: apt-get install -y chromium (make test installs it)")
    from playwright.sync_api import sync_playwright

    with sync_playwright() as p:
        browser = p.chromium.launch(executable_path=CHROMIUM, headless=True, args=CHROMIUM_ARGS)
        try:
            yield browser
        finally:
            browser.close()


@contextmanager
def running_service(viewer: bool = True, example: bool = True, **env):
    """``python -m server serve`` (the ``ocqs serve`` command) on free loopback ports.

    Yields ``(base_url, health)``; with the viewer on, waits until it runs (and, with
    ``example``, until the PUMA example is planned, so the viewer shows it).
    """
    port = free_port()
    environ = {k: v for k, v in os.environ.items() if not k.startswith("OCQS_")}
    environ.update({"OCQS_VIEWER": str(viewer).lower(), "OCQS_VIEWER_PORT": str(free_port()),
                    "OCQS_VIEWER_EXAMPLE": str(example).lower()})
    environ.update({f"OCQS_{k.upper()}": str(v) for k, v in env.items()})
    with tempfile.TemporaryFile("w+") as log:
        proc = subprocess.Popen([sys.executable, "-m", "server", "serve", "--port", str(port)], cwd=ROOT,
                                env=environ, stdout=log, stderr=subprocess.STDOUT)
        base = f"http://127.0.0.1:{port}"
        try:
            deadline = time.monotonic() + 90
            while True:
                if proc.poll() is not None:
                    log.seek(0)
                    raise RuntimeError(f"the service exited with {proc.returncode}:\n{log.read()}")
                try:
                    health = httpx.get(base + "/health", timeout=2, trust_env=False).json()
                    if not (viewer and example) or health["plans_stored"] >= 1:
                        break
                except httpx.TransportError:
                    pass
                if time.monotonic() > deadline:
                    log.seek(0)
                    raise RuntimeError(f"the service was not ready within 90 s:\n{log.read()}")
                time.sleep(0.2)
            yield base, health
        finally:
            proc.terminate()
            try:
                proc.wait(15)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait(10)


def wait_for_viser(page, timeout_ms: int = 60_000) -> None:
    """A viser page is ready once its canvas is there and the client says "Connected"."""
    page.wait_for_selector("canvas", timeout=timeout_ms)
    page.get_by_text("Connected").first.wait_for(timeout=timeout_ms)
    assert page.get_by_text("WebGL unavailable").count() == 0, "the browser has no WebGL"


# viser's "Software WebGL rendering detected" notice (expected here) covers part of the view:
# close it whenever it is there (a DOM click: Playwright's pointer click waits on a page that
# renders without pause).
_CLOSE_NOTICE = """() => {
  for (const n of document.querySelectorAll('.mantine-Notification-root')) {
    if (n.textContent.includes('Software WebGL')) n.querySelector('button')?.click();
  }
}"""


def screenshot(page, name: str) -> np.ndarray:
    """A screenshot of the page as an RGB array, also saved as ``artifacts/<name>.png``."""
    from PIL import Image

    ARTIFACTS.mkdir(exist_ok=True)
    page.evaluate(_CLOSE_NOTICE)
    png = page.screenshot()
    (ARTIFACTS / f"{name}.png").write_bytes(png)
    return np.asarray(Image.open(io.BytesIO(png)).convert("RGB"))


def crop(image: np.ndarray, box=VIEW_CROP) -> np.ndarray:
    left, top, right, bottom = box
    return image[top:bottom, left:right]


# Hue windows (degrees) of the PUMA 600's link materials in its URDF.
LINK_HUES = {"link2 orange": (15, 40), "link5 yellow": (45, 65), "link4 green": (110, 150), "link3 blue": (200, 225)}


def link_colour_pixels(image: np.ndarray) -> dict[str, int]:
    """Pixels of each of the PUMA's link colours, by hue: saturated and not dark, whatever the
    shading. The via-point markers (crimson), the path (black), the base and link 1 (greys)
    and the background fall outside every window. (The viewer's capsules, drawn for a robot
    without meshes, are orange and blue: they count too.)"""
    return {name: int(mask.sum()) for name, mask in link_colour_masks(image).items()}


def link_colour_masks(image: np.ndarray) -> dict[str, np.ndarray]:
    """Where each of the link colours of :func:`link_colour_pixels` is, as boolean images."""
    rgb = image.astype(float) / 255.0
    mx, mn = rgb.max(axis=2), rgb.min(axis=2)
    d = np.maximum(mx - mn, 1e-9)
    sat = np.where(mx > 0, (mx - mn) / np.maximum(mx, 1e-9), 0.0)
    r, g, b = rgb[..., 0], rgb[..., 1], rgb[..., 2]
    hue = np.select([mx == r, mx == g], [((g - b) / d) % 6, (b - r) / d + 2], (r - g) / d + 4) * 60.0
    vivid = (sat > 0.45) & (mx > 0.25)
    return {name: vivid & (hue >= lo) & (hue <= hi) for name, (lo, hi) in LINK_HUES.items()}


def shows_the_arm(counts: dict[str, int], total: int = 400, colours: int = 2, each: int = 40) -> bool:
    """At least ``total`` link-coloured pixels, of at least ``colours`` links with ``each``."""
    return sum(counts.values()) >= total and sum(v >= each for v in counts.values()) >= colours


def wait_for_the_arm(page, name: str, timeout: float = 45.0) -> tuple[np.ndarray, dict[str, int]]:
    """Screenshots until the 3D view shows the arm (viser fades its canvas in over a few
    seconds under software WebGL); the last crop and its colour counts, shown or not."""
    deadline = time.monotonic() + timeout
    while True:
        view = crop(screenshot(page, name))
        counts = link_colour_pixels(view)
        if shows_the_arm(counts) or time.monotonic() > deadline:
            return view, counts
        time.sleep(0.5)


def changed_fraction(a: np.ndarray, b: np.ndarray, threshold: int = 40) -> float:
    """Share of pixels whose colour changed by more than ``threshold`` in some channel."""
    return float((np.abs(a.astype(int) - b.astype(int)).max(axis=2) > threshold).mean())


@asynccontextmanager
async def app_with_client(**settings):
    """The app of ``create_app(Settings(**settings))`` with its lifespan running, and an httpx
    client on it in-process; yields (app, client)."""
    from server import Settings, create_app

    app = create_app(Settings(**settings))
    async with app.router.lifespan_context(app):
        transport = httpx.ASGITransport(app=app)
        async with httpx.AsyncClient(transport=transport, base_url="http://testserver", timeout=120) as client:
            yield app, client


async def wait_for_health(c: httpx.AsyncClient, tasks: list[asyncio.Task] = (), **want) -> dict:
    """Poll /health until it reports ``want``; ``tasks`` (the requests in flight) are described
    when it never does: a request that ended early says how."""
    # bounded: 60 s (a loaded machine can take seconds to bring a request to the queue; the
    # wait ends as soon as /health says so)
    deadline = time.monotonic() + 60.0
    while True:
        h = (await c.get("/health")).json()
        if all(h[k] == v for k, v in want.items()):
            return h
        if time.monotonic() > deadline:
            raise AssertionError(f"/health never reported {want}: {h}; requests: {[_told(t) for t in tasks]}")
        await asyncio.sleep(0.01)


def _told(task: asyncio.Task) -> str:
    if not task.done():
        return "in flight"
    if task.exception() is not None:
        return f"raised {task.exception()!r}"
    r = task.result()
    return f"{r.status_code} {r.text[:200]}"
