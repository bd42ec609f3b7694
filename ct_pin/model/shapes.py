"""Write URDFs that follow the ct-pin convention (docs/urdf.md) from a small shape description.

Pure Python + numpy: computes the payload's mass properties in closed form (a uniform prism,
an optional CG shift, optional point masses combined exactly by the parallel-axis theorem) and
writes the URDF and an OBJ mesh of the payload beside it.

Two levels:

- :class:`AssemblySpec` (with :class:`PlateSpec`, :class:`PointMass`, :class:`DroneSpec`) is the
  concrete description: vertices, masses and mount placements in the payload frame B.
  :func:`write_assembly` writes it.
- :class:`ShapeSpec` is the small user-facing description (a preset or a vertex list, mass or
  density, CG offset or point masses, mount points by vertices / list / evenly spaced on the
  boundary, drone types). :func:`shape_from_dict` / :func:`load_shape` read it from YAML,
  :func:`build_assembly` turns it into an :class:`AssemblySpec`, :func:`write_shape` writes it.
  ``ct-pin make-urdf`` (:mod:`ct_pin.cli.make_urdf`) is its command line.

Frames: B, the payload frame, sits at the geometric centre (the centroid of the outline, at
mid-depth of the prism); x and y span the outline's plane, z is its normal (the prism spans
``z in [-depth/2, +depth/2]``).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Annotated, Any, Literal, get_args
from xml.sax.saxutils import quoteattr

import numpy as np

from ct_pin.config import schema
from ct_pin.config.schema import InvalidError, Length, Range
from ct_pin.errors import ConfigError
from ct_pin.io import read_yaml, write_text
from ct_pin.spatial import FloatArray

HECTOR_MESH = (
    "package://example-robot-data/robots/hector_description/meshes/quadrotor/quadrotor_base.dae"
)
HECTOR_ARM_M = 0.31
"""Approximate rotor-centre radius of the hector mesh (m); the mesh is scaled so it matches L."""

POINT_MASS_DENSITY = 7800.0
"""Density (kg/m^3, steel) used only to size the sphere that draws a point mass."""

Vec3 = tuple[float, float, float]


class ShapeError(ConfigError):
    """A shape description (YAML file, mapping or ``make-urdf`` options) is invalid.

    Args:
        message: what is wrong and what would be valid.
        path: the shape file, when known.
        field: the offending key (``size``, ``point_masses[0].mass``), when known.
    """


# ---------------------------------------------------------------------------- specs
@dataclass(frozen=True)
class DroneSpec:
    """A quadrotor type.

    Attributes:
        mass: kg.
        inertia_diag: principal inertia about its CoM (kg m^2), shape (3,).
        arm_length: L, rotor centre to drone centre (m).
        mesh: visual mesh URI (``package://`` URIs resolve against installed packages).
    """

    mass: float = 1.0
    inertia_diag: tuple[float, float, float] = (0.0078, 0.0078, 0.01476)
    arm_length: float = 0.12
    mesh: str = HECTOR_MESH

    def __post_init__(self) -> None:
        if not (math.isfinite(self.mass) and self.mass > 0):
            raise ValueError(f"drone mass must be a positive number (kg), got {self.mass}")
        if not (math.isfinite(self.arm_length) and self.arm_length > 0):
            raise ValueError(f"drone arm_length must be positive (m), got {self.arm_length}")
        if len(self.inertia_diag) != 3 or not all(
            math.isfinite(x) and x > 0 for x in self.inertia_diag
        ):
            raise ValueError(
                f"drone inertia_diag must be three positive numbers (kg m^2), got "
                f"{self.inertia_diag}"
            )


DRONE_TYPES: dict[str, DroneSpec] = {"hector": DroneSpec()}
"""Named drone types. ``hector``: the paper's 1 kg quadrotor, L = 0.12 m, drawn with the hector
mesh of example-robot-data."""


def drone_of_type(
    type_name: str = "hector",
    mass: float | None = None,
    arm_length: float | None = None,
    inertia_diag: Sequence[float] | None = None,
) -> DroneSpec:
    """A drone of a named type with optional overrides.

    Without an explicit ``inertia_diag`` the type's inertia is scaled as a geometrically similar
    airframe: ``I = I_type (m / m_type) (L / L_type)^2``.

    Args:
        type_name: a key of :data:`DRONE_TYPES`.
        mass: kg (default: the type's).
        arm_length: L (m) (default: the type's).
        inertia_diag: principal inertia about the CoM (kg m^2), shape (3,).

    Raises:
        ValueError: unknown type or invalid numbers.
    """
    if type_name not in DRONE_TYPES:
        raise ValueError(f"unknown drone type {type_name!r}; known: {', '.join(DRONE_TYPES)}")
    base = DRONE_TYPES[type_name]
    m = base.mass if mass is None else float(mass)
    L = base.arm_length if arm_length is None else float(arm_length)
    if inertia_diag is None:
        s = (m / base.mass) * (L / base.arm_length) ** 2 if m > 0 and L > 0 else 1.0
        diag = tuple(float(x) * s for x in base.inertia_diag)
    else:
        diag = tuple(float(x) for x in inertia_diag)
    if len(diag) != 3:
        raise ValueError(f"drone inertia_diag must be three numbers, got {list(diag)}")
    return DroneSpec(mass=m, inertia_diag=(diag[0], diag[1], diag[2]), arm_length=L, mesh=base.mesh)


@dataclass(frozen=True)
class PointMass:
    """A point mass added to the payload (ballast, a battery, a tool).

    Attributes:
        mass: kg, positive.
        position: where it sits, relative to the geometric centre in the payload frame B (m),
            shape (3,).
    """

    mass: float
    position: Vec3

    def __post_init__(self) -> None:
        if not (math.isfinite(self.mass) and self.mass > 0):
            raise ValueError(f"point mass must be a positive number (kg), got {self.mass}")
        if len(self.position) != 3 or not all(math.isfinite(x) for x in self.position):
            raise ValueError(
                f"point mass position must be three finite numbers (m), got {self.position}"
            )


@dataclass(frozen=True)
class PlateSpec:
    """A prism payload: polygon (counter-clockwise, metres) extruded by ``thickness``.

    Attributes:
        vertices: polygon vertices in the payload frame's xy plane, shape (k, 2); the frame
            origin is placed at the polygon's centroid (the geometric centre).
        thickness: prism depth along z (m); for a box payload, its height.
        mass: kg, of the prism (point masses come on top).
        cg_offset: CG of the prism relative to the geometric centre (m), shape (3,). The
            rotational inertia about it is that of the uniform prism about its centroid (a
            model of a plate whose mass is not uniform). Without point masses this is the
            payload's r_G.
        point_masses: extra point masses; the payload's CG and inertia then combine the prism
            and the points exactly (parallel-axis theorem, products of inertia included).
        ballast: point masses written as links of their own (``ballast_<k>``, each fixed to
            the payload link at its position): the same mass properties as ``point_masses``,
            reached through the loader's merge of the payload's rigid subtree.
    """

    vertices: tuple[tuple[float, float], ...]
    thickness: float = 0.01
    mass: float = 0.2
    cg_offset: tuple[float, float, float] = (0.0, 0.0, 0.0)
    point_masses: tuple[PointMass, ...] = ()
    ballast: tuple[PointMass, ...] = ()


@dataclass(frozen=True)
class AssemblySpec:
    """A payload and where its drones are mounted.

    Attributes:
        name: robot name (also the file stem).
        plate: the payload.
        mounts: mount points relative to the geometric centre (m), shape (n, 3).
        mount_yaw: yaw of each drone's frame relative to the payload (rad), shape (n,) or
            empty (all zero).
        drones: one DroneSpec per mount (or one shared).
        mount_rpy: full orientation of each drone's frame relative to the payload, URDF
            roll-pitch-yaw (rad), shape (n, 3) or empty; when given it replaces ``mount_yaw``.
    """

    name: str
    plate: PlateSpec
    mounts: tuple[tuple[float, float, float], ...]
    mount_yaw: tuple[float, ...] = ()
    drones: tuple[DroneSpec, ...] = field(default_factory=lambda: (DroneSpec(),))
    mount_rpy: tuple[tuple[float, float, float], ...] = ()


@dataclass(frozen=True)
class MassProperties:
    """Mass properties of a rigid body.

    Attributes:
        mass: kg.
        com: centre of mass in the body frame (m), shape (3,).
        inertia: rotational inertia about ``com``, body axes (kg m^2), shape (3, 3).
    """

    mass: float
    com: FloatArray
    inertia: FloatArray


# ---------------------------------------------------------------------------- polygons
def polygon_area_centroid(vertices: FloatArray) -> tuple[float, FloatArray]:
    """Signed area and centroid of a simple polygon (shoelace formula)."""
    v = np.asarray(vertices, dtype=np.float64)
    x, y = v[:, 0], v[:, 1]
    xn, yn = np.roll(x, -1), np.roll(y, -1)
    cross = x * yn - xn * y
    area = 0.5 * cross.sum()
    cx = ((x + xn) * cross).sum() / (6 * area)
    cy = ((y + yn) * cross).sum() / (6 * area)
    return float(area), np.array([cx, cy])


def polygon_area(vertices: FloatArray) -> float:
    """Signed area (m^2) of a simple polygon: positive when counter-clockwise."""
    v = np.asarray(vertices, dtype=np.float64)
    x, y = v[:, 0], v[:, 1]
    return float(0.5 * (x * np.roll(y, -1) - np.roll(x, -1) * y).sum())


def polygon_second_moments(vertices: FloatArray) -> FloatArray:
    """Area second moments ``[[Sxx, Sxy], [Sxy, Syy]]`` = integral of ``[x; y][x y] dA``.

    Taken about the origin of the given coordinates, for a counter-clockwise polygon.
    """
    v = np.asarray(vertices, dtype=np.float64)
    x, y = v[:, 0], v[:, 1]
    xn, yn = np.roll(x, -1), np.roll(y, -1)
    cross = x * yn - xn * y
    sxx = ((x * x + x * xn + xn * xn) * cross).sum() / 12.0
    syy = ((y * y + y * yn + yn * yn) * cross).sum() / 12.0
    sxy = ((x * yn + 2 * x * y + 2 * xn * yn + xn * y) * cross).sum() / 24.0
    return np.array([[sxx, sxy], [sxy, syy]])


def plate_inertia_about_centroid(vertices: FloatArray, thickness: float, mass: float) -> FloatArray:
    """Rotational inertia (kg m^2, 3x3) of a uniform prism about its centroid.

    Args:
        vertices: polygon relative to its centroid, counter-clockwise, shape (k, 2).
        thickness: m.
        mass: kg.
    """
    area, _ = polygon_area_centroid(vertices)
    S = polygon_second_moments(vertices) * (mass / area)  # mass-weighted second moments
    t2 = mass * thickness**2 / 12.0
    ixx = S[1, 1] + t2
    iyy = S[0, 0] + t2
    izz = S[0, 0] + S[1, 1]
    ixy = -S[0, 1]
    return np.array([[ixx, ixy, 0.0], [ixy, iyy, 0.0], [0.0, 0.0, izz]])


def parallel_axis(mass: float, r: FloatArray) -> FloatArray:
    """Inertia (kg m^2, 3x3) of a point mass ``mass`` (kg) at ``r`` (m, shape (3,)) about 0.

    ``m (|r|^2 I - r r^T)``: the term the parallel-axis theorem adds when an inertia is moved
    from a body's CG to a point at ``-r`` from it; its off-diagonal entries are the products
    of inertia ``-m x y`` etc.
    """
    r = np.asarray(r, dtype=np.float64)
    return np.asarray(mass * (float(r @ r) * np.eye(3) - np.outer(r, r)), dtype=np.float64)


def _with_points(
    mass: float, com: FloatArray, inertia: FloatArray, points: Sequence[PointMass]
) -> MassProperties:
    """A body (kg, CoM in B (m), inertia about the CoM (kg m^2)) combined with point masses.

    ``M = m + sum m_k``, ``c = (m r + sum m_k p_k) / M``,
    ``I_c = I + P(m, r - c) + sum P(m_k, p_k - c)`` with ``P`` :func:`parallel_axis`.
    """
    masses = np.array([mass] + [pm.mass for pm in points], dtype=np.float64)
    where = np.vstack([com] + [np.array(pm.position, float) for pm in points])
    M = float(masses.sum())
    c = (masses[:, None] * where).sum(axis=0) / M
    total = inertia.copy()
    for m, p in zip(masses, where, strict=True):
        total += parallel_axis(float(m), p - c)
    return MassProperties(M, c, 0.5 * (total + total.T))


def payload_link_mass_properties(plate: PlateSpec) -> MassProperties:
    """Mass, CG (in B) and inertia about the CG of the ``payload`` link: prism + point masses.

    Without point masses: the plate's mass, ``cg_offset`` and the uniform prism's inertia about
    its centroid, exactly as given. With point masses: their exact combination
    (:func:`parallel_axis`). The ``ballast`` links are not part of this link.
    """
    verts = np.asarray(plate.vertices, dtype=np.float64)
    _, centroid = polygon_area_centroid(verts)
    I_plate = plate_inertia_about_centroid(verts - centroid, plate.thickness, plate.mass)
    c_plate = np.array(plate.cg_offset, dtype=np.float64)
    if not plate.point_masses:
        return MassProperties(float(plate.mass), c_plate, I_plate)
    return _with_points(float(plate.mass), c_plate, I_plate, plate.point_masses)


def payload_mass_properties(plate: PlateSpec) -> MassProperties:
    """Mass, CG (in B) and inertia about the CG of the whole payload (link and ballast links).

    The ``payload`` link and its ``ballast`` links, as :class:`ct_pin.model.urdf.AssemblyModel`
    merges them. Without ballast this is :func:`payload_link_mass_properties`; with ballast,
    the link and the ballast point masses combined exactly (:func:`parallel_axis`).
    """
    link = payload_link_mass_properties(plate)
    if not plate.ballast:
        return link
    return _with_points(link.mass, link.com, link.inertia, plate.ballast)


def triangle_from_sides(l1: float, l2: float, l3: float) -> FloatArray:
    """Vertices (counter-clockwise, centroid at the origin) of a triangle with side lengths.

    ``l1`` is the side from vertex 1 to vertex 2, ``l2`` from 2 to 3, ``l3`` from 3 to 1.

    Raises:
        ValueError: if the lengths violate the triangle inequality.
    """
    if not (l1 < l2 + l3 and l2 < l1 + l3 and l3 < l1 + l2):
        raise ValueError(f"side lengths {l1}, {l2}, {l3} do not form a triangle")
    x3 = (l1**2 + l3**2 - l2**2) / (2 * l1)
    y3 = math.sqrt(l3**2 - x3**2)
    v = np.array([[0.0, 0.0], [l1, 0.0], [x3, y3]])
    return v - v.mean(axis=0)


def rectangle_vertices(size_x: float, size_y: float) -> FloatArray:
    """Counter-clockwise corners of a ``size_x`` by ``size_y`` (m) rectangle centred at 0.

    Returns:
        Shape (4, 2), starting at ``(-x/2, -y/2)``.
    """
    hx, hy = size_x / 2.0, size_y / 2.0
    return np.array([[-hx, -hy], [hx, -hy], [hx, hy], [-hx, hy]])


def regular_polygon_vertices(n_sides: int, radius: float, rotation: float = 0.0) -> FloatArray:
    """Counter-clockwise vertices of a regular polygon centred at 0.

    Args:
        n_sides: number of sides (>= 3).
        radius: circumradius (m).
        rotation: angle of the first vertex from +x (rad).

    Returns:
        Shape (n_sides, 2).
    """
    a = rotation + 2.0 * np.pi * np.arange(n_sides) / n_sides
    return np.stack([radius * np.cos(a), radius * np.sin(a)], axis=1)


def polygon_plate_shape(n: int, heavy: bool) -> dict[str, Any]:
    """A regular n-gon plate with a drone at each vertex (n >= 3): the benchmarks' assembly.

    Radius ``max(0.3, 0.45 n / 2 pi)`` m (0.45 m of rim per drone), 1 cm thick. Light: 0.07 kg
    of payload per drone, CG 10 % of the radius towards drone 1. Heavy: 0.6 kg per drone, CG
    60 % of the way to drone 1 (with a 6 N thrust ceiling the QP's rotor bounds are active).

    Returns:
        A shape mapping for :func:`write_shape`.
    """
    radius = max(0.3, 0.45 * n / (2 * math.pi))
    v = regular_polygon_vertices(n, radius)
    cg = (0.6 if heavy else 0.1) * v[0]
    return {
        "name": f"bench_{n}_{'heavy' if heavy else 'light'}",
        "vertices": v.tolist(),
        "thickness": 0.01,
        "mass": (0.6 if heavy else 0.07) * n,
        "cg": [float(cg[0]), float(cg[1]), 0.0],
        "mounts": "vertices",
    }


def l_shape_vertices(size_x: float, size_y: float, width_x: float, width_y: float) -> FloatArray:
    """Counter-clockwise vertices of an L-shaped outline with its outer corner at 0.

    The horizontal leg spans ``[0, size_x] x [0, width_y]``, the vertical leg
    ``[0, width_x] x [0, size_y]`` (m). Vertex 4, ``(width_x, width_y)``, is the reflex corner.

    Returns:
        Shape (6, 2).
    """
    return np.array(
        [
            [0.0, 0.0],
            [size_x, 0.0],
            [size_x, width_y],
            [width_x, width_y],
            [width_x, size_y],
            [0.0, size_y],
        ]
    )


def boundary_points(vertices: FloatArray, n: int, start: float = 0.0) -> FloatArray:
    """``n`` points evenly spaced by arc length along a closed polygon's boundary.

    Args:
        vertices: the polygon, shape (k, 2).
        n: number of points.
        start: where the first point sits, as a fraction of the perimeter measured from
            vertex 1 along the boundary (counter-clockwise for a CCW polygon), in [0, 1).

    Returns:
        Shape (n, 2), in the vertices' coordinates.
    """
    v = np.asarray(vertices, dtype=np.float64)
    edges = np.roll(v, -1, axis=0) - v
    lengths = np.linalg.norm(edges, axis=1)
    cum = np.concatenate([[0.0], np.cumsum(lengths)])
    s = ((start + np.arange(n) / n) % 1.0) * cum[-1]
    idx = np.clip(np.searchsorted(cum, s, side="right") - 1, 0, len(v) - 1)
    t = (s - cum[idx]) / lengths[idx]
    return np.asarray(v[idx] + t[:, None] * edges[idx], dtype=np.float64)


def _segment_distance(p: FloatArray, q: FloatArray, a: FloatArray, b: FloatArray) -> float:
    """The shortest distance between the segments pq and ab (m); 0 when they touch or cross."""

    def cross(o: FloatArray, u: FloatArray, w: FloatArray) -> float:
        return float((u[0] - o[0]) * (w[1] - o[1]) - (u[1] - o[1]) * (w[0] - o[0]))

    d1, d2, d3, d4 = cross(a, b, p), cross(a, b, q), cross(p, q, a), cross(p, q, b)
    if ((d1 > 0 > d2) or (d1 < 0 < d2)) and ((d3 > 0 > d4) or (d3 < 0 < d4)):
        return 0.0  # a proper crossing

    def point_segment(x: FloatArray, u: FloatArray, w: FloatArray) -> float:
        e = w - u
        ee = float(e @ e)
        t = 0.0 if ee == 0.0 else min(1.0, max(0.0, float((x - u) @ e) / ee))
        return float(np.linalg.norm(x - (u + t * e)))

    return min(point_segment(p, a, b), point_segment(q, a, b), point_segment(a, p, q),
               point_segment(b, p, q))  # fmt: skip


def simple_polygon_problem(v: FloatArray) -> tuple[str, str] | None:
    """Why a closed outline is not a simple polygon, or None when it is one.

    Simple: no two vertices coincide, no edge folds back onto the previous one (a zero-width
    spike), and no edge touches or crosses an edge it is not adjacent to (which also catches a
    vertex lying on another edge). Distances are compared with 1e-9 of the outline's size.

    Returns:
        ``(field, message)``: the vertex field (``vertices[3]``) and what is wrong.
    """
    v = np.asarray(v, dtype=np.float64)
    k = len(v)
    size = float(np.max(np.ptp(v, axis=0))) if k else 0.0
    tol = 1e-9 * max(size, 1e-300)

    def pt(i: int) -> str:
        return f"({v[i][0]:g}, {v[i][1]:g})"

    for i in range(k):
        for j in range(i + 1, k):
            if float(np.linalg.norm(v[i] - v[j])) <= tol:
                return (
                    f"vertices[{j}]",
                    f"vertices {i} and {j} coincide at {pt(i)}: a polygon visits each point once",
                )
    for i in range(k):
        a, b, c = v[i - 1], v[i], v[(i + 1) % k]
        e1, e2 = b - a, c - b
        crs = float(e1[0] * e2[1] - e1[1] * e2[0])
        if (
            abs(crs) <= tol * (float(np.linalg.norm(e1)) + float(np.linalg.norm(e2)))
            and float(e1 @ e2) < 0
        ):
            return (
                f"vertices[{i}]",
                f"the outline folds back at vertex {i} {pt(i)}: a zero-width spike",
            )
    for i in range(k):
        p, q = v[i], v[(i + 1) % k]
        for j in range(i + 1, k):
            if j == i + 1 or (j + 1) % k == i:
                continue  # adjacent edges share a vertex
            a, b = v[j], v[(j + 1) % k]
            if _segment_distance(p, q, a, b) <= tol:
                return (
                    f"vertices[{j}]",
                    f"edge {j}-{(j + 1) % k} ({pt(j)} to {pt((j + 1) % k)}) touches or crosses "
                    f"edge {i}-{(i + 1) % k} ({pt(i)} to {pt((i + 1) % k)}): the outline must "
                    "not meet itself",
                )
    return None


# ---------------------------------------------------------------------------- writing
def _num(x: float) -> str:
    return f"{float(x) + 0.0:.15g}"  # + 0.0 turns -0.0 into 0.0


def _fmt(values: FloatArray | tuple[float, ...] | list[float]) -> str:
    return " ".join(_num(x) for x in values)


def _write_obj(path: Path, vertices: FloatArray, thickness: float) -> None:
    """A closed prism mesh of the polygon (ear-clipped caps; fine for convex and L shapes)."""
    k = len(vertices)
    lines = ["# ct-pin payload mesh"]
    for z in (-thickness / 2, thickness / 2):
        lines += [f"v {x:.15g} {y:.15g} {z:.15g}" for x, y in vertices]
    # Ear-free fan from vertex 0 is only valid for star-shaped polygons; triangulate by ear
    # clipping so that concave outlines (L shapes) are drawn correctly.
    tris = _ear_clip(vertices)
    for a, b, c in tris:
        lines.append(f"f {k + a + 1} {k + b + 1} {k + c + 1}")  # top, counter-clockwise
        lines.append(f"f {a + 1} {c + 1} {b + 1}")  # bottom, reversed
    for i in range(k):
        j = (i + 1) % k
        lines.append(f"f {i + 1} {j + 1} {k + j + 1}")
        lines.append(f"f {i + 1} {k + j + 1} {k + i + 1}")
    _atomic_write(path, "\n".join(lines) + "\n")


def _ear_clip(vertices: FloatArray) -> list[tuple[int, int, int]]:
    idx = list(range(len(vertices)))
    v = np.asarray(vertices)
    tris: list[tuple[int, int, int]] = []

    def inside(p: FloatArray, a: FloatArray, b: FloatArray, c: FloatArray) -> bool:
        def s(p1: FloatArray, p2: FloatArray, p3: FloatArray) -> float:
            return float((p1[0] - p3[0]) * (p2[1] - p3[1]) - (p2[0] - p3[0]) * (p1[1] - p3[1]))

        d1, d2, d3 = s(p, a, b), s(p, b, c), s(p, c, a)
        return not ((d1 < 0 or d2 < 0 or d3 < 0) and (d1 > 0 or d2 > 0 or d3 > 0))

    guard = 0
    while len(idx) > 3 and guard < 10000:
        guard += 1
        for j in range(len(idx)):
            i0, i1, i2 = idx[j - 1], idx[j], idx[(j + 1) % len(idx)]
            a, b, c = v[i0], v[i1], v[i2]
            if (b[0] - a[0]) * (c[1] - a[1]) - (b[1] - a[1]) * (c[0] - a[0]) <= 0:
                continue  # reflex corner
            if any(inside(v[m], a, b, c) for m in idx if m not in (i0, i1, i2)):
                continue
            tris.append((i0, i1, i2))
            idx.pop(j)
            break
    tris.append((idx[0], idx[1], idx[2]))
    return tris


def _atomic_write(path: Path, text: str) -> None:
    write_text(path, text)


def _per_drone(spec: AssemblySpec) -> tuple[tuple[DroneSpec, ...], list[str]]:
    """The drone of each mount and the ``rpy`` attribute text of each mount joint."""
    n = len(spec.mounts)
    if len(spec.drones) == n:
        drones = spec.drones
    elif len(spec.drones) == 1:
        drones = spec.drones * n
    else:
        raise ValueError(
            f"drones: give one DroneSpec or one per mount ({n}), got {len(spec.drones)}"
        )
    if spec.mount_rpy:
        if len(spec.mount_rpy) != n:
            raise ValueError(
                f"mount_rpy: give one (roll, pitch, yaw) per mount ({n}), got {len(spec.mount_rpy)}"
            )
        rpys = [_fmt(rpy) for rpy in spec.mount_rpy]
    else:
        if spec.mount_yaw and len(spec.mount_yaw) != n:
            raise ValueError(f"mount_yaw: give one yaw per mount ({n}), got {len(spec.mount_yaw)}")
        yaws = spec.mount_yaw if spec.mount_yaw else (0.0,) * n
        rpys = [f"0 0 {yaw:.15g}" for yaw in yaws]
    return drones, rpys


def _point_mass_radius(mass: float) -> float:
    """Radius (m) of the steel sphere that draws a point mass of ``mass`` (kg)."""
    return float((3.0 * mass / (4.0 * math.pi * POINT_MASS_DENSITY)) ** (1.0 / 3.0))


def assembly_urdf(spec: AssemblySpec, mesh_filename: str | None) -> str:
    """Render the URDF text of an assembly (see docs/urdf.md for the convention).

    Raises:
        ValueError: clockwise or degenerate polygon, or per-mount lists of the wrong length.
    """
    plate = spec.plate
    verts = np.asarray(plate.vertices, dtype=np.float64)
    area, _ = polygon_area_centroid(verts)
    if area <= 0:
        raise ValueError("polygon vertices must be counter-clockwise with positive area")
    mp = payload_link_mass_properties(plate)
    inertia = mp.inertia
    drones, rpys = _per_drone(spec)
    out = [
        '<?xml version="1.0"?>',
        "<!-- Generated by ct_pin.model.shapes; convention: docs/urdf.md -->",
        f"<robot name={quoteattr(spec.name)}>",
        '  <link name="payload">',
        "    <inertial>",
        f'      <origin xyz="{_fmt(mp.com)}" rpy="0 0 0"/>',
        f'      <mass value="{mp.mass:.15g}"/>',
        f'      <inertia ixx="{_num(inertia[0, 0])}" ixy="{_num(inertia[0, 1])}" '
        f'ixz="{_num(inertia[0, 2])}" '
        f'iyy="{_num(inertia[1, 1])}" iyz="{_num(inertia[1, 2])}" izz="{_num(inertia[2, 2])}"/>',
        "    </inertial>",
    ]
    if mesh_filename is not None:
        out += [
            "    <visual>",
            "      <geometry>",
            f"        <mesh filename={quoteattr(mesh_filename)}/>",
            "      </geometry>",
            '      <material name="payload"><color rgba="0.85 0.55 0.2 1"/></material>',
            "    </visual>",
        ]
    for pm in plate.point_masses:
        out += [
            "    <visual>",
            f'      <origin xyz="{_fmt(pm.position)}" rpy="0 0 0"/>',
            "      <geometry>",
            f'        <sphere radius="{_point_mass_radius(pm.mass):.6g}"/>',
            "      </geometry>",
            '      <material name="point_mass"><color rgba="0.3 0.3 0.35 1"/></material>',
            "    </visual>",
        ]
    out.append("  </link>")
    # Ballast: a link of its own per point mass, fixed to the payload at its position (its
    # frame is the point, so its <inertial> is a mass with zero rotational inertia).
    for k, pm in enumerate(plate.ballast, start=1):
        out += [
            f'  <joint name="ballast_{k}_joint" type="fixed">',
            '    <parent link="payload"/>',
            f'    <child link="ballast_{k}"/>',
            f'    <origin xyz="{_fmt(pm.position)}" rpy="0 0 0"/>',
            "  </joint>",
            f'  <link name="ballast_{k}">',
            "    <inertial>",
            '      <origin xyz="0 0 0" rpy="0 0 0"/>',
            f'      <mass value="{pm.mass:.15g}"/>',
            '      <inertia ixx="0" ixy="0" ixz="0" iyy="0" iyz="0" izz="0"/>',
            "    </inertial>",
            "    <visual>",
            "      <geometry>",
            f'        <sphere radius="{_point_mass_radius(pm.mass):.6g}"/>',
            "      </geometry>",
            '      <material name="point_mass"><color rgba="0.3 0.3 0.35 1"/></material>',
            "    </visual>",
            "  </link>",
        ]
    for i, (mount, drone, rpy) in enumerate(zip(spec.mounts, drones, rpys, strict=True), start=1):
        L = drone.arm_length
        s = L / HECTOR_ARM_M
        name = f"drone_{i}"
        out += [
            f'  <joint name="{name}_mount" type="fixed">',
            '    <parent link="payload"/>',
            f'    <child link="{name}"/>',
            f'    <origin xyz="{_fmt(mount)}" rpy="{rpy}"/>',
            "  </joint>",
            f'  <link name="{name}">',
            "    <inertial>",
            '      <origin xyz="0 0 0" rpy="0 0 0"/>',
            f'      <mass value="{drone.mass:.15g}"/>',
            f'      <inertia ixx="{drone.inertia_diag[0]:.15g}" ixy="0" ixz="0" '
            f'iyy="{drone.inertia_diag[1]:.15g}" iyz="0" izz="{drone.inertia_diag[2]:.15g}"/>',
            "    </inertial>",
            "    <visual>",
            "      <geometry>",
            f'        <mesh filename={quoteattr(drone.mesh)} scale="{s:.6g} {s:.6g} {s:.6g}"/>',
            "      </geometry>",
            "    </visual>",
            "  </link>",
            f'  <joint name="{name}_ft_joint" type="fixed">',
            f'    <parent link="{name}"/>',
            f'    <child link="{name}_ft"/>',
            '    <origin xyz="0 0 0" rpy="0 0 0"/>',
            "  </joint>",
            f'  <link name="{name}_ft"/>',
        ]
        # Paper eq. 12: tau_x = L (f2 - f4), tau_y = L (f3 - f1), tau_z = t1 - t2 + t3 - t4.
        rotor_xy = [(L, 0.0), (0.0, L), (-L, 0.0), (0.0, -L)]
        spins = [-1, 1, -1, 1]  # rotors 1 and 3 spin clockwise: drag torque +z
        for k, ((rx, ry), spin) in enumerate(zip(rotor_xy, spins, strict=True), start=1):
            out += [
                f'  <joint name="{name}_rotor_{k}_joint" type="fixed">',
                f'    <parent link="{name}"/>',
                f'    <child link="{name}_rotor_{k}"/>',
                f'    <origin xyz="{rx:.15g} {ry:.15g} 0" rpy="0 0 0"/>',
                f'    <axis xyz="0 0 {spin}"/>',
                "  </joint>",
                f'  <link name="{name}_rotor_{k}"/>',
            ]
    out.append("</robot>")
    return "\n".join(out) + "\n"


def write_assembly(spec: AssemblySpec, urdf_path: str | Path) -> Path:
    """Write ``spec`` as a URDF (and its payload mesh under ``meshes/`` beside it).

    Returns:
        The URDF path.
    """
    urdf_path = Path(urdf_path)
    verts = np.asarray(spec.plate.vertices, dtype=np.float64)
    _, centroid = polygon_area_centroid(verts)
    mesh_rel = f"meshes/{urdf_path.stem}_payload.obj"
    text = assembly_urdf(spec, mesh_rel)  # validate before writing anything
    _write_obj(urdf_path.parent / mesh_rel, verts - centroid, spec.plate.thickness)
    _atomic_write(urdf_path, text)
    return urdf_path


def paper_triangle_spec() -> AssemblySpec:
    """The paper's system (section 6).

    Sides 0.54 / 0.41 / 0.35 m, m_o = 0.2 kg, r_G = (0.08, 0.07, 0) m, three 1 kg drones at
    the vertices.
    """
    verts = triangle_from_sides(0.54, 0.41, 0.35)
    return AssemblySpec(
        name="paper_triangle",
        plate=PlateSpec(
            vertices=tuple(map(tuple, verts)), thickness=0.01, mass=0.2, cg_offset=(0.08, 0.07, 0.0)
        ),
        mounts=tuple((float(x), float(y), 0.0) for x, y in verts),
    )


# ---------------------------------------------------------------------------- shapes
Preset = Literal["triangle", "rectangle", "polygon", "L", "box", "vertices"]
MountMode = Literal["vertices", "boundary", "list"]
PRESETS: tuple[str, ...] = get_args(Preset)
MOUNT_MODES: tuple[str, ...] = get_args(MountMode)


def _finite_positive(x: float) -> bool:
    return isinstance(x, int | float) and math.isfinite(x) and x > 0


@dataclass(frozen=True)
class ShapeSpec:
    """A small description of a payload and its drones, from which a URDF is generated.

    Positions (``vertices``, ``point_masses``, ``mount_points``) are in the *outline's
    coordinates*: those of the given vertices, or of the preset (centred at 0 for triangle,
    rectangle, polygon and box; outer corner at 0 for L). The URDF's payload frame B is at the
    outline's centroid, so they are shifted by it in x and y. ``cg_offset`` is r_G itself,
    relative to the geometric centre.

    Attributes:
        name: robot name.
        preset: ``triangle`` (``sides`` = three side lengths), ``rectangle`` (``size``),
            ``polygon`` (``n_sides``, ``radius``, ``rotation``), ``L`` (``size`` outer,
            ``leg_width``), ``box`` (``size``, ``height``) or ``vertices`` (``vertices``).
        sides: triangle side lengths l1 (v1-v2), l2 (v2-v3), l3 (v3-v1) (m).
        size: outer extent (x, y) (m) of rectangle, box and L.
        leg_width: L-shape leg widths (m): ``(w,)`` for both, or ``(width_x, width_y)`` with
            ``width_x`` the vertical leg's extent in x and ``width_y`` the horizontal leg's in y.
        n_sides: regular polygon's number of sides.
        radius: regular polygon's circumradius (m).
        rotation: regular polygon's first-vertex angle from +x (rad).
        vertices: counter-clockwise polygon, shape (k, 2) (m).
        thickness: plate depth along z (m); not used by ``box``.
        height: box height along z (m); ``box`` only.
        mass: mass of the uniform prism (kg); give exactly one of ``mass`` and ``density``.
        density: kg/m^3; mass = density x area x depth.
        cg_offset: prism CG relative to the geometric centre (m), shape (3,).
        point_masses: point masses added to the prism (positions in outline coordinates).
        ballast: point masses written as links of their own, fixed to the payload (positions
            in outline coordinates).
        mounts: ``vertices`` (one drone per outline vertex; for a box, the top-face corners),
            ``boundary`` (``n_drones`` evenly spaced along the outline from
            ``boundary_start``) or ``list`` (``mount_points``).
        mount_points: explicit mount points, each (x, y) or (x, y, z) (m).
        n_drones: number of drones; 0 means as many as ``mounts`` gives (required for
            ``boundary``).
        boundary_start: first boundary mount as a fraction of the perimeter from vertex 1,
            in [0, 1).
        mount_z: z of the mounts (m) where not given explicitly; default 0 (mid-plane) for
            plates, ``+height/2`` (top face) for a box.
        mount_yaw: drone yaw relative to the payload (rad): empty (0), one value for all, one
            per drone, or ``"radial"`` (each drone's +x pointing away from the centre).
        mount_rpy: full URDF roll-pitch-yaw per drone (rad), shape (n, 3); replaces
            ``mount_yaw``.
        drones: one DroneSpec for all drones, or one per drone.
    """

    name: str
    preset: Preset = "vertices"
    sides: tuple[float, ...] = ()
    size: tuple[float, ...] = ()
    leg_width: tuple[float, ...] = ()
    n_sides: int = 0
    radius: float = 0.0
    rotation: float = 0.0
    vertices: tuple[tuple[float, float], ...] = ()
    thickness: float = 0.01
    height: float = 0.0
    mass: float | None = None
    density: float | None = None
    cg_offset: Vec3 = (0.0, 0.0, 0.0)
    point_masses: tuple[PointMass, ...] = ()
    ballast: tuple[PointMass, ...] = ()
    mounts: MountMode = "vertices"
    mount_points: tuple[tuple[float, ...], ...] = ()
    n_drones: int = 0
    boundary_start: float = 0.0
    mount_z: float | None = None
    mount_yaw: tuple[float, ...] | Literal["radial"] = ()
    mount_rpy: tuple[Vec3, ...] = ()
    drones: tuple[DroneSpec, ...] = field(default_factory=lambda: (DroneSpec(),))

    def __post_init__(self) -> None:
        def bad(key: str, msg: str) -> ShapeError:
            return ShapeError(msg, None, key)

        if not self.name:
            raise bad("name", "must be a non-empty string")
        if self.preset not in PRESETS:
            raise bad("preset", f"must be one of {', '.join(PRESETS)}; got {self.preset!r}")
        p = self.preset
        need = {
            "triangle": {"sides"},
            "rectangle": {"size"},
            "polygon": {"n_sides", "radius"},
            "L": {"size", "leg_width"},
            "box": {"size", "height"},
            "vertices": {"vertices"},
        }[p]
        used = {
            k
            for k, v in (
                ("sides", self.sides),
                ("size", self.size),
                ("leg_width", self.leg_width),
                ("n_sides", self.n_sides),
                ("radius", self.radius),
                ("vertices", self.vertices),
                ("height", self.height),
            )
            if v
        }
        if self.rotation:
            used.add("rotation")
        allowed = need | ({"rotation"} if p == "polygon" else set())
        extra = sorted(used - allowed)
        key_of = {"n_sides": "sides"}  # ShapeSpec field -> its key in a shape file
        need = {key_of.get(k, k) for k in need}
        used = {key_of.get(k, k) for k in used}
        extra = [key_of.get(k, k) for k in extra]
        if extra:
            raise bad(
                extra[0], f"does not apply to preset {p!r} (it takes {', '.join(sorted(need))})"
            )
        missing = sorted(need - used)
        if missing:
            raise bad(missing[0], f"preset {p!r} needs {', '.join(sorted(need))}")
        if p == "triangle":
            if len(self.sides) != 3 or not all(_finite_positive(x) for x in self.sides):
                raise bad(
                    "sides",
                    f"a triangle needs three positive side lengths (m), got {list(self.sides)}",
                )
            a, b, c = self.sides
            if not (a < b + c and b < a + c and c < a + b):
                raise bad("sides", f"side lengths {a}, {b}, {c} violate the triangle inequality")
        if p in ("rectangle", "box", "L") and (
            len(self.size) != 2 or not all(_finite_positive(x) for x in self.size)
        ):
            raise bad("size", f"must be two positive lengths (x, y) in m, got {list(self.size)}")
        if p == "polygon":
            if (
                isinstance(self.n_sides, bool)
                or not isinstance(self.n_sides, int)
                or self.n_sides < 3
            ):
                raise bad(
                    "n_sides",
                    f"a regular polygon needs an integer >= 3 sides, got {self.n_sides!r}",
                )
            if not _finite_positive(self.radius):
                raise bad("radius", f"must be a positive circumradius (m), got {self.radius}")
        if p == "L":
            w = self.leg_width
            if len(w) not in (1, 2) or not all(_finite_positive(x) for x in w):
                raise bad("leg_width", f"must be one or two positive widths (m), got {list(w)}")
            wx, wy = (w[0], w[0]) if len(w) == 1 else (w[0], w[1])
            if not (wx < self.size[0] and wy < self.size[1]):
                raise bad(
                    "leg_width",
                    f"legs ({wx}, {wy}) must be narrower than the outer size {list(self.size)}",
                )
        if p == "box" and not _finite_positive(self.height):
            raise bad("height", f"must be a positive box height (m), got {self.height}")
        if p == "vertices":
            v = np.asarray(self.vertices, dtype=np.float64)
            if v.ndim != 2 or v.shape[1] != 2 or len(v) < 3 or not np.all(np.isfinite(v)):
                raise bad("vertices", "must be at least three finite (x, y) pairs (m)")
            problem = simple_polygon_problem(v)
            if problem is not None:
                raise bad(*problem)
            area = polygon_area(v)
            if not area > 1e-12:
                raise bad(
                    "vertices",
                    "must be counter-clockwise and enclose a positive area "
                    f"(signed area {area:.3g} m^2)",
                )
        if p != "box" and not _finite_positive(self.thickness):
            raise bad("thickness", f"must be positive (m), got {self.thickness}")
        if (self.mass is None) == (self.density is None):
            raise bad("mass", "give exactly one of mass (kg) and density (kg/m^3)")
        if self.mass is not None and not _finite_positive(self.mass):
            raise bad("mass", f"must be a positive number (kg), got {self.mass}")
        if self.density is not None and not _finite_positive(self.density):
            raise bad("density", f"must be a positive number (kg/m^3), got {self.density}")
        if len(self.cg_offset) != 3 or not all(math.isfinite(x) for x in self.cg_offset):
            raise bad("cg", f"must be three finite numbers (m), got {list(self.cg_offset)}")
        if self.mounts not in MOUNT_MODES:
            raise bad("mounts", f"must be one of {', '.join(MOUNT_MODES)}; got {self.mounts!r}")
        if self.mounts == "list":
            if not self.mount_points:
                raise bad("mounts", "an explicit mount list needs at least one point")
            for i, mpt in enumerate(self.mount_points):
                if len(mpt) not in (2, 3) or not all(math.isfinite(x) for x in mpt):
                    raise bad(f"mounts[{i}]", f"must be (x, y) or (x, y, z) in m, got {list(mpt)}")
        elif self.mount_points:
            raise bad("mounts", f"mount points given but mounts is {self.mounts!r}")
        if self.mounts == "boundary" and self.n_drones < 1:
            raise bad("drones", "evenly spaced boundary mounts need the number of drones")
        if (
            isinstance(self.n_drones, bool)
            or not isinstance(self.n_drones, int)
            or self.n_drones < 0
        ):
            raise bad("drones", f"must be a non-negative integer, got {self.n_drones!r}")
        if not 0.0 <= self.boundary_start < 1.0:
            raise bad("boundary_start", f"must be in [0, 1), got {self.boundary_start}")
        if self.mount_z is not None and not math.isfinite(self.mount_z):
            raise bad("mount_z", f"must be finite (m), got {self.mount_z}")
        if not self.drones:
            raise bad("drone", "needs at least one drone type")

    # ------------------------------------------------------------------ derived
    @property
    def depth(self) -> float:
        """Prism depth along z (m): the box height, else the plate thickness."""
        return self.height if self.preset == "box" else self.thickness

    def outline(self) -> FloatArray:
        """The outline's vertices in outline coordinates (m), counter-clockwise, shape (k, 2)."""
        p = self.preset
        if p == "triangle":
            return triangle_from_sides(*self.sides)
        if p in ("rectangle", "box"):
            return rectangle_vertices(self.size[0], self.size[1])
        if p == "polygon":
            return regular_polygon_vertices(self.n_sides, self.radius, self.rotation)
        if p == "L":
            w = self.leg_width
            wx, wy = (w[0], w[0]) if len(w) == 1 else (w[0], w[1])
            return l_shape_vertices(self.size[0], self.size[1], wx, wy)
        return np.asarray(self.vertices, dtype=np.float64)

    def plate_mass(self) -> float:
        """Mass of the uniform prism (kg), from ``mass`` or ``density``."""
        if self.mass is not None:
            return float(self.mass)
        area = polygon_area(self.outline())
        assert self.density is not None
        return float(self.density * area * self.depth)


def build_assembly(shape: ShapeSpec) -> AssemblySpec:
    """Turn a shape description into the concrete :class:`AssemblySpec` (payload frame B).

    Raises:
        ShapeError: inconsistent drone counts or per-drone lists, or mounts all on one line.
    """
    verts = shape.outline()
    _, centroid = polygon_area_centroid(verts)
    c3 = np.array([centroid[0], centroid[1], 0.0])
    z_default = shape.depth / 2.0 if shape.preset == "box" else 0.0
    z0 = z_default if shape.mount_z is None else float(shape.mount_z)
    if shape.mounts == "vertices":
        pts = np.column_stack([verts, np.full(len(verts), z0)])
        if shape.n_drones and shape.n_drones != len(pts):
            raise ShapeError(
                f"{shape.n_drones} drones but mounts: vertices gives {len(pts)} (one per "
                "vertex); use mounts: boundary or an explicit list for another count",
                None,
                "drones",
            )
    elif shape.mounts == "boundary":
        xy = boundary_points(verts, shape.n_drones, shape.boundary_start)
        pts = np.column_stack([xy, np.full(len(xy), z0)])
    else:
        pts = np.array([(m[0], m[1], m[2] if len(m) == 3 else z0) for m in shape.mount_points])
        if shape.n_drones and shape.n_drones != len(pts):
            raise ShapeError(
                f"{shape.n_drones} drones but {len(pts)} mount points are listed", None, "drones"
            )
    pts = pts - c3
    n = len(pts)
    tol = 1e-9 * max(float(np.max(np.ptp(pts, axis=0))) if n else 0.0, 1e-300)
    for i in range(n):
        for j in range(i + 1, n):
            if float(np.linalg.norm(pts[i] - pts[j])) <= tol:
                raise ShapeError(
                    f"mounts {i} and {j} coincide at ({', '.join(f'{x:g}' for x in pts[i] + c3)})"
                    " m: two drones cannot share one point",
                    None,
                    f"mounts[{j}]" if shape.mounts == "list" else "mounts",
                )
    centred = pts - pts.mean(axis=0)
    if n < 3 or np.linalg.matrix_rank(centred, tol=1e-9) < 2:
        raise ShapeError(
            f"the {n} mount point(s) lie on one line: the drones' forces could not produce "
            "every object moment (the grasp matrix would lose rank); use at least three "
            "mounts not on a line",
            None,
            "mounts",
        )
    if len(shape.drones) not in (1, n):
        raise ShapeError(
            f"give one drone type for all or one per drone ({n}), got {len(shape.drones)}",
            None,
            "drone",
        )
    yaw: tuple[float, ...] = ()
    if shape.mount_yaw == "radial":
        yaw = tuple(float(math.atan2(p[1], p[0])) for p in pts)
    elif shape.mount_yaw:
        ys = tuple(float(y) for y in shape.mount_yaw)
        if len(ys) == 1:
            ys = ys * n
        if len(ys) != n:
            raise ShapeError(
                f"give one yaw for all or one per drone ({n}), got {len(ys)}", None, "mount_yaw"
            )
        yaw = ys
    if shape.mount_rpy and len(shape.mount_rpy) != n:
        raise ShapeError(
            f"give one (roll, pitch, yaw) per drone ({n}), got {len(shape.mount_rpy)}",
            None,
            "mount_rpy",
        )

    def in_B(points: tuple[PointMass, ...]) -> tuple[PointMass, ...]:
        return tuple(
            PointMass(pm.mass, (pm.position[0] - c3[0], pm.position[1] - c3[1], pm.position[2]))
            for pm in points
        )

    point_masses = in_B(shape.point_masses)
    plate = PlateSpec(
        vertices=tuple((float(x), float(y)) for x, y in verts),
        thickness=float(shape.depth),
        mass=shape.plate_mass(),
        cg_offset=(
            float(shape.cg_offset[0]),
            float(shape.cg_offset[1]),
            float(shape.cg_offset[2]),
        ),
        point_masses=point_masses,
        ballast=in_B(shape.ballast),
    )
    return AssemblySpec(
        name=shape.name,
        plate=plate,
        mounts=tuple((float(x), float(y), float(z)) for x, y, z in pts),
        mount_yaw=yaw,
        drones=shape.drones,
        mount_rpy=tuple(shape.mount_rpy),
    )


def write_shape(shape: ShapeSpec | Mapping[str, Any], urdf_path: str | Path) -> Path:
    """Generate the URDF (and payload mesh) of a shape: the Python face of ``ct-pin make-urdf``.

    Args:
        shape: a :class:`ShapeSpec`, or a mapping in the YAML format of :func:`shape_from_dict`
            (its name defaults to the URDF's file stem).
        urdf_path: where to write; the mesh goes to ``meshes/<stem>_payload.obj`` beside it.

    Returns:
        The URDF path.

    Raises:
        ShapeError: an invalid description.
    """
    urdf_path = Path(urdf_path)
    if not isinstance(shape, ShapeSpec):
        shape = shape_from_dict(shape, "<dict>", default_name=urdf_path.stem)
    return write_assembly(build_assembly(shape), urdf_path)


# ---------------------------------------------------------------------------- YAML loading
SHAPE_KEYS: dict[str, str] = {
    "name": "robot name (default: the file's stem)",
    "preset": f"one of {', '.join(PRESETS)}",
    "sides": "triangle: three side lengths (m); polygon: number of sides",
    "size": "rectangle, box, L: outer (x, y) (m)",
    "leg_width": "L: leg width (m), or (width_x, width_y)",
    "radius": "polygon: circumradius (m)",
    "rotation_deg": "polygon: first vertex angle from +x (deg)",
    "vertices": "vertices preset: list of [x, y] (m), counter-clockwise",
    "thickness": "plate depth (m)",
    "height": "box height (m)",
    "mass": "prism mass (kg)",
    "density": "prism density (kg/m^3)",
    "cg": "prism CG offset from the geometric centre [x, y, z] (m)",
    "point_masses": "list of {mass: kg, position: [x, y, z] m}",
    "ballast": "list of {mass: kg, position: [x, y, z] m}, each written as a link of its own",
    "mounts": "vertices, boundary, or a list of [x, y] / [x, y, z] (m)",
    "drones": "number of drones",
    "boundary_start": "boundary: first mount as a fraction of the perimeter, [0, 1)",
    "mount_z": "z of the mounts (m)",
    "mount_yaw_deg": "a number, one per drone, or radial",
    "mount_rpy_deg": "list of [roll, pitch, yaw] (deg), one per drone",
    "drone": "{type, mass, arm_length, inertia} or a list of those, one per drone",
}
_SPEC_TO_KEY = {
    "n_sides": "sides",
    "cg_offset": "cg",
    "mount_yaw": "mount_yaw_deg",
    "mount_rpy": "mount_rpy_deg",
    "rotation": "rotation_deg",
}
"""ShapeSpec field -> its key in a shape file (for messages)."""
_SAME_KEYS = (
    "size",
    "radius",
    "vertices",
    "thickness",
    "height",
    "mass",
    "density",
    "boundary_start",
    "mount_z",
)
"""Shape-file keys that are ShapeSpec fields of the same name and unit."""


@dataclass(frozen=True)
class _DroneFile:
    """A ``drone:`` entry: a drone type with optional overrides (:func:`drone_of_type`)."""

    type: str = "hector"
    mass: float | None = None
    arm_length: float | None = None
    inertia: Vec3 | None = None

    def __post_init__(self) -> None:
        if self.type not in DRONE_TYPES:
            raise InvalidError(
                "type", f"unknown drone type {self.type!r}; known: {', '.join(DRONE_TYPES)}"
            )
        self.spec()

    def spec(self) -> DroneSpec:
        try:
            return drone_of_type(self.type, self.mass, self.arm_length, self.inertia)
        except ValueError as exc:
            raise InvalidError(None, str(exc)) from None


@dataclass(frozen=True)
class _PointMassFile:
    """A ``point_masses`` entry."""

    mass: float
    position: Vec3

    def __post_init__(self) -> None:
        try:
            PointMass(self.mass, self.position)
        except ValueError as exc:
            raise InvalidError("mass", str(exc)) from None


_DroneEntry = str | _DroneFile
_MountPoint = Annotated[tuple[float, ...], Length(2, 3)]


@dataclass(frozen=True)
class _ShapeFile:
    """The shape YAML format (:data:`SHAPE_KEYS`), checked by :mod:`ct_pin.config.schema`.

    :meth:`spec` turns it into a :class:`ShapeSpec`, which checks the geometry.
    """

    name: Annotated[str, Length(1)] | None = None
    preset: Preset = "vertices"
    sides: float | tuple[float, ...] | None = None
    size: tuple[float, float] | None = None
    leg_width: float | Annotated[tuple[float, ...], Length(1, 2)] | None = None
    radius: float | None = None
    rotation_deg: float | None = None
    vertices: tuple[tuple[float, float], ...] | None = None
    thickness: float | None = None
    height: float | None = None
    mass: float | None = None
    density: float | None = None
    cg: Vec3 | None = None
    point_masses: tuple[_PointMassFile, ...] | None = None
    ballast: tuple[_PointMassFile, ...] | None = None
    mounts: Literal["vertices", "boundary"] | tuple[_MountPoint, ...] | None = None
    drones: Annotated[int, Range(ge=1)] | None = None
    boundary_start: float | None = None
    mount_z: float | None = None
    mount_yaw_deg: Literal["radial"] | float | Annotated[tuple[float, ...], Length(1)] | None = None
    mount_rpy_deg: Annotated[tuple[Vec3, ...], Length(1)] | None = None
    drone: _DroneEntry | Annotated[tuple[_DroneEntry, ...], Length(1)] | None = None

    def __post_init__(self) -> None:
        if self.preset == "box" and self.thickness is not None:
            raise InvalidError("thickness", "a box takes height, not thickness")
        if self.sides is not None and self.preset == "polygon":
            self._n_sides()
        elif isinstance(self.sides, float):
            raise InvalidError("sides", f"must be a list of 3 numbers, got {self.sides:g}")
        elif self.sides is not None and len(self.sides) != 3:
            raise InvalidError("sides", f"must be a list of 3 numbers, got {list(self.sides)}")

    def _n_sides(self) -> int:
        v = self.sides
        if isinstance(v, tuple) and len(v) == 1:
            v = v[0]
        if not (isinstance(v, float) and v.is_integer()):
            shown = list(v) if isinstance(v, tuple) else v
            raise InvalidError("sides", f"a polygon's sides must be an integer count, got {shown}")
        return int(v)

    def spec(self, default_name: str) -> ShapeSpec:
        """The :class:`ShapeSpec` (SI units, radians).

        Raises:
            ShapeError: invalid geometry (field: the ShapeSpec field).
            InvalidError: an unknown drone type.
        """
        kw: dict[str, Any] = {
            "name": default_name if self.name is None else self.name,
            "preset": self.preset,
        }
        if self.sides is not None and self.preset == "polygon":
            kw["n_sides"] = self._n_sides()
        elif self.sides is not None:
            kw["sides"] = self.sides
        for key in _SAME_KEYS:
            if getattr(self, key) is not None:
                kw[key] = getattr(self, key)
        if self.leg_width is not None:
            w = self.leg_width
            kw["leg_width"] = (w,) if isinstance(w, float) else w
        if self.rotation_deg is not None:
            kw["rotation"] = math.radians(self.rotation_deg)
        if self.cg is not None:
            kw["cg_offset"] = self.cg
        if self.point_masses is not None:
            kw["point_masses"] = tuple(PointMass(p.mass, p.position) for p in self.point_masses)
        if self.ballast is not None:
            kw["ballast"] = tuple(PointMass(p.mass, p.position) for p in self.ballast)
        if isinstance(self.mounts, str):
            kw["mounts"] = self.mounts
        elif self.mounts is not None:
            kw["mounts"], kw["mount_points"] = "list", self.mounts
        if self.drones is not None:
            kw["n_drones"] = self.drones
        y = self.mount_yaw_deg
        if y == "radial":
            kw["mount_yaw"] = "radial"
        elif y is not None:
            kw["mount_yaw"] = tuple(math.radians(v) for v in ((y,) if isinstance(y, float) else y))
        if self.mount_rpy_deg is not None:
            kw["mount_rpy"] = tuple(
                (math.radians(r), math.radians(p), math.radians(w))
                for r, p, w in self.mount_rpy_deg
            )
        if isinstance(self.drone, tuple):
            kw["drones"] = tuple(_drone(d, f"drone[{i}]") for i, d in enumerate(self.drone))
        elif self.drone is not None:
            kw["drones"] = (_drone(self.drone, "drone"),)
        return ShapeSpec(**kw)


def _drone(entry: str | _DroneFile, key: str) -> DroneSpec:
    if isinstance(entry, _DroneFile):
        return entry.spec()
    if entry not in DRONE_TYPES:
        raise InvalidError(key, f"unknown drone type {entry!r}; known: {', '.join(DRONE_TYPES)}")
    return drone_of_type(entry)


def shape_from_dict(
    data: Mapping[str, Any], source: str = "<dict>", default_name: str = "assembly"
) -> ShapeSpec:
    """Build and validate a :class:`ShapeSpec` from a plain mapping (a shape YAML file).

    Keys (all SI, angles in degrees where the key ends in ``_deg``): see :data:`SHAPE_KEYS`
    and ``docs/shapes.md``. Unknown keys are errors.

    Args:
        data: the mapping.
        source: the file it came from, for messages.
        default_name: the name when ``data`` has none.

    Raises:
        ShapeError: naming ``source``, the key and what would be valid.
    """
    try:
        file: _ShapeFile = schema.build(_ShapeFile, data, source)
        with schema.located(source):
            shape = file.spec(default_name)
            build_assembly(shape)  # the count and rank checks
    except ConfigError as exc:
        key = _SPEC_TO_KEY.get(exc.field or "", exc.field)
        raise ShapeError(exc.detail, source, key) from None
    return shape


def load_shape(path: str | Path) -> ShapeSpec:
    """Load a shape YAML file (its name defaults to the file's stem).

    Raises:
        ShapeError: missing/unreadable file, YAML syntax (with its line), or invalid content.
    """
    p = Path(path)
    data = read_yaml(p, ShapeError)
    return shape_from_dict(data if data is not None else {}, str(p), default_name=p.stem)
