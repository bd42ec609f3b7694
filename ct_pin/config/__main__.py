"""``python -m ct_pin.config > docs/config.md``: the scenario reference (docs/config.md)."""

from ct_pin.config.scenario import config_reference_markdown

print(config_reference_markdown(), end="")
