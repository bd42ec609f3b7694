"""The worker side of a sweep: a point as a plain-data Dask task and the function that runs it.

:func:`run_point` and :func:`warm_up` run on Dask workers, which import them by this module's
path (tasks are pickled by reference). A task carries the files its run needs, so workers that
do not share this filesystem can run it.
"""

from __future__ import annotations

import contextlib
import copy
import os
import socket
import tempfile
import time
from collections.abc import Mapping
from pathlib import Path
from typing import Any
from xml.etree import ElementTree

from ct_pin.config.scenario import (
    Scenario,
    replace_field,
    scenario_from_dict,
    scenario_to_dict,
)
from ct_pin.experiments.sweep.expand import Point, _file_sha, _rules_path, _sha


def _bundle(sc: Scenario, cache: dict[str, Any]) -> dict[str, Any]:
    """The files a run needs: the URDF, its relative meshes and a rules file.

    Sent with each task so that workers which do not share this filesystem can run it; cached
    per path in ``cache``.
    """
    out: dict[str, Any] = {}
    upath = sc.urdf_path.resolve()
    key = str(upath)
    if key not in cache:
        data = upath.read_bytes() if upath.is_file() else b""
        meshes: dict[str, bytes] = {}
        if data:
            with contextlib.suppress(ElementTree.ParseError):
                for el in ElementTree.fromstring(data).iter("mesh"):
                    fn = el.get("filename", "")
                    if fn and "://" not in fn and not Path(fn).is_absolute():
                        mp = upath.parent / fn
                        if mp.is_file() and ".." not in Path(fn).parts:
                            meshes[fn] = mp.read_bytes()
        cache[key] = {"path": key, "sha256": _sha(data), "data": data, "meshes": meshes}
    out["urdf"] = cache[key]
    if sc.controller.fuzzy.rules != "paper":
        rp = _rules_path(sc).resolve()
        rkey = str(rp)
        if rkey not in cache:
            data = rp.read_bytes() if rp.is_file() else b""
            cache[rkey] = {"path": rkey, "sha256": _sha(data), "data": data, "meshes": {}}
        out["rules"] = cache[rkey]
    return out


def make_task(
    point: Point, logs: bool = False, cache: dict[str, Any] | None = None
) -> dict[str, Any]:
    """The Dask task of a point: plain data that :func:`run_point` runs anywhere.

    Args:
        point: the point.
        logs: ask for the full log back.
        cache: file bundles already read (shared across the tasks of a sweep).
    """
    return {
        "id": point.id,
        "scenario": scenario_to_dict(point.scenario),
        "source": point.scenario.source,
        "files": _bundle(point.scenario, {} if cache is None else cache),
        "logs": logs,
    }


def _local_file(entry: Mapping[str, Any]) -> str:
    """Where a bundled file is on this worker: its own path if identical, else a local copy."""
    p = Path(entry["path"])
    if not entry["data"] or (p.is_file() and _file_sha(p) == entry["sha256"]):
        return str(p)
    root = Path(tempfile.gettempdir()) / "ct-pin-sweep-files" / entry["sha256"][:16]
    target = root / p.name
    if not target.is_file():
        for rel, blob in entry["meshes"].items():
            mp = root / rel
            mp.parent.mkdir(parents=True, exist_ok=True)
            _write_bytes(mp, blob)
        _write_bytes(target, entry["data"])
    return str(target)


def _write_bytes(path: Path, data: bytes) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    with os.fdopen(fd, "wb") as fh:
        fh.write(data)
    os.replace(tmp, path)


def _worker_name() -> str:
    return f"{socket.gethostname()}:{os.getpid()}"


def task_scenario(task: Mapping[str, Any]) -> Scenario:
    """The scenario of a task, with its files found or materialised locally."""
    d = copy.deepcopy(task["scenario"])
    files = task.get("files", {})
    if "urdf" in files:
        d["urdf"] = _local_file(files["urdf"])
    if "rules" in files:
        d["controller"]["fuzzy"]["rules"] = _local_file(files["rules"])
    return scenario_from_dict(d, task.get("source", "<sweep>"))


def run_point(task: Mapping[str, Any]) -> dict[str, Any]:
    """Run one sweep point (the Dask task). Never raises for a failing run.

    Args:
        task: ``id``, ``scenario`` (plain mapping), ``source``, ``files`` (see :func:`_bundle`)
            and ``logs`` (return the full log too).

    Returns:
        ``id``, ``worker`` and either ``summary`` (plus ``log`` when asked) or ``error``.
    """
    from ct_pin.sim.run import run

    out: dict[str, Any] = {"id": task["id"], "worker": _worker_name()}
    try:
        sc = task_scenario(task)
        res = run(sc, out_dir=None, progress=False)
    except Exception as exc:  # every failure becomes a row, never a lost sweep
        out["error"] = f"{type(exc).__name__}: {exc}"
        return out
    out["summary"] = res.summary
    if task.get("logs"):
        out["log"] = res.log
    return out


def warm_up(task: Mapping[str, Any]) -> float:
    """Build the per-process caches (FL surface, numba kernels) with a 10 ms run of a point.

    Returns:
        The wall time it took (s); errors are ignored (the real run reports them).
    """
    from ct_pin.sim.run import run

    t0 = time.perf_counter()
    with contextlib.suppress(Exception):
        sc = task_scenario(task)
        run(replace_field(sc, "duration", 10.0 / sc.rates.control_hz), out_dir=None)
    return time.perf_counter() - t0
