"""The meshcat scene of a ct-pin assembly, shared by the live viewer and the replay.

One assembly lives under one meshcat path, its *run root* (``/meshcat/ct_pin/live`` for the live
view, ``/meshcat/ct_pin/run_<k>`` in a replay)::

    <root>/assembly                      moves with the payload frame B (T_world_payload)
    <root>/assembly/urdf/visuals/...     the model file's visuals (every payload link's,
                                         hector quadrotors), loaded by Pinocchio's
                                         MeshcatVisualizer from AssemblyModel.visual_model(),
                                         fixed in B
    <root>/assembly/cg                   payload CG marker (black sphere at r_G in B)
    <root>/assembly/rotors/drone_<i>/rotor_<k>
                                         a disc per rotor, coloured by closeness to its bounds
                                         (replay: one child bin_<b> per colour, one visible)
    <root>/forces/...                    contact-force arrows at the mount points, world axes:
                                         desired F_i^d wide translucent blue, measured F_i solid
                                         magenta inside it (live: one mesh per kind,
                                         forces/desired and forces/measured; replay:
                                         forces/drone_<i>/<kind>)
    <root>/goal                          goal marker (translucent green sphere)
    <root>/trail                         payload-origin trail (replay: segments trail/seg_<j>)
    <root>/world                         the run's world frame (small triad)
    <root>/label                         allocator and scenario, as a text panel

Every per-frame quantity is computed here, vectorised over time, as plain arrays
(:class:`FrameData`); :mod:`viz.live` streams them and :mod:`viz.replay` writes them into a
``meshcat.animation.Animation``.

Arrow length is ``force_scale * |F|`` (m per N); by default the payload's weight share per drone,
``m_payload g / n``, is drawn 0.15 m long. A rotor's *closeness* to its thrust bounds is
``1 - min(T - T_min, T_max - T) / ((T_max - T_min) / 2)``, clipped to [0, 1]: 0 at mid-range, 1
at a bound; its colour runs green (0) - yellow (0.5) - red (1), in :data:`ROTOR_BINS` steps.
"""

from __future__ import annotations

import atexit
import contextlib
import functools
import io
import math
import os
import subprocess
import sys
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any, Literal

import meshcat
import meshcat.geometry as mg
import meshcat.transformations as mtf
import numpy as np
import pinocchio as pin

from ct_pin.model.urdf import AssemblyModel
from ct_pin.spatial import FloatArray, rotation_from_quat_xyzw

#: Scene root of everything ct-pin draws (below meshcat's own ``/meshcat``).
ROOT = "ct_pin"
#: Background colour, RGB 0..255 (solid: meshcat's gradient with equal ends).
BACKGROUND_RGB = (244, 245, 247)
#: Number of colour steps of the rotor closeness colour map.
ROTOR_BINS = 8
#: Length (m) of a force arrow for the payload's weight share per drone (default scale).
ARROW_REFERENCE_LENGTH = 0.15

DESIRED_FORCE_COLOUR = 0x2F6FDF
#: Vivid magenta: apart from the blue desired arrow, the orange payload, the rotors' green to red
#: and the grey grid, and lit from within (``emissive``) so that its shaded side stays vivid.
MEASURED_FORCE_COLOUR = 0xE0007A
MEASURED_FORCE_EMISSIVE = 0x70003D
#: Vertical field of view (deg) of the replay's camera (meshcat's default: 75).
CAMERA_FOV_DEG = 40.0
CG_COLOUR = 0x111111
GOAL_COLOUR = 0x22AA44
TRAIL_COLOUR = 0x303030

_ROTOR_RADIUS = 0.045  # m
_ROTOR_THICKNESS = 0.006  # m
_ROTOR_LIFT = 0.012  # m above the rotor frame origin, along its +z, so the disc shows
_CG_RADIUS = 0.016  # m
_GOAL_RADIUS = 0.035  # m
_LABEL_HEIGHT = 0.14  # m
_MIN_ARROW = 1e-6  # m; a zero-length arrow would make a singular transform

# Three.js cylinders and cones are built along their local +y; this turns +y into +z.
_Y_TO_Z = mtf.rotation_matrix(np.pi / 2, [1, 0, 0])


class _Plane(mg.Geometry):
    """A flat rectangle in its local xy plane, facing +z (three.js ``PlaneGeometry``)."""

    def __init__(self, width: float, height: float) -> None:
        super().__init__()
        self.width = width
        self.height = height

    def lower(self, object_data: Any) -> dict[str, Any]:
        return {
            "uuid": self.uuid,
            "type": "PlaneGeometry",
            "width": self.width,
            "height": self.height,
            "widthSegments": 1,
            "heightSegments": 1,
        }


class _PlacedCylinder(mg.Cylinder):
    """A cylinder with a fixed placement baked into its object (kept across ``set_object``).

    Args:
        height: along the cylinder axis (m).
        radius_top: radius at the +axis end (m).
        radius_bottom: radius at the -axis end (m).
        placement: 4x4 transform applied to three.js's y-axis cylinder.
    """

    def __init__(
        self, height: float, radius_top: float, radius_bottom: float, placement: FloatArray
    ) -> None:
        super().__init__(height, radiusTop=radius_top, radiusBottom=radius_bottom)
        self.radialSegments = 24
        self._placement = np.asarray(placement, dtype=float)

    def intrinsic_transform(self) -> FloatArray:
        # meshcat flattens this row by row; three.js reads the array column by column.
        return self._placement.T


def _triad(scale: float) -> mg.LineSegments:
    """World-frame axes x, y, z in plain red, green, blue (m)."""
    pts = np.array([[0, 0, 0], [1, 0, 0], [0, 0, 0], [0, 1, 0], [0, 0, 0], [0, 0, 1]]) * scale
    col = np.array([[1, 0, 0], [1, 0, 0], [0, 0.7, 0], [0, 0.7, 0], [0, 0, 1], [0, 0, 1]])
    return mg.LineSegments(
        mg.PointsGeometry(pts.astype(np.float32).T, color=col.astype(np.float32).T),
        mg.LineBasicMaterial(vertexColors=True),
    )


def _translation(p: Sequence[float] | FloatArray) -> FloatArray:
    T = np.eye(4)
    T[:3, 3] = p
    return T


def closeness(thrust: FloatArray, thrust_min: float, thrust_max: float) -> FloatArray:
    """Closeness of rotor thrusts to their bounds: 0 at mid-range, 1 at (or beyond) a bound.

    Args:
        thrust: rotor thrusts (N), any shape.
        thrust_min: lower thrust bound (N).
        thrust_max: upper thrust bound (N), greater than ``thrust_min``.

    Returns:
        Same shape as ``thrust``, in [0, 1].
    """
    half = 0.5 * (thrust_max - thrust_min)
    margin = np.minimum(thrust - thrust_min, thrust_max - thrust)
    return np.asarray(np.clip(1.0 - margin / half, 0.0, 1.0))


def closeness_bin(c: FloatArray, bins: int = ROTOR_BINS) -> np.ndarray:
    """The colour step (0 .. bins-1) of closeness values in [0, 1]."""
    return np.minimum((np.asarray(c) * bins).astype(int), bins - 1)


def bin_colour(b: int, bins: int = ROTOR_BINS) -> int:
    """Hex RGB colour of closeness step ``b``: green, through yellow, to red."""
    c = (b + 0.5) / bins
    green, yellow, red = (
        np.array([0.15, 0.75, 0.25]),
        np.array([0.95, 0.80, 0.10]),
        np.array([0.90, 0.12, 0.10]),
    )
    rgb = (
        green + (yellow - green) * (c / 0.5)
        if c < 0.5
        else yellow + (red - yellow) * ((c - 0.5) / 0.5)
    )
    r, g, bl = (round(255 * float(x)) for x in rgb)
    return (r << 16) | (g << 8) | bl


def quat_z_to(d: FloatArray) -> FloatArray:
    """Unit quaternions ``[x, y, z, w]`` rotating +z onto each direction ``d`` (..., 3).

    ``d`` need not be normalised; zero vectors give the identity, directions along -z a half
    turn about x.
    """
    d = np.asarray(d, dtype=float)
    n = np.linalg.norm(d, axis=-1, keepdims=True)
    u = np.divide(d, n, out=np.zeros_like(d), where=n > 0)
    u[..., 2] = np.where(n[..., 0] > 0, u[..., 2], 1.0)
    q = np.stack([-u[..., 1], u[..., 0], np.zeros_like(u[..., 0]), 1.0 + u[..., 2]], axis=-1)
    qn = np.linalg.norm(q, axis=-1, keepdims=True)
    flip = qn[..., 0] < 1e-9
    q = np.where(flip[..., None], np.array([1.0, 0.0, 0.0, 0.0]), q / np.maximum(qn, 1e-300))
    return q


def rotation_z_to(d: FloatArray) -> FloatArray:
    """Rotation matrices (..., 3, 3) turning +z onto each direction ``d`` (..., 3).

    The same rotations as ``quat_to_matrix(quat_z_to(d))`` (the smallest turn; zero vectors
    give the identity, directions along -z a half turn about x), in closed form.
    """
    d = np.asarray(d, dtype=float)
    n = np.linalg.norm(d, axis=-1)
    ok = n > 0
    u = np.where(ok[..., None], d / np.where(ok, n, 1.0)[..., None], [0.0, 0.0, 1.0])
    x, y, c = u[..., 0], u[..., 1], u[..., 2]
    flip = c < -1.0 + 1e-12
    k = 1.0 / np.where(flip, 1.0, 1.0 + c)
    R = np.empty((*d.shape[:-1], 3, 3))
    R[..., 0, 0] = 1.0 - x * x * k
    R[..., 0, 1] = -x * y * k
    R[..., 0, 2] = x
    R[..., 1, 0] = -x * y * k
    R[..., 1, 1] = 1.0 - y * y * k
    R[..., 1, 2] = y
    R[..., 2, 0] = -x
    R[..., 2, 1] = -y
    R[..., 2, 2] = c
    if flip.any():
        R[flip] = np.diag([1.0, -1.0, -1.0])
    return R


def quat_to_matrix(q: FloatArray) -> FloatArray:
    """Rotation matrices (..., 3, 3) of unit quaternions ``[x, y, z, w]`` (..., 4)."""
    return rotation_from_quat_xyzw(q)


@dataclass(frozen=True)
class FrameData:
    """Per-frame placements of the moving parts, for T frames and n drones.

    Attributes:
        position: payload-frame origin in the world (m), (T, 3).
        quaternion: payload orientation ``[x, y, z, w]`` (world <- B), (T, 4).
        mount: mount points in the world (m), (T, n, 3).
        desired_quat, measured_quat: arrow orientations (+z along the force), (T, n, 4).
        desired_length, measured_length: arrow lengths (m), (T, n).
        rotor_bin: colour step of each rotor, (T, n, 4) int.
    """

    position: FloatArray
    quaternion: FloatArray
    mount: FloatArray
    desired_quat: FloatArray
    measured_quat: FloatArray
    desired_length: FloatArray
    measured_length: FloatArray
    rotor_bin: np.ndarray


_ARROW_SIDES = 10
_ARROW_SHAFT = 0.8  # fraction of the length
_ARROW_HEAD_RADIUS = 2.2  # times the shaft radius


def _unit_arrow() -> tuple[FloatArray, np.ndarray]:
    """Vertices and faces of an arrow from 0 to +z 1, shaft radius 1, as a faceted prism."""
    a = 2 * np.pi * np.arange(_ARROW_SIDES) / _ARROW_SIDES
    ring = np.column_stack([np.cos(a), np.sin(a), np.zeros_like(a)])
    h = _ARROW_SHAFT
    verts = np.vstack(
        [
            ring,  # 0: shaft bottom
            ring + np.array([0.0, 0.0, h]),  # 1: shaft top
            ring * _ARROW_HEAD_RADIUS + np.array([0.0, 0.0, h]),  # 2: head base
            [[0.0, 0.0, 1.0], [0.0, 0.0, 0.0], [0.0, 0.0, h]],  # tip, bottom centre, base centre
        ]
    )
    m = _ARROW_SIDES
    tip, bottom, base = 3 * m, 3 * m + 1, 3 * m + 2
    faces = []
    for j in range(m):
        k = (j + 1) % m
        faces += [[j, k, m + k], [j, m + k, m + j]]  # shaft side
        faces += [[2 * m + j, 2 * m + k, tip]]  # head cone
        faces += [[2 * m + k, 2 * m + j, base]]  # head base (facing -z)
        faces += [[k, j, bottom]]  # bottom cap
    return verts, np.array(faces, dtype=np.uint32)


_UNIT_ARROW = _unit_arrow()


def arrow_mesh(
    origins: FloatArray, rotations: FloatArray, lengths: FloatArray, radius: float | FloatArray
) -> tuple[FloatArray, np.ndarray]:
    """Triangles of m arrows, each along its rotation's +z from its origin.

    Args:
        origins: arrow tails (m), (m, 3).
        rotations: orientations (+z along the arrow), (m, 3, 3); see :func:`rotation_z_to`.
        lengths: arrow lengths (m), (m,).
        radius: shaft radius (m), one for all or (m,); the head is 2.2 times wider.

    Returns:
        Vertices (m V, 3) float32 and faces (m F, 3) uint32.
    """
    v0, f0 = _UNIT_ARROW
    m = len(lengths)
    scale = np.empty((m, 1, 3))
    scale[:, 0, 0] = scale[:, 0, 1] = radius
    scale[:, 0, 2] = lengths
    local = v0[None, :, :] * scale  # (m, V, 3)
    verts = local @ np.swapaxes(np.asarray(rotations, dtype=float), 1, 2)
    verts += np.asarray(origins, dtype=float)[:, None, :]
    faces = f0[None, :, :] + (np.arange(m, dtype=np.uint32) * v0.shape[0])[:, None, None]
    return verts.reshape(-1, 3).astype(np.float32), faces.reshape(-1, 3)


def arrow_material(kind: Literal["desired", "measured"]) -> mg.MeshPhongMaterial:
    """Material of the desired (translucent blue) or measured (solid magenta) force arrows.

    The desired arrow is wide and see-through, and writes no depth, so that the measured arrow
    inside it (thinner, solid, self-lit) shows whole through it.
    """
    if kind == "desired":
        return mg.MeshPhongMaterial(
            color=DESIRED_FORCE_COLOUR, opacity=0.35, flatShading=True, depthWrite=False
        )
    return mg.MeshPhongMaterial(
        color=MEASURED_FORCE_COLOUR, emissive=MEASURED_FORCE_EMISSIVE, flatShading=True
    )


#: Shaft radius (m) of the desired and the measured force arrows.
ARROW_RADIUS: dict[str, float] = {"desired": 0.015, "measured": 0.0085}


@functools.lru_cache(maxsize=4)
def _label_font(size: int) -> Any:
    from PIL import ImageFont

    try:
        return ImageFont.load_default(size=size)
    except TypeError:  # Pillow < 10.1: a small bitmap font only
        return ImageFont.load_default()


def warm_up() -> None:
    """Import and load, ahead of time, what :meth:`AssemblyScene.build` needs.

    The live viewer calls this when it is created, so that the first frame, inside the
    simulation loop, does not pay for imports (Pinocchio's visualizer, Pillow's PNG writer)
    or for loading the label font.
    """
    import pinocchio.visualize  # noqa: F401
    from PIL import Image

    Image.preinit()
    _label_font(48)


def label_png(text: str, px_height: int = 96) -> tuple[bytes, float]:
    """Render ``text`` as a PNG panel: dark text on a light, rounded, translucent box.

    Uses Pillow (a meshcat dependency) and its bundled font, so it is quick and offline.

    Returns:
        The PNG bytes and the panel's width / height ratio.
    """
    from PIL import Image, ImageDraw

    font = _label_font(int(px_height * 0.5))
    pad = int(px_height * 0.25)
    x0, y0, x1, y1 = ImageDraw.Draw(Image.new("L", (1, 1))).textbbox((0, 0), text, font=font)
    w = int(x1 - x0) + 2 * pad
    img = Image.new("RGBA", (w, px_height), (0, 0, 0, 0))
    draw = ImageDraw.Draw(img)
    draw.rounded_rectangle(
        (1, 1, w - 2, px_height - 2),
        radius=px_height // 5,
        fill=(255, 255, 255, 235),
        outline=(136, 136, 136, 255),
        width=2,
    )
    draw.text((pad - x0, (px_height - (y1 - y0)) / 2 - y0), text, font=font, fill=(26, 26, 26, 255))
    buf = io.BytesIO()
    img.save(buf, format="PNG")
    return buf.getvalue(), w / px_height


def ground_grid(lo: FloatArray, hi: FloatArray, step: float = 0.25) -> mg.LineSegments:
    """A square grid on the ground plane z = 0 covering the box ``lo``..``hi`` in x and y (m)."""
    x0, y0 = (np.floor(np.asarray(lo[:2]) / step) - 1) * step
    x1, y1 = (np.ceil(np.asarray(hi[:2]) / step) + 1) * step
    xs = np.arange(x0, x1 + 0.5 * step, step)
    ys = np.arange(y0, y1 + 0.5 * step, step)
    seg = [([x, y0, 0.0], [x, y1, 0.0]) for x in xs] + [([x0, y, 0.0], [x1, y, 0.0]) for y in ys]
    pts = np.array(seg, dtype=np.float32).reshape(-1, 3)
    return mg.LineSegments(mg.PointsGeometry(pts.T), mg.LineBasicMaterial(color=0xB8BCC4))


def camera_distance(
    centre: FloatArray,
    points: FloatArray,
    extents: FloatArray | float,
    direction: Sequence[float] | FloatArray,
    fov_deg: float = CAMERA_FOV_DEG,
    aspect: float = 1.3,
    fill: float = 0.92,
) -> float:
    """How far from ``centre`` a camera looking at it must be for some objects to fill the view.

    Each object (a point and its half-size on screen: the assembly around a point of its path,
    a label, the goal) must fall inside ``fill`` of the view: the vertical field of view
    ``fov_deg`` and the horizontal one of a window ``aspect`` times wider than high (1.3, so
    that 4:3 and wider windows show them all).

    Args:
        centre: where the camera looks (m, world).
        points: the objects' centres (m, world), (N, 3).
        extents: their half-sizes across and up the screen (m): (N, 2), or (N,) or one
            number for both.
        direction: from ``centre`` towards the camera (world axes, any length).
        fov_deg: vertical field of view (deg).
        aspect: width / height of the window assumed.
        fill: fraction of the view the objects may take, in each direction.

    Returns:
        The distance (m).
    """
    back = np.asarray(direction, dtype=float)
    back = back / np.linalg.norm(back)
    right = np.cross(-back, [0.0, 0.0, 1.0])
    if np.linalg.norm(right) < 1e-9:  # looking straight down or up
        right = np.array([1.0, 0.0, 0.0])
    right /= np.linalg.norm(right)
    up = np.cross(right, -back)
    rel = np.atleast_2d(np.asarray(points, dtype=float)) - np.asarray(centre, dtype=float)
    e = np.asarray(extents, dtype=float)
    e = np.broadcast_to(e[..., None] if e.ndim < 2 else e, (len(rel), 2))
    tan_v = math.tan(math.radians(fov_deg) / 2.0) * fill
    tan_h = tan_v * aspect
    need = np.maximum((np.abs(rel @ right) + e[:, 0]) / tan_h, (np.abs(rel @ up) + e[:, 1]) / tan_v)
    return float(max((need + rel @ back + e.max(axis=1)).max(), 0.2))


def frame_view(
    vis: meshcat.Visualizer,
    lo: FloatArray,
    hi: FloatArray,
    direction: Sequence[float] = (1.0, -1.35, 0.75),
    *,
    fov_deg: float | None = None,
    objects: tuple[FloatArray, FloatArray] | None = None,
) -> None:
    """Centre the view on a world box: shift ct-pin's root, draw a ground grid, place the camera.

    meshcat 0.3.2's orbit controls always look at the world origin, so the scene is shifted
    instead: everything under :data:`ROOT` moves by minus the box centre. meshcat's own 20 m grid
    and axes are hidden; ct-pin draws a grid on the ground plane z = 0 under the box (and each
    run its own world triad). (Lines that pass behind the camera are dropped by some software
    renderers, which would leave meshcat's big grid half drawn.)

    Args:
        vis: the visualizer (its root path).
        lo: lower corner of the box to show (m, world).
        hi: upper corner (m, world).
        direction: from the box centre towards the camera (world axes; normalised here).
        fov_deg: set the camera's vertical field of view (deg) and put the camera where
            ``objects`` (or the box's corners) just fill the view (:func:`camera_distance`);
            None: meshcat's field of view and a distance of 0.3 m plus 0.75 times the box's
            largest side.
        objects: what must be in view: centres (m, world), (N, 3), and half-sizes on screen
            (m), (N, 2) (:func:`camera_distance`).
    """
    lo = np.asarray(lo, dtype=float)
    hi = np.asarray(hi, dtype=float)
    c = 0.5 * (lo + hi)
    extent = float(max(np.max(hi - lo), 0.8))
    vis[ROOT].set_transform(_translation(-c))
    vis[ROOT]["ground"].set_object(ground_grid(lo, hi))
    vis["/Grid"].set_property("visible", False)
    vis["/Axes"].set_property("visible", False)
    d = np.asarray(direction, dtype=float)
    camera = vis["/Cameras/default/rotated/<object>"]
    if fov_deg is None:
        distance = 0.3 + 0.75 * extent
    else:
        camera.set_property("fov", float(fov_deg))
        if objects is None:
            corners = np.array([[a, b, e] for a in (0, 1) for b in (0, 1) for e in (0, 1)])
            objects = (lo + corners * (hi - lo), np.zeros(8))
        distance = camera_distance(c, objects[0], objects[1], d, fov_deg)
    eye = d / np.linalg.norm(d) * distance
    # The camera sits in meshcat's y-up "rotated" frame: world (x, y, z) is (x, z, -y) there.
    camera.set_property("position", [float(eye[0]), float(eye[2]), float(-eye[1])])


def set_background(vis: meshcat.Visualizer, rgb: Sequence[int] = BACKGROUND_RGB) -> None:
    """A solid background: meshcat's gradient with both ends ``rgb`` (0..255).

    meshcat's JavaScript takes the colour as three numbers in [0, 1].
    """
    c = [x / 255.0 for x in rgb]
    vis["/Background"].set_property("top_color", c)
    vis["/Background"].set_property("bottom_color", c)


class AssemblyScene:
    """The drawing of one assembly: static objects, and the moving parts' placements.

    Args:
        model: the assembly.
        thrust_min: lower rotor thrust bound (N).
        thrust_max: upper rotor thrust bound (N).
        goal: goal position of the payload-frame origin (m, world), (3,).
        label: text of the label panel (None: no label).
        force_scale: arrow length per newton (m/N); None: the payload's weight share per drone
            is drawn :data:`ARROW_REFERENCE_LENGTH` long.
    """

    def __init__(
        self,
        model: AssemblyModel,
        thrust_min: float,
        thrust_max: float,
        goal: FloatArray,
        *,
        label: str | None = None,
        force_scale: float | None = None,
    ) -> None:
        if not thrust_max > thrust_min:
            raise ValueError(f"thrust_max ({thrust_max}) must exceed thrust_min ({thrust_min})")
        self.am = model
        self.n = model.n
        self.thrust_min = float(thrust_min)
        self.thrust_max = float(thrust_max)
        self.goal = np.asarray(goal, dtype=float).reshape(3)
        self.label = label
        if force_scale is None:
            geo = model.geometry
            share = geo.payload_mass * geo.gravity / self.n
            force_scale = ARROW_REFERENCE_LENGTH / share
        self.force_scale = float(force_scale)
        self.p_body_mounts = np.array([d.p_body_sensor for d in model.geometry.drones])
        self.B_M_rotors = [
            [model.model.frames[fid].placement.homogeneous for fid in fr.rotor_frame_ids]
            for fr in model.drone_frames
        ]
        # m, radius of a sphere about B's origin holding the drones and their rotors
        self.radius = float(np.max(np.linalg.norm(self.p_body_mounts, axis=1)) + 0.2)

    def margins(self) -> tuple[FloatArray, FloatArray]:
        """Room (m) to leave around the payload-origin path: below, and above (arrows)."""
        r = self.radius
        return np.array([r, r, 0.1]), np.array([r, r, 0.1 + 1.5 * ARROW_REFERENCE_LENGTH])

    # ------------------------------------------------------------------ static objects
    def build(
        self,
        vis: meshcat.Visualizer,
        mode: Literal["live", "replay"] = "live",
        label_facing: Sequence[float] = (1.0, -1.35, 0.0),
    ) -> None:
        """Send the static objects under ``vis`` (the run root).

        Args:
            vis: the run root node.
            mode: ``"live"``: one disc per rotor, recoloured with :meth:`rotor_disc`, and the
                force arrows of each kind as one mesh ``forces/<kind>``, re-sent every frame
                (:func:`arrow_mesh`); ``"replay"``: :data:`ROTOR_BINS` discs per rotor, one per
                colour step, shown one at a time through their ``visible`` property, and one
                unit arrow per drone and kind, ``forces/drone_<i>/<kind>``, placed and stretched
                by the animation.
            label_facing: horizontal direction the label faces (world).
        """
        from pinocchio.visualize import MeshcatVisualizer

        am = self.am
        # Every link's visuals (each payload link, each drone) at its placement in B, from the
        # URDF, the expanded xacro or the MJCF file alike.
        geom = am.visual_model()
        asm = vis["assembly"]
        mv = MeshcatVisualizer(am.model, None, geom)
        mv.initViewer(viewer=asm)
        mv.loadViewerModel(rootNodeName="urdf")
        mv.display(pin.neutral(am.model))  # root at identity: visuals at their placement in B

        cg = asm["cg"]
        cg.set_object(mg.Sphere(_CG_RADIUS), mg.MeshLambertMaterial(color=CG_COLOUR))
        cg.set_transform(_translation(am.geometry.p_body_cg))

        for i, Ms in enumerate(self.B_M_rotors):
            for k, M in enumerate(Ms):
                node = asm[f"rotors/drone_{i + 1}/rotor_{k + 1}"]
                node.set_transform(M @ _translation([0.0, 0.0, _ROTOR_LIFT]))
                if mode == "replay":  # live: the first frame draws the discs
                    for b in range(ROTOR_BINS):
                        self.rotor_disc(node[f"bin_{b}"], b)

        kinds: tuple[Literal["desired", "measured"], ...] = ("desired", "measured")
        for kind in kinds:
            if mode == "live":
                continue  # drawn by the live viewer, frame by frame
            one = np.zeros((1, 3))
            v, f = arrow_mesh(one, np.eye(3)[None], np.ones(1), ARROW_RADIUS[kind])
            for i in range(self.n):
                vis[f"forces/drone_{i + 1}/{kind}"].set_object(
                    mg.TriangularMeshGeometry(v, f), arrow_material(kind)
                )

        goal = vis["goal"]
        goal.set_object(
            mg.Sphere(_GOAL_RADIUS),
            mg.MeshLambertMaterial(color=GOAL_COLOUR, opacity=0.55),
        )
        goal.set_transform(_translation(self.goal))
        vis["world"].set_object(_triad(0.2))

        if self.label:
            png, aspect = label_png(self.label)
            tex = mg.ImageTexture(image=mg.PngImage(png))
            mat = mg.MeshBasicMaterial(map=tex, transparent=True)
            node = vis["label"]
            node.set_object(mg.Mesh(_Plane(_LABEL_HEIGHT * aspect, _LABEL_HEIGHT), mat))
            f = np.array([label_facing[0], label_facing[1], 0.0], dtype=float)
            z = f / np.linalg.norm(f)
            y = np.array([0.0, 0.0, 1.0])
            T = np.eye(4)
            T[:3, :3] = np.column_stack([np.cross(y, z), y, z])
            node.set_transform(T)  # placed by the caller through place_label()
            self._label_R = T[:3, :3]

    def label_size(self) -> tuple[float, float]:
        """Width and height (m) of the label panel (zero without a label)."""
        if not self.label:
            return 0.0, 0.0
        _, aspect = label_png(self.label)
        return _LABEL_HEIGHT * aspect, _LABEL_HEIGHT

    def place_label(self, vis: meshcat.Visualizer, position: FloatArray) -> None:
        """Put the label panel's centre at ``position`` (m, world of the run)."""
        if not self.label:
            return
        T = np.eye(4)
        T[:3, :3] = self._label_R
        T[:3, 3] = position
        vis["label"].set_transform(T)

    @staticmethod
    def rotor_disc(node: meshcat.Visualizer, b: int) -> None:
        """(Re)draw a rotor disc at ``node`` (a rotor frame) in the colour of step ``b``."""
        disc = _PlacedCylinder(_ROTOR_THICKNESS, _ROTOR_RADIUS, _ROTOR_RADIUS, _Y_TO_Z)
        node.set_object(disc, mg.MeshLambertMaterial(color=bin_colour(b), opacity=0.85))

    # ------------------------------------------------------------------ moving parts
    def frames(
        self,
        q: FloatArray,
        F_des: FloatArray,
        F_meas: FloatArray,
        thrust: FloatArray,
    ) -> FrameData:
        """Placements of the moving parts for T frames.

        Args:
            q: free-flyer poses ``[x y z qx qy qz qw]`` (m, unit quaternion), (T, 7).
            F_des: desired contact wrenches at the mounts, world axes ``[force; torque]``
                (N, N m), (T, n, 6).
            F_meas: measured contact wrenches, same layout, (T, n, 6).
            thrust: rotor thrusts (N), (T, n, 4).

        Returns:
            The frame data.
        """
        q = np.asarray(q, dtype=float)
        pos = q[:, :3]
        quat = q[:, 3:7] / np.linalg.norm(q[:, 3:7], axis=1, keepdims=True)
        R = quat_to_matrix(quat)
        mount = pos[:, None, :] + np.einsum("tij,nj->tni", R, self.p_body_mounts)
        fd = np.asarray(F_des, dtype=float)[..., :3]
        fm = np.asarray(F_meas, dtype=float)[..., :3]
        return FrameData(
            position=pos,
            quaternion=quat,
            mount=mount,
            desired_quat=quat_z_to(fd),
            measured_quat=quat_z_to(fm),
            desired_length=np.maximum(self.force_scale * np.linalg.norm(fd, axis=-1), _MIN_ARROW),
            measured_length=np.maximum(self.force_scale * np.linalg.norm(fm, axis=-1), _MIN_ARROW),
            rotor_bin=closeness_bin(
                closeness(np.asarray(thrust), self.thrust_min, self.thrust_max)
            ),
        )


# Runs meshcat's own server (meshcat.servers.zmqserver) without executing meshcat/__init__.py,
# which imports the client side (numpy, Pillow, IPython): the server needs none of it, and
# skipping it halves the server's start-up CPU, which a short run would otherwise pay for.
_SERVER_LAUNCHER = """
import importlib.util, sys, types
spec = importlib.util.find_spec("meshcat")
pkg = types.ModuleType("meshcat")
pkg.__path__ = list(spec.submodule_search_locations)
sys.modules["meshcat"] = pkg
from meshcat.servers.zmqserver import main
sys.argv = ["meshcat-server"]
main()
"""

#: Niceness added to the server process: the viewer must not slow the simulation down.
SERVER_NICENESS = 5


def _launch_server() -> tuple[subprocess.Popen[bytes], str, str]:
    """Start the server process; returns it, its ZMQ address and its web address."""
    proc = subprocess.Popen(
        [sys.executable, "-u", "-c", _SERVER_LAUNCHER],
        stdout=subprocess.PIPE,
        stderr=subprocess.DEVNULL,
        stdin=subprocess.DEVNULL,
        start_new_session=True,
    )
    with contextlib.suppress(OSError, AttributeError):
        os.setpriority(os.PRIO_PROCESS, proc.pid, SERVER_NICENESS)
    assert proc.stdout is not None
    urls: dict[str, str] = {}
    while len(urls) < 2:
        line = proc.stdout.readline().decode("utf-8", "replace").strip()
        if not line and proc.poll() is not None:
            raise RuntimeError(f"the meshcat server exited at start (status {proc.returncode})")
        key, _, value = line.partition("=")
        if key in ("zmq_url", "web_url"):
            urls[key] = value
    atexit.register(_kill, proc)
    return proc, urls["zmq_url"], urls["web_url"]


def _kill(proc: subprocess.Popen[bytes]) -> None:
    if proc.poll() is None:
        proc.kill()
        proc.wait()


def start_server() -> meshcat.Visualizer:
    """Start meshcat's own server (a subprocess on 127.0.0.1) and connect to it.

    Like ``meshcat.Visualizer()``, but without its printed banner (callers print the URL their
    own way, and nothing touches ``sys.stdout``, so this may run in a worker thread), with a
    lighter server start (:data:`_SERVER_LAUNCHER`) and the server at a lower priority. Falls
    back to meshcat's own launcher if that fails.
    """
    from meshcat.visualizer import ViewerWindow

    win = ViewerWindow.__new__(ViewerWindow)
    try:
        win.server_proc, win.zmq_url, win.web_url = _launch_server()
    except (RuntimeError, OSError):
        from meshcat.servers.zmqserver import start_zmq_server_as_subprocess

        win.server_proc, win.zmq_url, win.web_url = start_zmq_server_as_subprocess()
    win.connect_zmq()
    return meshcat.Visualizer(window=win)


def stop_server(vis: meshcat.Visualizer) -> None:
    """Close the connection of ``vis`` and stop its server if it started one (idempotent)."""
    win = vis.window
    sock = getattr(win, "zmq_socket", None)
    if sock is not None:
        sock.close(linger=0)
    proc = getattr(win, "server_proc", None)
    if proc is not None and proc.poll() is None:
        proc.kill()
        proc.wait()


def trail_line(points: FloatArray, colour: int = TRAIL_COLOUR) -> mg.Line:
    """A polyline through ``points`` (m, world), (N, 3)."""
    return mg.Line(
        mg.PointsGeometry(np.asarray(points, dtype=np.float32).T),
        mg.LineBasicMaterial(color=colour),
    )


def run_label(summary: dict[str, Any], config: dict[str, Any], fallback: str) -> str:
    """``"<allocator> | <scenario>"`` from a run's summary (or config)."""
    alloc = summary.get("allocator") or (config.get("allocator") or {}).get("type") or "?"
    name = summary.get("scenario") or config.get("name") or fallback
    return f"{alloc} | {name}"


__all__ = [
    "BACKGROUND_RGB",
    "ROOT",
    "ROTOR_BINS",
    "AssemblyScene",
    "FrameData",
    "arrow_material",
    "arrow_mesh",
    "bin_colour",
    "camera_distance",
    "closeness",
    "closeness_bin",
    "frame_view",
    "label_png",
    "quat_to_matrix",
    "quat_z_to",
    "rotation_z_to",
    "run_label",
    "set_background",
    "start_server",
    "stop_server",
    "trail_line",
    "warm_up",
]
