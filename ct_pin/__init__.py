"""ct-pin: cooperative transport of an offset-CG payload by rigidly attached quadrotors.

The public API (``docs/api.md``): :func:`load_scenario`, :func:`run`, :func:`load_run`, and the
types a plug-in allocator or per-drone controller uses.
"""

from ct_pin.api import Run, load_run, load_scenario, run
from ct_pin.config.scenario import Scenario
from ct_pin.control.allocation import AllocationLimits, AllocationResult
from ct_pin.control.interfaces import DroneController, DroneKnowledge, DroneObservation
from ct_pin.control.reference import Reference
from ct_pin.errors import AllocationError, ConfigError, CtPinError, SimulationError, UrdfError
from ct_pin.model.geometry import AssemblyGeometry, DroneGeometry
from ct_pin.signals import ObjectState
from ct_pin.sim.loop import Simulation
from ct_pin.sim.run import RunResult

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
    "load_run",
    "load_scenario",
    "run",
]
