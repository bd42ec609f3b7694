"""Robustness study of issue 7, from the configs shipped in configs/reliability/.

    python benchmarks/reliability.py [--out FILE] [--duration S]

Writes a Markdown table (default benchmarks/results/reliability.md) and prints it.
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from pathlib import Path

from ct_pin.config.scenario import Scenario, load_scenario, replace_field
from ct_pin.io import write_text
from ct_pin.sim.run import run

ROOT = Path(__file__).resolve().parent.parent
REL = ROOT / "configs" / "reliability"
TUNED = ROOT / "configs" / "paper_triangle_tuned.yaml"


def cases() -> list[tuple[str, str, Scenario]]:
    """(study, label, scenario) rows."""
    base = replace_field(load_scenario(TUNED), "controller.thrust_law", "feedforward")
    rows: list[tuple[str, str, Scenario]] = []
    for typ in ("fuzzy", "linear"):
        rows.append(
            ("F/T noise", f"0 N / 0 N m, {typ}", replace_field(base, "controller.type", typ))
        )
        for lvl in ("0.1", "0.3", "1.0"):
            sc = load_scenario(REL / f"noise_{lvl}.yaml")
            rows.append(
                (
                    "F/T noise",
                    f"{lvl} N / {float(lvl) / 10:g} N m, {typ}",
                    replace_field(sc, "controller.type", typ),
                )
            )
    for pct in ("50", "100"):
        for alloc in ("pinv", "qp"):
            label = f"rotor 1 of drone 1 at {100 - int(pct)} % from 8 s, {alloc}"
            label += " (informed after 0.1 s)" if alloc == "qp" else " (not informed)"
            rows.append(
                ("rotor loss", label, load_scenario(REL / f"rotor_loss_{pct}_{alloc}.yaml"))
            )
    rows.append(
        (
            "drone loss",
            "drone 3 without thrust from 8 s, qp informed",
            load_scenario(REL / "drone_lost_qp.yaml"),
        )
    )
    rows.append(("drone loss", "drone 3 without thrust from 8 s, pinv", replace_field(
        replace_field(load_scenario(REL / "drone_lost_qp.yaml"), "allocator.type", "pinv"),
        "fault_detection.inform_allocator", False)))  # fmt: skip
    rows.append(
        (
            "sensor faults",
            "drone 2: bias, drift, 1 s dropout",
            load_scenario(REL / "sensor_faults.yaml"),
        )
    )
    rows.append(("CG mismatch", "CG known exactly", base))
    for cm in ("2", "5"):
        rows.append(
            (
                "CG mismatch",
                f"CG believed {cm} cm off (+x)",
                load_scenario(REL / f"cg_wrong_{cm}cm.yaml"),
            )
        )
    return rows


def fmt(v: float | None, spec: str = ".3g") -> str:
    """Format a number, '-' for None/NaN."""
    if v is None or (isinstance(v, float) and math.isnan(v)):
        return "-"
    return format(v, spec)


def main(argv: list[str] | None = None) -> int:
    """Run every case and write the table."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default=str(ROOT / "benchmarks" / "results" / "reliability.md"))
    ap.add_argument(
        "--duration", type=float, default=None, help="override every run's duration (s)"
    )
    args = ap.parse_args(argv)
    lines = [
        "| study | case | exit status | final error [m] | settle [s] | max tilt [deg] | peak thrust [N] | contact RMS (N, N m) |",
        "|---|---|---|---|---|---|---|---|",
    ]
    t0 = time.perf_counter()
    for study, label, sc in cases():
        if args.duration:
            sc = replace_field(sc, "duration", args.duration)
        s = run(sc).summary
        c = s["contact_wrench_rms_error_last_5s"]
        lines.append(
            f"| {study} | {label} | {s['exit_status']} | {fmt(s['final_position_error_m'])} | "
            f"{fmt(s['settle_time_s'], '.1f')} | {fmt(math.degrees(s['max_tilt_rad']), '.2f')} | "
            f"{fmt(s['peak_rotor_thrust_N'], '.2f')} | {fmt(c['force_N'])}, {fmt(c['torque_Nm'])} |"
        )
        print(lines[-1], flush=True)
    text = (
        "\n".join(lines)
        + f"\n\n({time.perf_counter() - t0:.0f} s wall, {sc.duration:g} s simulated per run)\n"
    )
    write_text(args.out, text)
    print(f"written: {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
