"""ct-pin: cooperative transport of an offset-CG payload by rigidly attached quadrotors.

The public API (``docs/api.md``): :func:`load_scenario`, :func:`run`, :func:`load_run` (whose
``dataset`` and ``frame()`` give the log as an ``xarray.Dataset`` and a pandas DataFrame;
:func:`log_dataset` does it for an in-memory log), :func:`load_sweep_results`, and the types a
plug-in allocator or per-drone controller uses.
"""

from typing import TYPE_CHECKING, Any

from ct_pin.errors import AllocationError, ConfigError, CtPinError, SimulationError, UrdfError

if TYPE_CHECKING:
    from ct_pin.api import (
        Run,
        dataset_frame,
        load_run,
        load_scenario,
        load_sweep_results,
        log_dataset,
        run,
    )
    from ct_pin.config.scenario import Scenario
    from ct_pin.control.allocation import AllocationLimits, AllocationResult
    from ct_pin.control.interfaces import DroneController, DroneKnowledge, DroneObservation
    from ct_pin.control.reference import Reference
    from ct_pin.model.geometry import AssemblyGeometry, DroneGeometry
    from ct_pin.signals import ObjectState
    from ct_pin.sim.loop import Simulation
    from ct_pin.sim.run import RunResult

# Imported on first use (PEP 562): `import ct_pin.errors` or the CLI's start-up stays light,
# so a Ctrl-C in the first second reaches the CLI's own handler instead of an import.
_LAZY = {
    "Run": "ct_pin.api",
    "dataset_frame": "ct_pin.api",
    "load_run": "ct_pin.api",
    "load_scenario": "ct_pin.api",
    "load_sweep_results": "ct_pin.api",
    "log_dataset": "ct_pin.api",
    "run": "ct_pin.api",
    "Scenario": "ct_pin.config.scenario",
    "AllocationLimits": "ct_pin.control.allocation",
    "AllocationResult": "ct_pin.control.allocation",
    "DroneController": "ct_pin.control.interfaces",
    "DroneKnowledge": "ct_pin.control.interfaces",
    "DroneObservation": "ct_pin.control.interfaces",
    "Reference": "ct_pin.control.reference",
    "AssemblyGeometry": "ct_pin.model.geometry",
    "DroneGeometry": "ct_pin.model.geometry",
    "ObjectState": "ct_pin.signals",
    "Simulation": "ct_pin.sim.loop",
    "RunResult": "ct_pin.sim.run",
}


def __getattr__(name: str) -> Any:
    module = _LAZY.get(name)
    if module is None:
        raise AttributeError(f"module 'ct_pin' has no attribute {name!r}")
    import importlib

    value = getattr(importlib.import_module(module), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted(__all__)


__version__ = "0.1.0"

__all__ = [
    "AllocationError",
    "AllocationLimits",
    "AllocationResult",
    "AssemblyGeometry",
    "ConfigError",
    "CtPinError",
    "DroneController",
    "DroneGeometry",
    "DroneKnowledge",
    "DroneObservation",
    "ObjectState",
    "Reference",
    "Run",
    "RunResult",
    "Scenario",
    "Simulation",
    "SimulationError",
    "UrdfError",
    "__version__",
    "dataset_frame",
    "load_run",
    "load_scenario",
    "load_sweep_results",
    "log_dataset",
    "run",
]
