"""Drive headless Debian Chromium for the browser tests: screenshots and network logs.

Chromium runs with a fresh profile, no sandbox (CI runs as root), software WebGL
(SwiftShader), and every background service off, so that the only network traffic is what the
page itself asks for; ``--log-net-log`` records that traffic for the tests to inspect.
"""

from __future__ import annotations

import json
import shutil
import subprocess
import tempfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np

CHROMIUM_NAMES = ("chromium", "chromium-browser", "google-chrome")

BASE_FLAGS = (
    "--headless",
    "--no-sandbox",
    "--disable-gpu",
    "--disable-quic",
    "--no-first-run",
    "--no-default-browser-check",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
    "--disable-extensions",
    "--disable-domain-reliability",
    "--metrics-recording-only",
    "--mute-audio",
    "--hide-scrollbars",
    "--use-angle=swiftshader",
    "--enable-unsafe-swiftshader",
)


BROWSER_INITIATOR = "not an origin"


def find_chromium() -> str | None:
    """Path of a Chromium executable on PATH, or None."""
    for name in CHROMIUM_NAMES:
        path = shutil.which(name)
        if path:
            return path
    return None


@dataclass
class Shot:
    """A screenshot and what the page fetched.

    Attributes:
        rgb: the screenshot, (H, W, 3) uint8.
        requests: ``(url, initiator)`` of every network request in the browser's net log.
            Chromium's own services (update checks and the like, which no flag fully silences)
            have the initiator ``"not an origin"``; the page's requests carry its origin
            (``"null"`` for a ``file://`` page). ``file:`` and ``data:`` loads never reach the
            network stack, so they are not listed.
        png: where the screenshot was written.
    """

    rgb: np.ndarray
    requests: list[tuple[str, str]]
    png: Path

    @property
    def page_requests(self) -> list[str]:
        """URLs the page itself asked the network for."""
        return sorted({u for u, who in self.requests if who != BROWSER_INITIATOR})


def screenshot(
    url: str,
    png: Path,
    *,
    size: tuple[int, int] = (1024, 768),
    budget_ms: int = 4000,
    timeout_s: float = 60.0,
    offline: bool = False,
) -> Shot:
    """Load ``url`` in headless Chromium and screenshot it after ``budget_ms`` of virtual time.

    Args:
        url: page to load (``file://...`` or ``http://127.0.0.1:...``).
        png: where to write the screenshot.
        size: window width and height (px).
        budget_ms: virtual time the page gets before the screenshot (ms).
        timeout_s: wall-clock limit for the whole browser run (s).
        offline: also route every hostname to nowhere and use an unreachable proxy, so any
            attempt to reach the network fails.

    Returns:
        The screenshot and the requested URLs.

    Raises:
        RuntimeError: Chromium is missing, fails, or writes no screenshot.
    """
    exe = find_chromium()
    if exe is None:
        raise RuntimeError("chromium not found on PATH")
    from PIL import Image

    with tempfile.TemporaryDirectory(prefix="ct-pin-chromium-") as tmp:
        netlog = Path(tmp) / "netlog.json"
        cmd = [
            exe,
            *BASE_FLAGS,
            f"--user-data-dir={tmp}/profile",
            f"--window-size={size[0]},{size[1]}",
            f"--virtual-time-budget={budget_ms}",
            f"--screenshot={png}",
            f"--log-net-log={netlog}",
        ]
        if offline:
            cmd += ["--proxy-server=http://127.0.0.1:9", "--host-resolver-rules=MAP * ~NOTFOUND"]
        cmd.append(url)
        png.unlink(missing_ok=True)
        proc = subprocess.run(cmd, capture_output=True, text=True, timeout=timeout_s)
        if proc.returncode != 0 or not png.is_file():
            raise RuntimeError(
                f"chromium failed (exit {proc.returncode}) on {url}:\n{proc.stderr[-2000:]}"
            )
        requests = net_log_requests(netlog)
    rgb = np.asarray(Image.open(png).convert("RGB"))
    return Shot(rgb, requests, png)


def net_log_requests(netlog: Path) -> list[tuple[str, str]]:
    """``(url, initiator)`` of each request started in a Chromium net log (``--log-net-log``)."""
    try:
        text = netlog.read_text()
    except FileNotFoundError:
        return []
    try:
        data = json.loads(text)
    except json.JSONDecodeError:
        # Chromium may leave the closing brackets off when it exits; close them ourselves.
        data = json.loads(text.rstrip().rstrip(",") + "]}")
    start = data.get("constants", {}).get("logEventTypes", {}).get("URL_REQUEST_START_JOB")
    out = set()
    for ev in data.get("events", []):
        params = ev.get("params") or {}
        if ev.get("type") == start and isinstance(params.get("url"), str):
            out.add((params["url"], str(params.get("initiator", ""))))
    return sorted(out)


def rgb_to_hsv(rgb: np.ndarray) -> np.ndarray:
    """HSV of RGB pixels: hue in degrees [0, 360), saturation and value in [0, 1]."""
    x = rgb.astype(float) / 255.0
    r, g, b = x[..., 0], x[..., 1], x[..., 2]
    mx = x.max(axis=-1)
    mn = x.min(axis=-1)
    d = mx - mn
    h = np.zeros_like(mx)
    nz = d > 1e-9
    rm = nz & (mx == r)
    gm = nz & (mx == g) & ~rm
    bm = nz & ~rm & ~gm
    h[rm] = (60 * ((g - b)[rm] / d[rm])) % 360
    h[gm] = 60 * ((b - r)[gm] / d[gm]) + 120
    h[bm] = 60 * ((r - g)[bm] / d[bm]) + 240
    s = np.where(mx > 0, d / np.maximum(mx, 1e-9), 0.0)
    return np.stack([h, s, mx], axis=-1)


def colour_mask(
    rgb: np.ndarray, target: tuple[float, float, float], hue_tol: float = 9.0
) -> np.ndarray:
    """Pixels of the same hue as ``target`` (RGB 0..1) and clearly saturated.

    Shading changes a lit surface's brightness, hardly its hue: this finds a coloured material
    under meshcat's lights.
    """
    t = rgb_to_hsv(np.array(target).reshape(1, 1, 3) * 255.0)[0, 0]
    hsv = rgb_to_hsv(rgb)
    dh = np.abs((hsv[..., 0] - t[0] + 180) % 360 - 180)
    return (dh <= hue_tol) & (hsv[..., 1] >= 0.55 * t[1]) & (hsv[..., 2] >= 0.25)


def differs_from(rgb: np.ndarray, colour: tuple[int, int, int], tol: int = 24) -> np.ndarray:
    """Pixels farther than ``tol`` (max over channels, 0..255) from ``colour``."""
    return np.max(np.abs(rgb.astype(int) - np.array(colour)), axis=-1) > tol


def chromatic(rgb: np.ndarray, min_saturation: float = 0.25) -> np.ndarray:
    """Pixels with some colour (not white, grey or black: meshcat's grid is grey)."""
    hsv = rgb_to_hsv(rgb)
    return (hsv[..., 1] >= min_saturation) & (hsv[..., 2] >= 0.15)
