"""Stream a running simulation to a meshcat viewer in the browser (``ct-pin run --meshcat``).

:class:`LiveViewer` is the ``on_step`` callback of :func:`ct_pin.sim.run`. It starts
meshcat's own server on 127.0.0.1 and prints its URL once. The simulation calls it after every
control step (1 kHz in the paper's scenario); it draws at most ``rate_hz`` frames per simulated
second and returns at once otherwise (one float comparison), so streaming costs little. A draw
sends three commands: the assembly's ``set_transform``, and one mesh for all desired and one for
all measured force arrows; plus, now and then, the trail (every ``trail_every`` draws) and the
rotor discs whose colour step changed (see :mod:`viz.scene`). The commands are pipelined
(:class:`PipelinedWindow`) and packed without meshcat's pure-Python packer where it matters
(:meth:`PipelinedWindow.set_transform`, :class:`ObjectStream`): the simulation never waits for
the server.

With ``realtime=True`` it also paces the simulation to the wall clock: at each draw it sleeps
until the wall time elapsed since the first step catches up with the simulated time (a run that
is slower than real time is not slowed further). The clock and the sleep are parameters
(``clock``, ``sleep``; :func:`time.perf_counter` and :func:`time.sleep` by default), so that
the pacing and the frame cap can be tested without measuring time.
"""

from __future__ import annotations

import contextlib
import math
import time
from collections.abc import Callable
from typing import TYPE_CHECKING, Literal

import meshcat
import meshcat.geometry as mg
import numpy as np
import umsgpack
import zmq
from meshcat.commands import SetObject

from ct_pin.errors import ConfigError, CtPinError
from ct_pin.viz.scene import (
    ARROW_RADIUS,
    ROOT,
    AssemblyScene,
    arrow_material,
    arrow_mesh,
    closeness,
    closeness_bin,
    frame_view,
    quat_to_matrix,
    rotation_z_to,
    set_background,
    start_server,
    stop_server,
    trail_line,
    warm_up,
)

if TYPE_CHECKING:
    from ct_pin.sim.run import Simulation, StepRecord


_F64_ITEM = np.dtype([("tag", "u1"), ("value", ">f8")])
_SNDMORE = int(zmq.SNDMORE)
_SNDMORE_NOBLOCK = int(zmq.SNDMORE | zmq.NOBLOCK)
_KINDS: tuple[Literal["desired", "measured"], ...] = ("desired", "measured")


class PipelinedWindow:
    """A meshcat "window" that sends commands without waiting for each reply.

    meshcat's own window talks to its server over a ZMQ REQ socket: every command waits for the
    server's "ok", a round trip between two processes that, on a busy machine, costs far more
    than the command. This one uses a DEALER socket to the same REP server: commands are queued
    and the replies are collected later (:meth:`drain`), so the simulation never waits for the
    viewer. ZMQ keeps the commands of one connection in order. If the server stops taking
    commands (it was killed), they are dropped once ZMQ's queue (1000 commands) is full, rather
    than blocking the simulation.

    Args:
        zmq_url: the meshcat server's ZMQ address.

    Attributes:
        pending: commands sent whose reply has not been collected.
        dropped: commands dropped because the queue was full.
    """

    def __init__(self, zmq_url: str) -> None:
        self.zmq_url = zmq_url
        self.socket: zmq.Socket[bytes] = zmq.Context.instance().socket(zmq.DEALER)
        self.socket.setsockopt(zmq.LINGER, 0)
        self.socket.connect(zmq_url)
        self.pending = 0
        self.dropped = 0
        self._heads: dict[str, bytes] = {}

    def send(self, command: object) -> None:
        """Queue one meshcat command (``SetTransform``, ``SetObject``, ...)."""
        data = command.lower()  # type: ignore[attr-defined]
        self._send_frames(
            data["type"].encode("utf-8"), data["path"].encode("utf-8"), umsgpack.packb(data)
        )
        self.drain()

    def set_transform(self, path: str, matrix: np.ndarray) -> None:
        """Queue a ``set_transform`` of ``path`` (``/meshcat/...``) to the 4x4 ``matrix``.

        The same bytes as ``meshcat.commands.SetTransform(matrix, path)`` packed by umsgpack
        (a three-entry map; the matrix as 16 float64 in column-major order), written directly:
        the pure-Python packer would cost more than the rest of a frame.
        """
        head = self._heads.get(path)
        if head is None:
            head = (
                b"\x83"
                + umsgpack.packb("type")
                + umsgpack.packb("set_transform")
                + umsgpack.packb("path")
                + umsgpack.packb(path)
                + umsgpack.packb("matrix")
                + b"\xdc\x00\x10"  # array of 16
            )
            self._heads[path] = head
        body = np.empty(16, dtype=_F64_ITEM)
        body["tag"] = 0xCB  # msgpack float64
        body["value"] = np.asarray(matrix, dtype=float).T.ravel()
        self._send_frames(b"set_transform", path.encode("utf-8"), head + body.tobytes())

    def send_packed(self, kind: str, path: str, packed: bytes) -> None:
        """Queue a command already packed (``kind`` is its ``type``, e.g. ``set_object``)."""
        self._send_frames(kind.encode("utf-8"), path.encode("utf-8"), packed)

    def _send_frames(self, kind: bytes, path: bytes, packed: bytes) -> None:
        # send_multipart, without its per-frame flag arithmetic. A full queue (a server that
        # stopped reading) drops the command instead of blocking the simulation; the rest of
        # a message whose first frame was taken cannot fail.
        sock = self.socket
        try:
            sock.send(b"", _SNDMORE_NOBLOCK)  # REQ-style envelope delimiter, for the REP server
        except zmq.Again:
            self.dropped += 1
            return
        sock.send(kind, _SNDMORE)
        sock.send(path, _SNDMORE)
        sock.send(packed, 0, copy=len(packed) < 65536)
        self.pending += 1

    def drain(self, timeout_s: float = 0.0) -> bool:
        """Collect the server's replies; wait up to ``timeout_s`` for all of them.

        Returns:
            True when no reply is outstanding.
        """
        deadline = time.perf_counter() + timeout_s
        while self.pending > 0:
            wait_ms = max(0.0, deadline - time.perf_counter()) * 1e3
            if not self.socket.poll(int(wait_ms) if wait_ms >= 1 else 0):
                return False
            self.socket.recv_multipart()
            self.pending -= 1
        return True

    def close(self, timeout_s: float = 2.0) -> None:
        """Wait (briefly) until the server has taken every command, then close the socket."""
        self.drain(timeout_s)
        self.socket.close(linger=0)


class ObjectStream:
    """An object re-sent with new vertex positions, packing only the positions.

    The ``set_object`` command is packed once by meshcat, from an object made with placeholder
    positions; each frame splices the new float32 positions into those bytes (same topology,
    material and ids), so no pure-Python packing happens per frame.

    Args:
        node: where the object goes.
        make: builds the object from vertex positions (m), (n_vertices, 3).
        n_vertices: number of vertices (fixed).
    """

    def __init__(
        self,
        node: meshcat.Visualizer,
        make: Callable[[np.ndarray], mg.Object],
        n_vertices: int,
    ) -> None:
        # Positions no real frame would produce: their bytes occur once in the packed command.
        marker = (np.arange(3 * n_vertices, dtype=np.float32).reshape(-1, 3) + 0.25) * 1e-30
        packed = umsgpack.packb(SetObject(make(marker), path=node.path).lower())
        key = marker.tobytes()
        at = packed.find(key)
        if at < 0 or packed.find(key, at + 1) >= 0:
            raise RuntimeError("cannot locate the vertex positions in the packed object")
        self.node = node
        self.make = make
        self.path = node.path.lower()
        self.n_vertices = n_vertices
        self._head = packed[:at]
        self._tail = packed[at + len(key) :]

    def packed(self, vertices: np.ndarray) -> bytes:
        """The ``set_object`` command with these positions (m), (n_vertices, 3)."""
        v = np.ascontiguousarray(vertices, dtype=np.float32)
        if v.shape != (self.n_vertices, 3):
            raise ValueError(f"expected ({self.n_vertices}, 3) vertices, got {v.shape}")
        return self._head + v.tobytes() + self._tail


def _arrow_maker(
    faces: np.ndarray, kind: Literal["desired", "measured"]
) -> Callable[[np.ndarray], mg.Object]:
    """Builds the arrow mesh of one kind from its vertex positions."""

    def make(vertices: np.ndarray) -> mg.Object:
        return mg.Mesh(mg.TriangularMeshGeometry(vertices, faces), arrow_material(kind))

    return make


class LiveViewer:
    """A rate-limited meshcat view of a running simulation (an ``on_step`` callback).

    Args:
        rate_hz: at most this many frames per simulated second (Hz, > 0).
        realtime: pace the simulation to the wall clock.
        max_fps: and at most this many frames per wall-clock second (0: no cap; ignored with
            ``realtime``): a run faster than real time skips the frames a browser could not
            show anyway, so streaming stays cheap however fast the simulation is.
        trail_every: redraw the payload trail every this many frames.
        trail_points: the trail keeps this many most recent frames.
        vis: draw into this visualizer instead of starting a server (it is not closed).
        quiet: do not print the viewer's URL.
        clock: the wall clock used for the pacing and the frame cap (s, monotonic; the
            default :func:`time.perf_counter`).
        sleep: how the pacing waits (s; the default :func:`time.sleep`).

    Attributes:
        draws: number of frames drawn so far.
        skipped: frames due by simulated time but skipped by the wall-clock cap.

    Raises:
        ConfigError: a rate or trail setting out of range (also a ``ValueError``).

    Creating the viewer starts the server and waits for it (about 0.2 s), so that none of its
    start-up falls inside the simulation loop and every frame, from the first step, is drawn.
    """

    def __init__(
        self,
        rate_hz: float = 30.0,
        realtime: bool = False,
        *,
        max_fps: float = 60.0,
        trail_every: int = 5,
        trail_points: int = 600,
        vis: meshcat.Visualizer | None = None,
        quiet: bool = False,
        clock: Callable[[], float] = time.perf_counter,
        sleep: Callable[[float], object] = time.sleep,
    ) -> None:
        if not (rate_hz > 0 and math.isfinite(rate_hz)):
            raise ConfigError(
                f"must be a positive number of frames per simulated second, got {rate_hz}",
                field="meshcat rate (rate_hz)",
            )
        if not (max_fps >= 0 and math.isfinite(max_fps)):
            raise ConfigError(
                f"must be a number of frames per wall-clock second >= 0 (0: no cap), got {max_fps}",
                field="meshcat frame cap (max_fps)",
            )
        if trail_every < 1 or trail_points < 2:
            raise ConfigError(
                f"need trail_every >= 1 and trail_points >= 2, got {trail_every}, {trail_points}",
                field="trail",
            )
        self.rate_hz = float(rate_hz)
        self.realtime = bool(realtime)
        self.trail_every = int(trail_every)
        self.draws = 0
        self._period = 1.0 / self.rate_hz
        self._t_next = -math.inf
        self.max_fps = float(max_fps)
        self._wall_period = 1.0 / self.max_fps if self.max_fps > 0 else 0.0
        self._wall_next = -math.inf
        self.skipped = 0
        self._clock = clock
        self._sleep = sleep
        self._own_server = vis is None
        warm_up()  # imports and fonts now, not at the first frame inside the loop
        if vis is None:
            try:
                vis = start_server()
            except (RuntimeError, OSError) as exc:
                raise CtPinError(f"could not start the meshcat server: {exc}") from exc
        self._vis = vis
        if not quiet:
            print(f"meshcat: live view at {vis.url()}", flush=True)
        zmq_url = getattr(vis.window, "zmq_url", None)
        self._pipe = PipelinedWindow(zmq_url) if zmq_url else None
        # Everything, the static scene included, goes through one pipelined connection, in
        # order; the simulation waits neither for the server nor for the browser.
        self._fast = meshcat.Visualizer(window=self._pipe) if self._pipe is not None else vis
        self._root = self._fast[ROOT]["live"]
        self._scene: AssemblyScene | None = None
        self._arrows: dict[str, ObjectStream] = {}
        self._trail_stream: ObjectStream | None = None
        self._radii = np.zeros(0)
        self._assembly_path = ""
        self._bins: np.ndarray | None = None
        self._trail = np.zeros((trail_points, 3))
        self._trail_n = 0
        self._last: StepRecord | None = None
        self._drawn_t = math.nan
        self._t0 = 0.0
        self._wall0 = 0.0
        self._closed = False

    @property
    def vis(self) -> meshcat.Visualizer:
        """The meshcat visualizer."""
        return self._vis

    @property
    def url(self) -> str:
        """The viewer's web address."""
        return str(self._vis.url())

    # ------------------------------------------------------------------ callback
    def wants(self, t: float) -> bool:
        """Whether a call at simulated time ``t`` (s) could draw.

        The run loop builds a step record for the viewer only then (and for the run's last
        step in any case).
        """
        return t >= self._t_next

    def __call__(self, sim: Simulation, rec: StepRecord) -> None:
        """Draw a frame if one is due at ``rec.t`` (else return at once)."""
        self._last = rec
        t = rec.t
        if t < self._t_next:
            return
        # Next frame at the next multiple of the period (frames are never bunched up).
        self._t_next = (math.floor(t * self.rate_hz + 1e-9) + 1) * self._period
        if self._wall_period and not self.realtime:
            # A simulation faster than real time would ask for more frames per wall second
            # than a browser shows: those are skipped (the run's last step is still drawn).
            now = self._clock()
            if now < self._wall_next and self._scene is not None:
                self.skipped += 1
                return
            self._wall_next = now + self._wall_period
        if self._scene is None:
            self._build(sim, rec)
        self._draw(rec)
        if self.realtime:
            ahead = (t - self._t0) - (self._clock() - self._wall0)
            if ahead > 0:
                self._sleep(ahead)

    def close(self) -> None:
        """Draw the last step if it was not drawn, and stop the server this viewer started."""
        if self._closed:
            return
        self._closed = True
        last, self._last = self._last, None
        if last is not None and self._scene is not None and last.t != self._drawn_t:
            with contextlib.suppress(zmq.ZMQError, OSError):  # the server may be gone already
                self._draw(last)
        if self._pipe is not None:
            self._pipe.close()
        if self._own_server:
            stop_server(self._vis)

    def __enter__(self) -> LiveViewer:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    # ------------------------------------------------------------------ drawing
    def _build(self, sim: Simulation, rec: StepRecord) -> None:
        rot = sim.sc.rotors
        scene = AssemblyScene(
            sim.am,
            rot.thrust_min,
            rot.thrust_max,
            sim.goal,
            label=f"{sim.sc.allocator.type} | {sim.sc.name}",
        )
        vis, root = self._fast, self._root
        set_background(vis)
        start = np.asarray(rec.q[:3], dtype=float)
        m_lo, m_hi = scene.margins()
        lo = np.minimum(start, scene.goal) - m_lo
        hi = np.maximum(start, scene.goal) + m_hi
        frame_view(vis, lo, hi)
        scene.build(root, mode="live")
        scene.place_label(
            root, np.array([0.5 * (lo[0] + hi[0]), 0.5 * (lo[1] + hi[1]), hi[2] + 0.05])
        )
        self._scene = scene
        self._bins = np.full((scene.n, 4), -1)
        n = scene.n
        _, faces = arrow_mesh(np.zeros((n, 3)), np.tile(np.eye(3), (n, 1, 1)), np.ones(n), 0.01)
        self._arrows = {
            kind: ObjectStream(root["forces"][kind], _arrow_maker(faces, kind), faces.max() + 1)
            for kind in _KINDS
        }
        self._radii = np.repeat([ARROW_RADIUS["desired"], ARROW_RADIUS["measured"]], n)
        self._trail_stream = ObjectStream(root["trail"], trail_line, self._trail.shape[0])
        self._assembly_path = root["assembly"].path.lower()
        self._t0 = rec.t
        self._wall0 = self._clock()

    def _send(self, stream: ObjectStream, vertices: np.ndarray) -> None:
        if self._pipe is not None:
            self._pipe.send_packed("set_object", stream.path, stream.packed(vertices))
        else:
            stream.node.set_object(stream.make(vertices))

    def _draw(self, rec: StepRecord) -> None:
        scene = self._scene
        root = self._root
        assert scene is not None and self._bins is not None
        q = np.asarray(rec.q, dtype=float)
        R = quat_to_matrix(q[3:7] / np.linalg.norm(q[3:7]))
        T = np.eye(4)
        T[:3, :3] = R
        T[:3, 3] = q[:3]
        if self._pipe is not None:
            self._pipe.set_transform(self._assembly_path, T)
        else:
            root["assembly"].set_transform(T)
        # Force arrows at the mounts, world axes: desired then measured, one mesh per kind.
        mount = q[:3] + scene.p_body_mounts @ R.T
        f = np.concatenate((rec.F_des[:, :3], rec.F_meas[:, :3]))
        length = np.maximum(scene.force_scale * np.linalg.norm(f, axis=1), 1e-6)
        v, _ = arrow_mesh(np.concatenate((mount, mount)), rotation_z_to(f), length, self._radii)
        half = v.shape[0] // 2
        self._send(self._arrows["desired"], v[:half])
        self._send(self._arrows["measured"], v[half:])
        # Rotor discs, re-coloured when their colour step changes.
        bins = closeness_bin(closeness(rec.thrusts, scene.thrust_min, scene.thrust_max))
        for i, k in np.argwhere(bins != self._bins):
            node = root["assembly"][f"rotors/drone_{i + 1}/rotor_{k + 1}"]
            AssemblyScene.rotor_disc(node, int(bins[i, k]))
        self._bins = bins
        # Trail: a ring of recent positions, re-sent every few frames (padded to full length
        # with its oldest point, so that its packed form keeps one size).
        ring = self._trail
        m = ring.shape[0]
        ring[self._trail_n % m] = q[:3]
        self._trail_n += 1
        if self.draws % self.trail_every == 0 and self._trail_stream is not None:
            j = self._trail_n % m
            if self._trail_n < m:
                pts = np.vstack([np.repeat(ring[:1], m - self._trail_n, axis=0), ring[:j]])
            else:
                pts = np.vstack([ring[j:], ring[:j]])
            self._send(self._trail_stream, pts)
        if self._pipe is not None:
            self._pipe.drain()
        self.draws += 1
        self._drawn_t = rec.t


__all__ = ["LiveViewer"]
