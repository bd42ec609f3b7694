"""Replay recorded runs in meshcat: an animation of ``log.npz``, served or as one offline HTML file.

``replay([run_dir])`` starts meshcat's server on 127.0.0.1, draws the assembly (see
:mod:`viz.scene`) and records its motion as a ``meshcat.animation.Animation`` at ``fps`` frames
per simulated second (the log, 50 Hz by default, is sampled at the nearest logged time). With
several run directories the assemblies are drawn side by side, offset along y, each labelled by
its allocator and scenario.

With ``html`` the scene is written with ``static_html()``: one self-contained file (meshcat's
JavaScript and every mesh inline, fetched only from ``data:`` URLs) that plays offline. ct-pin adds
one small script to it: open the file with ``#t=SECONDS`` (e.g. ``replay.html#t=4.5``) and the
animation starts paused at that simulated time.
"""

from __future__ import annotations

import contextlib
import itertools
import math
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import meshcat
import numpy as np
from meshcat.animation import Animation, AnimationClip, AnimationTrack

from ct_pin.errors import CtPinError
from viz.scene import (
    ROOT,
    ROTOR_BINS,
    AssemblyScene,
    FrameData,
    frame_view,
    run_label,
    set_background,
    start_server,
    stop_server,
    trail_line,
)

#: Frames per simulated second of the replay animation.
DEFAULT_FPS = 30.0
#: At most this many trail segments per run (each appears once the payload has passed it).
MAX_TRAIL_SEGMENTS = 100

#: Appended to the exported HTML: ``#t=SECONDS`` in the URL pauses the animation at that time.
SEEK_SCRIPT = """
<script id="ct-pin-seek">
// ct-pin: open this file as replay.html#t=SECONDS to start paused at that simulated time.
(function () {
  var m = /[#&]t=([0-9.eE+-]+)/.exec(window.location.hash);
  if (!m) { return; }
  var t = parseFloat(m[1]);
  var applied = 0;
  var timer = setInterval(function () {
    var a = window.viewer && window.viewer.animator;
    if (!a || a.actions.length === 0) { return; }
    a.pause();
    a.seek(t);
    a.display_progress(t);
    // Re-apply a few times: scene commands decoded after the first seek must not win.
    applied += 1;
    if (applied >= 5) { clearInterval(timer); document.title = "MeshCat t=" + t; }
  }, 50);
})();
</script>
"""


@dataclass
class ReplayRun:
    """One run directory, loaded for replay.

    Attributes:
        path: the run directory.
        log: the ``log.npz`` arrays.
        summary: ``summary.json`` (may be empty).
        config: ``config.yaml``.
        scene: the drawing of its assembly.
    """

    path: Path
    log: dict[str, np.ndarray]
    summary: dict[str, Any]
    config: dict[str, Any]
    scene: AssemblyScene


def load_replay_run(run_dir: str | Path) -> ReplayRun:
    """Read a run directory and build the drawing of its assembly.

    Raises:
        CtPinError: ``run_dir`` is not a run directory, or its log lacks what a replay needs.
    """
    from viz.plots import load_run

    d = Path(run_dir)
    if not d.is_dir():
        raise CtPinError(f"{d}: not a run directory (no such directory)")
    log, summary, config = load_run(d)
    missing = [k for k in ("t", "q", "ft_des", "ft_meas", "thrust") if k not in log]
    if missing:
        raise CtPinError(f"{d / 'log.npz'}: cannot replay, missing arrays {missing}")
    if len(log["t"]) == 0:
        raise CtPinError(
            f"{d / 'log.npz'}: the log is empty (the run stopped before its first step)"
        )
    urdf = config.get("urdf")
    if not urdf:
        raise CtPinError(f"{d}: no config.yaml with the assembly's 'urdf' path (needed to draw it)")
    from ct_pin.model.urdf import AssemblyModel

    am = AssemblyModel(urdf)
    rotors = config.get("rotors") or {}
    goal = np.asarray(log["goal"]) if "goal" in log else np.asarray(log["q"][-1, :3])
    scene = AssemblyScene(
        am,
        float(rotors.get("thrust_min", 0.0)),
        float(rotors.get("thrust_max", 8.0)),
        goal,
        label=run_label(summary, config, d.name),
    )
    return ReplayRun(d, log, summary, config, scene)


def sample_times(t: np.ndarray, fps: float) -> tuple[np.ndarray, np.ndarray]:
    """Frame times ``k / fps`` up to the log's end, and the nearest logged sample of each.

    Args:
        t: logged times (s), increasing, (T,).
        fps: frames per simulated second.

    Returns:
        Frame times (s), (K,), and indices into ``t``, (K,).
    """
    t0, t1 = float(t[0]), float(t[-1])
    k = np.arange(math.floor((t1 - t0) * fps + 1e-9) + 1)
    tf = t0 + k / fps
    j = np.clip(np.searchsorted(t, tf), 1, max(len(t) - 1, 1))
    if len(t) > 1:
        j = np.where(np.abs(t[j - 1] - tf) <= np.abs(t[j] - tf), j - 1, j)
    else:
        j = np.zeros_like(k)
    return tf, j


def _track(name: str, jstype: str, frames: Sequence[int], values: Sequence[Any]) -> AnimationTrack:
    return AnimationTrack(name, jstype, frames=list(frames), values=list(values))


def _clip(fps: float, *tracks: AnimationTrack) -> AnimationClip:
    return AnimationClip(tracks={t.name: t for t in tracks}, fps=fps)


def _switch_track(on: np.ndarray) -> tuple[list[int], list[bool]]:
    """Keys of a boolean track: the first frame, every change, and the last frame."""
    on = np.asarray(on, dtype=bool)
    keys = [0, *(np.nonzero(on[1:] != on[:-1])[0] + 1).tolist(), len(on) - 1]
    keys = sorted(set(keys))
    return keys, [bool(on[k]) for k in keys]


def animate_run(
    anim: Animation,
    vis: meshcat.Visualizer,
    scene: AssemblyScene,
    fd: FrameData,
    fps: float,
) -> None:
    """Record one run's frames into ``anim`` (paths under the run root ``vis``).

    Every track has a key at the first and at the last frame, so every clip of a run lasts the
    run's whole duration.
    """
    K = fd.position.shape[0]
    frames = list(range(K))
    anim.clips[vis["assembly"].path] = _clip(
        fps,
        _track("position", "vector3", frames, fd.position.tolist()),
        _track("quaternion", "quaternion", frames, fd.quaternion.tolist()),
    )
    for i in range(scene.n):
        for kind, quat, length in (
            ("desired", fd.desired_quat, fd.desired_length),
            ("measured", fd.measured_quat, fd.measured_length),
        ):
            scale = np.ones((K, 3))
            scale[:, 2] = length[:, i]
            anim.clips[vis[f"forces/drone_{i + 1}/{kind}"].path] = _clip(
                fps,
                _track("position", "vector3", frames, fd.mount[:, i].tolist()),
                _track("quaternion", "quaternion", frames, quat[:, i].tolist()),
                _track("scale", "vector3", frames, scale.tolist()),
            )
        for k in range(4):
            rotor = vis["assembly"][f"rotors/drone_{i + 1}/rotor_{k + 1}"]
            bins = fd.rotor_bin[:, i, k]
            for b in range(ROTOR_BINS):
                keys, vals = _switch_track(bins == b)
                anim.clips[rotor[f"bin_{b}"].path] = _clip(
                    fps, _track("visible", "boolean", keys, vals)
                )
    # Trail: each segment is shown from the frame at which the payload reaches its end.
    for s, (_, end) in enumerate(trail_segments(K)):
        keys, vals = _switch_track(np.arange(K) >= end)
        anim.clips[vis[f"trail/seg_{s}"].path] = _clip(
            fps, _track("visible", "boolean", keys, vals)
        )


def trail_segments(frames: int) -> list[tuple[int, int]]:
    """Frame ranges ``(start, end)`` (inclusive, consecutive ones sharing an end) of the trail.

    At most :data:`MAX_TRAIL_SEGMENTS`, covering frames 0 .. frames-1 (frames >= 2).
    """
    m = max(1, math.ceil((frames - 1) / MAX_TRAIL_SEGMENTS))
    return [(a, min(a + m, frames - 1)) for a in range(0, frames - 1, m)]


def _draw_trail(vis: meshcat.Visualizer, position: np.ndarray) -> None:
    for s, (a, b) in enumerate(trail_segments(position.shape[0])):
        vis[f"trail/seg_{s}"].set_object(trail_line(position[a : b + 1]))


def build_replay(
    runs: Sequence[ReplayRun], vis: meshcat.Visualizer, fps: float = DEFAULT_FPS
) -> Animation:
    """Draw the runs side by side in ``vis`` and return their animation (not yet sent).

    Run k's whole scene (``/meshcat/ct_pin/run_<k>``) is offset along y so that its box (path,
    goal and room for the assembly) clears the previous run's; the view is framed on them all.

    Returns:
        The animation, ready for ``vis.set_animation``.
    """
    set_background(vis)
    datas: list[FrameData] = []
    boxes = []
    for r in runs:
        _, idx = sample_times(r.log["t"], fps)
        if len(idx) == 1:  # a one-sample log: hold it for one frame (a clip must last > 0)
            idx = np.repeat(idx, 2)
        fd = r.scene.frames(
            r.log["q"][idx], r.log["ft_des"][idx], r.log["ft_meas"][idx], r.log["thrust"][idx]
        )
        datas.append(fd)
        pts = np.vstack([fd.position, r.scene.goal[None, :]])
        margin_lo, margin_hi = r.scene.margins()
        boxes.append((pts.min(axis=0) - margin_lo, pts.max(axis=0) + margin_hi))
    # Lanes along y: each run's box starts 0.3 m past the previous one's.
    y_offsets = [0.0]
    for (_, hi_prev), (lo_next, _) in itertools.pairwise(boxes):
        y_offsets.append(y_offsets[-1] + hi_prev[1] - lo_next[1] + 0.3)
    multi = len(runs) > 1
    direction = (1.5, -0.55, 0.8) if multi else (1.0, -1.35, 0.75)
    lo_all = np.full(3, np.inf)
    hi_all = np.full(3, -np.inf)
    anim = Animation(default_framerate=fps)
    for k, (r, fd, (lo, hi)) in enumerate(zip(runs, datas, boxes, strict=True)):
        offset = np.array([0.0, y_offsets[k], 0.0])
        root = vis[ROOT][f"run_{k + 1}"]
        T = np.eye(4)
        T[:3, 3] = offset
        root.set_transform(T)
        r.scene.build(root, mode="replay", label_facing=(direction[0], direction[1], 0.0))
        label_at = np.array([0.5 * (lo[0] + hi[0]), 0.5 * (lo[1] + hi[1]), hi[2] + 0.05])
        r.scene.place_label(root, label_at)
        _draw_trail(root, fd.position)
        animate_run(anim, root, r.scene, fd, fps)
        lo_all = np.minimum(lo_all, lo + offset)
        hi_all = np.maximum(hi_all, np.maximum(hi, label_at + 0.1) + offset)
    frame_view(vis, lo_all, hi_all, direction)
    return anim


#: Servers left running by ``replay(..., wait=False)`` (stopped by :func:`close_viewers`).
_open_viewers: list[meshcat.Visualizer] = []


def close_viewers() -> None:
    """Stop the servers that ``replay(..., wait=False)`` left running."""
    while _open_viewers:
        stop_server(_open_viewers.pop())


def export_html(vis: meshcat.Visualizer, path: Path) -> Path:
    """Write the scene of ``vis`` as one self-contained HTML file, with :data:`SEEK_SCRIPT`."""
    page = vis.static_html()
    cut = page.rfind("</body>")
    page = page[:cut] + SEEK_SCRIPT + page[cut:] if cut >= 0 else page + SEEK_SCRIPT
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(page, encoding="utf-8")
    return path


def replay(
    dirs: Sequence[Path],
    html: Path | None = None,
    wait: bool = True,
    *,
    fps: float = DEFAULT_FPS,
) -> str:
    """Replay run directories in meshcat.

    Args:
        dirs: one or more run directories (several are drawn side by side).
        html: write a self-contained HTML file there instead of serving; no server is left
            running, and the file plays offline.
        wait: without ``html``, print the viewer's URL and block until Enter or Ctrl-C, then
            stop the server. Without ``wait`` the server keeps running until the process exits
            (or :func:`close_viewers`), for use from Python (a notebook, a test).
        fps: animation frames per simulated second.

    Returns:
        The HTML file's path, or the viewer's URL.

    Raises:
        CtPinError: a directory is not a run directory, or its log cannot be replayed.
    """
    if not dirs:
        raise CtPinError("replay needs at least one run directory")
    if not (fps > 0 and math.isfinite(fps)):
        raise CtPinError(f"fps must be a positive number of frames per second, got {fps}")
    runs = [load_replay_run(d) for d in dirs]
    vis = start_server()
    try:
        anim = build_replay(runs, vis, fps)
        vis.set_animation(anim, play=True, repetitions=1)
        if html is not None:
            return str(export_html(vis, Path(html)))
        url = str(vis.url())
        if not wait:
            _open_viewers.append(vis)
            return url
        print(f"meshcat: replay at {url}  (press Enter or Ctrl-C to stop the viewer)", flush=True)
        with contextlib.suppress(KeyboardInterrupt, EOFError):
            input()
        return url
    finally:
        if vis not in _open_viewers:
            stop_server(vis)


__all__ = [
    "DEFAULT_FPS",
    "SEEK_SCRIPT",
    "ReplayRun",
    "animate_run",
    "build_replay",
    "close_viewers",
    "export_html",
    "load_replay_run",
    "replay",
    "sample_times",
    "trail_segments",
]
