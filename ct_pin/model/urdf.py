"""Load a ct-pin URDF into Pinocchio and discover payload, drones, rotors and sensors.

The convention (docs/urdf.md): a root link ``payload``; drone ``i`` is link ``drone_<i>``
attached to the payload by a fixed joint ``drone_<i>_mount``; its F/T sensor frame is link
``drone_<i>_ft`` (fixed to the drone) and its rotors are links ``drone_<i>_rotor_<k>``, k = 1..4,
fixed to the drone, each thrusting along its own +z with spin given by its joint's ``<axis>``.

Pinocchio merges fixed-joint links into the root body (``model.nv == 6``) and keeps them as
frames; this module reads the same file with ElementTree to recover each drone's own inertia
and the spin directions, and checks both readings against each other.
"""

from __future__ import annotations

import contextlib
import importlib.metadata
import os
import re
import sys
import tempfile
import xml.etree.ElementTree as ET
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pinocchio as pin

from ct_pin.errors import UrdfError
from ct_pin.model.geometry import AssemblyGeometry, DroneGeometry
from ct_pin.spatial import FloatArray

_DRONE_RE = re.compile(r"^drone_(\d+)$")


def package_dirs() -> list[str]:
    """Directories against which ``package://`` mesh URIs are resolved (installed packages)."""
    dirs: list[str] = []
    try:
        dist = importlib.metadata.distribution("example-robot-data")
        share = Path(str(dist.locate_file("cmeel.prefix/share")))
        if share.is_dir():
            dirs.append(str(share))
    except importlib.metadata.PackageNotFoundError:
        pass
    return dirs


def resolve_mesh_uri(uri: str, urdf_dir: Path) -> Path:
    """Resolve a URDF mesh filename (``package://pkg/...``, absolute, or relative to the URDF)."""
    if uri.startswith("package://"):
        rel = uri[len("package://") :]
        for d in package_dirs():
            p = Path(d) / rel
            if p.exists():
                return p
        return Path("/nonexistent") / rel
    if uri.startswith("file://"):
        return Path(uri[len("file://") :])
    p = Path(uri)
    return p if p.is_absolute() else urdf_dir / p


@dataclass(frozen=True)
class _Link:
    mass: float
    com: FloatArray
    R_com: FloatArray
    inertia: FloatArray  # about com, com-frame axes


@dataclass(frozen=True)
class _Joint:
    name: str
    type: str
    parent: str
    child: str
    M: pin.SE3
    axis: FloatArray


def _vec(text: str | None, default: str, where: str, path: str) -> FloatArray:
    try:
        v = np.array([float(x) for x in (text if text is not None else default).split()])
    except ValueError as exc:
        raise UrdfError(f"expected three numbers, got {text!r}", path, where) from exc
    if v.shape != (3,) or not np.all(np.isfinite(v)):
        raise UrdfError(f"expected three finite numbers, got {text!r}", path, where)
    return v


def _origin(el: ET.Element | None, where: str, path: str) -> pin.SE3:
    if el is None:
        return pin.SE3.Identity()
    xyz = _vec(el.get("xyz"), "0 0 0", where + " origin xyz", path)
    rpy = _vec(el.get("rpy"), "0 0 0", where + " origin rpy", path)
    return pin.SE3(pin.rpy.rpyToMatrix(rpy), xyz)


def _parse(
    path: Path,
) -> tuple[str, dict[str, _Link | None], dict[str, _Joint], dict[str, list[str]]]:
    spath = str(path)
    try:
        root = ET.parse(path).getroot()
    except FileNotFoundError as exc:
        raise UrdfError("file not found", spath) from exc
    except ET.ParseError as exc:
        raise UrdfError(f"malformed XML: {exc}", spath) from exc
    except OSError as exc:
        raise UrdfError(f"cannot read: {exc.strerror}", spath) from exc
    if root.tag != "robot":
        raise UrdfError(f"root element is <{root.tag}>, expected <robot>", spath)
    links: dict[str, _Link | None] = {}
    meshes: dict[str, list[str]] = {}
    for el in root.findall("link"):
        name = el.get("name", "")
        where = f"link '{name}'"
        inertial = el.find("inertial")
        meshes[name] = [m.get("filename", "") for m in el.iter("mesh")]
        if inertial is None:
            links[name] = None
            continue
        mass_el = inertial.find("mass")
        try:
            mass = float(mass_el.get("value", "nan")) if mass_el is not None else float("nan")
        except ValueError:
            mass = float("nan")
        if not (np.isfinite(mass) and mass > 0):
            raise UrdfError(
                f"<inertial><mass value> must be a positive number (kg), got "
                f"{None if mass_el is None else mass_el.get('value')!r}",
                spath,
                where,
            )
        o = _origin(inertial.find("origin"), where + " inertial", spath)
        ie = inertial.find("inertia")
        if ie is None:
            raise UrdfError("<inertial> has no <inertia>", spath, where)
        try:
            ixx, ixy, ixz, iyy, iyz, izz = (
                float(ie.get(k, "0")) for k in ("ixx", "ixy", "ixz", "iyy", "iyz", "izz")
            )
        except ValueError as exc:
            raise UrdfError(f"<inertia> has a non-numeric entry: {exc}", spath, where) from exc
        I = np.array([[ixx, ixy, ixz], [ixy, iyy, iyz], [ixz, iyz, izz]])
        if not np.all(np.isfinite(I)):
            raise UrdfError(
                f"<inertia> entries must be finite numbers (kg m^2), got {ie.attrib}", spath, where
            )
        if np.any(np.linalg.eigvalsh(I) < -1e-12):
            raise UrdfError("<inertia> is not positive semi-definite", spath, where)
        links[name] = _Link(mass, o.translation.copy(), o.rotation.copy(), I)
    joints: dict[str, _Joint] = {}
    for el in root.findall("joint"):
        name = el.get("name", "")
        where = f"joint '{name}'"
        parent, child = el.find("parent"), el.find("child")
        if parent is None or child is None:
            raise UrdfError("joint needs <parent link> and <child link>", spath, where)
        axis_el = el.find("axis")
        axis = _vec(
            None if axis_el is None else axis_el.get("xyz"), "1 0 0", where + " axis", spath
        )
        joints[name] = _Joint(
            name,
            el.get("type", ""),
            parent.get("link", ""),
            child.get("link", ""),
            _origin(el.find("origin"), where, spath),
            axis,
        )
    return root.get("name", path.stem), links, joints, meshes


@contextlib.contextmanager
def _captured_stderr() -> Iterator[Callable[[], list[str]]]:
    """Capture what C/C++ code writes to file descriptor 2 inside the block.

    Yields a function returning the captured lines (after the block). Where fd 2 cannot be
    redirected (no such descriptor), nothing is captured.
    """
    lines: list[str] = []
    try:
        saved = os.dup(2)
    except OSError:  # no fd 2: nothing to capture
        yield lambda: lines
        return
    try:
        tmp = tempfile.TemporaryFile(mode="w+b")
    except OSError:  # no temporary file (a full disk): the parser speaks for itself
        os.close(saved)
        yield lambda: lines
        return
    with tmp:
        with contextlib.suppress(Exception):
            sys.stderr.flush()
        os.dup2(tmp.fileno(), 2)
        try:
            yield lambda: lines
        finally:
            os.dup2(saved, 2)
            os.close(saved)
            tmp.seek(0)
            lines.extend(tmp.read().decode("utf-8", "replace").splitlines())


def payload_only_model(inertia: pin.Inertia, gravity: pin.Motion) -> pin.Model:
    """A free-flyer Pinocchio model of the payload alone (for the object wrench, eq. 20).

    Args:
        inertia: the payload's spatial inertia in its frame B (CG lever included).
        gravity: the gravity to use.
    """
    model = pin.Model()
    model.gravity = gravity
    jid = model.addJoint(0, pin.JointModelFreeFlyer(), pin.SE3.Identity(), "root")
    model.appendBodyToJoint(jid, inertia, pin.SE3.Identity())
    return model


@dataclass(frozen=True)
class DroneFrames:
    """Pinocchio frame ids and placements of one drone.

    Attributes:
        sensor_frame_id: id of ``drone_<i>_ft``.
        rotor_frame_ids: ids of ``drone_<i>_rotor_1..4``.
        jMs: placement of the sensor frame in the root joint frame (= payload frame B).
    """

    sensor_frame_id: int
    rotor_frame_ids: tuple[int, int, int, int]
    jMs: pin.SE3


class AssemblyModel:
    """A payload with rigidly mounted drones, loaded from a URDF that follows docs/urdf.md.

    Attributes:
        urdf_path: the file.
        name: the robot name.
        model: Pinocchio model of the whole rigid assembly (free-flyer root, ``nv == 6``).
        payload_model: Pinocchio model of the payload alone (for the object wrench, eq. 20).
        geometry: static geometry (pure numpy) for allocation and controllers.
        drone_frames: frame ids and placements per drone.
        drone_inertias: each drone's pin.Inertia at its sensor frame, in sensor axes.
    """

    def __init__(self, urdf_path: str | Path, gravity: float = 9.81) -> None:
        self.urdf_path = Path(urdf_path)
        spath = str(self.urdf_path)
        name, links, joints, meshes = _parse(self.urdf_path)
        self.name = name
        self.mesh_uris = meshes
        if "payload" not in links:
            raise UrdfError("no link named 'payload' (the root link of the assembly)", spath)
        payload_link = links["payload"]
        if payload_link is None:
            raise UrdfError(
                "the payload needs an <inertial> with a positive mass", spath, "link 'payload'"
            )
        eig = np.linalg.eigvalsh(payload_link.inertia)
        if not eig.min() > 1e-12 * max(1.0, float(eig.max())):
            raise UrdfError(
                "the payload's <inertia> must be positive definite (every principal moment > 0 "
                f"kg m^2; the controllers invert it), got principal moments {eig.tolist()}",
                spath,
                "link 'payload'",
            )
        child_joint = {j.child: j for j in joints.values()}
        if "payload" in child_joint:
            raise UrdfError(
                f"'payload' must be the root link, but joint '{child_joint['payload'].name}' "
                "has it as child",
                spath,
            )
        drone_names = sorted(
            (n for n in links if _DRONE_RE.match(n)), key=lambda s: int(s.split("_")[1])
        )
        if not drone_names:
            raise UrdfError(
                "no drone: expected links named drone_1, drone_2, ... (docs/urdf.md)", spath
            )
        expected = [f"drone_{i}" for i in range(1, len(drone_names) + 1)]
        if drone_names != expected:
            raise UrdfError(
                f"drones must be numbered 1..n without gaps, found {drone_names}", spath
            )
        for owner, uri_list in meshes.items():
            for uri in uri_list:
                if not uri.strip():
                    raise UrdfError(
                        '<mesh filename=""> names no file; give the mesh file, or drop the '
                        "<visual> or <collision> element",
                        spath,
                        f"link '{owner}'",
                    )
                if not resolve_mesh_uri(uri, self.urdf_path.parent).is_file():
                    raise UrdfError(
                        f"mesh {uri!r} not found (package:// URIs resolve against "
                        f"{package_dirs()}; relative paths against the URDF's folder)",
                        spath,
                        f"link '{owner}'",
                    )

        # --- Structure from the XML alone, before Pinocchio parses it (its parser refuses some
        # movable joints, e.g. a revolute without limits, with a message naming nothing).
        for dn in drone_names:
            mount = child_joint.get(dn)
            where = f"link '{dn}'"
            if mount is None or mount.parent != "payload":
                raise UrdfError("a drone must be attached to 'payload' by a joint", spath, where)
            if mount.name != f"{dn}_mount":
                raise UrdfError(
                    f"its joint to the payload must be named '{dn}_mount', found '{mount.name}'",
                    spath,
                    where,
                )
            if mount.type != "fixed":
                raise UrdfError(
                    f"mount joint type is '{mount.type}', expected 'fixed' "
                    "(drones are rigidly attached)",
                    spath,
                    f"joint '{mount.name}'",
                )
        for j in joints.values():
            if j.type != "fixed":
                raise UrdfError(
                    f"joint type is '{j.type}', expected 'fixed' "
                    "(the assembly must be one rigid body)",
                    spath,
                    f"joint '{j.name}'",
                )

        # --- Pinocchio model of the whole rigid assembly.
        failure: str | None = None
        with _captured_stderr() as said:
            try:
                self.model = pin.buildModelFromUrdf(spath, pin.JointModelFreeFlyer())
            except Exception as exc:  # pinocchio raises plain RuntimeError/ValueError
                failure = " ".join(str(exc).split())
        if failure is not None:
            # urdfdom writes its reason ("Error: ...") to the C stderr: put it in our one line
            reasons = [
                " ".join(line.split()).removeprefix("Error: ").strip()
                for line in said()
                if line.strip().startswith("Error:")
            ]
            detail = "; ".join(r for r in reasons if r) or failure
            raise UrdfError(f"Pinocchio could not load it: {detail}", spath) from None
        for line in said():  # anything else the parser said (warnings) still reaches the user
            print(line, file=sys.stderr)
        self.model.gravity = pin.Motion(np.array([0, 0, -gravity, 0, 0, 0]))
        self.data = self.model.createData()
        if self.model.nv != 6:
            movable = [j.name for j in joints.values() if j.type != "fixed"]
            raise UrdfError(
                "the assembly must be one rigid body (every joint fixed); "
                f"movable joints: {movable}",
                spath,
            )

        def frame_id(link: str) -> int:
            if not self.model.existFrame(link):
                raise UrdfError(f"link '{link}' is missing from the loaded model", spath)
            return int(self.model.getFrameId(link))

        drones: list[DroneGeometry] = []
        frames: list[DroneFrames] = []
        inertias: list[pin.Inertia] = []
        for dn in drone_names:
            mount = child_joint[dn]  # checked above: fixed, named drone_<i>_mount
            where = f"link '{dn}'"
            dl = links[dn]
            if dl is None:
                raise UrdfError("a drone needs an <inertial> with a positive mass", spath, where)
            sensor = f"{dn}_ft"
            sj = child_joint.get(sensor)
            if sensor not in links or sj is None or sj.parent != dn or sj.type != "fixed":
                raise UrdfError(
                    f"no F/T sensor: expected a link '{sensor}' fixed to '{dn}'", spath, where
                )
            rotor_joints = [child_joint.get(f"{dn}_rotor_{k}") for k in range(1, 5)]
            extra = [
                j.child
                for j in joints.values()
                if j.parent == dn
                and re.match(rf"^{dn}_rotor_(\d+)$", j.child)
                and j.child not in {f"{dn}_rotor_{k}" for k in range(1, 5)}
            ]
            found = [j.child for j in rotor_joints if j is not None and j.parent == dn]
            if len(found) != 4 or extra:
                raise UrdfError(
                    f"a drone needs exactly four rotors {dn}_rotor_1..4 fixed to it, found "
                    f"{sorted(found + extra)}",
                    spath,
                    where,
                )
            # Placements in the payload frame B from the XML tree (all fixed joints).
            bMd = mount.M
            dMs = sj.M
            bMs = bMd * dMs
            sMd = dMs.inverse()
            p_s_rotors, a_s_rotors, spins = [], [], []
            for rj in rotor_joints:
                assert rj is not None
                if rj.type != "fixed":
                    raise UrdfError("rotor joints must be fixed", spath, f"joint '{rj.name}'")
                sMr = sMd * rj.M
                p_s_rotors.append(sMr.translation.copy())
                a_s_rotors.append(sMr.rotation[:, 2].copy())
                az = float(rj.axis[2])
                if abs(abs(az) - np.linalg.norm(rj.axis)) > 1e-9 or az == 0:
                    raise UrdfError(
                        f"rotor spin axis must be '0 0 1' or '0 0 -1', got {rj.axis.tolist()}",
                        spath,
                        f"joint '{rj.name}'",
                    )
                spins.append(np.sign(az))
            # Drone inertia: about its CoM, expressed in sensor axes.
            sMc = sMd * pin.SE3(dl.R_com, dl.com)
            I_s = sMc.rotation @ dl.inertia @ sMc.rotation.T
            drones.append(
                DroneGeometry(
                    name=dn,
                    mass=dl.mass,
                    p_body_sensor=bMs.translation.copy(),
                    R_body_sensor=bMs.rotation.copy(),
                    p_sensor_com=sMc.translation.copy(),
                    inertia_sensor_com=I_s,
                    p_sensor_rotors=np.array(p_s_rotors),
                    axis_sensor_rotors=np.array(a_s_rotors),
                    rotor_spin=np.array(spins),
                )
            )
            inertias.append(pin.Inertia(dl.mass, sMc.translation.copy(), I_s))
            sid = frame_id(sensor)
            rids = tuple(frame_id(f"{dn}_rotor_{k}") for k in range(1, 5))
            jMs = self.model.frames[sid].placement
            if not np.allclose(jMs.homogeneous, bMs.homogeneous, atol=1e-9):
                raise UrdfError(
                    "sensor placement differs between Pinocchio and the XML", spath, where
                )
            frames.append(DroneFrames(sid, rids, jMs.copy()))  # type: ignore[arg-type]

        pl = payload_link
        I_cg = pl.R_com @ pl.inertia @ pl.R_com.T
        self.geometry = AssemblyGeometry(
            payload_mass=pl.mass,
            p_body_cg=pl.com,
            payload_inertia_cg=I_cg,
            drones=tuple(drones),
            gravity=gravity,
        )
        self.drone_frames = tuple(frames)
        self.drone_inertias = tuple(inertias)
        self.payload_inertia = pin.Inertia(pl.mass, pl.com.copy(), I_cg)
        self._check_mass_properties()
        self._check_grasp_rank()

        self.payload_model = payload_only_model(self.payload_inertia, self.model.gravity)
        self.payload_data = self.payload_model.createData()

    # ------------------------------------------------------------------ checks
    def _check_mass_properties(self) -> None:
        """The merged inertia Pinocchio built must equal payload + drones read from the XML."""
        total = pin.Inertia(self.payload_inertia)
        for fr, Y in zip(self.drone_frames, self.drone_inertias, strict=True):
            total += fr.jMs.act(Y)
        # Pinocchio also merges massless links; compare what it built with our sum.
        Yp = self.model.inertias[1]
        if not (
            abs(Yp.mass - total.mass) < 1e-9 * max(1.0, total.mass)
            and np.allclose(Yp.lever, total.lever, atol=1e-9)
            and np.allclose(Yp.inertia, total.inertia, atol=1e-9)
        ):
            raise UrdfError(
                "mass properties differ between Pinocchio's merged body and the links' sum "
                "(is every link of the assembly under 'payload'?)",
                str(self.urdf_path),
            )

    def _check_grasp_rank(self) -> None:
        from ct_pin.model.grasp import grasp_matrix

        W = grasp_matrix(self.geometry.d_body_cg_mounts)
        # Force-only rank: torques can always be produced by each drone, so what matters for the
        # paper's allocation is that the mounts span a plane (their forces make any moment).
        Wf = W[:, [6 * i + k for i in range(self.geometry.n) for k in range(3)]]
        if np.linalg.matrix_rank(Wf, tol=1e-6) < 6 and self.geometry.n >= 1:
            d = self.geometry.d_body_cg_mounts
            centred = d - d.mean(axis=0)
            if np.linalg.matrix_rank(centred, tol=1e-6) < 2:
                n = self.geometry.n
                pts = "; ".join(
                    " ".join(f"{x:.4g}" for x in dr.p_body_sensor) for dr in self.geometry.drones
                )
                raise UrdfError(
                    "all drone mounts lie on one line: the drones' forces cannot produce every "
                    "object moment (the grasp matrix's force part loses rank); expected at "
                    f"least three mounts not on a line, found ({pts}) m",
                    str(self.urdf_path),
                    "joints " + ", ".join(f"'drone_{i}_mount'" for i in range(1, n + 1)),
                )

    # ------------------------------------------------------------------ helpers
    @property
    def n(self) -> int:
        """Number of drones."""
        return self.geometry.n

    @property
    def total_mass(self) -> float:
        """Mass of the rigid assembly (kg), as Pinocchio merged it."""
        return float(self.model.inertias[1].mass)

    @property
    def assembly_com_body(self) -> FloatArray:
        """Centre of mass of the whole assembly in the payload frame B (m)."""
        return np.array(self.model.inertias[1].lever)
