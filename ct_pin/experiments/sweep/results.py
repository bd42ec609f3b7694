"""``results.csv``: the sweep's table of finished runs, its columns and the success definition."""

from __future__ import annotations

import contextlib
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
from ct_pin.io import make_dirs, output_error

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
            rows = read_results(path)  # a corrupt table is an error naming its line
            header = _header(path)
            if header is not None and header != columns:
                raise CtPinError(
                    f"{path}: its columns belong to another sweep ({', '.join(header[4:8])}, ...); "
                    "use another --out"
                )
            try:
                data = path.read_bytes()
                if data and not data.endswith(b"\n"):  # a torn last line: cut it off
                    with open(path, "r+b") as fh:
                        fh.truncate(data.rfind(b"\n") + 1)
                if header is None and not rows:
                    path.unlink()
            except OSError as exc:
                raise output_error(exc, path) from None
        if not path.exists():
            make_dirs(path.parent)
            self._write_line(columns, fresh=True)

    def _write_line(self, values: Sequence[str], fresh: bool = False) -> None:
        buf = io.StringIO()
        csv.writer(buf, lineterminator="\n").writerow(values)
        try:
            if self._fh is None:
                self._fh = open(self.path, "w" if fresh else "a", newline="", encoding="utf-8")
            self._fh.write(buf.getvalue())
            self._fh.flush()
            os.fsync(self._fh.fileno())
        except OSError as exc:  # a full disk: the line is torn at worst, and cut on reopening
            raise output_error(exc, self.path) from None

    def append(self, row: Mapping[str, Any]) -> None:
        """Append one row (missing columns are empty)."""
        self._write_line([_cell(row.get(c)) for c in self.columns])

    def close(self) -> None:
        """Close the file."""
        if self._fh is not None:
            with contextlib.suppress(OSError):  # a full disk: every line was fsynced already
                self._fh.close()
            self._fh = None


_FLOAT_COLS = set(SUMMARY_COLUMNS)


_FIX = "fix or delete that line (its point then runs again), or use another --out"


def _text(p: Path) -> str:
    """The table's text without a torn last line (an interrupted write).

    Raises:
        CtPinError: unreadable, or not UTF-8 text (naming the line).
    """
    try:
        data = p.read_bytes()
    except OSError as exc:
        raise CtPinError(f"{p}: cannot read: {exc.strerror or exc}") from None
    if data and not data.endswith(b"\n"):
        data = data[: data.rfind(b"\n") + 1]
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError as exc:
        line = data[: exc.start].count(b"\n") + 1
        raise CtPinError(f"{p}: line {line}: corrupt (not UTF-8 text); {_FIX}") from None


def _header(p: Path) -> list[str] | None:
    text = _text(p)
    try:
        return next(csv.reader(io.StringIO(text)), None)
    except csv.Error as exc:
        raise CtPinError(f"{p}: line 1: corrupt header ({exc}); use another --out") from None


def _value(k: str, v: str) -> Any:
    """One cell of :func:`read_results` with its type; ValueError when it has none."""
    if k in _FLOAT_COLS:
        return float(v) if v else None
    if k in ("index", "session"):
        return int(v) if v else None
    if k == "success":
        if v not in ("true", "false", ""):
            raise ValueError(f"{v!r} is neither true nor false")
        return v == "true"
    if k == "summary":
        if not v:
            return None
        summary = json.loads(v)
        if not isinstance(summary, dict):
            raise ValueError("not a JSON object")
        return summary
    if k in ("id", "status", "worker", "finished_at"):
        return v
    try:
        return json.loads(v)
    except ValueError:
        return v


def read_results(path: str | Path) -> list[dict[str, Any]]:
    """Read ``results.csv`` back with types (numbers, booleans, the summary as a mapping).

    A partial last line (an interrupted write) is ignored.

    Raises:
        CtPinError: a corrupt table (not text, a malformed row, a cell of the wrong type),
            naming the file, the line and the column.
    """
    p = Path(path)
    if not p.is_file():
        return []
    reader = csv.reader(io.StringIO(_text(p)))
    rows = []
    try:
        header = next(reader, None)
        if header is None:
            return []
        if "id" not in header:
            raise CtPinError(f"{p}: line 1: not a results table (no id column); use another --out")
        for cells in reader:
            line = reader.line_num
            if len(cells) != len(header):
                raise CtPinError(
                    f"{p}: line {line}: corrupt: {len(cells)} fields, the header has "
                    f"{len(header)}; {_FIX}"
                )
            row: dict[str, Any] = {}
            for k, v in zip(header, cells, strict=True):
                try:
                    row[k] = _value(k, v)
                except (ValueError, RecursionError) as exc:
                    raise CtPinError(
                        f"{p}: line {line}: column {k}: corrupt ({exc}); {_FIX}"
                    ) from None
            rows.append(row)
    except csv.Error as exc:
        raise CtPinError(f"{p}: line {reader.line_num}: corrupt ({exc}); {_FIX}") from None
    return rows


def results_frame(path: str | Path, latest: bool = True) -> Any:
    """``results.csv`` as a pandas DataFrame (:func:`ct_pin.load_sweep_results`).

    The columns of :func:`read_results` with their types, the nested ``summary`` flattened into
    ``summary.<field>`` columns (``summary.contact_wrench_rms_error_last_5s.force_N``).

    Args:
        path: the CSV file.
        latest: keep only the latest row of each point id (as ``report.md`` counts them).
    """
    import pandas as pd

    rows = read_results(path)
    if latest:
        by_id = {r["id"]: r for r in rows}  # a later row of the same point replaces the earlier
        rows = list(by_id.values())
    summaries = [r.pop("summary", None) or {} for r in rows]
    frame = pd.DataFrame(rows)
    if any(summaries):
        flat = pd.json_normalize(summaries, sep=".").add_prefix("summary.")
        frame = pd.concat([frame.reset_index(drop=True), flat], axis=1)
    return frame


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
