"""The public Python API (``docs/api.md``): load a scenario, run it, load a run back.

::

    import ct_pin

    sc = ct_pin.load_scenario("configs/paper_triangle_tuned.yaml", {"duration": 10})
    result = ct_pin.run(sc)                     # in memory
    result = ct_pin.run(sc, out_dir="runs/x")   # and written to a run directory
    back = ct_pin.load_run("runs/x")            # summary, scenario, log
"""

from __future__ import annotations

import json
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from ct_pin.config.scenario import Scenario, replace_field
from ct_pin.config.scenario import load_scenario as _load_file
from ct_pin.errors import ConfigError
from ct_pin.experiments.loading import load_with_overrides
from ct_pin.sim.run import RunResult
from ct_pin.sim.run import run as _run


def load_scenario(
    path: str | Path,
    overrides: Mapping[str, Any] | Sequence[str] = (),
    allocator: str | None = None,
) -> Scenario:
    """A scenario YAML, validated, with overrides applied.

    Args:
        path: the scenario file (``base:`` chains are followed).
        overrides: field values by dotted path, as a mapping (``{"duration": 5,
            "controller.gains.kp": [1, 1, 1]}``) or as ``FIELD=VALUE`` strings with YAML values
            (the CLI's ``--set``).
        allocator: ``allocator.type`` to use instead of the file's: a built-in name (``pinv``,
            ``weighted_pinv``, ``qp``) or a plug-in ``module:Class`` / ``file.py:Class``.

    Raises:
        ConfigError: naming the file and the field, for anything the scenario does not accept.
    """
    if isinstance(overrides, Mapping):
        sc = _load_file(path)
        if allocator:
            sc = replace_field(sc, "allocator.type", allocator)
        for key, value in overrides.items():
            sc = replace_field(sc, key, value)
        return sc
    return load_with_overrides(path, allocator, list(overrides))


def run(
    scenario: Scenario | str | Path,
    out_dir: str | Path | None = None,
    progress: bool = False,
) -> RunResult:
    """Fly a scenario to its end (or until it diverges or is interrupted).

    Args:
        scenario: a :class:`~ct_pin.config.scenario.Scenario` or the path of a scenario YAML.
        out_dir: a run directory to write (``config.yaml``, ``log.npz``, ``summary.json``);
            None keeps everything in memory.
        progress: a progress bar on stderr.

    Returns:
        ``summary`` (the ``summary.json`` content), ``log`` (the time series, arrays by name,
        ``docs/api.md``) and ``out_dir``.
    """
    sc = scenario if isinstance(scenario, Scenario) else load_scenario(scenario)
    return _run(sc, out_dir=out_dir, progress=progress)


@dataclass(frozen=True)
class Run:
    """A run directory read back.

    Attributes:
        path: the directory.
        summary: ``summary.json``.
        scenario: ``config.yaml``, validated (enough to fly the run again).
        log: ``log.npz``, arrays by name (``docs/api.md`` lists them).
    """

    path: Path
    summary: dict[str, Any]
    scenario: Scenario
    log: dict[str, np.ndarray]


def load_run(run_dir: str | Path) -> Run:
    """Read a run directory written by :func:`run` or ``ct-pin run``.

    Raises:
        ConfigError: the directory is not a run directory, or a file in it is unreadable.
    """
    d = Path(run_dir)
    missing = [f for f in ("summary.json", "config.yaml", "log.npz") if not (d / f).is_file()]
    if missing:
        raise ConfigError(f"not a run directory: missing {', '.join(missing)}", str(d))
    try:
        summary = json.loads((d / "summary.json").read_text())
    except (OSError, ValueError) as exc:
        raise ConfigError(f"unreadable summary.json: {exc}", str(d / "summary.json")) from None
    scenario = _load_file(d / "config.yaml")
    try:
        with np.load(d / "log.npz") as z:
            log = {k: z[k] for k in z.files}
    except (OSError, ValueError) as exc:
        raise ConfigError(f"unreadable log.npz: {exc}", str(d / "log.npz")) from None
    return Run(d, summary, scenario, log)
