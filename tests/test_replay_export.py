"""The replay's overlay (time readout, legend), its framing and label, and its video export."""

from __future__ import annotations

import base64
import math
import re
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import umsgpack

from ct_pin.config.scenario import load_scenario, replace_field
from ct_pin.sim.run import run
from ct_pin.viz import scene as vs
from ct_pin.viz.replay import label_lift, load_replay_run, replay
from ct_pin.viz.video import export_video, frame_times
from tests.browser import find_chromium, screenshot
from tests.conftest import CONFIGS, WAIT_BUDGET_S

needs_chromium = pytest.mark.skipif(
    find_chromium() is None,
    reason="needs headless Chromium on PATH (Debian package 'chromium'; `make test` installs it)",
)


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A 1 s run of the tuned paper scenario."""
    out = tmp_path_factory.mktemp("replay-export") / "run"
    sc = replace_field(load_scenario(CONFIGS / "paper_triangle_tuned.yaml"), "duration", 1.0)
    run(sc, out)
    return out


@pytest.fixture(scope="module")
def page(run_dir: Path, tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("replay-page") / "replay.html"
    replay([run_dir], html=out, wait=False)
    return out


def _commands(html: Path) -> list[dict[str, Any]]:
    blobs = re.findall(r"data:application/octet-binary;base64,([A-Za-z0-9+/=]+)", html.read_text())
    return [umsgpack.unpackb(base64.b64decode(b)) for b in blobs]


def test_page_has_overlay_and_the_label_follows_the_assembly(page: Path, run_dir: Path) -> None:
    text = page.read_text()
    assert 'id="ct-pin-time"' in text and 'id="ct-pin-legend"' in text
    for colour in (vs.DESIRED_FORCE_COLOUR, vs.MEASURED_FORCE_COLOUR, vs.bin_colour(0)):
        assert f"#{colour:06x}" in text
    cmds = _commands(page)
    (anim,) = [c for c in cmds if c["type"] == "set_animation"]
    clips = {a["path"]: a["clip"] for a in anim["animations"]}
    base = "/meshcat/ct_pin/run_1"

    def track(path: str) -> np.ndarray:
        (tr,) = [t for t in clips[path]["tracks"] if t["name"] == ".position"]
        return np.array([k["value"] for k in tr["keys"]])

    lift = label_lift(load_replay_run(run_dir).scene)
    above = track(f"{base}/assembly") + np.array([0.0, 0.0, lift])
    np.testing.assert_allclose(track(f"{base}/label"), above, atol=1e-6)
    # Framed on the assembly: a narrower field of view, the camera where the path fits.
    props = [c for c in cmds if c["type"] == "set_property"]
    fov = [c["value"] for c in props if c["property"] == "fov"]
    assert fov == [vs.CAMERA_FOV_DEG]
    (eye,) = [c["value"] for c in props if c["property"] == "position" and "Cameras" in c["path"]]
    dist = float(np.linalg.norm(eye))
    path = track(f"{base}/assembly")
    span = float(np.linalg.norm(path.max(axis=0) - path.min(axis=0)))
    r = load_replay_run(run_dir).scene.radius
    # Far enough for the assembly (2 r across) and its path, not much farther.
    half_view = dist * math.tan(math.radians(vs.CAMERA_FOV_DEG) / 2)
    assert r < half_view < 2.5 * (span + 2 * r)


def test_frame_times_cover_the_run() -> None:
    for t1, fps, speed in ((1.0, 10.0, 1.0), (599.95, 15.0, 30.0), (0.04, 15.0, 1.0)):
        times = frame_times(0.0, t1, fps, speed)
        assert times[0] == 0.0 and times[-1] <= t1 + 1e-9 < times[-1] + speed / fps
        np.testing.assert_allclose(np.diff(times), speed / fps)


def _readout(rgb: np.ndarray) -> np.ndarray:
    return rgb[:70, :420]


def _legend(rgb: np.ndarray) -> np.ndarray:
    return rgb[-240:, -520:]


def _pixels_near(rgb: np.ndarray, colour: int, tol: int = 14) -> int:
    target = np.array([(colour >> 16) & 255, (colour >> 8) & 255, colour & 255])
    return int((np.abs(rgb.astype(int) - target).max(axis=-1) <= tol).sum())


@pytest.mark.browser
@needs_chromium
def test_browser_shows_time_readout_and_legend(page: Path, tmp_path: Path) -> None:
    shots = {}
    for t in (0.2, 0.8):
        expect = f"t = {t:.2f} s"
        shots[t] = screenshot(
            f"{page.as_uri()}#t={t}",
            tmp_path / f"t{t}.png",
            offline=True,
            ready_js="document.title.startsWith('MeshCat t=') && document.getElementById"
            f"('ct-pin-time').textContent.startsWith('{expect}')",
        ).rgb
    a, b = shots[0.2], shots[0.8]
    for rgb in (a, b):
        box = _readout(rgb)
        assert (box.min(axis=-1) == 255).sum() > 2000, "no readout panel"  # pure white
        assert (box.max(axis=-1) < 90).sum() > 150, "no text in the readout"
        legend = _legend(rgb)
        for colour in (
            vs.DESIRED_FORCE_COLOUR,
            vs.MEASURED_FORCE_COLOUR,
            vs.bin_colour(0),
            vs.bin_colour(vs.ROTOR_BINS - 1),
            vs.GOAL_COLOUR,
        ):
            assert _pixels_near(legend, colour) > 30, f"legend lacks #{colour:06x}"
    # The readout follows the animation; the legend stays as it is.
    assert np.abs(_readout(a).astype(int) - _readout(b)).max() > 100
    np.testing.assert_array_equal(_legend(a), _legend(b))


def _outside_readout(rgb: np.ndarray) -> np.ndarray:
    """The frame less the time readout's corner (top left); the legend does not change."""
    h, w, _ = rgb.shape
    out = rgb.astype(int)
    out[: int(0.2 * h), : int(0.6 * w)] = 0
    return out


@pytest.mark.browser
@needs_chromium
@pytest.mark.parametrize("suffix", [".gif", ".mp4"])
def test_video_export_has_every_frame_and_they_change(
    run_dir: Path, tmp_path: Path, suffix: str
) -> None:
    import imageio.v3 as iio
    import imageio_ffmpeg

    fps, speed = 10.0, 1.0
    out = tmp_path / f"replay{suffix}"
    video = export_video(
        [run_dir], out, fps=fps, speed=speed, size=(480, 270), budget_s=WAIT_BUDGET_S
    )
    t = np.load(run_dir / "log.npz")["t"]
    expected = math.floor((t[-1] - t[0]) * fps / speed + 1e-9) + 1
    assert video.frames == expected and video.path == out
    if suffix == ".gif":
        frames = iio.imread(out, index=None)
    else:
        reader = imageio_ffmpeg.read_frames(str(out))
        meta = next(reader)
        w, h = meta["size"]
        frames = np.stack([np.frombuffer(f, np.uint8).reshape(h, w, 3) for f in reader])
    assert frames.shape[:3] == (expected, 270, 480)
    diffs = [np.abs(frames[k + 1].astype(int) - frames[k]).max() for k in range(expected - 1)]
    assert min(diffs) > 40, diffs  # every frame differs from the one before (its readout at least)
    moved = np.abs(_outside_readout(frames[-1]) - _outside_readout(frames[0])).max(axis=-1)
    assert (moved > 40).sum() > 50  # and the scene moves
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".")]  # no temporary file
