"""Regenerate the figures of ``docs/gallery.md`` (``docs/gallery/*.png``).

Runs every shipped scenario (``configs/*.yaml``, their own durations: 30 s, and 600 s for the
paper's), writes each run's figures with ``ct_pin.viz.plots.plot_run`` at a small resolution and
keeps a few of them as 8-bit palette PNGs, so that the gallery stays small (a few hundred KB)::

    .venv/bin/python docs/gallery/make_gallery.py [--runs DIR]

``--runs`` keeps the run directories there (default: a temporary folder), so that a second
call only re-plots.
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
OUT = Path(__file__).resolve().parent
#: Resolution of the gallery's figures (dots per inch).
DPI = 56
#: Scenario (``name@allocator`` to override its allocator) -> the figures kept for it.
SCENARIOS = {
    "paper_triangle": [
        "payload_position",
        "payload_attitude",
        "overview",
        "contact_drones",
        "fl_drones",
        "thrust_drones",
    ],
    "paper_triangle_tuned": ["payload_position", "contact_drones"],
    "rectangle_4": ["payload_position"],
    "l_shape_4": ["payload_position"],
    "box_below_4": ["payload_position"],
    "pentagon_5": ["payload_position", "thrust_drones"],
    # The pseudo-inverse diverges on this one (docs/allocation.md); the QP carries it.
    "heavy_offset": ["overview", "thrust_drones"],
    "heavy_offset@qp": ["payload_position", "thrust_drones"],
}


def main(argv: list[str] | None = None) -> int:
    """Run the scenarios, plot them and write the gallery's PNG files."""
    from PIL import Image

    from ct_pin.viz.plots import plot_run

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=Path, help="keep the run directories here")
    args = ap.parse_args(argv)
    with tempfile.TemporaryDirectory(prefix="ct-pin-gallery-") as tmp:
        runs = args.runs or Path(tmp)
        exe = str(Path(sys.executable).with_name("ct-pin"))
        for key, figures in SCENARIOS.items():
            scenario, _, allocator = key.partition("@")
            name = key.replace("@", "_")
            run_dir = runs / name
            if not (run_dir / "log.npz").is_file():
                config = ROOT / "configs" / f"{scenario}.yaml"
                cmd = [exe, "run", str(config), "--out", str(run_dir), "--no-plots", "--quiet"]
                cmd += ["--allocator", allocator] if allocator else []
                # exit status 1: the run diverged, and its results are written all the same
                done = subprocess.run(cmd, stdout=subprocess.DEVNULL)
                if done.returncode not in (0, 1):
                    raise SystemExit(f"{' '.join(cmd)}: exit status {done.returncode}")
            for f in plot_run(run_dir, dpi=DPI):
                if f.stem in figures:
                    target = OUT / f"{name}_{f.stem}.png"
                    img = Image.open(f).convert("RGB").quantize(colors=64, dither=Image.Dither.NONE)
                    img.save(target, optimize=True)
                    print(f"{target.relative_to(ROOT)}  {target.stat().st_size // 1024} KB")
    return 0


if __name__ == "__main__":
    sys.exit(main())
