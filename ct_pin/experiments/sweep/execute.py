"""Running a sweep on Dask: the output folder's lock and manifest, the cluster, and resuming.

Every point becomes one Dask task (:func:`~ct_pin.experiments.sweep.tasks.run_point`) on a local
cluster (default) or an existing one (``scheduler``). Only summaries travel back unless full logs
are asked for. Each finished run is appended as one line to ``results.csv`` (flushed and
fsynced), so an interrupted sweep keeps everything that finished; rerunning the same sweep
resumes: the points already in the table are not run again. A run that raises becomes a row with
status ``error: <message>``.
"""

from __future__ import annotations

import contextlib
import json
import os
import sys
import time
import uuid
from collections.abc import Callable, Iterator, Mapping
from pathlib import Path
from typing import Any

from ct_pin.config.scenario import (
    Scenario,
    scenario_to_dict,
)
from ct_pin.errors import CtPinError, OutputError, RunFailedError, Terminated
from ct_pin.experiments.sweep.expand import Point, expand
from ct_pin.experiments.sweep.report import write_report
from ct_pin.experiments.sweep.results import ResultsTable, _row, read_results, table_columns
from ct_pin.experiments.sweep.spec import SweepSpec, load_sweep
from ct_pin.experiments.sweep.tasks import make_task, run_point, warm_up
from ct_pin.io import (
    FileLock,
    RunDirectory,
    available_cores,
    make_dirs,
    output_error,
    write_json,
    write_npz,
    write_yaml,
)


def check_out_dir(out: Path) -> None:
    """A folder a sweep may write into: absent, empty, or one a sweep wrote (it resumes).

    Raises:
        OutputError: a file, under a file, or a non-empty folder that is not a sweep's.
    """
    if os.path.lexists(out) and not os.path.isdir(out):
        raise OutputError(f"{out}: exists and is not a directory", str(out))
    for parent in out.parents:
        if os.path.lexists(parent) and not os.path.isdir(parent):
            raise OutputError(f"{out}: cannot create the directory: {parent} is a file", str(out))
    if os.path.isdir(out):
        try:
            entries = set(os.listdir(out))
        except OSError as exc:
            raise output_error(exc, out, "cannot read") from None
        if entries and not entries & {"sweep.json", "results.csv"}:
            raise OutputError(
                f"{out}: not empty and not a sweep's folder (no sweep.json or results.csv); "
                "choose another --out",
                str(out),
            )


@contextlib.contextmanager
def _lock(out: Path) -> Iterator[None]:
    """One sweep process per output folder at a time."""
    check_out_dir(out)
    make_dirs(out)
    with FileLock(out / ".lock", f"{out}: another sweep is writing into this folder"):
        yield


def default_out_dir(spec: SweepSpec, root: str | Path = "runs/sweeps") -> Path:
    """``runs/sweeps/<name>/``: fixed, so that rerunning the same command resumes."""
    return Path(root) / spec.name


def _git_head() -> str | None:
    import subprocess

    try:
        r = subprocess.run(
            ["git", "rev-parse", "--short", "HEAD"],
            cwd=Path(__file__).resolve().parent,
            capture_output=True,
            text=True,
            timeout=5,
            check=False,
        )
    except (OSError, subprocess.SubprocessError):
        return None
    return r.stdout.strip() or None


def _manifest(spec: SweepSpec, points: list[Point], old: dict[str, Any] | None) -> dict[str, Any]:
    return {
        "name": spec.name,
        "spec": str(Path(spec.source).resolve()) if spec.source != "<dict>" else spec.source,
        "spec_content": spec.raw,
        "base_scenario": str(Path(spec.base.source).resolve()) if spec.base.source else "",
        "n_points": len(points),
        "columns": spec.columns,
        "success": (
            f"exit_status == completed and final_position_error_m < {spec.max_final_error_m} m"
        ),
        "created": (old or {}).get("created", time.strftime("%Y-%m-%dT%H:%M:%S")),
        "sessions": list((old or {}).get("sessions", [])),
        "points": [{"index": p.index, "id": p.id, "values": p.values} for p in points],
    }


def _read_manifest(path: Path) -> dict[str, Any] | None:
    try:
        data = json.loads(path.read_text())
    except (OSError, ValueError):
        return None
    return data if isinstance(data, dict) else None


def _write_log_dir(run_dir: Path, sc: Scenario, out: Mapping[str, Any]) -> None:
    """A point's run directory (``runs/<id>/``), one transaction like ``ct-pin run``'s.

    Written before the point's row: killed in between, the point runs again on resume and
    replaces it. A failed point's directory holds its config and is marked ``INCOMPLETE``.
    """
    with RunDirectory(run_dir, replace=True) as rd:
        write_yaml(rd.work / "config.yaml", scenario_to_dict(sc, relative_to=rd.path))
        if "summary" in out:
            write_json(rd.work / "summary.json", out["summary"])
        if "log" in out:
            write_npz(rd.work / "log.npz", out["log"])
        complete = "summary" in out and "log" in out
        rd.commit(complete=complete, why=str(out.get("error", "no log")))


def _start_client(workers: int | None, scheduler: str | None) -> tuple[Any, Any, str]:
    """A Dask client: on ``scheduler``, or on a new local cluster of ``workers`` processes."""
    try:
        from distributed import Client, LocalCluster
    except ImportError as exc:  # pragma: no cover - a dependency
        raise CtPinError(f"ct-pin sweep needs dask.distributed: {exc}") from None
    if scheduler:
        try:
            client = Client(scheduler, timeout="20s")
        except (OSError, TimeoutError) as exc:
            raise CtPinError(f"cannot reach the Dask scheduler at {scheduler}: {exc}") from None
        try:
            client.wait_for_workers(1, timeout=120)
        except TimeoutError:
            client.close()
            raise CtPinError(
                f"no Dask worker joined the scheduler at {scheduler} in 120 s"
            ) from None
        return client, None, f"scheduler {scheduler}"
    n = workers or available_cores()
    import logging

    import dask

    # The workers' background wake-ups (statistical profiler every 10 ms, monitors every
    # 0.5 s) take the GIL from the simulation thread: ~10 % per run, measured. Without a
    # dashboard nobody reads them. The nanny hands this config to the worker processes.
    with dask.config.set(LOCAL_WORKER_CONFIG):
        cluster = LocalCluster(
            n_workers=n,
            threads_per_worker=1,
            processes=True,
            host="127.0.0.1",
            dashboard_address=None,
            # no dashboard; the scheduler's small HTTP server (health, metrics) on a free port
            scheduler_kwargs={"dashboard_address": "127.0.0.1:0"},
            # CRITICAL, not ERROR: a worker whose scheduler closes under it (a full disk, Ctrl-C,
            # a busy machine at shutdown) logs a heartbeat traceback; what a run hit comes back
            # as its task's exception, which the sweep records in results.csv.
            silence_logs=logging.CRITICAL,
        )
    client = Client(cluster)
    # Ctrl-C reaches the whole process group: let the client stop the workers cleanly instead.
    with contextlib.suppress(Exception):
        client.run(_ignore_sigint)
    return client, cluster, f"local cluster of {n} workers"


def _ignore_sigint() -> None:
    """Run on local workers: leave SIGINT (Ctrl-C) to the client that owns them."""
    import signal

    with contextlib.suppress(ValueError):  # not the main thread: nothing to do
        signal.signal(signal.SIGINT, signal.SIG_IGN)


LOCAL_WORKER_CONFIG: dict[str, Any] = {
    "distributed.worker.profile.enabled": False,
    "distributed.admin.system-monitor.interval": "5s",
    "distributed.worker.memory.monitor-interval": "5s",
}
"""Dask settings of the local cluster's workers (see :func:`_start_client`)."""


class _DropSyncCancelNameError:
    """Drop the one traceback distributed's ``sync`` logs when Ctrl-C lands too early.

    ``distributed.utils.sync`` schedules ``cancel()`` on the event loop when a
    KeyboardInterrupt interrupts its wait; if the wait began before the coroutine bound
    ``future``, ``cancel`` raises ``NameError`` and tornado logs it with a traceback
    (distributed 2026.11). Nothing is lost (the run is being cancelled anyway), but a user
    who pressed Ctrl-C would read a traceback. Only that record is dropped.
    """

    def filter(self, record: Any) -> bool:
        exc = record.exc_info[1] if record.exc_info else None
        if not isinstance(exc, NameError) or "'future'" not in str(exc):
            return True
        tb = exc.__traceback__
        while tb is not None and tb.tb_next is not None:
            tb = tb.tb_next
        code = tb.tb_frame.f_code if tb is not None else None
        return not (
            code is not None and code.co_name == "cancel" and "distributed" in code.co_filename
        )


_SYNC_CANCEL_FILTER = _DropSyncCancelNameError()


def _close(client: Any, cluster: Any) -> None:
    with contextlib.suppress(Exception):
        client.close(timeout=10)
    if cluster is not None:
        with contextlib.suppress(Exception):
            cluster.close(timeout=20)


def _total_threads(client: Any) -> int:
    try:
        return max(1, sum(client.nthreads().values()))
    except Exception:  # the scheduler went away: the next result will say so
        return 1


def run_sweep(
    path_or_spec: str | Path | SweepSpec,
    out_dir: str | Path | None = None,
    workers: int | None = None,
    scheduler: str | None = None,
    *,
    logs: bool | None = None,
    max_runs: int | None = None,
    retry_errors: bool = False,
    progress: bool = True,
    warm: bool = True,
    report: bool = True,
    on_result: Callable[[dict[str, Any]], None] | None = None,
) -> Path:
    """Run (or resume) a sweep and write its table, manifest and report.

    Args:
        path_or_spec: a sweep YAML file or a loaded :class:`SweepSpec`.
        out_dir: the output folder (default ``runs/sweeps/<name>/``); an existing one resumes.
        workers: local cluster size (default: the cores available); ignored with ``scheduler``.
        scheduler: address of an existing Dask scheduler (``tcp://host:8786``).
        logs: bring full logs back into ``runs/<id>/`` (default: the sweep file's ``logs``).
        max_runs: run at most this many of the remaining points in this session.
        retry_errors: run again the points whose row is an error.
        progress: show a progress bar.
        warm: build every worker's caches (FL surface, numba) before submitting.
        report: write ``report.md`` and the plots at the end.
        on_result: called with each new row as it is recorded (tests, live monitoring). An
            exception from it stops the sweep like Ctrl-C (and is raised again).

    Returns:
        The results table path (``results.csv``).

    Raises:
        ConfigError: an invalid sweep file.
        CtPinError: the output folder belongs to another sweep or is in use, no scheduler.
        KeyboardInterrupt: after cancelling the pending runs, closing the cluster and keeping
            every finished row.
    """
    spec = path_or_spec if isinstance(path_or_spec, SweepSpec) else load_sweep(path_or_spec)
    out = Path(out_dir) if out_dir is not None else default_out_dir(spec)
    want_logs = spec.logs if logs is None else logs
    with _lock(out):
        points = expand(spec, out)
        table_path = out / "results.csv"
        table = ResultsTable(table_path, table_columns(spec))
        previous = read_results(table_path)
        last: dict[str, dict[str, Any]] = {}
        for r in previous:
            last[r["id"]] = r
        done = {
            pid
            for pid, r in last.items()
            if not (retry_errors and str(r.get("status", "")).startswith("error"))
        }
        todo = [p for p in points if p.id not in done]
        if max_runs is not None:
            todo = todo[: max(0, max_runs)]
        manifest_path = out / "sweep.json"
        manifest = _manifest(spec, points, _read_manifest(manifest_path))
        for old in manifest["sessions"]:  # we hold the lock: a session still running was killed
            if isinstance(old, dict) and old.get("status") == "running":
                old["status"] = "killed"
        session = len(manifest["sessions"]) + 1
        sess: dict[str, Any] = {
            "session": session,
            "started": time.strftime("%Y-%m-%dT%H:%M:%S"),
            "code": _git_head(),
            "to_run": len(todo),
            "ran": 0,
            "errors": 0,
            "status": "running",
        }
        manifest["sessions"].append(sess)
        write_json(manifest_path, manifest)
        n_done = sum(1 for p in points if p.id in done)
        try:
            if todo:
                _execute(
                    spec,
                    todo,
                    out,
                    table,
                    session,
                    sess,
                    workers,
                    scheduler,
                    want_logs,
                    progress,
                    warm,
                    n_done,
                    len(points),
                    on_result,
                )
            sess["status"] = "completed"
        except Terminated:
            sess["status"] = "terminated"
            raise
        except OutputError as exc:  # a full disk: every finished row is in the table
            sess["status"] = "failed"
            raise RunFailedError(
                f"{exc}; the finished runs are in {table_path}: free some space and run the same "
                "command again to resume"
            ) from None
        except BaseException:
            sess["status"] = "interrupted"
            raise
        finally:
            table.close()
            sess["ended"] = time.strftime("%Y-%m-%dT%H:%M:%S")
            try:
                write_json(manifest_path, manifest)
            except OutputError as exc:  # the table is what matters; say so, do not mask
                print(f"warning: {exc}", file=sys.stderr)
            if report:
                try:
                    write_report(spec, out, points)
                except Exception as exc:  # a report failure must not lose the sweep
                    print(f"warning: sweep report failed: {exc}", file=sys.stderr)
    return table_path


def _execute(
    spec: SweepSpec,
    todo: list[Point],
    out: Path,
    table: ResultsTable,
    session: int,
    sess: dict[str, Any],
    workers: int | None,
    scheduler: str | None,
    logs: bool,
    progress: bool,
    warm: bool,
    n_done: int,
    n_total: int,
    on_result: Callable[[dict[str, Any]], None] | None,
) -> None:
    """Submit ``todo`` in a bounded window, record results as they finish."""
    from distributed import as_completed
    from tqdm import tqdm

    cache: dict[str, Any] = {}

    def task(p: Point) -> dict[str, Any]:
        return make_task(p, logs, cache)

    import logging

    tornado_log = logging.getLogger("tornado.application")
    tornado_log.addFilter(_SYNC_CANCEL_FILTER)  # removed in the ``finally`` below
    t_start = time.perf_counter()
    try:
        client, cluster, where = _start_client(workers, scheduler)
    except BaseException:
        tornado_log.removeFilter(_SYNC_CANCEL_FILTER)
        raise
    sess["backend"] = where
    token = uuid.uuid4().hex[:8]
    futures: dict[str, tuple[Any, Point]] = {}
    bar = None
    try:
        sess["startup_s"] = round(time.perf_counter() - t_start, 3)
        if warm:
            t0 = time.perf_counter()
            first = task(todo[0])
            client.gather(
                [
                    client.submit(
                        warm_up,
                        first,
                        workers=[addr],
                        allow_other_workers=False,
                        pure=False,
                        key=f"ct-pin-warm-up-{k}-{token}",
                    )
                    for k, addr in enumerate(client.nthreads())
                ]
            )
            sess["warm_up_s"] = round(time.perf_counter() - t0, 3)
        t_submit = time.perf_counter()
        queue = iter(todo)
        ac = as_completed()

        def submit_next() -> bool:
            p = next(queue, None)
            if p is None:
                return False
            f = client.submit(run_point, task(p), key=f"ct-pin-{p.id}-{token}", pure=False)
            futures[f.key] = (f, p)
            ac.add(f)
            return True

        def window() -> int:
            return max(4, 2 * _total_threads(client))

        w = window()
        while len(futures) < w and submit_next():
            pass
        bar = tqdm(
            total=n_total,
            initial=n_done,
            desc=f"sweep {spec.name}",
            unit="run",
            disable=not progress,
            mininterval=0.5,
            dynamic_ncols=True,
        )
        ok = 0
        for fut in ac:
            f, p = futures.pop(fut.key)
            try:
                res = f.result()
            except Exception as exc:  # a worker died, the task was lost, ...
                res = {"id": p.id, "error": f"{type(exc).__name__}: {exc}"}
            row = _row(p, res, spec, session)
            if logs:  # before the row: see _write_log_dir
                _write_log_dir(out / "runs" / p.id, p.scenario, res)
            table.append(row)
            sess["ran"] += 1
            if "error" in res:
                sess["errors"] += 1
            ok += bool(row["success"])
            bar.update(1)
            bar.set_postfix(ok=ok, errors=sess["errors"], refresh=False)
            elapsed = time.perf_counter() - t_submit
            sess["sweep_s"] = round(elapsed, 3)
            sess["runs_per_minute"] = round(60.0 * sess["ran"] / elapsed, 2) if elapsed else None
            if on_result is not None:
                on_result(row)
            w = window()
            while len(futures) < w and submit_next():
                pass
    except BaseException:
        with contextlib.suppress(Exception):
            client.cancel([f for f, _ in futures.values()])
        raise
    finally:
        if bar is not None:
            bar.close()
        _close(client, cluster)
        tornado_log.removeFilter(_SYNC_CANCEL_FILTER)
