"""Load a ct-pin assembly (URDF, xacro or MJCF) into Pinocchio; find payload, drones, rotors.

The convention (docs/urdf.md): a root link ``payload``; drone ``i`` is link ``drone_<i>``
attached to the payload by a fixed joint ``drone_<i>_mount``; its F/T sensor frame is link
``drone_<i>_ft`` (fixed to the drone) and its rotors are links ``drone_<i>_rotor_<k>``, k = 1..4,
fixed to the drone, each thrusting along its own +z with spin given by its joint's ``<axis>``.
Every other link fixed to the payload (directly or through other links) is part of the payload:
its mass properties are those of the whole rigid subtree. Likewise a drone is its link and
everything fixed below it.

Three file formats are read:

- **URDF** (``<robot>``): Pinocchio's URDF parser builds the model; this module reads the same
  file with ElementTree to recover what merging hides (each drone's own inertia, the spin
  directions) and checks both readings against each other.
- **xacro** (a file named ``*.xacro``): expanded by the ``xacro`` package with the scenario's
  ``urdf_args``, then read as a URDF.
- **MJCF** (``<mujoco>``): Pinocchio's MJCF parser builds the model and is the reading of the
  numbers (it computes inertias from geoms where a body has no ``<inertial>``); the file's
  structure (bodies, sites, joints) and the rotors' ``<motor>`` actuators (spin) are read here.

Pinocchio merges every fixed-joint link into the root body (``model.nv == 6``) and keeps them
as frames, each carrying its own inertia (``Frame.inertia``).
"""

from __future__ import annotations

import contextlib
import importlib.metadata
import io
import math
import os
import re
import sys
import tempfile
import threading
import xml.etree.ElementTree as ET
from collections.abc import Callable, Iterator, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Literal

import numpy as np
import pinocchio as pin

from ct_pin.errors import UrdfError
from ct_pin.model.geometry import AssemblyGeometry, DroneGeometry
from ct_pin.spatial import FloatArray

if TYPE_CHECKING:
    from ct_pin.config.scenario import Scenario

_DRONE_RE = re.compile(r"^drone_(\d+)$")
#: Names reserved for a drone's sensor and rotor frames: never part of the payload.
_DRONE_PART_RE = re.compile(r"^drone_\d+_(ft|rotor_\d+)$")
#: The one movable joint a payload may have: a prismatic rail carrying a moving mass (its child
#: link and everything fixed below it; docs/urdf.md, "A moving mass").
RAIL_JOINT = "payload_rail"
XACRO_NS = "http://www.ros.org/wiki/xacro"
#: A xacro argument's value as a scenario gives it (``urdf_args``); passed to xacro as text.
UrdfArg = str | float | int | bool
SourceFormat = Literal["urdf", "xacro", "mjcf"]
_XACRO_LOCK = threading.Lock()  # xacro keeps its state in module globals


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


def is_xacro(path: str | Path) -> bool:
    """Whether a model file goes through xacro: its name ends in ``.xacro``.

    Any other file is URDF or MJCF by its root element (``<robot>`` or ``<mujoco>``).
    """
    return Path(path).name.lower().endswith(".xacro")


# ---------------------------------------------------------------------------- the link tree
@dataclass(frozen=True)
class _Link:
    """A rigid part of the assembly: a URDF link, or an MJCF body or site.

    Attributes:
        name: its name (the Pinocchio frame's).
        element: how messages name it (``link 'ballast'``, ``site 'drone_1_rotor_1'``).
        inertia: its spatial inertia in its own frame (CoM lever, rotational inertia about
            the CoM in its axes; kg, m, kg m^2); None when massless.
    """

    name: str
    element: str
    inertia: pin.Inertia | None


@dataclass(frozen=True)
class _Joint:
    """A connection of a child link to its parent (a URDF joint, or MJCF nesting).

    Attributes:
        name: the URDF joint's name (MJCF: the child's name).
        element: how messages name it (``joint 'drone_1_mount'``, ``body 'drone_1'``).
        type: URDF joint type (``fixed``); MJCF nesting is always ``fixed``.
        parent: parent link.
        child: child link.
        M: placement of the child frame in the parent frame.
    """

    name: str
    element: str
    type: str
    parent: str
    child: str
    M: pin.SE3


@dataclass
class _Tree:
    """What a file says about the assembly's structure, before the common checks.

    Attributes:
        fmt: ``urdf`` (also after xacro) or ``mjcf``.
        name: the robot / model name.
        links: every link by name.
        parent_joint: the joint of each non-root link, by child name.
        spin_axes: the spin axis of each rotor by rotor link name, in the rotor frame, with
            the element that gives it (URDF: the rotor joint's ``<axis>``; MJCF: the sign of
            the rotor's ``<motor gear>`` torque).
    """

    fmt: Literal["urdf", "mjcf"]
    name: str
    links: dict[str, _Link]
    parent_joint: dict[str, _Joint]
    spin_axes: dict[str, tuple[FloatArray, str]]

    def children(self, link: str) -> list[str]:
        """Child links of ``link``, in file order.

        A joint to a link the file does not have is skipped here; Pinocchio's parser then
        refuses the file with its own words.
        """
        return [
            j.child
            for j in self.parent_joint.values()
            if j.parent == link and j.child in self.links
        ]

    def subtree(self, root: str, stop: Callable[[str], bool] = lambda _: False) -> list[str]:
        """``root`` and every link below it (depth first), not descending into ``stop`` links."""
        out, todo = [], [root]
        while todo:
            link = todo.pop(0)
            out.append(link)
            todo[:0] = [c for c in self.children(link) if not stop(c)]
        return out

    def placement(self, ancestor: str, link: str) -> pin.SE3:
        """Placement of ``link``'s frame in ``ancestor``'s (chain of fixed joints)."""
        M = pin.SE3.Identity()
        while link != ancestor:
            j = self.parent_joint[link]
            M = j.M * M
            link = j.parent
        return M

    def relative(self, frame: str, link: str) -> pin.SE3:
        """Placement of ``link``'s frame in ``frame``'s, both anywhere in the tree."""
        if frame == "payload":
            return self.placement("payload", link)
        return self.placement("payload", frame).inverse() * self.placement("payload", link)


def _vec(text: str | None, default: str, where: str, path: str, n: int = 3) -> FloatArray:
    try:
        v = np.array([float(x) for x in (text if text is not None else default).split()])
    except ValueError as exc:
        raise UrdfError(f"expected {n} numbers, got {text!r}", path, where) from exc
    if v.shape != (n,) or not np.all(np.isfinite(v)):
        raise UrdfError(f"expected {n} finite numbers, got {text!r}", path, where)
    return v


def _origin(el: ET.Element | None, where: str, path: str) -> pin.SE3:
    if el is None:
        return pin.SE3.Identity()
    xyz = _vec(el.get("xyz"), "0 0 0", where + " origin xyz", path)
    rpy = _vec(el.get("rpy"), "0 0 0", where + " origin rpy", path)
    return pin.SE3(pin.rpy.rpyToMatrix(rpy), xyz)


def _check_rotational_inertia(I: FloatArray, attrib: object, path: str, where: str) -> None:
    if not np.all(np.isfinite(I)):
        raise UrdfError(
            f"<inertia> entries must be finite numbers (kg m^2), got {attrib}", path, where
        )
    if np.any(np.linalg.eigvalsh(I) < -1e-12):
        raise UrdfError("<inertia> is not positive semi-definite", path, where)


# ---------------------------------------------------------------------------- reading files
def _read_bytes(path: Path) -> bytes:
    spath = str(path)
    try:
        return path.read_bytes()
    except FileNotFoundError as exc:
        raise UrdfError("file not found", spath) from exc
    except OSError as exc:
        raise UrdfError(f"cannot read: {exc.strerror}", spath) from exc


def _parse_xml(data: bytes | str, spath: str) -> ET.Element:
    try:
        return ET.fromstring(data)
    except ET.ParseError as exc:
        raise UrdfError(f"malformed XML: {exc}", spath) from exc


def _arg_text(value: UrdfArg) -> str:
    """A scenario value as xacro argument text (``true``/``false``, shortest float repr)."""
    if isinstance(value, bool):
        return "true" if value else "false"
    return value if isinstance(value, str) else repr(value)


_ARG_DECL_RE = re.compile(r"""<xacro:arg\s[^>]*?name\s*=\s*["']([^"']+)["']""")
_ARG_USE_RE = re.compile(r"\$\(arg\s+([^\s)]+)\s*\)")


def expand_xacro(path: str | Path, args: Mapping[str, UrdfArg] | None = None) -> str:
    """The URDF text of a xacro file, expanded by the ``xacro`` package.

    Args:
        path: the ``*.xacro`` file.
        args: values of its ``<xacro:arg>`` arguments (the scenario's ``urdf_args``); an
            argument the file neither declares nor uses is an error.

    Raises:
        UrdfError: xacro is not installed, the file does not expand (its message), or an
            argument is unknown.
    """
    p = Path(path)
    spath = str(p)
    _read_bytes(p)  # a missing or unreadable file: the same one line as a URDF's
    try:
        import xacro  # imported here: only a xacro model needs it
    except ImportError:  # pragma: no cover - a dependency of ct-pin
        raise UrdfError(
            "loading a .xacro file needs the xacro package (pip install xacro)", spath
        ) from None
    mappings = {str(k): _arg_text(v) for k, v in (args or {}).items()}
    said = io.StringIO()
    with _XACRO_LOCK, contextlib.redirect_stderr(said):
        try:
            doc = xacro.process_file(spath, mappings=dict(mappings))
            included = [str(f) for f in xacro.all_includes]
        except Exception as exc:  # xacro raises XacroException, XML and Python errors alike
            detail = " ".join(str(exc).split()) or type(exc).__name__
            raise UrdfError(f"xacro could not expand it: {detail}", spath) from None
    for line in said.getvalue().splitlines():  # xacro's warnings still reach the user
        print(line, file=sys.stderr)
    if mappings:
        known: set[str] = set()
        for f in [spath, *included]:
            with contextlib.suppress(OSError):
                text = Path(f).read_text(errors="replace")
                known |= set(_ARG_DECL_RE.findall(text)) | set(_ARG_USE_RE.findall(text))
        for key in mappings:
            if key not in known:
                raise UrdfError(
                    f"urdf_args gives {key!r}, but the file declares no such <xacro:arg> "
                    f"(its arguments: {', '.join(sorted(known)) or 'none'})",
                    spath,
                    f"xacro argument '{key}'",
                )
    return str(doc.toxml())


def _urdf_tree(root: ET.Element, spath: str) -> tuple[_Tree, dict[str, list[str]]]:
    """The link tree of a URDF document, and the mesh filenames of each link."""
    if root.tag != "robot":
        raise UrdfError(
            f"root element is <{root.tag}>, expected <robot> (URDF) or <mujoco> (MJCF)", spath
        )
    for el in root.iter():
        if isinstance(el.tag, str) and el.tag.startswith("{" + XACRO_NS + "}"):
            local = el.tag.split("}", 1)[1]
            raise UrdfError(
                f"<xacro:{local}> is a xacro element: name the file *.xacro (e.g. .urdf.xacro) "
                "so that ct-pin expands it with xacro",
                spath,
                f"element <xacro:{local}>" + (f" '{el.get('name')}'" if el.get("name") else ""),
            )
    links: dict[str, _Link] = {}
    meshes: dict[str, list[str]] = {}
    for el in root.findall("link"):
        name = el.get("name", "")
        where = f"link '{name}'"
        meshes[name] = [m.get("filename", "") for m in el.iter("mesh")]
        inertial = el.find("inertial")
        if inertial is None:
            links[name] = _Link(name, where, None)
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
        _check_rotational_inertia(I, ie.attrib, spath, where)
        R = o.rotation
        links[name] = _Link(name, where, pin.Inertia(mass, o.translation.copy(), R @ I @ R.T))
    parent_joint: dict[str, _Joint] = {}
    spin_axes: dict[str, tuple[FloatArray, str]] = {}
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
        j = _Joint(
            name,
            where,
            el.get("type", ""),
            parent.get("link", ""),
            child.get("link", ""),
            _origin(el.find("origin"), where, spath),
        )
        parent_joint[j.child] = j
        spin_axes[j.child] = (axis, where)
    return _Tree("urdf", root.get("name", Path(spath).stem), links, parent_joint, spin_axes), meshes


_MJCF_NO_JOINT = (
    "the assembly must be one rigid body: only the payload carries a joint (its <freejoint/>)"
)


@dataclass(frozen=True)
class _MjcfStructure:
    """What an MJCF file says before Pinocchio reads the numbers.

    Attributes:
        name: the model name.
        frames: ``(name, kind, parent body)`` of every named body (kind ``body``) and site
            (kind ``site``) below the payload, in file order.
        spin_axes: each motor-driven site's spin axis in its frame, with the motor's element.
        mesh_files: the mesh files the bodies' geoms use, with the owning body's element.
    """

    name: str
    frames: tuple[tuple[str, str, str], ...]
    spin_axes: dict[str, tuple[FloatArray, str]]
    mesh_files: tuple[tuple[str, str, str], ...]  # (file attribute, resolved path, element)


def _mjcf_structure(root: ET.Element, path: Path) -> _MjcfStructure:
    """Read an MJCF document's bodies, sites, joints, motors and meshes (no numbers).

    Raises:
        UrdfError: naming the element and the rule it breaks.
    """
    spath = str(path)
    for el in root.iter("include"):
        raise UrdfError(
            "<include> is not read by ct-pin: put the included elements in the file itself",
            spath,
            f"include '{el.get('file', '')}'",
        )
    top = [b for wb in root.findall("worldbody") for b in wb.findall("body")]
    names = [b.get("name", "") for b in top]
    if names != ["payload"]:
        raise UrdfError(
            "<worldbody> must hold exactly one body, named 'payload' (the drones and every "
            f"other part of the assembly nest inside it), found {names}",
            spath,
            "worldbody",
        )
    payload = top[0]
    free = [
        j
        for j in payload
        if j.tag == "freejoint" or (j.tag == "joint" and j.get("type", "hinge") == "free")
    ]
    if len(free) != 1:
        raise UrdfError(
            "the payload body needs one <freejoint/> (without it MuJoCo welds it to the world)",
            spath,
            "body 'payload'",
        )
    frames: list[tuple[str, str, str]] = []
    uses: dict[str, str] = {}  # mesh asset name -> element of the first body whose geom uses it
    seen: dict[str, str] = {"payload": "body 'payload'"}

    def walk(body: ET.Element, name: str) -> None:
        where = f"body '{name}'"
        for el in body:
            if el.tag in ("joint", "freejoint") and el is not free[0]:
                raise UrdfError(
                    _MJCF_NO_JOINT, spath, f"<{el.tag}> '{el.get('name', '')}' in {where}"
                )
            if el.tag in ("frame", "replicate", "attach"):
                raise UrdfError(
                    f"<{el.tag}> is not read by Pinocchio's MJCF parser: write the bodies and "
                    "sites out",
                    spath,
                    f"<{el.tag}> in {where}",
                )
            if el.tag == "geom" and el.get("mesh"):
                uses.setdefault(str(el.get("mesh")), where)
            if el.tag not in ("body", "site"):
                continue
            child = el.get("name", "")
            if not child:
                if el.tag == "site":
                    continue  # an unnamed site is no frame of the convention and has no mass
                raise UrdfError(
                    "every body of the assembly needs a name (its Pinocchio frame)",
                    spath,
                    f"unnamed <body> in {where}",
                )
            kind = el.tag
            if child in seen:
                raise UrdfError(
                    f"the name is also that of {seen[child]}: bodies and sites need distinct "
                    "names (each is one Pinocchio frame)",
                    spath,
                    f"{kind} '{child}'",
                )
            seen[child] = f"{kind} '{child}'"
            frames.append((child, kind, name))
            if kind == "body":
                walk(el, child)

    walk(payload, "payload")

    spin_axes: dict[str, tuple[FloatArray, str]] = {}
    for act in root.iter("actuator"):
        for m in act:
            site = m.get("site")
            if not site:
                continue
            where = f"<{m.tag}> of site '{site}'"
            if m.get("gear") is None:
                raise UrdfError(
                    "give the gear explicitly, '0 0 1 0 0 G': thrust along the site's +z, G the "
                    "drag torque per newton (its sign gives the spin direction)",
                    spath,
                    where,
                )
            g = _vec(m.get("gear"), "", where + " gear", spath, 6)
            scale = float(np.abs(g[:5]).max(initial=0.0))
            if not (g[2] > 0 and abs(g[0]) + abs(g[1]) <= 1e-12 * g[2]) or abs(g[3]) + abs(
                g[4]
            ) > 1e-12 * max(scale, 1.0):
                raise UrdfError(
                    f"a rotor's gear must be '0 0 1 0 0 G' (thrust along the site's +z, drag "
                    f"torque about it), got {m.get('gear')!r}",
                    spath,
                    where,
                )
            if g[5] == 0:
                raise UrdfError(
                    "the gear's sixth entry G (drag torque about +z per newton) gives the spin "
                    "direction and must not be 0: G < 0 for a rotor spinning about +z (URDF "
                    "axis '0 0 1'), G > 0 about -z",
                    spath,
                    where,
                )
            # The drag torque on the airframe opposes the spin: G < 0 means spin about +z.
            spin_axes[site] = (np.array([0.0, 0.0, -math.copysign(1.0, float(g[5]))]), where)

    compiler = root.find("compiler")
    base = path.parent
    if compiler is not None:
        d = compiler.get("meshdir") or compiler.get("assetdir")
        if d:
            base = Path(d) if Path(d).is_absolute() else base / d
    mesh_files: list[tuple[str, str, str]] = []
    for asset in root.iter("asset"):
        for m in asset.iter("mesh"):
            if m.get("file") is None:
                continue  # a mesh given by its vertices in the file
            name = m.get("name") or Path(str(m.get("file"))).stem
            owner = uses.get(name, f"mesh '{name}'")
            f = str(m.get("file"))
            mesh_files.append((f, str(base / f) if f.strip() else "", owner))
    return _MjcfStructure(root.get("model", path.stem), tuple(frames), spin_axes, tuple(mesh_files))


def _mjcf_tree(model: pin.Model, st: _MjcfStructure, spath: str) -> _Tree:
    """The link tree of an MJCF model: structure from the file, numbers from Pinocchio."""

    def frame(name: str, kind: str) -> pin.Frame:
        ftype = pin.FrameType.BODY if kind == "body" else pin.FrameType.OP_FRAME
        if not model.existFrame(name, ftype):
            raise UrdfError(
                "is missing from the model Pinocchio's MJCF parser built", spath, f"{kind} '{name}'"
            )
        return model.frames[model.getFrameId(name, ftype)]

    root_frame = frame("payload", "body")
    if not root_frame.placement.isIdentity(1e-12):
        raise UrdfError(
            "the <freejoint/> must sit at the payload body's origin (frame B)",
            spath,
            "body 'payload'",
        )
    bM: dict[str, pin.SE3] = {"payload": pin.SE3.Identity()}
    links: dict[str, _Link] = {}
    parent_joint: dict[str, _Joint] = {}
    placed = pin.Inertia.Zero()
    for name, kind, parent in st.frames:
        where = f"{kind} '{name}'"
        f = frame(name, kind)
        bM[name] = f.placement.copy()
        Y: pin.Inertia | None = None
        if kind == "body":
            fixed = model.frames[f.parentFrame]
            if fixed.type == pin.FrameType.FIXED_JOINT and fixed.inertia.mass > 0:
                Y = pin.Inertia(fixed.inertia)
                placed += fixed.placement.act(Y)
        links[name] = _Link(name, where, Y)
        parent_joint[name] = _Joint(
            name, where, "fixed", parent, name, bM[parent].inverse() * bM[name]
        )
    merged = model.inertias[1]
    own = merged - placed  # the payload body's own share of the merged root body
    tol = 1e-12 * max(1.0, merged.mass)
    links["payload"] = _Link(
        "payload", "body 'payload'", pin.Inertia(own) if own.mass > tol else None
    )
    return _Tree("mjcf", st.name, links, parent_joint, dict(st.spin_axes))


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


def _pinocchio(build: Callable[[], pin.Model], spath: str) -> pin.Model:
    """Run one of Pinocchio's parsers; its failure (and what it wrote to fd 2) as one line."""
    failure: str | None = None
    model: pin.Model | None = None
    with _captured_stderr() as said:
        try:
            model = build()
        except Exception as exc:  # pinocchio raises plain RuntimeError/ValueError
            failure = " ".join(str(exc).split())
    if failure is not None or model is None:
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
    return model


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


def _merged(tree: _Tree, frame: str, links: list[str]) -> pin.Inertia | None:
    """The spatial inertia of ``links`` (kg, m, kg m^2) in ``frame``, in list order; None: 0 kg.

    The first massive link starts the sum, so that a single link's inertia comes out exactly as
    written (no ``0 + m c / m`` round-off).
    """
    total: pin.Inertia | None = None
    for name in links:
        Y = tree.links[name].inertia
        if Y is None:
            continue
        Y_f = tree.relative(frame, name).act(Y)
        total = Y_f if total is None else total + Y_f
    return total


@dataclass(frozen=True)
class Rail:
    """A payload's moving mass: a body on the prismatic joint :data:`RAIL_JOINT`.

    The rail coordinate ``s`` (m) is the mass's displacement along the rail axis from where the
    file places it (``s = 0``: the joint's ``<origin>``, the position the rigid
    :attr:`AssemblyModel.model` and the geometry freeze it in).

    Attributes:
        joint: the joint's name.
        child: the moving mass's link (with everything fixed below it).
        model: Pinocchio model of the assembly with the rail free: free-flyer root and the
            prismatic joint (``nv == 7``, ``nq == 8``; ``q[7]`` is ``s``). The plant's.
        axis_body: the rail's unit axis in the payload frame B.
        lower: the joint's lower limit (m), from its ``<limit>``.
        upper: its upper limit (m).
        mass: the moving mass (kg).
        p_body_mass: the moving mass's CoM in B at ``s = 0`` (m).
        rigid_inertia: spatial inertia of the payload without the moving mass, in B.
        mass_inertia: spatial inertia of the moving mass at ``s = 0``, in B.
    """

    joint: str
    child: str
    model: pin.Model
    axis_body: FloatArray
    lower: float
    upper: float
    mass: float
    p_body_mass: FloatArray
    rigid_inertia: pin.Inertia
    mass_inertia: pin.Inertia

    def payload_inertia(self, s: float) -> pin.Inertia:
        """The whole payload's spatial inertia in B with the mass at rail position ``s`` (m)."""
        moved = pin.SE3(np.eye(3), s * self.axis_body).act(self.mass_inertia)
        return self.rigid_inertia + moved

    def payload_cg(self, s: float) -> FloatArray:
        """The whole payload's CG in B (m) with the mass at ``s`` (m): the true r_G, (3,)."""
        m_r, m_m = float(self.rigid_inertia.mass), self.mass
        p_m = self.p_body_mass + s * self.axis_body
        return (m_r * np.asarray(self.rigid_inertia.lever) + m_m * p_m) / (m_r + m_m)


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
    """A payload with rigidly mounted drones, loaded from a file that follows docs/urdf.md.

    Args:
        urdf_path: the URDF (``<robot>``), xacro (``*.xacro``) or MJCF (``<mujoco>``) file.
        gravity: g (m/s^2).
        urdf_args: a xacro file's arguments (the scenario's ``urdf_args``); an error for any
            other file.

    Attributes:
        urdf_path: the file.
        source_format: ``urdf``, ``xacro`` or ``mjcf``.
        name: the robot name.
        model: Pinocchio model of the whole rigid assembly (free-flyer root, ``nv == 6``); with
            a rail, the assembly with the moving mass frozen at ``s = 0``.
        rail: the moving mass (:class:`Rail`, with the plant's 7-DoF model), or None for a
            rigid payload.
        payload_model: Pinocchio model of the payload alone (for the object wrench, eq. 20).
        geometry: static geometry (pure numpy) for allocation and controllers.
        drone_frames: frame ids and placements per drone.
        drone_inertias: each drone's pin.Inertia at its sensor frame, in sensor axes.
        payload_links: the links (MJCF: bodies and sites) that make up the payload, the root
            ``payload`` first.
        drone_links: the links of each drone (its link, sensor, rotors and anything fixed
            below it).
        mesh_uris: mesh filenames by link (URDF, xacro) or body (MJCF), as written.
    """

    def __init__(
        self,
        urdf_path: str | Path,
        gravity: float = 9.81,
        *,
        urdf_args: Mapping[str, UrdfArg] | None = None,
    ) -> None:
        self.urdf_path = Path(urdf_path)
        spath = str(self.urdf_path)
        self.urdf_args = dict(urdf_args or {})
        self._urdf_root: ET.Element | None = None
        self.rail_joint: _Joint | None = None
        self.rail_links: tuple[str, ...] = ()
        self.rail: Rail | None = None
        full: pin.Model | None = None
        xacro_file = is_xacro(self.urdf_path)
        if self.urdf_args and not xacro_file:
            raise UrdfError(
                "urdf_args are xacro arguments: they apply to a *.xacro file only",
                spath,
                "urdf_args",
            )
        if xacro_file:
            text = expand_xacro(self.urdf_path, self.urdf_args)
            root = _parse_xml(text, spath)
            self.source_format: SourceFormat = "xacro"
        else:
            root = _parse_xml(_read_bytes(self.urdf_path), spath)
            self.source_format = "mjcf" if root.tag == "mujoco" else "urdf"

        self.mesh_uris: dict[str, list[str]] = {}
        if self.source_format == "mjcf":
            st = _mjcf_structure(root, self.urdf_path)
            for uri, resolved, owner in st.mesh_files:
                self.mesh_uris.setdefault(owner, []).append(uri)
                self._check_mesh(uri, Path(resolved) if resolved else None, owner)
            model = _pinocchio(lambda: pin.buildModelFromMJCF(spath), spath)
            if model.njoints != 2 or model.nv != 6:
                raise UrdfError(
                    f"expected one free-flyer joint (the payload's), Pinocchio built "
                    f"{[model.names[i] for i in range(1, model.njoints)]}",
                    spath,
                )
            # B is the payload body; where it starts is the scenario's initial_state.
            model.jointPlacements[1] = pin.SE3.Identity()
            tree = _mjcf_tree(model, st, spath)
            self._check_tree(tree)
        else:
            tree, meshes = _urdf_tree(root, spath)
            self._urdf_root = root
            self.mesh_uris = meshes
            self._check_tree(tree)  # from the XML alone, before Pinocchio parses it
            for owner, uri_list in meshes.items():
                for uri in uri_list:
                    found = resolve_mesh_uri(uri, self.urdf_path.parent) if uri.strip() else None
                    self._check_mesh(uri, found, f"link '{owner}'")
            if self.source_format == "xacro":
                xml = text
                model = _pinocchio(
                    lambda: pin.buildModelFromXML(xml, pin.JointModelFreeFlyer()), spath
                )
            else:
                model = _pinocchio(
                    lambda: pin.buildModelFromUrdf(spath, pin.JointModelFreeFlyer()), spath
                )
            if model.nv != 6 + (self.rail_joint is not None):
                raise UrdfError("the assembly must be one rigid body (every joint fixed)", spath)
            if self.rail_joint is not None:  # the plant's model; the rest sees s = 0, frozen
                full = model
                jid = full.getJointId(RAIL_JOINT)
                model = pin.buildReducedModel(full, [jid], pin.neutral(full))
        self.name = tree.name
        self.model = model
        self.model.gravity = pin.Motion(np.array([0, 0, -gravity, 0, 0, 0]))
        self.data = self.model.createData()
        self._assemble(tree, gravity)
        if full is not None:
            full.gravity = self.model.gravity
            self.rail = self._rail(tree, full)

    @classmethod
    def from_scenario(cls, sc: Scenario) -> AssemblyModel:
        """The assembly a scenario flies: its ``urdf`` with its ``urdf_args``."""
        return cls(sc.urdf_path, urdf_args=sc.urdf_args)

    # ------------------------------------------------------------------ loading
    def _check_mesh(self, uri: str, resolved: Path | None, owner: str) -> None:
        spath = str(self.urdf_path)
        if not uri.strip() or resolved is None:
            tag = '<mesh file="">' if self.source_format == "mjcf" else '<mesh filename="">'
            raise UrdfError(
                f"{tag} names no file; give the mesh file, or drop the element that uses it",
                spath,
                owner,
            )
        if not resolved.is_file():
            rule = (
                "MJCF mesh files resolve against <compiler meshdir> or the file's folder"
                if self.source_format == "mjcf"
                else f"package:// URIs resolve against {package_dirs()}; relative paths "
                "against the URDF's folder"
            )
            raise UrdfError(f"mesh {uri!r} not found ({rule})", spath, owner)

    def _check_tree(self, tree: _Tree) -> None:
        """The convention's rules on the link tree (names, attachments, joints, rotors).

        Sets ``drone_names``, ``payload_links`` and ``drone_links``.
        """
        spath = str(self.urdf_path)
        urdf = tree.fmt == "urdf"
        links, parent_joint = tree.links, tree.parent_joint
        if "payload" not in links:
            raise UrdfError("no link named 'payload' (the root link of the assembly)", spath)
        if "payload" in parent_joint:
            raise UrdfError(
                f"'payload' must be the root link, but joint '{parent_joint['payload'].name}' "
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
        if urdf:  # MJCF nesting has no joints to name, and _mjcf_structure refused any joint
            for dn in drone_names:
                mount = parent_joint.get(dn)
                if mount is None:
                    raise UrdfError(
                        "a drone must be attached to 'payload' by a joint", spath, f"link '{dn}'"
                    )
                if mount.name != f"{dn}_mount":
                    raise UrdfError(
                        f"its joint to the payload must be named '{dn}_mount', found "
                        f"'{mount.name}'",
                        spath,
                        f"link '{dn}'",
                    )
                if mount.type != "fixed":
                    raise UrdfError(
                        f"mount joint type is '{mount.type}', expected 'fixed' "
                        "(drones are rigidly attached)",
                        spath,
                        mount.element,
                    )
            rails: list[_Joint] = []
            for j in parent_joint.values():
                if j.type == "fixed":
                    continue
                if j.name != RAIL_JOINT or j.type != "prismatic" or rails:
                    raise UrdfError(
                        f"joint type is '{j.type}', expected 'fixed': the assembly is one rigid "
                        f"body, but for at most one prismatic joint named '{RAIL_JOINT}' (a "
                        "moving mass on a rail, docs/urdf.md)",
                        spath,
                        j.element,
                    )
                rails.append(j)
            self.rail_joint = rails[0] if rails else None

        # The payload: every link reached from 'payload' without entering a drone.
        payload_links = tree.subtree("payload", stop=lambda c: bool(_DRONE_RE.match(c)))
        in_payload = set(payload_links)
        rail = self.rail_joint if urdf else None
        rail_links: list[str] = []
        if rail is not None:  # the moving mass: the rail's child and everything fixed below it
            if rail.parent not in in_payload:
                raise UrdfError(
                    f"the rail's parent '{rail.parent}' is not part of the payload: the rail "
                    "must hang on 'payload' or a link fixed to it (docs/urdf.md)",
                    spath,
                    rail.element,
                )
            rail_links = tree.subtree(rail.child)
            if not any(tree.links[name].inertia is not None for name in rail_links):
                raise UrdfError(
                    f"the moving mass '{rail.child}' needs an <inertial> with a positive mass",
                    spath,
                    rail.element,
                )
        on_rail = set(rail_links)
        for name in payload_links:
            if _DRONE_PART_RE.match(name):
                j = parent_joint[name]
                raise UrdfError(
                    f"a drone's sensor or rotor frame must be fixed to its drone "
                    f"'{name.split('_')[0]}_{name.split('_')[1]}', but its parent is "
                    f"'{j.parent}', part of the payload",
                    spath,
                    links[name].element,
                )
        drone_links: list[list[str]] = []
        for dn in drone_names:
            mount = parent_joint.get(dn)
            if mount is not None and mount.parent in on_rail:
                raise UrdfError(
                    f"a drone must be mounted on the rigid part of the payload, not on the "
                    f"moving mass below joint '{RAIL_JOINT}' (found parent '{mount.parent}')",
                    spath,
                    links[dn].element,
                )
            if mount is None or mount.parent not in in_payload:
                owner = "no parent" if mount is None else f"parent '{mount.parent}'"
                raise UrdfError(
                    "a drone must be attached to 'payload' (or a link fixed to it) by a joint, "
                    f"not to another drone; found {owner}",
                    spath,
                    links[dn].element,
                )
            sub = tree.subtree(dn)
            drone_links.append(sub)
            where = links[dn].element
            sensor = f"{dn}_ft"
            sj = parent_joint.get(sensor)
            if sensor not in links or sj is None or sj.parent != dn:
                raise UrdfError(
                    f"no F/T sensor: expected a link '{sensor}' fixed to '{dn}'"
                    + ("" if urdf else " (a <site> or <body> directly in it)"),
                    spath,
                    where,
                )
            rotor_names = {f"{dn}_rotor_{k}" for k in range(1, 5)}
            found = [c for c in tree.children(dn) if c in rotor_names]
            extra = [
                c
                for c in tree.children(dn)
                if re.match(rf"^{dn}_rotor_(\d+)$", c) and c not in rotor_names
            ]
            if len(found) != 4 or extra:
                raise UrdfError(
                    f"a drone needs exactly four rotors {dn}_rotor_1..4 fixed to it, found "
                    f"{sorted(found + extra)}",
                    spath,
                    where,
                )
            for k in range(1, 5):
                rotor = f"{dn}_rotor_{k}"
                if rotor not in tree.spin_axes:
                    raise UrdfError(
                        "a rotor needs a <motor site=...> actuator whose gear gives its spin "
                        "direction (docs/urdf.md)",
                        spath,
                        links[rotor].element,
                    )
                axis, axis_where = tree.spin_axes[rotor]
                az = float(axis[2])
                if abs(abs(az) - np.linalg.norm(axis)) > 1e-9 or az == 0:
                    raise UrdfError(
                        f"rotor spin axis must be '0 0 1' or '0 0 -1', got {axis.tolist()}",
                        spath,
                        axis_where,
                    )
        self.drone_names = drone_names
        self.payload_links = tuple(payload_links)
        self.rail_links = tuple(rail_links)
        self.drone_links = tuple(tuple(s) for s in drone_links)
        self._payload_inertia(tree)  # before Pinocchio parses a URDF: its own words stay out

    def _payload_inertia(self, tree: _Tree) -> pin.Inertia:
        """The merged payload's spatial inertia in B; refused without mass or if singular."""
        spath = str(self.urdf_path)
        payload = _merged(tree, "payload", list(self.payload_links))
        # The checks are on the rigid part (the payload without a moving mass): it alone must
        # carry the mass and a positive definite inertia (the composite then does too).
        rigid_links = [x for x in self.payload_links if x not in self.rail_links]
        rigid = _merged(tree, "payload", rigid_links) if self.rail_links else payload
        others = len(rigid_links) - 1
        what = (
            "the payload"
            + (f" (link 'payload' and the {others} links fixed to it)" * bool(others))
            + (" without its moving mass" if self.rail_links else "")
        )
        if rigid is None or payload is None:
            raise UrdfError(
                f"{what} needs a positive mass: give it an <inertial>", spath, "link 'payload'"
            )
        eig = np.linalg.eigvalsh(rigid.inertia)
        if not eig.min() > 1e-12 * max(1.0, float(eig.max())):
            raise UrdfError(
                f"the inertia of {what} must be positive definite (every principal moment > 0 "
                f"kg m^2; the controllers invert it), got principal moments {eig.tolist()}",
                spath,
                "link 'payload'",
            )
        return payload

    def _assemble(self, tree: _Tree, gravity: float) -> None:
        """Geometry, frames and inertias from the checked tree; cross-checks with Pinocchio."""
        spath = str(self.urdf_path)

        def frame_id(link: str) -> int:
            ftype = (
                pin.FrameType.OP_FRAME if tree.links[link].element.startswith("site")
                else pin.FrameType.BODY
            )  # fmt: skip
            if not self.model.existFrame(link, ftype):
                raise UrdfError(f"link '{link}' is missing from the loaded model", spath)
            return int(self.model.getFrameId(link, ftype))

        payload = self._payload_inertia(tree)

        drones: list[DroneGeometry] = []
        frames: list[DroneFrames] = []
        inertias: list[pin.Inertia] = []
        for dn, sub in zip(self.drone_names, self.drone_links, strict=True):
            where = tree.links[dn].element
            sensor = f"{dn}_ft"
            bMs = tree.placement("payload", sensor)
            dMs = tree.placement(dn, sensor)
            Y_s = _merged(tree, sensor, list(sub))
            if Y_s is None:
                raise UrdfError("a drone needs an <inertial> with a positive mass", spath, where)
            sMd = dMs.inverse()
            p_s_rotors, a_s_rotors, spins = [], [], []
            for k in range(1, 5):
                rotor = f"{dn}_rotor_{k}"
                sMr = sMd * tree.placement(dn, rotor)
                p_s_rotors.append(sMr.translation.copy())
                a_s_rotors.append(sMr.rotation[:, 2].copy())
                spins.append(np.sign(float(tree.spin_axes[rotor][0][2])))
            drones.append(
                DroneGeometry(
                    name=dn,
                    mass=float(Y_s.mass),
                    p_body_sensor=bMs.translation.copy(),
                    R_body_sensor=bMs.rotation.copy(),
                    p_sensor_com=np.array(Y_s.lever),
                    inertia_sensor_com=np.array(Y_s.inertia),
                    p_sensor_rotors=np.array(p_s_rotors),
                    axis_sensor_rotors=np.array(a_s_rotors),
                    rotor_spin=np.array(spins),
                )
            )
            inertias.append(pin.Inertia(Y_s))
            sid = frame_id(sensor)
            rids = tuple(frame_id(f"{dn}_rotor_{k}") for k in range(1, 5))
            jMs = self.model.frames[sid].placement
            if not np.allclose(jMs.homogeneous, bMs.homogeneous, atol=1e-9):
                raise UrdfError(
                    "sensor placement differs between Pinocchio and the XML", spath, where
                )
            frames.append(DroneFrames(sid, rids, jMs.copy()))  # type: ignore[arg-type]

        self.geometry = AssemblyGeometry(
            payload_mass=float(payload.mass),
            p_body_cg=np.array(payload.lever),
            payload_inertia_cg=np.array(payload.inertia),
            drones=tuple(drones),
            gravity=gravity,
        )
        self.drone_frames = tuple(frames)
        self.drone_inertias = tuple(inertias)
        self.payload_inertia = pin.Inertia(payload)
        self._check_mass_properties()
        self._check_grasp_rank()

        self.payload_model = payload_only_model(self.payload_inertia, self.model.gravity)
        self.payload_data = self.payload_model.createData()

    def _rail(self, tree: _Tree, full: pin.Model) -> Rail:
        """The moving mass, from the XML and the 7-DoF model; both readings must agree."""
        spath = str(self.urdf_path)
        j = self.rail_joint
        assert j is not None
        jid = full.getJointId(j.name)
        if full.parents[jid] != 1:
            raise UrdfError(
                "the rail must be the only joint between the payload and the moving mass",
                spath,
                j.element,
            )
        data = full.createData()
        q = pin.neutral(full)
        pin.forwardKinematics(full, data, q)
        at0 = data.oMi[jid].copy()
        q[7] = 1.0
        pin.forwardKinematics(full, data, q)
        axis = data.oMi[jid].translation - at0.translation  # the joint frame moves along it
        moving = at0.act(full.inertias[jid])
        rigid = _merged(
            tree, "payload", [x for x in self.payload_links if x not in self.rail_links]
        )
        assert rigid is not None  # _payload_inertia refused a rigid part without mass
        whole = rigid + moving
        if not (
            abs(whole.mass - self.payload_inertia.mass) < 1e-9 * max(1.0, whole.mass)
            and np.allclose(whole.lever, self.payload_inertia.lever, atol=1e-9)
            and np.allclose(whole.inertia, self.payload_inertia.inertia, atol=1e-9)
        ):
            raise UrdfError(
                "the moving mass Pinocchio built differs from the links below the rail in the "
                "XML: is everything below the rail fixed to its child link?",
                spath,
                j.element,
            )
        return Rail(
            joint=j.name,
            child=j.child,
            model=full,
            axis_body=axis / np.linalg.norm(axis),
            lower=float(full.lowerPositionLimit[7]),
            upper=float(full.upperPositionLimit[7]),
            mass=float(moving.mass),
            p_body_mass=np.array(moving.lever),
            rigid_inertia=rigid,
            mass_inertia=moving,
        )

    # ------------------------------------------------------------------ checks
    def _check_mass_properties(self) -> None:
        """The merged inertia Pinocchio built must equal payload + drones read from the file."""
        total = pin.Inertia(self.payload_inertia)
        for fr, Y in zip(self.drone_frames, self.drone_inertias, strict=True):
            total += fr.jMs.act(Y)
        Yp = self.model.inertias[1]
        if not (
            abs(Yp.mass - total.mass) < 1e-9 * max(1.0, total.mass)
            and np.allclose(Yp.lever, total.lever, atol=1e-9)
            and np.allclose(Yp.inertia, total.inertia, atol=1e-9)
        ):
            raise UrdfError(
                "mass properties differ between Pinocchio's merged body "
                f"({Yp.mass:.6g} kg, CoM {np.round(Yp.lever, 6).tolist()} m) and the sum of "
                f"the payload's and drones' links ({total.mass:.6g} kg, CoM "
                f"{np.round(total.lever, 6).tolist()} m): is every link of the assembly "
                "fixed below 'payload'?",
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

    # ------------------------------------------------------------------ drawing
    def visual_model(self) -> pin.GeometryModel:
        """The visuals of every link (payload links, drones) as a Pinocchio GeometryModel.

        Placed on the frames of :attr:`model` (root joint at B). URDF and xacro meshes are
        resolved the way the load checked them (``package://``, relative to the file's folder).
        """
        vis = pin.GeometryType.VISUAL
        if self.source_format == "mjcf":
            return pin.buildGeomFromMJCF(self.model, str(self.urdf_path), vis)
        assert self._urdf_root is not None
        root = ET.fromstring(ET.tostring(self._urdf_root))  # a copy to rewrite
        for m in root.iter("mesh"):
            m.set("filename", str(resolve_mesh_uri(m.get("filename", ""), self.urdf_path.parent)))
        text = ET.tostring(root, encoding="unicode")
        return pin.buildGeomFromUrdfString(self.model, text, vis, package_dirs=package_dirs())
