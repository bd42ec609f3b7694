"""ct-pin: cooperative transport of an offset-CG payload by rigidly attached quadrotors."""

from ct_pin.errors import AllocationError, ConfigError, CtPinError, SimulationError, UrdfError

__version__ = "0.1.0"

__all__ = [
    "AllocationError",
    "ConfigError",
    "CtPinError",
    "SimulationError",
    "UrdfError",
    "__version__",
]
