"""Loading a scenario with command-line style overrides (``--allocator``, ``--set FIELD=VALUE``).

Shared by the command line (``ct-pin run``) and :func:`ct_pin.experiments.compare.compare`.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

from ct_pin.config.scenario import (
    Scenario,
    check_thrust_law,
    load_scenario,
    replace_field,
    replace_fields,
    thrust_law_conflict,
)
from ct_pin.errors import ConfigError, CtPinError
from ct_pin.io import parse_yaml


def _short(text: str) -> str:
    shown = repr(text)
    return shown if len(shown) <= 60 else shown[:56] + " ..."


def load_with_overrides(
    config: str | Path,
    allocator: str | None = None,
    overrides: Sequence[str] = (),
    adapt_thrust_law: bool = False,
    adapt_belief: bool = False,
) -> Scenario:
    """Load a scenario YAML, then set ``allocator.type`` and each ``FIELD=VALUE`` override.

    Args:
        config: the scenario YAML.
        allocator: ``allocator.type`` to use instead of the file's, or None to keep it.
        overrides: ``FIELD=VALUE`` items, the field a dotted path (``controller.gains.kp``) and
            the value parsed as YAML (``duration=5``, ``sensors.force_bias=[0, 0, 1]``).
        adapt_thrust_law: fly ``thrust_law: feedforward`` where the scenario's ``paper`` law
            cannot fly the allocator (``compare`` does, and says so) instead of refusing.
        adapt_belief: fly the shared belief (``estimation.per_drone_belief: false``) where the
            allocator cannot fly per-drone beliefs (the QP; ``compare`` does, and says so)
            instead of refusing.

    Raises:
        CtPinError: an item without ``=`` or with a value that is not YAML.
        ConfigError: the file, or a field or value it does not accept.
    """
    sc = load_scenario(config, check=False)
    items: list[tuple[str, object]] = [("allocator.type", allocator)] if allocator else []
    for item in overrides:
        if "=" not in item:
            raise CtPinError(f"--set expects FIELD=VALUE (e.g. duration=5), got {item!r}")
        key, value = item.split("=", 1)
        try:
            parsed = parse_yaml(value, f"--set {key}")
        except ConfigError as exc:
            raise CtPinError(
                f"--set {key}: cannot parse value {_short(value)}: {' '.join(exc.detail.split())}"
            ) from None
        items.append((key, parsed))
    if items:  # validated with every override set: fields valid only together, in any order
        try:
            sc = replace_fields(sc, items)
        except ConfigError as exc:
            if not (adapt_belief and exc.field == "estimation.per_drone_belief"):
                raise
            sc = replace_fields(sc, [*items, ("estimation.per_drone_belief", False)])
    if adapt_thrust_law and thrust_law_conflict(sc) is not None:
        sc = replace_field(sc, "controller.thrust_law", "feedforward")
    check_thrust_law(sc)
    return sc
