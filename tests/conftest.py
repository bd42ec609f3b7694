from __future__ import annotations

import os
from pathlib import Path

import pytest

# The suite checks results, never speed: it compiles at the quick tier (ct_pin/jit.py) and never
# starts the background build of the full one. Set before ct_pin (and numba) is imported.
os.environ.setdefault("CT_PIN_JIT", "quick")
os.environ.setdefault("CT_PIN_COMPILE_HELPER", "0")  # one test turns it on (test_jit_tiers)

from hypothesis import settings

from ct_pin.model.urdf import AssemblyModel

# Property tests draw the same examples on every run (CI caught a new counterexample on one run
# and not the next): a failure is reproducible, and the suite's verdict is the code's, not the
# draw's. HYPOTHESIS_PROFILE=explore draws new examples, to search for counterexamples on
# purpose; add what it finds as an @example.
settings.register_profile("ct-pin", derandomize=True, database=None, print_blob=True)
settings.register_profile("explore", derandomize=False, print_blob=True)
settings.load_profile(os.environ.get("HYPOTHESIS_PROFILE", "ct-pin"))

ROOT = Path(__file__).resolve().parent.parent
PAPER_URDF = ROOT / "urdf" / "paper_triangle.urdf"
CONFIGS = ROOT / "configs"


@pytest.fixture(scope="session")
def paper_model() -> AssemblyModel:
    return AssemblyModel(PAPER_URDF)


#: Overall wall-clock budget (s) of any wait in the tests: a browser run, a server's answer, a
#: subprocess reaching a state. Waits poll for their condition and end as soon as it holds, so
#: the budget only bounds how long a test takes to report a hang; it is generous on purpose (a
#: slow or busy machine must never fail a test). ``CT_PIN_TEST_WAIT_S`` overrides it.
WAIT_BUDGET_S = float(os.environ.get("CT_PIN_TEST_WAIT_S", "300"))
