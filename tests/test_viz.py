"""The meshcat visualisation: scene maths, live viewer, replay, and what a real browser shows."""

from __future__ import annotations

import base64
import dataclasses
import inspect
import re
import sys
import threading
import time
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import umsgpack

from ct_pin.config.scenario import load_scenario, replace_field
from ct_pin.errors import CtPinError
from ct_pin.sim.run import Simulation, StepRecord, run
from ct_pin.viz import scene as vs
from ct_pin.viz.live import LiveViewer, ObjectStream, PipelinedWindow
from ct_pin.viz.replay import SEEK_SCRIPT, load_replay_run, replay, sample_times
from tests.browser import chromatic, colour_mask, differs_from, find_chromium, screenshot
from tests.conftest import CONFIGS, WAIT_BUDGET_S

PAYLOAD_RGB = (0.85, 0.55, 0.2)  # the payload's URDF colour
TUNED = CONFIGS / "paper_triangle_tuned.yaml"

needs_chromium = pytest.mark.skipif(
    find_chromium() is None,
    reason="needs headless Chromium on PATH (Debian package 'chromium'; `make test` installs it)",
)


# ---------------------------------------------------------------------------- fixtures
def _scenario(duration: float, allocator: str | None = None) -> Any:
    sc = replace_field(load_scenario(TUNED), "duration", duration)
    if allocator:
        sc = replace_field(sc, "allocator.type", allocator)
        if allocator != "pinv":  # the unequal-share allocators need the feedforward thrust law
            sc = replace_field(sc, "controller.thrust_law", "feedforward")
    return sc


@pytest.fixture(scope="module")
def run_dirs(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    """A 2 s run of the tuned scenario (pinv), and a 1 s one with weighted_pinv."""
    root = tmp_path_factory.mktemp("viz-runs")
    dirs = {"pinv": root / "pinv", "weighted_pinv": root / "wpinv"}
    run(_scenario(2.0), dirs["pinv"])
    run(_scenario(1.0, "weighted_pinv"), dirs["weighted_pinv"])
    return dirs


@pytest.fixture(scope="module")
def replay_html(run_dirs: dict[str, Path], tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("viz-html") / "replay.html"
    assert replay([run_dirs["pinv"]], html=out, wait=False) == str(out)
    return out


@pytest.fixture(scope="module")
def sim_and_record() -> tuple[Simulation, StepRecord]:
    sim = Simulation(_scenario(1.0))
    sim.step()
    return sim, sim.record(copy=True)


class FakeClock:
    """A wall clock that moves only when told to: by the test (:meth:`advance`) or a sleep.

    Passed as a :class:`LiveViewer`'s ``clock`` and (:meth:`sleep`) ``sleep``, so the pacing
    and the frame cap are tested without measuring time.
    """

    def __init__(self, now: float = 1000.0) -> None:
        self.now = now
        self.sleeps: list[float] = []

    def __call__(self) -> float:
        return self.now

    def advance(self, dt: float) -> None:
        self.now += dt

    def sleep(self, dt: float) -> None:
        assert dt > 0, f"asked to sleep {dt} s"
        self.sleeps.append(dt)
        self.now += dt


def _commands(html: Path) -> list[dict[str, Any]]:
    """The meshcat commands embedded in a static HTML page, decoded."""
    blobs = re.findall(r"data:application/octet-binary;base64,([A-Za-z0-9+/=]+)", html.read_text())
    return [umsgpack.unpackb(base64.b64decode(b)) for b in blobs]


# ---------------------------------------------------------------------------- scene maths
def test_closeness_is_zero_mid_range_and_one_at_bounds() -> None:
    c = vs.closeness(np.array([0.0, 2.0, 4.0, 6.0, 8.0, 9.0, -1.0]), 0.0, 8.0)
    np.testing.assert_allclose(c, [1.0, 0.5, 0.0, 0.5, 1.0, 1.0, 1.0])
    bins = vs.closeness_bin(c)
    assert bins.min() >= 0 and bins.max() == vs.ROTOR_BINS - 1
    assert vs.closeness_bin(np.array([0.0]))[0] == 0


def test_rotor_colours_run_green_to_red() -> None:
    def rgb(b: int) -> tuple[int, int, int]:
        c = vs.bin_colour(b)
        return (c >> 16) & 255, (c >> 8) & 255, c & 255

    r0, g0, _ = rgb(0)
    r1, g1, _ = rgb(vs.ROTOR_BINS - 1)
    assert g0 > r0 and r1 > g1


def test_quat_z_to_turns_z_onto_each_direction() -> None:
    rng = np.random.default_rng(7)
    d = np.vstack([rng.normal(size=(50, 3)), [[0, 0, -2.0], [0, 0, 3.0], [1e-12, 0, -1]]])
    R = vs.quat_to_matrix(vs.quat_z_to(d))
    np.testing.assert_allclose(R[:, :, 2], d / np.linalg.norm(d, axis=1, keepdims=True), atol=1e-9)
    np.testing.assert_allclose(
        np.einsum("nij,nkj->nik", R, R), np.broadcast_to(np.eye(3), R.shape), atol=1e-9
    )
    np.testing.assert_allclose(vs.quat_z_to(np.zeros((1, 3))), [[0, 0, 0, 1.0]])
    # The closed-form matrices are the same rotations.
    np.testing.assert_allclose(vs.rotation_z_to(d), R, atol=1e-9)
    np.testing.assert_allclose(
        vs.rotation_z_to(np.zeros((2, 3))), np.broadcast_to(np.eye(3), (2, 3, 3))
    )


def test_arrow_mesh_tip_is_origin_plus_length_along_the_force() -> None:
    o = np.array([[0.1, -0.2, 0.3], [1.0, 1.0, 1.0]])
    f = np.array([[0.0, 0.0, 1.0], [1.0, -1.0, 0.0]])
    L = np.array([0.2, 0.5])
    v, faces = vs.arrow_mesh(o, vs.rotation_z_to(f), L, np.array([0.01, 0.02]))
    nv = v.shape[0] // 2
    tip = 3 * vs._ARROW_SIDES  # vertex index of the tip in one arrow
    for i in range(2):
        expected = o[i] + L[i] * f[i] / np.linalg.norm(f[i])
        np.testing.assert_allclose(v[i * nv + tip], expected, atol=1e-6)
    assert faces.max() == v.shape[0] - 1 and faces.min() == 0


def test_frames_place_mounts_and_scale_arrows(paper_model: Any) -> None:
    scene = vs.AssemblyScene(paper_model, 0.0, 8.0, np.ones(3))
    n = paper_model.n
    q = np.array([[1.0, 2.0, 3.0, 0.0, 0.0, np.sin(np.pi / 4), np.cos(np.pi / 4)]])  # yaw 90 deg
    F = np.zeros((1, n, 6))
    F[0, :, 2] = 2.0
    fd = scene.frames(q, F, 0.5 * F, np.full((1, n, 4), 4.0))
    p = scene.p_body_mounts
    np.testing.assert_allclose(
        fd.mount[0], q[0, :3] + np.column_stack([-p[:, 1], p[:, 0], p[:, 2]])
    )
    np.testing.assert_allclose(fd.desired_length[0], 2.0 * scene.force_scale)
    np.testing.assert_allclose(fd.measured_length[0], 1.0 * scene.force_scale)
    assert (fd.rotor_bin == 0).all()  # mid-range thrust
    share = paper_model.geometry.payload_mass * paper_model.geometry.gravity / n
    assert scene.force_scale * share == pytest.approx(vs.ARROW_REFERENCE_LENGTH)


def test_label_png_is_a_png() -> None:
    png, aspect = vs.label_png("pinv | paper_triangle")
    assert png[:8] == b"\x89PNG\r\n\x1a\n" and aspect > 3


# ---------------------------------------------------------------------------- fast packing
class _CapturingWindow(PipelinedWindow):
    """A PipelinedWindow without a socket: keeps what it would send."""

    def __init__(self) -> None:
        self._heads = {}
        self.pending = 0
        self.dropped = 0
        self.sent: list[list[bytes]] = []
        outer = self

        class _Socket:
            def __init__(self) -> None:
                self.parts: list[bytes] = []

            def send(self, data: bytes, flags: int = 0, copy: bool = True) -> None:
                self.parts.append(data)
                if not flags:  # the last frame of a message
                    outer.sent.append(self.parts)
                    self.parts = []

            def poll(self, timeout: int) -> int:
                return 0

        self.socket = _Socket()  # type: ignore[assignment]


def test_fast_set_transform_packs_the_bytes_meshcat_would() -> None:
    from meshcat.commands import SetTransform
    from meshcat.path import Path as MPath

    w = _CapturingWindow()
    M = np.random.default_rng(0).normal(size=(4, 4))
    w.set_transform("/meshcat/ct_pin/live/assembly", M)
    ref = SetTransform(M, MPath(("meshcat", "ct_pin", "live", "assembly"))).lower()
    assert w.sent[0][0] == b"" and w.sent[0][1] == b"set_transform"
    assert w.sent[0][3] == umsgpack.packb(ref)


def test_object_stream_packs_what_meshcat_would_up_to_ids() -> None:
    import meshcat
    import meshcat.geometry as mg
    from meshcat.commands import SetObject

    node = meshcat.Visualizer(window=_CapturingWindow())["ct_pin"]["live"]["forces"]["desired"]
    v, f = vs.arrow_mesh(np.zeros((3, 3)), np.tile(np.eye(3), (3, 1, 1)), np.ones(3), 0.01)

    def make(vertices: np.ndarray) -> mg.Object:
        return mg.Mesh(mg.TriangularMeshGeometry(vertices, f), vs.arrow_material("desired"))

    stream = ObjectStream(node, make, v.shape[0])
    v2 = v + np.float32(0.5)
    ours = umsgpack.unpackb(stream.packed(v2))
    ref = umsgpack.unpackb(umsgpack.packb(SetObject(make(v2), path=node.path).lower()))

    def strip(x: Any) -> Any:
        if isinstance(x, dict):
            return {
                k: strip(val) for k, val in x.items() if k not in ("uuid", "geometry", "material")
            }
        if isinstance(x, list):
            return [strip(val) for val in x]
        return x

    assert strip(ours) == strip(ref)
    assert (
        ours["object"]["geometries"][0]["data"]["attributes"]["position"]["array"].data
        == v2.tobytes()
    )
    with pytest.raises(ValueError, match="vertices"):
        stream.packed(v[:-1])
    trail = ObjectStream(node, vs.trail_line, 5)  # a line works the same way
    pts = np.arange(15, dtype=np.float32).reshape(5, 3)
    got = umsgpack.unpackb(trail.packed(pts))["object"]["geometries"][0]
    assert got["data"]["attributes"]["position"]["array"].data == pts.tobytes()


def test_pipelined_window_drops_instead_of_blocking_when_nobody_reads() -> None:
    import socket

    with socket.socket() as s:  # a free port, with no server behind it
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    w = PipelinedWindow(f"tcp://127.0.0.1:{port}")

    def send_all() -> None:
        for _ in range(1500):
            w.set_transform("/meshcat/x", np.eye(4))

    # A blocking send would never return: run the sends aside, so that a regression fails
    # (after the budget) instead of hanging the suite. How long they take is not the point.
    sender = threading.Thread(target=send_all, daemon=True)
    sender.start()
    sender.join(WAIT_BUDGET_S)
    assert not sender.is_alive(), "set_transform blocked on a server that reads nothing"
    assert w.dropped >= 400 and w.pending + w.dropped == 1500
    w.close(timeout_s=0.1)


# ---------------------------------------------------------------------------- live viewer
def test_live_viewer_rate_limits_to_about_rate_per_simulated_second(
    sim_and_record: tuple[Simulation, StepRecord],
) -> None:
    sim, rec = sim_and_record
    viewer = LiveViewer(rate_hz=30.0, quiet=True, max_fps=0)  # no wall-clock cap here
    try:
        assert viewer.url.startswith("http://127.0.0.1:")
        for k in range(2000):  # 2 s of 1 kHz control steps
            viewer(sim, dataclasses.replace(rec, t=k * 1e-3))
        assert viewer.draws == 60
        # The calls that draw nothing are cheap (one comparison): they call nothing at all,
        # neither the clock, nor numpy, nor the socket, nor a drawing method.
        idle_rec = dataclasses.replace(rec, t=1.9995)
        code = type(viewer).__call__.__code__
        called: list[str] = []

        def profile(frame: Any, event: str, arg: Any) -> None:
            if event == "c_call" and frame.f_code is code:
                called.append(getattr(arg, "__qualname__", repr(arg)))
            elif event == "call" and frame.f_back is not None and frame.f_back.f_code is code:
                called.append(frame.f_code.co_qualname)

        sys.setprofile(profile)
        try:
            for _ in range(1000):
                viewer(sim, idle_rec)
        finally:
            sys.setprofile(None)
        assert viewer.draws == 60
        assert called == [], f"a call that draws nothing called {sorted(set(called))}"
    finally:
        viewer.close()
    viewer.close()  # idempotent


def test_live_viewer_caps_frames_per_wall_second(
    sim_and_record: tuple[Simulation, StepRecord],
) -> None:
    """Faster than real time, frames beyond max_fps per wall second are skipped, not queued.

    The wall clock is a fake one that the test moves: each 1 ms control step takes
    ``wall_per_step`` of it.
    """
    sim, rec = sim_and_record

    def fly(max_fps: float, wall_per_step: float) -> tuple[list[float], list[float], int]:
        """Wall times of the frames drawn and of those skipped; draws at close."""
        clock = FakeClock()
        drawn: list[float] = []
        skipped: list[float] = []
        with LiveViewer(rate_hz=30.0, quiet=True, max_fps=max_fps, clock=clock) as viewer:
            for k in range(2000):  # 2 s simulated, 60 frames due
                clock.advance(wall_per_step)
                before = (viewer.draws, viewer.skipped)
                viewer(sim, dataclasses.replace(rec, t=k * 1e-3))
                if viewer.draws > before[0]:
                    drawn.append(clock.now)
                if viewer.skipped > before[1]:
                    skipped.append(clock.now)
            assert viewer.draws + viewer.skipped == 60
            assert viewer.draws == len(drawn) and viewer.skipped == len(skipped)
        return drawn, skipped, viewer.draws - len(drawn)

    # Ten times faster than real time (0.2 s of wall time): at most 20 frames per wall second.
    period = 1 / 20.0
    drawn, skipped, at_close = fly(20.0, 1e-4)
    assert len(drawn) >= 2
    gaps = np.diff(drawn)
    assert gaps.min() >= period - 1e-9, f"frames {gaps.min()} s apart, cap {period} s"
    # A frame is skipped only when one was drawn less than a cap period before (not queued
    # either: the skipped frames are never drawn later; close draws only the run's last step).
    for t in skipped:
        last = max(d for d in drawn if d <= t)
        assert t - last < period, f"frame at {t} skipped, {t - last} s after the last one drawn"
    assert at_close == 1
    # At real time, 30 frames per simulated second are under a 60 fps cap: none is skipped.
    drawn, skipped, _ = fly(60.0, 1e-3)
    assert len(drawn) == 60 and skipped == []
    with pytest.raises(ValueError, match="max_fps"):
        LiveViewer(quiet=True, max_fps=-1.0)


def test_fused_run_passes_the_viewer_only_due_steps_and_the_last(
    sim_and_record: tuple[Simulation, StepRecord],
) -> None:
    class Probe:
        def __init__(self) -> None:
            self.times: list[float] = []

        def wants(self, t: float) -> bool:
            return round(t * 1000) % 100 == 0

        def __call__(self, sim: Simulation, rec: StepRecord) -> None:
            self.times.append(rec.t)

    probe = Probe()
    res = run(_scenario(0.35), None, on_step=probe)
    assert res.summary["exit_status"] == "completed"
    assert [round(t * 1000) for t in probe.times] == [0, 100, 200, 300, 349]


def test_live_viewer_other_rates_and_bad_rate(
    sim_and_record: tuple[Simulation, StepRecord], tmp_path: Path
) -> None:
    sim, rec = sim_and_record
    with LiveViewer(rate_hz=10.0, quiet=True, max_fps=0) as viewer:
        for k in range(1000):
            viewer(sim, dataclasses.replace(rec, t=k * 1e-3))
        assert viewer.draws == 10
    for bad in (0.0, -1.0, float("inf"), float("nan")):
        with pytest.raises(ValueError, match="rate_hz"):
            LiveViewer(rate_hz=bad, quiet=True)
    from ct_pin.cli.main import main

    args = ["run", str(TUNED), "--out", str(tmp_path / "r"), "--meshcat", "--meshcat-rate", "0"]
    assert main(args) == 2


def test_live_viewer_realtime_paces_to_the_wall_clock(
    sim_and_record: tuple[Simulation, StepRecord],
) -> None:
    """At each frame it sleeps until the wall clock catches up with the simulated time.

    The wall clock is a fake one that the test moves (each 1 ms control step takes
    ``wall_per_step`` of it) and that the viewer's sleeps move.
    """
    sim, rec = sim_and_record

    def fly(wall_per_step: float) -> tuple[FakeClock, list[tuple[float, float]]]:
        """The clock, and (simulated, wall) time since the first frame of each later frame."""
        clock = FakeClock()
        frames: list[tuple[float, float]] = []
        with LiveViewer(
            rate_hz=30.0, realtime=True, quiet=True, clock=clock, sleep=clock.sleep
        ) as viewer:
            viewer(sim, dataclasses.replace(rec, t=0.0))  # first frame: builds the scene
            wall0 = clock.now
            for k in range(1, 500):
                clock.advance(wall_per_step)
                draws = viewer.draws
                t = k * 1e-3
                viewer(sim, dataclasses.replace(rec, t=t))
                wall = clock.now - wall0
                if viewer.draws > draws:  # a frame: shown no earlier than its simulated time
                    assert wall >= t - 1e-9, f"frame of t={t} shown at {wall} s"
                    frames.append((t, wall))
                # Between frames the simulation is at most one frame ahead of the wall clock.
                assert t - wall <= 1 / 30.0 + 1e-9, f"t={t} reached at {wall} s"
            assert viewer.draws == 15
        return clock, frames

    # Ten times faster than real time: at each frame it sleeps until exactly its simulated
    # time (neither shown early nor held longer), so 0.5 s simulated last 0.5 s.
    clock, frames = fly(1e-4)
    assert len(clock.sleeps) == 14 and len(frames) == 14
    for t, wall in frames:
        assert wall == pytest.approx(t, abs=1e-9), f"frame of t={t} shown at {wall} s"
    # Slower than real time: never asked to sleep (not slowed down further).
    clock, frames = fly(2e-3)
    assert clock.sleeps == [] and len(frames) == 14
    # By default the pacing uses the real clock and sleep.
    params = inspect.signature(LiveViewer).parameters
    assert params["clock"].default is time.perf_counter
    assert params["sleep"].default is time.sleep


def test_run_with_meshcat_prints_the_url_once(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    from ct_pin.cli.main import main

    out = tmp_path / "r"
    code = main(
        [
            "run",
            str(TUNED),
            "--out",
            str(out),
            "--quiet",
            "--no-plots",
            "--meshcat",
            "--set",
            "duration=0.3",
        ]
    )
    assert code == 0
    text = capsys.readouterr().out
    assert text.count("meshcat: live view at http://127.0.0.1:") == 1


# ---------------------------------------------------------------------------- replay
def test_sample_times_picks_the_nearest_logged_sample() -> None:
    t = np.arange(0, 2.0001, 0.02)
    tf, idx = sample_times(t, 30.0)
    assert len(tf) == 61 and tf[-1] == pytest.approx(2.0)
    assert np.all(np.abs(t[idx] - tf) <= 0.01 + 1e-12)
    tf1, idx1 = sample_times(np.array([0.5]), 30.0)
    assert len(tf1) == 1 and idx1[0] == 0


def test_replay_html_holds_the_scene_and_animation(
    replay_html: Path, run_dirs: dict[str, Path]
) -> None:
    text = replay_html.read_text()
    assert SEEK_SCRIPT.strip() in text
    # Self-contained: no address outside the page. The XHTML namespace is an identifier, and
    # ws://${location.host} is the websocket of viewer.connect(), which the static page never calls.
    remote = set(re.findall(r"(?:https?|wss?)://[^\s\"'<>)`]+", text))
    assert remote <= {"http://www.w3.org/1999/xhtml", "ws://${location.host}"}, remote
    cmds = _commands(replay_html)
    objects = {c["path"] for c in cmds if c["type"] == "set_object"}
    base = "/meshcat/ct_pin/run_1"
    assert f"{base}/assembly/urdf/visuals/payload_0" in objects
    assert {f"{base}/assembly/urdf/visuals/drone_{i}_0" for i in (1, 2, 3)} <= objects
    assert {f"{base}/assembly/cg", f"{base}/goal", f"{base}/label"} <= objects
    assert f"{base}/forces/drone_1/desired" in objects and f"{base}/trail/seg_0" in objects
    (anim,) = [c for c in cmds if c["type"] == "set_animation"]
    clips = {a["path"]: a["clip"] for a in anim["animations"]}
    clip = clips[f"{base}/assembly"]
    assert clip["fps"] == 30
    track = {t["name"]: t for t in clip["tracks"]}[".position"]
    log = np.load(run_dirs["pinv"] / "log.npz")
    t = log["t"]
    frames = int(np.floor((t[-1] - t[0]) * 30 + 1e-9)) + 1  # the log ends at t = 1.999 s
    assert frames == 60 and len(track["keys"]) == frames
    np.testing.assert_allclose(track["keys"][0]["value"], log["q"][0, :3])
    j = np.argmin(np.abs(t - (frames - 1) / 30))
    np.testing.assert_allclose(track["keys"][-1]["value"], log["q"][j, :3], atol=1e-12)
    # Every clip spans the whole run, so seeking any time is defined for every track.
    for c in clips.values():
        assert max(k["time"] for tr in c["tracks"] for k in tr["keys"]) == frames - 1


def test_replay_two_runs_side_by_side_with_labels(
    run_dirs: dict[str, Path], tmp_path: Path
) -> None:
    out = tmp_path / "two.html"
    replay([run_dirs["pinv"], run_dirs["weighted_pinv"]], html=out, wait=False)
    cmds = _commands(out)
    roots = {
        c["path"]: np.array(c["matrix"]).reshape(4, 4).T
        for c in cmds
        if c["type"] == "set_transform" and re.fullmatch(r"/meshcat/ct_pin/run_\d", c["path"])
    }
    assert set(roots) == {"/meshcat/ct_pin/run_1", "/meshcat/ct_pin/run_2"}
    dy = roots["/meshcat/ct_pin/run_2"][1, 3] - roots["/meshcat/ct_pin/run_1"][1, 3]
    assert dy > 1.0  # apart along y by more than an assembly
    np.testing.assert_allclose(roots["/meshcat/ct_pin/run_2"][[0, 2], 3], 0.0)
    labels = {c["path"] for c in cmds if c["type"] == "set_object" and c["path"].endswith("/label")}
    assert labels == {"/meshcat/ct_pin/run_1/label", "/meshcat/ct_pin/run_2/label"}
    assert (
        load_replay_run(run_dirs["weighted_pinv"]).scene.label
        == "weighted_pinv | paper_triangle_tuned"
    )


def test_replay_errors_name_the_directory(tmp_path: Path, run_dirs: dict[str, Path]) -> None:
    with pytest.raises(CtPinError, match="not a run directory"):
        replay([tmp_path], html=tmp_path / "x.html", wait=False)
    with pytest.raises(CtPinError, match="no such directory"):
        replay([tmp_path / "missing"], html=tmp_path / "x.html", wait=False)
    with pytest.raises(CtPinError, match="at least one"):
        replay([], html=tmp_path / "x.html", wait=False)
    half = tmp_path / "half"
    half.mkdir()
    (half / "log.npz").write_bytes((run_dirs["pinv"] / "log.npz").read_bytes())
    with pytest.raises(CtPinError, match=r"config\.yaml"):
        replay([half], html=tmp_path / "x.html", wait=False)
    assert not (tmp_path / "x.html").exists()


def test_cli_replay_writes_html_and_rejects_a_non_run(
    run_dirs: dict[str, Path], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    from ct_pin.cli.main import main

    out = tmp_path / "cli.html"
    assert main(["replay", str(run_dirs["pinv"]), "--html", str(out), "--no-wait"]) == 0
    assert str(out) in capsys.readouterr().out and out.stat().st_size > 500_000
    assert main(["replay", str(tmp_path), "--no-wait"]) == 2
    assert "not a run directory" in capsys.readouterr().err


# ---------------------------------------------------------------------------- in a browser
def _assert_scene_drawn(rgb: np.ndarray) -> np.ndarray:
    """Payload and drones drawn, not just the background; returns the payload's pixels."""
    h, w, _ = rgb.shape
    away = differs_from(rgb, vs.BACKGROUND_RGB)
    coloured = away & chromatic(rgb)  # the grid is grey; payload, drones, rotors, arrows are not
    assert coloured.sum() > 0.004 * h * w, f"only {coloured.sum()} coloured pixels"
    orange = colour_mask(rgb, PAYLOAD_RGB)
    assert orange.sum() > 400, f"the payload's orange covers only {orange.sum()} pixels"
    rotors = colour_mask(rgb, (0.6, 0.78, 0.2), hue_tol=25)  # green-yellow rotor discs
    assert rotors.sum() > 150, f"rotor discs cover only {rotors.sum()} pixels"
    return orange


def _scene_is_drawn(rgb: np.ndarray) -> bool:
    """What the browser tests wait for: :func:`_assert_scene_drawn` holds."""
    try:
        _assert_scene_drawn(rgb)
    except AssertionError:
        return False
    return True


#: True in a replay page once it has applied its ``#t=`` seek (:data:`viz.replay.SEEK_SCRIPT`).
SEEKED_JS = "document.title.startsWith('MeshCat t=')"


def _centroid(mask: np.ndarray) -> np.ndarray:
    ys, xs = np.nonzero(mask)
    return np.array([xs.mean(), ys.mean()])


@pytest.mark.browser
@needs_chromium
def test_browser_exported_replay_renders_offline(replay_html: Path, tmp_path: Path) -> None:
    shot = screenshot(
        f"{replay_html.as_uri()}#t=1",
        tmp_path / "replay.png",
        offline=True,
        ready_js=SEEKED_JS,
        ready=_scene_is_drawn,
    )
    _assert_scene_drawn(shot.rgb)
    assert shot.page_requests == [], f"the page fetched {shot.page_requests}"


@pytest.mark.browser
@needs_chromium
def test_browser_replay_seek_shows_two_places(replay_html: Path, tmp_path: Path) -> None:
    from concurrent.futures import ThreadPoolExecutor

    with ThreadPoolExecutor(2) as pool:  # two browsers at once
        a, b = pool.map(
            lambda t: screenshot(
                f"{replay_html.as_uri()}#t={t}",
                tmp_path / f"t{t}.png",
                offline=True,
                ready_js=SEEKED_JS,
                ready=_scene_is_drawn,
            ),
            (0, 2),
        )
    ca = _centroid(_assert_scene_drawn(a.rgb))
    cb = _centroid(_assert_scene_drawn(b.rgb))
    # In 2 s the assembly climbs about 0.37 m and moves 0.5 m in x and y: well over 40 px.
    assert np.linalg.norm(cb - ca) > 40, (ca, cb)


@pytest.mark.browser
@needs_chromium
def test_browser_live_server_page_shows_the_run(tmp_path: Path) -> None:
    viewer = LiveViewer(quiet=True, max_fps=0)
    try:
        run(_scenario(0.5), None, on_step=viewer)
        assert viewer.draws == 15
        # The page draws what the server sends it over its websocket: wait until it shows.
        shot = screenshot(viewer.url, tmp_path / "live.png", ready=_scene_is_drawn)
    finally:
        viewer.close()
    _assert_scene_drawn(shot.rgb)
    host = viewer.url.split("/static")[0]
    assert shot.page_requests and all(
        u.startswith((host, host.replace("http", "ws"))) for u in shot.page_requests
    )


@pytest.mark.browser
@needs_chromium
def test_browser_net_log_sees_a_page_fetch(tmp_path: Path) -> None:
    """The offline check is not vacuous: a page's remote fetch does show in the net log."""
    page = tmp_path / "fetch.html"
    page.write_text('<html><body><img src="http://example.invalid/x.png"></body></html>')
    shot = screenshot(
        page.as_uri(),
        tmp_path / "fetch.png",
        offline=True,
        ready_js="Array.from(document.images).every((img) => img.complete)",  # tried and failed
    )
    assert shot.page_requests == ["http://example.invalid/x.png"]


def test_live_viewer_draws_the_last_step_at_close(
    sim_and_record: tuple[Simulation, StepRecord], capsys: pytest.CaptureFixture[str]
) -> None:
    sim, rec = sim_and_record
    viewer = LiveViewer()
    assert capsys.readouterr().out.count("meshcat: live view at http://127.0.0.1:") == 1
    viewer(sim, dataclasses.replace(rec, t=0.0))
    viewer(sim, dataclasses.replace(rec, t=0.001))  # not due
    assert viewer.draws == 1
    viewer.close()
    assert viewer.draws == 2
    assert viewer.vis.window.server_proc.poll() is not None  # its server is stopped


def test_replay_serves_and_waits_for_enter(
    run_dirs: dict[str, Path], monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    import urllib.request

    from ct_pin.viz import replay as vr

    asked: list[str] = []

    def fake_input(prompt: str = "") -> str:
        url = capsys.readouterr().out.split("replay at ")[1].split()[0]
        with urllib.request.urlopen(url, timeout=WAIT_BUDGET_S) as page:  # served while waiting
            asked.append(page.read().decode())
        return ""

    monkeypatch.setattr("builtins.input", fake_input)
    url = replay([run_dirs["pinv"]], wait=True)
    assert url.startswith("http://127.0.0.1:") and "MeshCat" in asked[0]
    with pytest.raises(OSError):  # stopped after Enter
        urllib.request.urlopen(url, timeout=WAIT_BUDGET_S)
    url = replay([run_dirs["pinv"]], wait=False)
    assert len(vr._open_viewers) == 1
    vr.close_viewers()
    assert vr._open_viewers == []
