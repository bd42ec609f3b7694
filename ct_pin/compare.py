"""``ct-pin compare``: one scenario flown once per allocator, side by side."""

from __future__ import annotations

import argparse
from typing import Any


def register(sub: Any) -> None:
    """Add ``compare`` to the ``ct-pin`` subcommands (filled in by the allocation stage)."""
    _ = (sub, argparse)
