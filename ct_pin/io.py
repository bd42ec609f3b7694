"""File I/O shared by every module.

Atomic writes (a crash or Ctrl-C never leaves a half-written result file) and YAML reading
whose errors name the file and the line.
"""

from __future__ import annotations

import json
import os
import tempfile
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from ct_pin.errors import ConfigError


def read_yaml(path: str | Path, error: type[ConfigError] = ConfigError) -> Any:
    """Parse a YAML file; any problem is an ``error`` naming the file (and the line).

    Args:
        path: the file.
        error: the :class:`ConfigError` subclass to raise.

    Returns:
        The parsed document (None for an empty file).
    """
    p = Path(path)
    try:
        text = p.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise error("file not found", str(p)) from None
    except (OSError, UnicodeDecodeError) as exc:
        raise error(f"cannot read: {getattr(exc, 'strerror', None) or exc}", str(p)) from None
    try:
        return yaml.safe_load(text)
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        line = f"line {mark.line + 1}: " if mark is not None else ""
        problem = getattr(exc, "problem", None) or str(exc)
        raise error(f"{line}YAML syntax error: {problem}", str(p)) from None


def _atomic(path: Path, write: Any, mode: str = "w") -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, mode) as fh:
            write(fh)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def _jsonable(obj: Any) -> Any:
    if isinstance(obj, dict):
        return {k: _jsonable(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [_jsonable(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return _jsonable(obj.tolist())
    if isinstance(obj, np.floating | float):
        f = float(obj)
        return f if np.isfinite(f) else None
    if isinstance(obj, np.integer):
        return int(obj)
    if isinstance(obj, np.bool_):
        return bool(obj)
    return obj


def write_json(path: str | Path, data: Any) -> None:
    """Write JSON atomically (non-finite floats become null)."""
    _atomic(Path(path), lambda fh: json.dump(_jsonable(data), fh, indent=2, sort_keys=False))


def write_text(path: str | Path, text: str) -> None:
    """Write a text file atomically."""
    _atomic(Path(path), lambda fh: fh.write(text))


def write_yaml(path: str | Path, data: Any) -> None:
    """Write YAML atomically."""
    _atomic(Path(path), lambda fh: yaml.safe_dump(_jsonable(data), fh, sort_keys=False))


def write_npz(path: str | Path, arrays: dict[str, np.ndarray]) -> None:
    """Write a compressed .npz atomically."""
    _atomic(Path(path), lambda fh: np.savez_compressed(fh, **arrays), mode="wb")  # type: ignore[arg-type]
