"""``results.csv``: the sweep's table of finished runs, its columns and the success definition."""

from __future__ import annotations

import csv
import io
import json
import math
import os
import time
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from ct_pin.errors import CtPinError
from ct_pin.experiments.sweep.expand import Point, _canon
from ct_pin.experiments.sweep.spec import SweepSpec

SUMMARY_COLUMNS: tuple[str, ...] = (
    "final_position_error_m",
    "settle_time_s",
    "max_tilt_rad",
    "max_abs_yaw_rad",
    "peak_rotor_thrust_N",
    "saturated_fraction",
    "duration_s",
    "wall_time_s",
)
"""Summary fields copied into their own columns (the whole summary is in ``summary`` too)."""


def table_columns(spec: SweepSpec) -> list[str]:
    """The header of ``results.csv``."""
    return [
        "id",
        "index",
        "status",
        "success",
        *spec.columns,
        *SUMMARY_COLUMNS,
        "worker",
        "session",
        "finished_at",
        "summary",
    ]


def _cell(v: Any) -> str:
    if v is None:
        return ""
    if isinstance(v, str):
        return " ".join(v.splitlines())
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, float):
        return repr(v) if math.isfinite(v) else ""
    if isinstance(v, int):
        return str(v)
    return _canon(v)


def is_success(status: str, final_error: float | None, max_final_error_m: float) -> bool:
    """The success definition: the run completed and ended within the threshold of the goal."""
    return status == "completed" and final_error is not None and final_error < max_final_error_m


class ResultsTable:
    """``results.csv``: one line per finished run, appended atomically line by line.

    Every line is written with one ``write`` call and flushed and fsynced before the next run is
    recorded, so an interruption loses at most the line being written; a partial last line
    (no newline) is cut off when the table is opened again.

    Args:
        path: the CSV file.
        columns: the header; an existing file must have the same one.
    """

    def __init__(self, path: Path, columns: list[str]) -> None:
        self.path = path
        self.columns = columns
        self._fh: io.TextIOWrapper | None = None
        if path.exists():
            data = path.read_bytes()
            if data and not data.endswith(b"\n"):
                cut = data.rfind(b"\n") + 1
                with open(path, "r+b") as fh:
                    fh.truncate(cut)
            with open(path, newline="") as fh:
                header = next(csv.reader(fh), None)
            if header is not None and header != columns:
                raise CtPinError(
                    f"{path}: its columns belong to another sweep ({', '.join(header[4:8])}, ...); "
                    "use another --out"
                )
            if header is None:
                path.unlink()
        if not path.exists():
            path.parent.mkdir(parents=True, exist_ok=True)
            self._write_line(columns, fresh=True)

    def _write_line(self, values: Sequence[str], fresh: bool = False) -> None:
        buf = io.StringIO()
        csv.writer(buf, lineterminator="\n").writerow(values)
        if self._fh is None:
            self._fh = open(self.path, "w" if fresh else "a", newline="")
        self._fh.write(buf.getvalue())
        self._fh.flush()
        os.fsync(self._fh.fileno())

    def append(self, row: Mapping[str, Any]) -> None:
        """Append one row (missing columns are empty)."""
        self._write_line([_cell(row.get(c)) for c in self.columns])

    def close(self) -> None:
        """Close the file."""
        if self._fh is not None:
            self._fh.close()
            self._fh = None


_FLOAT_COLS = set(SUMMARY_COLUMNS)


def read_results(path: str | Path) -> list[dict[str, Any]]:
    """Read ``results.csv`` back with types (numbers, booleans, the summary as a mapping).

    A partial last line (an interrupted write) is ignored.
    """
    p = Path(path)
    if not p.is_file():
        return []
    text = p.read_text()
    if text and not text.endswith("\n"):
        text = text[: text.rfind("\n") + 1]
    rows = []
    for r in csv.DictReader(io.StringIO(text)):
        row: dict[str, Any] = {}
        for k, v in r.items():
            if k is None:
                continue
            if k in _FLOAT_COLS:
                row[k] = float(v) if v else None
            elif k in ("index", "session"):
                row[k] = int(v) if v else None
            elif k == "success":
                row[k] = v == "true"
            elif k == "summary":
                row[k] = json.loads(v) if v else None
            elif k in ("id", "status", "worker", "finished_at"):
                row[k] = v
            else:
                try:
                    row[k] = json.loads(v)
                except ValueError:
                    row[k] = v
        rows.append(row)
    return rows


def _row(
    point: Point,
    out: Mapping[str, Any],
    spec: SweepSpec,
    session: int,
) -> dict[str, Any]:
    row: dict[str, Any] = {"id": point.id, "index": point.index, **point.values}
    if "error" in out:
        row["status"] = f"error: {out['error']}"
        row["success"] = False
    else:
        s = out["summary"]
        row["status"] = s["exit_status"]
        for c in SUMMARY_COLUMNS:
            row[c] = s.get(c)
        row["success"] = is_success(
            s["exit_status"], s.get("final_position_error_m"), spec.max_final_error_m
        )
        row["summary"] = s
    row["worker"] = out.get("worker", "")
    row["session"] = session
    row["finished_at"] = time.strftime("%Y-%m-%dT%H:%M:%S")
    return row
