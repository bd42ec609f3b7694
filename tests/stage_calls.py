"""Calling the package's compiled drone stages with explicit arrays (test helpers).

The run loop hands :func:`ct_pin.control.drone.process_readings` and
:func:`ct_pin.control.drone.drone_step` segments of its packed state; the unit tests call them
the same way, with arrays built from a :class:`DroneControllers`' parameters. ``rows`` selects
the drones a call sees: ``rows=[i]`` is a one-drone call that has drone i's data only (its
static parameters and its own readings), the decentralisation tests' yardstick.

This is test code that *calls* the compiled functions; the independent oracles are in
``tests/oracles`` and never call them.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from ct_pin.control.drone import DroneControllers, drone_step, process_readings
from ct_pin.control.reference import Reference
from ct_pin.signals import ObjectState
from ct_pin.spatial import FloatArray


class DroneState:
    """The drones' controller state the run loop keeps in its layout (``ETA_F``, ``LAST_FT``,
    ``FT_FILTERED``, the filter's started flag)."""

    def __init__(self, n: int) -> None:
        self.eta_F = np.zeros((n, 6))
        self.last = np.full((n, 6), np.nan)
        self.filtered = np.zeros((n, 6))
        self.started = np.zeros(1)


def readings(
    c: DroneControllers,
    st: DroneState,
    F_des: FloatArray,
    F_meas: FloatArray,
    dt: float,
) -> tuple[FloatArray, FloatArray, int]:
    """:func:`process_readings`: (the readings the controllers use, held flags, count held)."""
    n = F_des.shape[0]
    used, held = np.empty((n, 6)), np.empty(n)
    n_held = process_readings(
        np.ascontiguousarray(F_meas, dtype=float), np.ascontiguousarray(F_des, dtype=float),
        c.filter_gain(dt), st.last, st.filtered, st.started, used, held,
    )  # fmt: skip
    return used, held, n_held


def step(
    c: DroneControllers,
    state: ObjectState,
    ref: Reference,
    F_des: FloatArray,
    F_used: FloatArray,
    eta_F: FloatArray,
    dt: float,
    rows: Sequence[int] | None = None,
) -> dict[str, FloatArray]:
    """:func:`drone_step` for the drones in ``rows`` (default all); ``eta_F`` is updated.

    ``F_des``, ``F_used`` and ``eta_F`` have one row per drone in ``rows``; the static
    parameters are the controllers' rows ``rows``.
    """
    idx = np.arange(c.n) if rows is None else np.asarray(rows)
    n = len(idx)
    assert F_des.shape == F_used.shape == eta_F.shape == (n, 6)
    out = {
        "thrust": np.empty((n, 4)), "u": np.empty((n, 6)), "fl_inputs": np.empty((n, 4)),
        "attitude_des": np.empty((n, 2)), "rddot_z_des": np.empty(n), "collective": np.empty(n),
        "saturated": np.empty(n),
    }  # fmt: skip
    sel = lambda a: np.ascontiguousarray(a[idx], dtype=float)  # noqa: E731
    drone_step(
        np.ascontiguousarray(F_des, dtype=float), np.ascontiguousarray(F_used, dtype=float),
        eta_F, np.ascontiguousarray(ref.s_o, dtype=float), state.R_world_body, state.eta,
        state.omega, float(ref.rddot_or[2]), dt, sel(c.d_body), sel(c.R_body_sensor),
        sel(c.mixers), sel(c.m_i), sel(c.m_share), np.tile(c.gains, (n, 1)), c.surface_values,
        c.surface_range,
        c.cfg.type == "linear", c.cfg.thrust_law == "feedforward", out["thrust"], out["u"],
        out["fl_inputs"], out["attitude_des"], out["rddot_z_des"], out["collective"],
        out["saturated"], np.ascontiguousarray(c.thrust_bounds[:, idx], dtype=float),
        c.cfg.saturation == "keep_collective", c.cfg.fl_inputs == "feedback", sel(c.couple),
        c.cfg.attitude_torque == "couple",
    )  # fmt: skip
    return out
