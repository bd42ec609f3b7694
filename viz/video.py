"""Export a replay as a video (MP4) or an animated GIF: frames from headless Chromium.

``export_video([run_dir], "replay.mp4")`` writes the replay page of :mod:`ct_pin.viz.replay`
(scene, time readout and legend) into a temporary folder, opens it in headless Chromium
(Debian's ``chromium``), and for each frame seeks meshcat's animator to the frame's simulated
time, waits until the browser has drawn it and takes a screenshot. The frames are encoded with
imageio: a GIF through Pillow, an MP4 (H.264) through imageio-ffmpeg, whose wheel carries its
own ffmpeg. The file is written atomically (a temporary file beside it, then a rename).

Frame ``k`` shows the simulated time ``t0 + k * speed / fps`` (s), up to the end of the log:
``floor((t_end - t0) * fps / speed) + 1`` frames. ``speed`` is simulated seconds per second
of video; by default 1 for a run of up to :data:`AUTO_VIDEO_S` seconds, and for a longer run
whatever makes the video last that long.

Chromium runs headless with a fresh profile, no sandbox (CI runs as root), software WebGL
(SwiftShader) and every background service off; it is driven over its DevTools pipe. Every wait
polls for a condition within ``budget_s`` (generous by default): a slow machine only makes the
export take longer.
"""

from __future__ import annotations

import base64
import contextlib
import fcntl
import io
import json
import math
import os
import select
import shutil
import subprocess
import tempfile
import time
from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from ct_pin.errors import ConfigError, CtPinError

#: Executables tried, in order, on PATH.
CHROMIUM_NAMES = ("chromium", "chromium-browser", "google-chrome")
#: Flags of the headless browser (plus a fresh ``--user-data-dir`` and the window size).
CHROMIUM_FLAGS = (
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
    "--mute-audio",
    "--hide-scrollbars",
    "--use-angle=swiftshader",
    "--enable-unsafe-swiftshader",
)
#: Video formats, by file extension.
VIDEO_FORMATS = (".gif", ".mp4")
#: Frames per second of video, by default.
DEFAULT_VIDEO_FPS = 15.0
#: Frame size (px), width and height (even: H.264 wants them so).
DEFAULT_VIDEO_SIZE = (960, 540)
#: Runs longer than this (s) are sped up by default so that their video lasts this long.
AUTO_VIDEO_S = 20.0
#: Wall-clock budget (s) of each wait on the browser (its start, the page, a frame).
DEFAULT_BUDGET_S = 300.0


def find_chromium() -> str | None:
    """Path of a Chromium executable on PATH, or None."""
    for name in CHROMIUM_NAMES:
        path = shutil.which(name)
        if path:
            return path
    return None


def frame_times(t0: float, t1: float, fps: float, speed: float) -> np.ndarray:
    """Simulated times (s) of a video's frames: ``t0 + k * speed / fps`` up to ``t1``."""
    count = math.floor((t1 - t0) * fps / speed + 1e-9) + 1
    return t0 + np.arange(max(count, 1)) * (speed / fps)


def default_speed(duration: float) -> float:
    """Simulated seconds per video second: 1 up to :data:`AUTO_VIDEO_S`, then faster."""
    return max(1.0, duration / AUTO_VIDEO_S)


class _RefusedError(RuntimeError):
    """Chromium answered a DevTools command with an error."""


class Browser:
    """Headless Chromium driven over ``--remote-debugging-pipe`` (its file descriptors 3, 4).

    Args:
        size: viewport width and height (px).
        budget_s: how long any one wait on the browser may take (s).

    Raises:
        CtPinError: no Chromium on PATH, or it does not start.
    """

    def __init__(
        self, size: tuple[int, int] = DEFAULT_VIDEO_SIZE, budget_s: float = DEFAULT_BUDGET_S
    ) -> None:
        exe = find_chromium()
        if exe is None:
            raise CtPinError(
                "no chromium on PATH: the video export needs headless Chromium "
                "(Debian's package 'chromium'; `make chromium` installs it)"
            )
        self.budget_s = budget_s
        self._tmp = tempfile.TemporaryDirectory(prefix="ct-pin-video-chromium-")
        self._stderr = Path(self._tmp.name) / "stderr.txt"
        self._buf = b""
        self._id = 0
        flags = [
            *CHROMIUM_FLAGS,
            f"--user-data-dir={self._tmp.name}/profile",
            f"--window-size={size[0]},{size[1]}",
            "--remote-debugging-pipe",
        ]
        to_child, self._to = os.pipe()
        self._from, from_child = os.pipe()
        # Chromium reads commands on fd 3 and answers on fd 4: hand the pipe ends over above 9
        # (the moves to 3 and 4 cannot clash) and let bash put them in place.
        fd_in = fcntl.fcntl(to_child, fcntl.F_DUPFD_CLOEXEC, 10)
        fd_out = fcntl.fcntl(from_child, fcntl.F_DUPFD_CLOEXEC, 10)
        os.close(to_child)
        os.close(from_child)
        script = f'exec "$@" 3<&{fd_in} 4>&{fd_out} {fd_in}<&- {fd_out}>&-'
        try:
            with self._stderr.open("wb") as err:
                self.proc = subprocess.Popen(
                    ["bash", "-c", script, "bash", exe, *flags],
                    pass_fds=(fd_in, fd_out),
                    stdin=subprocess.DEVNULL,
                    stdout=subprocess.DEVNULL,
                    stderr=err,
                )
        finally:
            os.close(fd_in)
            os.close(fd_out)
        try:
            self.session = self._open_page(size)
        except BaseException:
            self.close()
            raise

    def __enter__(self) -> Browser:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def _fail(self, what: str) -> CtPinError:
        try:
            tail = self._stderr.read_text(errors="replace")[-1500:]
        except OSError:
            tail = ""
        return CtPinError(f"chromium {what} (exit {self.proc.poll()}): {tail.strip()}")

    def call(self, method: str, params: dict[str, Any] | None = None, session: str = "") -> Any:
        """Send one DevTools command and wait (at most ``budget_s``) for its result."""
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
        deadline = time.monotonic() + self.budget_s
        while True:
            while b"\0" not in self._buf:
                wait = deadline - time.monotonic()
                if wait <= 0 or not select.select([self._from], [], [], wait)[0]:
                    raise self._fail(f"did not answer {method} within {self.budget_s:g} s")
                chunk = os.read(self._from, 1 << 20)
                if not chunk:
                    raise self._fail(f"exited before answering {method}")
                self._buf += chunk
            raw, _, self._buf = self._buf.partition(b"\0")
            reply = json.loads(raw)
            if reply.get("id") == self._id:  # else an event
                if "error" in reply:
                    raise _RefusedError(f"chromium refused {method}: {reply['error']}")
                return reply.get("result", {})

    def _open_page(self, size: tuple[int, int]) -> str:
        targets = self.call("Target.getTargets")["targetInfos"]
        page = next((t for t in targets if t["type"] == "page"), None)
        if page is None:
            page = self.call("Target.createTarget", {"url": "about:blank"})
        sid = str(
            self.call("Target.attachToTarget", {"targetId": page["targetId"], "flatten": True})[
                "sessionId"
            ]
        )
        self.call(
            "Emulation.setDeviceMetricsOverride",
            {"width": size[0], "height": size[1], "deviceScaleFactor": 1, "mobile": False},
            sid,
        )
        return sid

    def navigate(self, url: str) -> None:
        """Load ``url`` in the page."""
        self.call("Page.navigate", {"url": url}, self.session)

    def evaluate(self, expression: str, await_promise: bool = False) -> Any:
        """The value of a JavaScript expression in the page (None while it throws)."""
        try:
            result = self.call(
                "Runtime.evaluate",
                {"expression": expression, "returnByValue": True, "awaitPromise": await_promise},
                self.session,
            )
        except _RefusedError:  # no execution context yet: the page is still loading
            return None
        if "exceptionDetails" in result:
            return None
        return result["result"].get("value")

    def wait_for(self, expression: str, what: str, poll_s: float = 0.1) -> None:
        """Poll until ``expression`` is true in the page, for at most ``budget_s``.

        Raises:
            CtPinError: it is not true within the budget.
        """
        deadline = time.monotonic() + self.budget_s
        while self.evaluate(expression) is not True:
            if time.monotonic() >= deadline:
                raise self._fail(f"page never got {what} within {self.budget_s:g} s")
            time.sleep(poll_s)

    def screenshot(self) -> bytes:
        """A PNG of the page's viewport."""
        data = self.call("Page.captureScreenshot", {"format": "png"}, self.session)["data"]
        return base64.b64decode(data)

    def close(self) -> None:
        """Close the browser (idempotent) and remove its profile."""
        if self.proc.poll() is None:
            with contextlib.suppress(CtPinError, OSError, RuntimeError):
                self.call("Browser.close")
            try:
                self.proc.wait(timeout=10)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait()
        for fd in (self._to, self._from):
            with contextlib.suppress(OSError):
                os.close(fd)
        self._to = self._from = -1
        self._tmp.cleanup()


def _rgb(png: bytes) -> np.ndarray:
    from PIL import Image

    return np.asarray(Image.open(io.BytesIO(png)).convert("RGB"))


def replay_frames(
    page: Path,
    times: Sequence[float] | np.ndarray,
    *,
    size: tuple[int, int] = DEFAULT_VIDEO_SIZE,
    budget_s: float = DEFAULT_BUDGET_S,
) -> Iterator[np.ndarray]:
    """Screenshots (H, W, 3) uint8 of a replay page at simulated times ``times`` (s), one by one.

    ``page`` is a file written by :func:`ct_pin.viz.replay.replay` (its overlay drives it).

    Before the first frame, the page is shown at the first time until two screenshots in a row
    are the same (every mesh and texture is in), within ``budget_s``.
    """
    with Browser(size, budget_s) as browser:
        browser.navigate(page.resolve().as_uri())
        browser.wait_for(
            "document.readyState === 'complete' && !!window.ctPin && window.ctPin.ready()",
            "meshcat's animation",
        )
        first = float(times[0])
        deadline = time.monotonic() + budget_s
        previous = None
        while True:  # settle: the meshes and the label texture load asynchronously
            browser.evaluate(f"window.ctPin.frame({first!r})", await_promise=True)
            shot = browser.screenshot()
            if shot == previous or time.monotonic() >= deadline:
                break
            previous = shot
            time.sleep(0.2)
        for t in times:
            browser.evaluate(f"window.ctPin.frame({float(t)!r})", await_promise=True)
            yield _rgb(browser.screenshot())


@dataclass(frozen=True)
class Video:
    """A video written by :func:`export_video`.

    Attributes:
        path: the file.
        frames: number of frames.
        fps: frames per second of video.
        speed: simulated seconds per second of video.
    """

    path: Path
    frames: int
    fps: float
    speed: float


def check_video_path(path: str | Path) -> Path:
    """``path`` if it ends in a video format of :data:`VIDEO_FORMATS`.

    Raises:
        ConfigError: any other extension.
    """
    p = Path(path)
    if p.suffix.lower() not in VIDEO_FORMATS:
        raise ConfigError(
            f"{p}: the video format is taken from the file name: "
            f"{' or '.join(VIDEO_FORMATS)}, not {p.suffix or 'none'}"
        )
    return p


def _encode(frames: Iterator[np.ndarray], tmp: Path, fps: float, size: tuple[int, int]) -> int:
    """Write the frames into ``tmp`` (GIF or MP4 by its suffix); returns their number."""
    count = 0
    if tmp.suffix.lower() == ".gif":
        import imageio.v3 as iio

        # Pillow keeps every frame until it writes the file: keep them as 8-bit palettes.
        with iio.imopen(tmp, "w", plugin="pillow", extension=".gif") as gif:
            for rgb in frames:
                gif.write(rgb, duration=1000.0 / fps, loop=0, bits=8)  # type: ignore[call-arg]
                count += 1
        return count
    import imageio_ffmpeg

    writer = imageio_ffmpeg.write_frames(
        str(tmp),
        size,
        fps=fps,
        codec="libx264",
        pix_fmt_in="rgb24",
        pix_fmt_out="yuv420p",
        quality=7,
        macro_block_size=2,
        ffmpeg_log_level="error",
    )
    writer.send(None)  # start ffmpeg
    try:
        for rgb in frames:
            writer.send(np.ascontiguousarray(rgb[: size[1], : size[0]]).tobytes())
            count += 1
    finally:
        writer.close()
    return count


def export_video(
    dirs: Sequence[Path],
    out: str | Path,
    *,
    fps: float = DEFAULT_VIDEO_FPS,
    speed: float | None = None,
    size: tuple[int, int] = DEFAULT_VIDEO_SIZE,
    budget_s: float = DEFAULT_BUDGET_S,
) -> Video:
    """Write the replay of run directories as a GIF or MP4 (by ``out``'s extension).

    Args:
        dirs: one or more run directories (several side by side, as in the replay).
        out: the file to write, ``.gif`` or ``.mp4``.
        fps: frames per second of video.
        speed: simulated seconds per second of video (None: :func:`default_speed`).
        size: frame width and height (px, even numbers).
        budget_s: wall-clock budget of each wait on the browser (s).

    Returns:
        What was written.

    Raises:
        CtPinError: a bad run directory, format, rate or size; no Chromium; the page does not
            render within the budget.
    """
    from ct_pin.io import make_dirs
    from ct_pin.viz.replay import DEFAULT_FPS, load_replay_run, replay

    out = check_video_path(out)
    if not (fps > 0 and math.isfinite(fps)):
        raise ConfigError(f"--fps {fps}: must be a positive number of frames per second")
    if speed is not None and not (speed > 0 and math.isfinite(speed)):
        raise ConfigError(f"--speed {speed}: must be a positive number")
    w, h = (int(x) for x in size)
    if w < 16 or h < 16 or w % 2 or h % 2:
        raise ConfigError(f"video size {w}x{h}: width and height must be even, at least 16 px")
    if not dirs:
        raise CtPinError("the video export needs at least one run directory")
    first = load_replay_run(dirs[0])
    t = first.log["t"]
    t0, t1 = float(t[0]), float(t[-1])
    speed = default_speed(t1 - t0) if speed is None else float(speed)
    times = frame_times(t0, t1, fps, speed)
    make_dirs(out.parent if str(out.parent) else Path("."))
    with tempfile.TemporaryDirectory(prefix="ct-pin-video-") as tmpdir:
        page = Path(tmpdir) / "replay.html"
        # The animation needs no more keys than frames of video (and no more than the replay's).
        replay(list(dirs), html=page, wait=False, fps=min(DEFAULT_FPS, fps / speed))
        fd, name = tempfile.mkstemp(prefix=f".{out.stem}.", suffix=out.suffix, dir=out.parent)
        os.close(fd)
        tmp = Path(name)
        umask = os.umask(0)
        os.umask(umask)
        tmp.chmod(0o666 & ~umask)  # mkstemp's 0600: the video is an ordinary file
        try:
            frames = replay_frames(page, times, size=(w, h), budget_s=budget_s)
            count = _encode(frames, tmp, fps, (w, h))
            os.replace(tmp, out)
        finally:
            tmp.unlink(missing_ok=True)
    return Video(out, count, fps, speed)


__all__ = [
    "AUTO_VIDEO_S",
    "CHROMIUM_FLAGS",
    "DEFAULT_VIDEO_FPS",
    "DEFAULT_VIDEO_SIZE",
    "VIDEO_FORMATS",
    "Browser",
    "Video",
    "check_video_path",
    "default_speed",
    "export_video",
    "find_chromium",
    "frame_times",
    "replay_frames",
]
