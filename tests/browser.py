"""Drive headless Debian Chromium for the browser tests: screenshots and network logs.

Chromium runs with a fresh profile, no sandbox (CI runs as root), software WebGL
(SwiftShader), and every background service off, so that the only network traffic is what the
page itself asks for; ``--log-net-log`` records that traffic for the tests to inspect. It is
driven over its DevTools pipe, and every wait polls for a condition within a generous budget
(:data:`tests.conftest.WAIT_BUDGET_S`), so a slow start or a busy machine only takes longer.
"""

from __future__ import annotations

import base64
import contextlib
import fcntl
import io
import json
import os
import select
import subprocess
import tempfile
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from ct_pin.viz.video import CHROMIUM_FLAGS, find_chromium
from tests.conftest import WAIT_BUDGET_S

# The product's headless-browser flags (ct_pin.viz.video, the replay's video export), plus one
# that keeps metrics off for the tests' network logs.
BASE_FLAGS = (*CHROMIUM_FLAGS, "--metrics-recording-only")


BROWSER_INITIATOR = "not an origin"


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
    ready_js: str | None = None,
    ready: Callable[[np.ndarray], bool] | None = None,
    budget_s: float = WAIT_BUDGET_S,
    poll_s: float = 0.25,
    offline: bool = False,
) -> Shot:
    """Load ``url`` in headless Chromium and screenshot it once it is ready.

    Nothing here waits a fixed time: Chromium is driven over its DevTools pipe, and the page is
    polled every ``poll_s`` until it has loaded (``document.readyState``), ``ready_js`` is true
    in it and its screenshot satisfies ``ready``. A slow machine only makes that take longer;
    ``budget_s`` (for the whole browser run, start and shutdown included) only bounds how long
    a page that never gets ready takes to fail.

    Args:
        url: page to load (``file://...`` or ``http://127.0.0.1:...``).
        png: where to write the screenshot.
        size: viewport width and height (px).
        ready_js: a JavaScript expression, true when the page is ready.
        ready: a test of the screenshot (H, W, 3) uint8, true when it shows what is awaited.
        budget_s: wall-clock budget of the whole browser run (s), generous by default.
        poll_s: interval between two looks at the page (s).
        offline: also route every hostname to nowhere and use an unreachable proxy, so any
            attempt to reach the network fails.

    Returns:
        The first screenshot that is ready, or, if none is within ``budget_s``, the last one
        taken (the caller's assertions then say what is missing); and the requested URLs.

    Raises:
        RuntimeError: Chromium is missing, fails, or does not answer within ``budget_s``.
    """
    exe = find_chromium()
    if exe is None:
        raise RuntimeError("chromium not found on PATH")
    from PIL import Image

    deadline = time.monotonic() + budget_s
    condition = "document.readyState === 'complete'"
    if ready_js:
        condition += f" && !!({ready_js})"
    with tempfile.TemporaryDirectory(prefix="ct-pin-chromium-") as tmp:
        netlog = Path(tmp) / "netlog.json"
        flags = [
            *BASE_FLAGS,
            f"--user-data-dir={tmp}/profile",
            f"--window-size={size[0]},{size[1]}",
            f"--log-net-log={netlog}",
        ]
        if offline:
            flags += ["--proxy-server=http://127.0.0.1:9", "--host-resolver-rules=MAP * ~NOTFOUND"]
        png.unlink(missing_ok=True)
        with _DevTools(exe, flags, Path(tmp) / "stderr.txt", deadline) as browser:
            page = browser.open_page(size)
            browser.call("Page.navigate", {"url": url}, page)
            shot: bytes | None = None
            while True:
                if browser.evaluate(condition, page):
                    shot = browser.capture(page)
                    if ready is None or ready(_decode(shot)):
                        break
                if time.monotonic() + poll_s >= deadline:
                    break
                time.sleep(poll_s)
            if shot is None:
                raise RuntimeError(
                    f"{url} was not ready ({condition}) within {budget_s:.0f} s\n{browser.stderr()}"
                )
            png.write_bytes(shot)
            browser.close()
        requests = net_log_requests(netlog)
    rgb = np.asarray(Image.open(png).convert("RGB"))
    return Shot(rgb, requests, png)


def _decode(png: bytes) -> np.ndarray:
    from PIL import Image

    return np.asarray(Image.open(io.BytesIO(png)).convert("RGB"))


class _RefusedError(RuntimeError):
    """Chromium answered a DevTools command with an error."""


class _DevTools:
    """A headless Chromium driven over ``--remote-debugging-pipe`` (its fds 3 and 4).

    Every read waits for Chromium at most until ``deadline`` (``time.monotonic()``); a
    Chromium that exits, or does not answer by then, raises ``RuntimeError`` with its stderr.
    """

    def __init__(self, exe: str, flags: list[str], stderr: Path, deadline: float) -> None:
        self.deadline = deadline
        self._stderr_path = stderr
        self._buf = b""
        self._id = 0
        to_child, self._to = os.pipe()
        self._from, from_child = os.pipe()
        # Chromium reads commands from fd 3 and writes replies to fd 4. Pass the pipe ends
        # above 9 (so that the moves to 3 and 4 cannot clash) and let bash put them in place;
        # Popen's pass_fds keeps them open only in this child, not in a concurrent one.
        fd_in = fcntl.fcntl(to_child, fcntl.F_DUPFD_CLOEXEC, 10)
        fd_out = fcntl.fcntl(from_child, fcntl.F_DUPFD_CLOEXEC, 10)
        os.close(to_child)
        os.close(from_child)
        script = f'exec "$@" 3<&{fd_in} 4>&{fd_out} {fd_in}<&- {fd_out}>&-'
        try:
            with stderr.open("wb") as err:
                self.proc = subprocess.Popen(
                    ["bash", "-c", script, "bash", exe, *flags, "--remote-debugging-pipe"],
                    pass_fds=(fd_in, fd_out),
                    stdin=subprocess.DEVNULL,
                    stdout=subprocess.DEVNULL,
                    stderr=err,
                )
        finally:
            os.close(fd_in)
            os.close(fd_out)

    def __enter__(self) -> _DevTools:
        return self

    def __exit__(self, *exc: object) -> None:
        if self.proc.poll() is None:
            self.proc.kill()
            self.proc.wait()
        os.close(self._to)
        os.close(self._from)

    def stderr(self) -> str:
        """The end of Chromium's stderr."""
        try:
            return self._stderr_path.read_text(errors="replace")[-2000:]
        except FileNotFoundError:
            return ""

    def _fail(self, what: str) -> RuntimeError:
        return RuntimeError(f"chromium {what} (exit {self.proc.poll()}):\n{self.stderr()}")

    def call(self, method: str, params: dict[str, Any] | None = None, session: str = "") -> Any:
        """Send one DevTools command and wait for its result."""
        self._id += 1
        msg: dict[str, Any] = {"id": self._id, "method": method, "params": params or {}}
        if session:
            msg["sessionId"] = session
        data = json.dumps(msg).encode() + b"\0"
        try:
            while data:
                data = data[os.write(self._to, data) :]
        except BrokenPipeError:
            raise self._fail(f"exited before {method}") from None
        while True:
            while b"\0" not in self._buf:
                wait = self.deadline - time.monotonic()
                if wait <= 0 or not select.select([self._from], [], [], wait)[0]:
                    raise self._fail(f"did not answer {method} within the budget")
                chunk = os.read(self._from, 1 << 20)
                if not chunk:
                    raise self._fail(f"exited before answering {method}")
                self._buf += chunk
            raw, _, self._buf = self._buf.partition(b"\0")
            reply = json.loads(raw)
            if reply.get("id") == self._id:  # else an event, or the answer to a timed-out call
                if "error" in reply:
                    raise _RefusedError(f"chromium refused {method}: {reply['error']}")
                return reply.get("result", {})

    def open_page(self, size: tuple[int, int]) -> str:
        """Attach to the browser's page; returns the session id."""
        targets = self.call("Target.getTargets")["targetInfos"]
        page = next((t for t in targets if t["type"] == "page"), None)
        if page is None:
            page = self.call("Target.createTarget", {"url": "about:blank"})
        session = self.call(
            "Target.attachToTarget", {"targetId": page["targetId"], "flatten": True}
        )
        sid = str(session["sessionId"])
        self.call(
            "Emulation.setDeviceMetricsOverride",
            {"width": size[0], "height": size[1], "deviceScaleFactor": 1, "mobile": False},
            sid,
        )
        return sid

    def evaluate(self, expression: str, session: str) -> bool:
        """Whether ``expression`` is true in the page (false while it throws or navigates)."""
        try:
            result = self.call(
                "Runtime.evaluate", {"expression": expression, "returnByValue": True}, session
            )
        except _RefusedError:  # e.g. no execution context yet, the page is still navigating
            return False
        return "exceptionDetails" not in result and result["result"].get("value") is True

    def capture(self, session: str) -> bytes:
        """A PNG screenshot of the page's viewport."""
        return base64.b64decode(
            self.call("Page.captureScreenshot", {"format": "png"}, session)["data"]
        )

    def close(self) -> None:
        """Close the browser and wait until it has exited (it writes its net log then)."""
        with contextlib.suppress(RuntimeError):  # it may exit before it answers
            self.call("Browser.close")
        try:
            self.proc.wait(timeout=max(self.deadline - time.monotonic(), 30.0))
        except subprocess.TimeoutExpired:
            raise self._fail("did not exit after Browser.close") from None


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
