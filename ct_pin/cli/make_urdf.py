r"""``ct-pin make-urdf``: write a URDF that follows docs/urdf.md from a small shape description.

Examples::

    ct-pin make-urdf --preset rectangle --size 0.6 0.4 --mass 0.5 --cg 0.05 0.02 0 \
        --mounts vertices --out urdf/rect.urdf
    ct-pin make-urdf --preset polygon --sides 5 --radius 0.3 --mass 0.4 --out urdf/penta.urdf
    ct-pin make-urdf --preset L --size 0.6 0.6 --leg-width 0.2 --mass 0.2 \
        --point-mass 0.1 0.55 0.1 0 --mount 0,0 --mount 0.2,0 --mount 0.2,0.6 --mount 0,0.6 \
        --out urdf/l.urdf
    ct-pin make-urdf --preset box --size 0.4 0.4 --height 0.2 --mass 0.3 --out urdf/box.urdf
    ct-pin make-urdf --preset rectangle --size 0.6 0.4 --mass 0.3 --ballast 0.15 0.12 0.06 -0.02 \
        --out urdf/plate_ballast.urdf
    ct-pin make-urdf --vertices 0,0 0.5,0 0.4,0.3 0,0.4 --density 2700 --thickness 0.003 \
        --mounts boundary --drones 4 --out urdf/quad.urdf
    ct-pin make-urdf --from-yaml urdf/shapes/rectangle_4.yaml --out urdf/rectangle_4.urdf

The options build the same mapping a shape YAML file holds (``docs/shapes.md``), so both are
validated by :func:`ct_pin.model.shapes.shape_from_dict`. After writing, the URDF is loaded with
:class:`ct_pin.model.urdf.AssemblyModel` (unless ``--no-check``) and a one-line summary is printed.
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from ct_pin.errors import CtPinError, OutputError
from ct_pin.io import make_dirs
from ct_pin.model.shapes import (
    DRONE_TYPES,
    PRESETS,
    ShapeError,
    ShapeSpec,
    load_shape,
    shape_from_dict,
    write_shape,
)

EXIT_BAD_INPUT = 2

# Shape key -> the option that sets it, for messages about command-line input.
_OPTION_OF_KEY = {
    "name": "--name",
    "preset": "--preset",
    "sides": "--sides",
    "size": "--size",
    "leg_width": "--leg-width",
    "radius": "--radius",
    "rotation_deg": "--rotation-deg",
    "vertices": "--vertices",
    "thickness": "--thickness",
    "height": "--height",
    "mass": "--mass",
    "density": "--density",
    "cg": "--cg",
    "point_masses": "--point-mass",
    "ballast": "--ballast",
    "mounts": "--mounts/--mount",
    "drones": "--drones",
    "boundary_start": "--boundary-start",
    "mount_z": "--mount-z",
    "mount_yaw_deg": "--mount-yaw-deg",
    "mount_rpy_deg": "--mount-rpy-deg",
    "drone": "--drone-type/--drone-mass/--arm-length",
}
_SHAPE_DESTS = (
    "preset",
    "sides",
    "size",
    "leg_width",
    "radius",
    "rotation_deg",
    "vertices",
    "thickness",
    "height",
    "mass",
    "density",
    "cg",
    "point_mass",
    "ballast",
    "mounts",
    "mount",
    "drones",
    "boundary_start",
    "mount_z",
    "mount_yaw_deg",
    "mount_rpy_deg",
    "drone_type",
    "drone_mass",
    "arm_length",
)


def add_arguments(p: argparse.ArgumentParser) -> None:
    """Add the ``make-urdf`` options to a parser."""
    p.add_argument("--out", required=True, help="URDF to write (its mesh goes to meshes/ beside)")
    p.add_argument("--name", help="robot name (default: the shape file's name or --out's stem)")
    p.add_argument("--from-yaml", metavar="SHAPE.yaml", help="read the shape from a YAML file")
    g = p.add_argument_group("outline")
    g.add_argument(
        "--preset",
        choices=[x for x in PRESETS if x != "vertices"],
        help="the outline's kind (docs/shapes.md); --vertices gives any polygon instead",
    )
    g.add_argument(
        "--sides",
        type=float,
        nargs="+",
        metavar="S",
        help="triangle: three side lengths l1 l2 l3 (m); polygon: the number of sides",
    )
    g.add_argument("--size", type=float, nargs=2, metavar=("X", "Y"), help="rectangle, box, L: (m)")
    g.add_argument("--leg-width", type=float, nargs="+", metavar="W", help="L: leg width(s) (m)")
    g.add_argument("--radius", type=float, help="polygon: circumradius (m)")
    g.add_argument("--rotation-deg", type=float, help="polygon: first vertex angle (deg)")
    g.add_argument(
        "--vertices", nargs="+", metavar="X,Y", help="polygon vertices (m), counter-clockwise"
    )
    g.add_argument("--thickness", type=float, help="plate thickness (m, default 0.01)")
    g.add_argument("--height", type=float, help="box: height (m)")
    m = p.add_argument_group("mass")
    mx = m.add_mutually_exclusive_group()
    mx.add_argument("--mass", type=float, help="prism mass (kg)")
    mx.add_argument("--density", type=float, help="prism density (kg/m^3)")
    m.add_argument("--cg", type=float, nargs=3, metavar=("X", "Y", "Z"), help="CG offset r_G (m)")
    m.add_argument(
        "--point-mass",
        type=float,
        nargs=4,
        action="append",
        metavar=("M", "X", "Y", "Z"),
        help="add a point mass M (kg) at (X, Y, Z) (m, outline coordinates); repeatable",
    )
    m.add_argument(
        "--ballast",
        type=float,
        nargs=4,
        action="append",
        metavar=("M", "X", "Y", "Z"),
        help="add a ballast mass M (kg) at (X, Y, Z) (m, outline coordinates) as a link of its "
        "own (ballast_<k>), fixed to the payload; repeatable",
    )
    d = p.add_argument_group("drones")
    d.add_argument(
        "--mounts",
        choices=["vertices", "boundary"],
        help="drones at the vertices or evenly spaced along the boundary (default vertices)",
    )
    d.add_argument(
        "--mount",
        action="append",
        metavar="X,Y[,Z]",
        help="an explicit mount point (m, outline coordinates); repeatable",
    )
    d.add_argument("--drones", type=int, help="number of drones")
    d.add_argument(
        "--boundary-start", type=float, help="boundary: first mount, fraction of the perimeter"
    )
    d.add_argument("--mount-z", type=float, help="z of the mounts (m)")
    d.add_argument(
        "--mount-yaw-deg", nargs="+", metavar="DEG", help="one yaw, one per drone, or radial"
    )
    d.add_argument(
        "--mount-rpy-deg",
        action="append",
        metavar="R,P,Y",
        help="full mount orientation (deg), one per drone; repeatable",
    )
    d.add_argument("--drone-type", choices=sorted(DRONE_TYPES), help="drone type (hector)")
    d.add_argument("--drone-mass", type=float, help="drone mass (kg)")
    d.add_argument("--arm-length", type=float, help="drone arm length L (m)")
    p.add_argument(
        "--no-check", action="store_true", help="do not load the written URDF to check it"
    )


def _pairs(items: Sequence[str], option: str, lengths: tuple[int, ...]) -> list[list[float]]:
    out = []
    for item in items:
        try:
            vals = [float(x) for x in item.split(",")]
        except ValueError:
            vals = []
        if len(vals) not in lengths:
            want = " or ".join(str(k) for k in lengths)
            raise ShapeError(f"expected {want} comma-separated numbers, got {item!r}", None, option)
        out.append(vals)
    return out


def shape_dict_from_args(args: argparse.Namespace) -> dict[str, Any]:
    """The shape mapping (YAML format of :func:`ct_pin.model.shapes.shape_from_dict`) of options."""
    data: dict[str, Any] = {}
    if args.vertices is not None:
        if args.preset is not None:
            raise ShapeError("give --preset or --vertices, not both", None, "--vertices")
        data["preset"] = "vertices"
        data["vertices"] = _pairs(args.vertices, "--vertices", (2,))
    elif args.preset is not None:
        data["preset"] = args.preset
    else:
        raise ShapeError("give an outline: --preset, --vertices or --from-yaml", None)
    if args.sides is not None:
        data["sides"] = args.sides[0] if len(args.sides) == 1 else list(args.sides)
    for dest, key in (
        ("size", "size"),
        ("leg_width", "leg_width"),
        ("cg", "cg"),
    ):
        v = getattr(args, dest)
        if v is not None:
            data[key] = list(v)
    for key in (
        "radius",
        "rotation_deg",
        "thickness",
        "height",
        "mass",
        "density",
        "drones",
        "boundary_start",
        "mount_z",
    ):
        v = getattr(args, key)
        if v is not None:
            data[key] = v
    if args.point_mass:
        data["point_masses"] = [{"mass": pm[0], "position": list(pm[1:])} for pm in args.point_mass]
    if args.ballast:
        data["ballast"] = [{"mass": b[0], "position": list(b[1:])} for b in args.ballast]
    if args.mount:
        if args.mounts is not None:
            raise ShapeError("give --mounts or --mount points, not both", None, "--mount")
        data["mounts"] = _pairs(args.mount, "--mount", (2, 3))
    elif args.mounts is not None:
        data["mounts"] = args.mounts
    if args.mount_yaw_deg is not None:
        y = args.mount_yaw_deg
        if y == ["radial"]:
            data["mount_yaw_deg"] = "radial"
        else:
            try:
                data["mount_yaw_deg"] = [float(v) for v in y]
            except ValueError:
                raise ShapeError(
                    f"expected numbers (deg) or radial, got {' '.join(y)!r}",
                    None,
                    "--mount-yaw-deg",
                ) from None
    if args.mount_rpy_deg:
        data["mount_rpy_deg"] = _pairs(args.mount_rpy_deg, "--mount-rpy-deg", (3,))
    drone: dict[str, Any] = {}
    for dest, key in (("drone_type", "type"), ("drone_mass", "mass"), ("arm_length", "arm_length")):
        v = getattr(args, dest)
        if v is not None:
            drone[key] = v
    if drone:
        data["drone"] = drone
    return data


def _shape_from_args(args: argparse.Namespace) -> ShapeSpec:
    out_stem = Path(args.out).stem
    if args.from_yaml is not None:
        given = [d for d in _SHAPE_DESTS if getattr(args, d) not in (None, [], False)]
        if given:
            option = "--" + given[0].replace("_", "-")
            raise ShapeError(f"--from-yaml takes the whole shape from the file; drop {option}")
        shape = load_shape(args.from_yaml)
    else:
        data = shape_dict_from_args(args)
        data["name"] = args.name or out_stem
        try:
            shape = shape_from_dict(data, "make-urdf")
        except ShapeError as exc:
            key = (exc.field or "").split("[")[0].split(".")[0]
            raise ShapeError(exc.detail, None, _OPTION_OF_KEY.get(key, exc.field)) from None
    if args.name:
        shape = dataclasses.replace(shape, name=args.name)
    return shape


def run(args: argparse.Namespace) -> int:
    """Write the URDF the options describe; print a one-line summary.

    Raises:
        ShapeError: invalid shape options or file.
        UrdfError: the written URDF does not load (a generator bug, or a missing drone mesh).
    """
    shape = _shape_from_args(args)
    out = Path(args.out)
    if os.path.isdir(out):
        raise OutputError(f"{out}: is a directory; --out takes the URDF file to write", str(out))
    make_dirs(out.parent)  # a file in the way or no permission: one line, nothing written
    path = write_shape(shape, out)
    if args.no_check:
        print(f"wrote {path}")
        return 0
    from ct_pin.model.urdf import AssemblyModel

    am = AssemblyModel(path)
    g = am.geometry
    cg = ", ".join(f"{x:.4g}" for x in g.p_body_cg)
    print(
        f"wrote {path}: {am.n} drones, payload {g.payload_mass:.4g} kg with CG ({cg}) m, "
        f"assembly {am.total_mass:.4g} kg"
    )
    return 0


def register(sub: Any) -> None:
    """Add ``make-urdf`` to the ``ct-pin`` subcommands (``sub`` from ``add_subparsers``)."""
    p = sub.add_parser(
        "make-urdf",
        help="write a URDF from a shape description (preset, vertices or YAML)",
        description=__doc__.split("\n\n")[0] if __doc__ else None,
    )
    add_arguments(p)
    p.set_defaults(func=run)


def build_parser() -> argparse.ArgumentParser:
    """A stand-alone parser of the ``make-urdf`` options (``ct-pin make-urdf`` without ct-pin)."""
    p = argparse.ArgumentParser(
        prog="ct-pin make-urdf",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    add_arguments(p)
    return p


def main(argv: Sequence[str] | None = None) -> int:
    """Run ``make-urdf`` on ``argv`` (the options after ``make-urdf``); return the exit status."""
    args = build_parser().parse_args(argv)
    try:
        return run(args)
    except CtPinError as exc:
        print(f"ct-pin make-urdf: error: {' '.join(str(exc).split())}", file=sys.stderr)
        return exc.exit_status


if __name__ == "__main__":
    sys.exit(main())
