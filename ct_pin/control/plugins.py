"""Finding plug-ins by name: ``package.module:Class`` or ``path/to/file.py:Class``.

A scenario names a plug-in allocator in ``allocator.type`` and a plug-in per-drone controller
in ``controller.type`` (``docs/api.md``); the CLI takes the same names
(``ct-pin compare --allocators pinv,qp,mypkg.alloc:EqualShare``).
"""

from __future__ import annotations

import importlib
import importlib.util
import sys
from pathlib import Path
from typing import Any

from ct_pin.errors import ConfigError

#: Controller types built into the compiled step.
BUILTIN_CONTROLLERS = ("fuzzy", "linear")
#: Allocator types built in.
BUILTIN_ALLOCATORS = ("pinv", "weighted_pinv", "qp")


def is_plugin(name: str) -> bool:
    """Whether ``name`` names a plug-in (``module:attribute``) rather than a built-in."""
    return ":" in name


def load_plugin(spec: str, field: str = "", source: str = "") -> Any:
    """The object ``spec`` names: ``package.module:Name`` or ``file.py:Name``.

    A file path is tried as given (relative to the working directory), then relative to the
    scenario file's folder.

    Raises:
        ConfigError: naming ``source`` and ``field``, when the module or the name cannot be
            found or the module fails to import.
    """
    module_name, sep, attr = spec.rpartition(":")
    if not sep or not module_name or not attr:
        raise ConfigError(
            f"{spec!r} is not a plug-in name: expected 'package.module:Name' or 'file.py:Name'",
            source,
            field,
        )
    try:
        if module_name.endswith(".py"):
            module = _load_file(module_name, source, field)
        else:
            module = importlib.import_module(module_name)
    except ConfigError:
        raise
    except Exception as exc:  # an import error inside the user's module
        raise ConfigError(
            f"cannot import {module_name!r} for {spec!r}: {type(exc).__name__}: {exc}",
            source,
            field,
        ) from exc
    try:
        return getattr(module, attr)
    except AttributeError:
        names = sorted(n for n in vars(module) if not n.startswith("_"))
        raise ConfigError(
            f"{module_name!r} has no {attr!r}; it defines: {', '.join(names)}", source, field
        ) from None


def _load_file(path_text: str, source: str, field: str) -> Any:
    candidates = [Path(path_text)]
    if source and not Path(path_text).is_absolute():
        candidates.append(Path(source).parent / path_text)
    for path in candidates:
        if path.is_file():
            name = f"ct_pin_plugin_{path.stem}_{abs(hash(str(path.resolve())))}"
            if name in sys.modules:
                return sys.modules[name]
            spec = importlib.util.spec_from_file_location(name, path)
            assert spec is not None and spec.loader is not None
            module = importlib.util.module_from_spec(spec)
            sys.modules[name] = module
            spec.loader.exec_module(module)
            return module
    raise ConfigError(
        f"plug-in file {path_text!r} not found (looked in: "
        f"{', '.join(str(p) for p in candidates)})",
        source,
        field,
    )
