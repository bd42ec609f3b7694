"""Parameter sweeps and Monte Carlo studies of scenarios, run on Dask (``ct-pin sweep``).

A sweep file (``docs/sweeps.md``) names a base scenario and the fields to vary: a grid over lists
of values (optionally with linked fields that vary together) and/or random samples drawn from
distributions with a seed. Scenario fields vary by dotted path through
:func:`~ct_pin.config.scenario.replace_field`, so any field the scenario has
(now or later) can be swept.
Geometry lives in the URDF: a ``shape:`` section (the :mod:`ct_pin.model.shapes` YAML format) with
variables ``shape.<key>`` / ``shape.<key>[i]`` generates one URDF per distinct shape into the
sweep's output folder.

Execution: every point becomes one Dask task (:func:`run_point`) on a local cluster (default) or
an existing one (``--scheduler``). Only summaries travel back unless full logs are asked for.
Each finished run is appended as one line to ``results.csv`` (flushed and fsynced), so an
interrupted sweep keeps everything that finished; rerunning the same command resumes: points
are identified by a hash of the base scenario and their variable values, and those already in
the table are not run again. A run that raises becomes a row with status ``error: <message>``.

Outputs in the sweep folder: ``sweep.json`` (manifest: points, sessions), ``results.csv``,
``report.md`` and ``plots/*.png``, ``urdf/`` (generated shapes) and, with logs, ``runs/<id>/``.

Modules, lowest first:

- :mod:`~ct_pin.experiments.sweep.spec`: the sweep file (:class:`SweepSpec`, :func:`load_sweep`).
- :mod:`~ct_pin.experiments.sweep.expand`: its points (:class:`Point`, :func:`expand`).
- :mod:`~ct_pin.experiments.sweep.tasks`: the worker side (:func:`make_task`, :func:`run_point`).
- :mod:`~ct_pin.experiments.sweep.results`: ``results.csv`` (:class:`ResultsTable`).
- :mod:`~ct_pin.experiments.sweep.report`: ``report.md`` and the plots (:func:`write_report`).
- :mod:`~ct_pin.experiments.sweep.execute`: running on Dask and resuming (:func:`run_sweep`).

The command line (``ct-pin sweep``) is :mod:`ct_pin.cli.sweep`.
"""

from ct_pin.experiments.sweep.execute import (
    LOCAL_WORKER_CONFIG,
    available_cores,
    check_out_dir,
    default_out_dir,
    run_sweep,
)
from ct_pin.experiments.sweep.expand import Point, expand, scenario_identity
from ct_pin.experiments.sweep.report import write_report
from ct_pin.experiments.sweep.results import (
    SUMMARY_COLUMNS,
    ResultsTable,
    is_success,
    read_results,
    table_columns,
)
from ct_pin.experiments.sweep.spec import (
    DEFAULT_MAX_FINAL_ERROR_M,
    DISTRIBUTIONS,
    SPEC_KEYS,
    Axis,
    RandomVar,
    SweepSpec,
    Variable,
    load_sweep,
    sweep_from_dict,
)
from ct_pin.experiments.sweep.tasks import make_task, run_point, task_scenario, warm_up

__all__ = [
    "DEFAULT_MAX_FINAL_ERROR_M",
    "DISTRIBUTIONS",
    "LOCAL_WORKER_CONFIG",
    "SPEC_KEYS",
    "SUMMARY_COLUMNS",
    "Axis",
    "Point",
    "RandomVar",
    "ResultsTable",
    "SweepSpec",
    "Variable",
    "available_cores",
    "check_out_dir",
    "default_out_dir",
    "expand",
    "is_success",
    "load_sweep",
    "make_task",
    "read_results",
    "run_point",
    "run_sweep",
    "scenario_identity",
    "sweep_from_dict",
    "table_columns",
    "task_scenario",
    "warm_up",
    "write_report",
]
