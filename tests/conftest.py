from __future__ import annotations

from pathlib import Path

import pytest

from ct_pin.model.urdf import AssemblyModel

ROOT = Path(__file__).resolve().parent.parent
PAPER_URDF = ROOT / "urdf" / "paper_triangle.urdf"
CONFIGS = ROOT / "configs"


@pytest.fixture(scope="session")
def paper_model() -> AssemblyModel:
    return AssemblyModel(PAPER_URDF)
