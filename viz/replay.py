"""Replay recorded runs in meshcat: an animation of ``log.npz``, served or as one offline HTML file.

``replay([run_dir])`` starts meshcat's server on 127.0.0.1, draws the assembly (see
:mod:`viz.scene`) and records its motion as a ``meshcat.animation.Animation`` at ``fps`` frames
per simulated second (the log, 50 Hz by default, is sampled at the nearest logged time). With
several run directories the assemblies are drawn side by side, offset along y, each labelled by
its allocator and scenario.

With ``html`` the scene is written with ``static_html()``: one self-contained file (meshcat's
JavaScript and every mesh inline, fetched only from ``data:`` URLs) that plays offline. ct-pin adds
one small script to it: open the file with ``#t=SECONDS`` (e.g. ``replay.html#t=4.5``) and the
animation starts paused at that simulated time; and an overlay (:func:`overlay_html`): a time
readout, top left, that follows the animation, and a legend of the colours, bottom right.

Served, the same page is served by a small HTTP server on 127.0.0.1 (:class:`PageServer`), so
that both ways show the same thing; meshcat's own server is only used to build the page.

The view is framed on the assembly: the camera looks at the middle of the payload's path and
stands where that path, widened by the assembly's size, just fills the view
(:func:`ct_pin.viz.scene.camera_distance`), with a 40 deg field of view. Each run's label
follows its assembly, above it.
"""

from __future__ import annotations

import contextlib
import html as html_lib
import itertools
import math
import threading
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import meshcat
import numpy as np
from meshcat.animation import Animation, AnimationClip, AnimationTrack

from ct_pin.errors import CtPinError
from ct_pin.io import write_text
from ct_pin.viz.scene import (
    ARROW_REFERENCE_LENGTH,
    CAMERA_FOV_DEG,
    CG_COLOUR,
    DESIRED_FORCE_COLOUR,
    GOAL_COLOUR,
    MEASURED_FORCE_COLOUR,
    ROOT,
    ROTOR_BINS,
    TRAIL_COLOUR,
    AssemblyScene,
    FrameData,
    bin_colour,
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
    from ct_pin.viz.plots import load_run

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
    if not isinstance(urdf, str):
        raise CtPinError(f"{d / 'config.yaml'}: corrupt: urdf must be a path, got {urdf!r}")
    from ct_pin.model.urdf import AssemblyModel

    am = AssemblyModel(urdf, urdf_args=config.get("urdf_args") or None)
    rotors = config.get("rotors") or {}
    try:
        thrust_min = float(rotors.get("thrust_min", 0.0))
        thrust_max = float(rotors.get("thrust_max", 8.0))
    except (AttributeError, TypeError, ValueError):
        raise CtPinError(
            f"{d / 'config.yaml'}: corrupt: rotors must map thrust_min/thrust_max to numbers"
        ) from None
    goal = np.asarray(log["goal"]) if "goal" in log else np.asarray(log["q"][-1, :3])
    scene = AssemblyScene(
        am,
        thrust_min,
        thrust_max,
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


def label_lift(scene: AssemblyScene) -> float:
    """Height (m) of a run's label centre above its payload-frame origin (clear of the arrows)."""
    return float(scene.margins()[1][2] + 0.1)


def animate_run(
    anim: Animation,
    vis: meshcat.Visualizer,
    scene: AssemblyScene,
    fd: FrameData,
    fps: float,
    *,
    label_lift: float | None = None,
) -> None:
    """Record one run's frames into ``anim`` (paths under the run root ``vis``).

    Every track has a key at the first and at the last frame, so every clip of a run lasts the
    run's whole duration.

    Args:
        anim: the animation.
        vis: the run root.
        scene: the run's drawing.
        fd: its frames.
        fps: frames per simulated second.
        label_lift: with a label, move it with the assembly, this high (m) above the
            payload-frame origin (its orientation stays: it keeps facing the camera).
    """
    K = fd.position.shape[0]
    frames = list(range(K))
    anim.clips[vis["assembly"].path] = _clip(
        fps,
        _track("position", "vector3", frames, fd.position.tolist()),
        _track("quaternion", "quaternion", frames, fd.quaternion.tolist()),
    )
    if scene.label and label_lift is not None:
        above = fd.position + np.array([0.0, 0.0, label_lift])
        anim.clips[vis["label"].path] = _clip(
            fps, _track("position", "vector3", frames, above.tolist())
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
    goal and room for the assembly and its label) clears the previous run's; the camera is
    framed on them all (:func:`ct_pin.viz.scene.frame_view` with :data:`CAMERA_FOV_DEG`).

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
        lo, hi = pts.min(axis=0) - margin_lo, pts.max(axis=0) + margin_hi
        if r.scene.label:  # the label rides above the assembly
            hi[2] = max(hi[2], float(fd.position[:, 2].max()) + label_lift(r.scene) + 0.1)
        boxes.append((lo, hi))
    # Lanes along y: each run's box starts 0.3 m past the previous one's.
    y_offsets = [0.0]
    for (_, hi_prev), (lo_next, _) in itertools.pairwise(boxes):
        y_offsets.append(y_offsets[-1] + hi_prev[1] - lo_next[1] + 0.3)
    multi = len(runs) > 1
    direction = (1.5, -0.55, 0.8) if multi else (1.0, -1.35, 0.75)
    lo_all = np.full(3, np.inf)
    hi_all = np.full(3, -np.inf)
    centres: list[np.ndarray] = []  # what the camera must show, and its size on screen
    extents: list[np.ndarray] = []
    anim = Animation(default_framerate=fps)
    for k, (r, fd, (lo, hi)) in enumerate(zip(runs, datas, boxes, strict=True)):
        offset = np.array([0.0, y_offsets[k], 0.0])
        root = vis[ROOT][f"run_{k + 1}"]
        T = np.eye(4)
        T[:3, 3] = offset
        root.set_transform(T)
        r.scene.build(root, mode="replay", label_facing=(direction[0], direction[1], 0.0))
        lift = label_lift(r.scene)
        r.scene.place_label(root, fd.position[0] + np.array([0.0, 0.0, lift]))
        _draw_trail(root, fd.position)
        animate_run(anim, root, r.scene, fd, fps, label_lift=lift)
        lo_all = np.minimum(lo_all, lo + offset)
        hi_all = np.maximum(hi_all, hi + offset)
        # On screen, the assembly along its path: its drones and rotors (flat, scene.radius
        # around the payload origin, foreshortened up the screen by the camera's elevation)
        # and the arrows above them; its label above it; its goal.
        path = fd.position[:: max(1, len(fd.position) // 200)] + offset
        up = abs(direction[2]) / float(np.linalg.norm(direction))
        flat = [r.scene.radius, r.scene.radius * up + 0.06]
        arrows = path + np.array([0.0, 0.0, 0.75 * ARROW_REFERENCE_LENGTH])
        label_w, label_h = r.scene.label_size()
        centres += [path, arrows, path + np.array([0.0, 0.0, lift]), (r.scene.goal + offset)[None]]
        extents += [
            np.tile(flat, (len(path), 1)),
            np.tile([0.05, 0.75 * ARROW_REFERENCE_LENGTH], (len(path), 1)),
            np.tile([0.5 * label_w, 0.5 * label_h], (len(path), 1)),
            np.array([[0.05, 0.05]]),
        ]
    shown = (np.vstack(centres), np.vstack(extents))
    frame_view(vis, lo_all, hi_all, direction, fov_deg=CAMERA_FOV_DEG, objects=shown)
    return anim


def _hex(colour: int) -> str:
    return f"#{colour:06x}"


def overlay_html(runs: Sequence[ReplayRun]) -> str:
    """The replay page's overlay: a time readout (top left), a legend of colours (bottom right).

    The readout shows the run's simulated time, ``t = <t0 + animation time> s``, and follows
    the animation (redrawn at every browser frame from meshcat's animator: playing, seeking,
    the time scrubber). The legend, bottom right, names the force arrows' colours (desired,
    measured) and their scale, the rotor discs' colour steps with the thrust bounds, the goal,
    the CG and the trail. The script also defines ``window.ctPin`` (``t0``, ``duration``,
    ``ready()``, ``seek(t)``, ``frame(t)``), which the video export drives.
    """
    r0 = runs[0]
    t = r0.log["t"]
    t0, t1 = float(t[0]), float(t[-1])
    bounds = {(r.scene.thrust_min, r.scene.thrust_max) for r in runs}
    if len(bounds) == 1:
        lo, hi = next(iter(bounds))
        thrust = f"T<sub>min</sub> = {lo:g} N, T<sub>max</sub> = {hi:g} N"
    else:
        thrust = "each run's T<sub>min</sub> and T<sub>max</sub>"
    scales = {round(ARROW_REFERENCE_LENGTH / r.scene.force_scale, 3) for r in runs}
    scale = (
        f"{ARROW_REFERENCE_LENGTH * 100:g} cm per {next(iter(scales)):g} N"
        if len(scales) == 1
        else f"{ARROW_REFERENCE_LENGTH * 100:g} cm per drone's share of the payload weight"
    )
    green, yellow, red = (_hex(bin_colour(b)) for b in (0, ROTOR_BINS // 2, ROTOR_BINS - 1))
    title = html_lib.escape(" / ".join(r.scene.label or r.path.name for r in runs))
    return OVERLAY_TEMPLATE.format(
        t0=repr(t0),
        duration=repr(t1 - t0),
        end=f"{t1:.2f}",
        title=title,
        desired=_hex(DESIRED_FORCE_COLOUR),
        measured=_hex(MEASURED_FORCE_COLOUR),
        scale=scale,
        thrust=thrust,
        green=green,
        yellow=yellow,
        red=red,
        goal=_hex(GOAL_COLOUR),
        cg=_hex(CG_COLOUR),
        trail=_hex(TRAIL_COLOUR),
    )


#: Filled in by :func:`overlay_html` (``str.format``: literal braces doubled).
OVERLAY_TEMPLATE = """
<div id="ct-pin-time" class="ct-pin-panel">t = 0.00 s</div>
<div id="ct-pin-legend" class="ct-pin-panel">
  <div class="ct-pin-head">{title}</div>
  <div><span class="ct-pin-bar" style="background:{desired}"></span>desired contact force
    F<sub>i</sub><sup>d</sup> (wide, see-through)</div>
  <div><span class="ct-pin-bar ct-pin-thin" style="background:{measured}"></span>measured
    contact force F<sub>i</sub> (inside it)</div>
  <div class="ct-pin-note">arrows at the mounts, world axes: {scale}</div>
  <div>rotor discs, thrust against {thrust}:</div>
  <div class="ct-pin-row"><span class="ct-pin-disc" style="background:{green}"></span>mid-range
    <span class="ct-pin-disc" style="background:{yellow}"></span>half-way
    <span class="ct-pin-disc" style="background:{red}"></span>at a bound</div>
  <div class="ct-pin-row"><span class="ct-pin-disc" style="background:{goal}"></span>goal
    <span class="ct-pin-disc" style="background:{cg}"></span>payload CG
    <span class="ct-pin-line" style="background:{trail}"></span>path</div>
</div>
<style>
  .ct-pin-panel {{ position: fixed; z-index: 10; pointer-events: none;
    background: #ffffff; border: 1px solid #888; border-radius: 6px;
    color: #1a1a1a; font-family: "DejaVu Sans", "Liberation Sans", Arial, sans-serif;
    font-size: clamp(6px, 1.9vmin, 13px); line-height: 1.45; }}
  #ct-pin-time {{ top: 10px; left: 10px; padding: 0.2em 0.5em; font-weight: bold;
    font-size: clamp(9px, 3.6vmin, 22px); font-variant-numeric: tabular-nums; }}
  #ct-pin-legend {{ bottom: 8px; right: 8px; padding: 0.4em 0.7em; }}
  .ct-pin-head {{ font-weight: bold; }}
  .ct-pin-note {{ color: #555; font-size: 0.92em; }}
  .ct-pin-bar {{ display: inline-block; width: 2.3em; height: 0.7em; margin: 0 0.5em 0.1em 0;
    vertical-align: middle; border-radius: 2px; }}
  .ct-pin-thin {{ height: 0.4em; margin-top: 0.15em; margin-bottom: 0.25em; }}
  .ct-pin-disc {{ display: inline-block; width: 0.95em; height: 0.95em; border-radius: 50%;
    margin: 0 0.3em 0.1em 0.6em; vertical-align: middle; }}
  .ct-pin-row .ct-pin-disc:first-child {{ margin-left: 0; }}
  .ct-pin-line {{ display: inline-block; width: 1.7em; height: 2px; margin: 0 0.3em 0.25em 0.6em;
    vertical-align: middle; }}
  body.ct-pin-video .dg {{ display: none; }}
</style>
<script id="ct-pin-overlay">
// ct-pin: the time readout follows meshcat's animator; window.ctPin drives the video export.
(function () {{
  var t0 = {t0}, duration = {duration};
  var readout = document.getElementById("ct-pin-time");
  function animator() {{ return window.viewer && window.viewer.animator; }}
  function update() {{
    var a = animator();
    var t = t0 + (a ? a.time : 0);
    var text = "t = " + t.toFixed(2) + " s  (of {end} s)";
    if (readout.textContent !== text) {{ readout.textContent = text; }}
    return text;
  }}
  function loop() {{ update(); window.requestAnimationFrame(loop); }}
  function seek(t) {{
    var a = animator();
    a.pause();
    a.seek(t - t0);
    a.display_progress(Math.max(0, Math.min(duration, t - t0)));
    window.viewer.render();
    return update();
  }}
  window.ctPin = {{
    t0: t0,
    duration: duration,
    ready: function () {{ var a = animator(); return !!(a && a.actions.length > 0); }},
    seek: seek,
    // Seek, then resolve once the browser has drawn two frames (the scene and the overlay).
    frame: function (t) {{
      document.body.classList.add("ct-pin-video");
      var text = seek(t);
      return new Promise(function (resolve) {{
        window.requestAnimationFrame(function () {{
          window.requestAnimationFrame(function () {{ resolve(text); }});
        }});
      }});
    }},
  }};
  loop();
}})();
</script>
"""


class PageServer:
    """One HTML page served over HTTP on 127.0.0.1, from a daemon thread, until :meth:`stop`.

    Args:
        page: the page (UTF-8 HTML), served at ``/`` (and at any path: one page only).
        port: first port tried (then the next 49; then any free one).
    """

    def __init__(self, page: str, port: int = 7000) -> None:
        from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer

        body = page.encode("utf-8")

        class _Handler(BaseHTTPRequestHandler):
            def do_GET(self) -> None:
                self.send_response(200)
                self.send_header("Content-Type", "text/html; charset=utf-8")
                self.send_header("Content-Length", str(len(body)))
                self.send_header("Cache-Control", "no-store")
                self.end_headers()
                self.wfile.write(body)

            def log_message(self, format: str, *args: Any) -> None:  # quiet
                pass

        server: ThreadingHTTPServer | None = None
        for p in [*range(port, port + 50), 0]:
            try:
                server = ThreadingHTTPServer(("127.0.0.1", p), _Handler)
                break
            except OSError:
                continue
        if server is None:  # pragma: no cover - port 0 always binds
            raise CtPinError("cannot open a local port for the replay page")
        server.daemon_threads = True
        self._server = server
        self.url = f"http://127.0.0.1:{server.server_address[1]}/"
        self._thread = threading.Thread(target=server.serve_forever, daemon=True)
        self._thread.start()

    def stop(self) -> None:
        """Stop serving and close the port (idempotent)."""
        if self._thread.is_alive():
            self._server.shutdown()
            self._thread.join()
        self._server.server_close()


#: Page servers left running by ``replay(..., wait=False)`` (stopped by :func:`close_viewers`).
_open_viewers: list[PageServer] = []


def close_viewers() -> None:
    """Stop the page servers that ``replay(..., wait=False)`` left running."""
    while _open_viewers:
        _open_viewers.pop().stop()


def replay_page(vis: meshcat.Visualizer, runs: Sequence[ReplayRun] = ()) -> str:
    """The scene of ``vis`` as one self-contained HTML page.

    With :data:`SEEK_SCRIPT` and, for ``runs``, the overlay (:func:`overlay_html`).
    """
    page = vis.static_html()
    extra = SEEK_SCRIPT + (overlay_html(runs) if runs else "")
    cut = page.rfind("</body>")
    return page[:cut] + extra + page[cut:] if cut >= 0 else page + extra


def export_html(vis: meshcat.Visualizer, path: Path, runs: Sequence[ReplayRun] = ()) -> Path:
    """Write :func:`replay_page` to ``path`` (atomically: an interrupted export leaves none)."""
    path = Path(path)
    write_text(path, replay_page(vis, runs))
    return path


def replay(
    dirs: Sequence[Path],
    html: Path | None = None,
    wait: bool = True,
    *,
    fps: float = DEFAULT_FPS,
) -> str:
    """Replay run directories in the browser.

    Args:
        dirs: one or more run directories (several are drawn side by side).
        html: write a self-contained HTML file there instead of serving; no server is left
            running, and the file plays offline.
        wait: without ``html``, print the page's URL and block until Enter or Ctrl-C, then
            stop serving it. Without ``wait`` the page is served until the process exits
            (or :func:`close_viewers`), for use from Python (a notebook, a test).
        fps: animation frames per simulated second.

    Returns:
        The HTML file's path, or the page's URL.

    Raises:
        CtPinError: a directory is not a run directory, or its log cannot be replayed.
    """
    if not dirs:
        raise CtPinError("replay needs at least one run directory")
    if not (fps > 0 and math.isfinite(fps)):
        raise CtPinError(f"fps must be a positive number of frames per second, got {fps}")
    runs = [load_replay_run(d) for d in dirs]
    vis = start_server()  # meshcat's server keeps the scene and writes the page
    try:
        anim = build_replay(runs, vis, fps)
        vis.set_animation(anim, play=True, repetitions=1)
        if html is not None:
            return str(export_html(vis, Path(html), runs))
        page = replay_page(vis, runs)
    finally:
        stop_server(vis)
    server = PageServer(page)
    if not wait:
        _open_viewers.append(server)
        return server.url
    try:
        print(
            f"meshcat: replay at {server.url}  (press Enter or Ctrl-C to stop the viewer)",
            flush=True,
        )
        with contextlib.suppress(KeyboardInterrupt, EOFError):
            input()
    finally:
        server.stop()
    return server.url


__all__ = [
    "DEFAULT_FPS",
    "OVERLAY_TEMPLATE",
    "SEEK_SCRIPT",
    "PageServer",
    "ReplayRun",
    "animate_run",
    "build_replay",
    "close_viewers",
    "export_html",
    "label_lift",
    "load_replay_run",
    "overlay_html",
    "replay",
    "replay_page",
    "sample_times",
    "trail_segments",
]
