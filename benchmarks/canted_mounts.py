"""Canted mounts (issue 16 item 2): the rectangle_4 plate with rolled, pitched or yawed mounts.

    python benchmarks/canted_mounts.py [--out FILE] [--duration S] [--jobs N] [--degrees D ...]

The plate and mounts of the must-show sweep (``tests/test_canted_mounts.py``: thrust axes
canted inward in mirror pairs, or one yaw for every drone), flown with the settings of
``configs/rectangle_canted_20.yaml`` (30 s to (1, 1, 1) m, pinv, feedforward thrust law) at
each angle. Writes a Markdown table (default ``benchmarks/results/canted_mounts.md``) and
prints it; the URDFs go to a temporary folder. At most ``--jobs`` runs at once (default 2).
"""

from __future__ import annotations

import argparse
import sys
import tempfile
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))  # tests.test_canted_mounts: the sweep's plate and mounts

from ct_pin.config.scenario import load_scenario, replace_field  # noqa: E402
from ct_pin.io import write_text  # noqa: E402
from ct_pin.sim.run import run  # noqa: E402
from tests.test_canted_mounts import CANTED, canted_urdf  # noqa: E402

AXES = ("roll", "pitch", "yaw")


def fly(job: tuple[str, float, float, str]) -> tuple[str, float, float, float, int, str]:
    """One run: (axis, deg, duration, folder) -> (axis, deg, final error m, max tilt deg,
    saturated steps, exit status)."""
    axis, deg, duration, folder = job
    sc = replace_field(load_scenario(CANTED), "urdf", str(canted_urdf(Path(folder), axis, deg)))
    sc = replace_field(sc, "duration", duration)
    s = run(sc).summary
    steps = round(s["duration_s"] * sc.rates.control_hz)
    return (
        axis,
        deg,
        float(s["final_position_error_m"]),
        float(s["max_tilt_rad"]) * 180.0 / 3.141592653589793,
        round(s["saturated_fraction"] * steps),
        s["exit_status"].split(":")[0],
    )


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--out", type=Path, default=ROOT / "benchmarks/results/canted_mounts.md")
    ap.add_argument("--duration", type=float, default=30.0)
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--degrees", type=float, nargs="+", default=[0.0, 10.0, 20.0, 30.0, 45.0])
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as folder:
        jobs = [(axis, deg, args.duration, folder) for axis in AXES for deg in args.degrees]
        with ProcessPoolExecutor(args.jobs) as pool:
            rows = list(pool.map(fly, jobs))
    out = [
        f"{args.duration:g} s to (1, 1, 1) m, configs/rectangle_canted_20.yaml's settings.",
        "",
        "| mounts | cant [deg] | final error [m] | max tilt [deg] | saturated steps | exit |",
        "|---|---|---|---|---|---|",
    ]
    out += [f"| {a} | {d:g} | {e:.2g} | {t:.2f} | {n} | {x} |" for a, d, e, t, n, x in rows]
    text = "\n".join(out) + "\n"
    args.out.parent.mkdir(parents=True, exist_ok=True)
    write_text(args.out, text)
    print(text, end="")


if __name__ == "__main__":
    main()
