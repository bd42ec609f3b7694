"""Write URDFs that follow the ct-pin convention (docs/urdf.md) from a small shape description.

Pure Python + numpy: computes the plate's mass properties in closed form (uniform prism plus an
optional CG shift) and writes the URDF and an OBJ mesh of the payload beside it.
"""

from __future__ import annotations

import math
import os
import tempfile
from dataclasses import dataclass, field
from pathlib import Path
from xml.sax.saxutils import quoteattr

import numpy as np

from ct_pin.spatial import FloatArray

HECTOR_MESH = (
    "package://example-robot-data/robots/hector_description/meshes/quadrotor/quadrotor_base.dae"
)
HECTOR_ARM_M = 0.31
"""Approximate rotor-centre radius of the hector mesh (m); the mesh is scaled so it matches L."""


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


@dataclass(frozen=True)
class PlateSpec:
    """A prism payload: polygon (counter-clockwise, metres) extruded by ``thickness``.

    Attributes:
        vertices: polygon vertices in the payload frame's xy plane, shape (k, 2); the frame
            origin is placed at the polygon's centroid (the geometric centre).
        thickness: m.
        mass: kg.
        cg_offset: r_G, CG relative to the geometric centre (m), shape (3,). The rotational
            inertia about the CG is that of the uniform prism about its centroid (a thin-plate
            model of a plate whose mass is not uniform).
    """

    vertices: tuple[tuple[float, float], ...]
    thickness: float = 0.01
    mass: float = 0.2
    cg_offset: tuple[float, float, float] = (0.0, 0.0, 0.0)


@dataclass(frozen=True)
class AssemblySpec:
    """A payload and where its drones are mounted.

    Attributes:
        name: robot name (also the file stem).
        plate: the payload.
        mounts: mount points relative to the geometric centre (m), shape (n, 3).
        mount_yaw: yaw of each drone's frame relative to the payload (rad), shape (n,).
        drones: one DroneSpec per mount (or one shared).
    """

    name: str
    plate: PlateSpec
    mounts: tuple[tuple[float, float, float], ...]
    mount_yaw: tuple[float, ...] = ()
    drones: tuple[DroneSpec, ...] = field(default_factory=lambda: (DroneSpec(),))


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


def _fmt(values: FloatArray | tuple[float, ...] | list[float]) -> str:
    return " ".join(f"{float(x):.15g}" for x in values)


def _write_obj(path: Path, vertices: FloatArray, thickness: float) -> None:
    """A closed prism mesh of the polygon (fan triangulation; fine for convex and L shapes)."""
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
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    with os.fdopen(fd, "w") as fh:
        fh.write(text)
    os.replace(tmp, path)


def assembly_urdf(spec: AssemblySpec, mesh_filename: str | None) -> str:
    """Render the URDF text of an assembly (see docs/urdf.md for the convention)."""
    plate = spec.plate
    verts = np.asarray(plate.vertices, dtype=np.float64)
    area, centroid = polygon_area_centroid(verts)
    if area <= 0:
        raise ValueError("polygon vertices must be counter-clockwise with positive area")
    verts = verts - centroid
    inertia = plate_inertia_about_centroid(verts, plate.thickness, plate.mass)
    n = len(spec.mounts)
    drones = spec.drones if len(spec.drones) == n else spec.drones * n
    yaws = spec.mount_yaw if len(spec.mount_yaw) == n else (0.0,) * n
    out = [
        '<?xml version="1.0"?>',
        "<!-- Generated by ct_pin.urdf_gen; convention: docs/urdf.md -->",
        f"<robot name={quoteattr(spec.name)}>",
        '  <link name="payload">',
        "    <inertial>",
        f'      <origin xyz="{_fmt(plate.cg_offset)}" rpy="0 0 0"/>',
        f'      <mass value="{plate.mass:.15g}"/>',
        f'      <inertia ixx="{inertia[0, 0]:.15g}" ixy="{inertia[0, 1]:.15g}" ixz="0" '
        f'iyy="{inertia[1, 1]:.15g}" iyz="0" izz="{inertia[2, 2]:.15g}"/>',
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
    out.append("  </link>")
    for i, (mount, drone, yaw) in enumerate(zip(spec.mounts, drones, yaws, strict=True), start=1):
        L = drone.arm_length
        s = L / HECTOR_ARM_M
        name = f"drone_{i}"
        out += [
            f'  <joint name="{name}_mount" type="fixed">',
            '    <parent link="payload"/>',
            f'    <child link="{name}"/>',
            f'    <origin xyz="{_fmt(mount)}" rpy="0 0 {yaw:.15g}"/>',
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
    _write_obj(urdf_path.parent / mesh_rel, verts - centroid, spec.plate.thickness)
    _atomic_write(urdf_path, assembly_urdf(spec, mesh_rel))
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
