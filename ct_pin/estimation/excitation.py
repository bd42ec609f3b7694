"""An excitation manoeuvre: a short, persistently exciting reference flown before the transfer.

The payload's mass and CG are identifiable only from motion that excites every direction of
the regressor (``docs/estimation.md`` section 3). At level hover the regressor sees only m and
the horizontal CG: the vertical CG enters through ``hat(a_o - g) r_G``, so it needs the gravity
direction to tilt in B (horizontal accelerations, tilts), and the inertia needs angular
accelerations about every axis. The manoeuvre visits offsets about the start in +x, +y (and
up), -x, -y (and down), alternating the desired yaw, and returns to the start at rest, as
pass-through waypoints of one minimum-jerk run (``docs/trajectories.md``). The transfer
follows: the scenario's own waypoints, or its goal.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from typing import Any

from ct_pin.config.scenario import Scenario, TrajectoryConfig, WaypointConfig

#: The manoeuvre's offsets from the start as multiples of the amplitude ``[x, y, z]``, and
#: its yaw as a multiple of the yaw amplitude: four directions, then back to the start.
PATTERN: tuple[tuple[float, float, float, float], ...] = (
    (1.0, 0.0, 0.0, 1.0),
    (0.0, 1.0, 0.5, -1.0),
    (-1.0, 0.0, 0.0, 1.0),
    (0.0, -1.0, -0.5, -1.0),
    (0.0, 0.0, 0.0, 0.0),
)


def excitation_waypoints(
    start: Sequence[float],
    start_yaw: float = 0.0,
    amplitude: float = 0.2,
    yaw_amplitude: float = 0.3,
    move_duration: float = 1.5,
    dwell: float = 1.0,
) -> tuple[WaypointConfig, ...]:
    """The excitation manoeuvre about ``start`` as waypoints (world, m; yaw in rad).

    Args:
        start: the position it starts and ends at (the scenario's initial position), (3,).
        start_yaw: the yaw it starts and ends at (rad).
        amplitude: offset of each excursion from the start (m).
        yaw_amplitude: yaw excursion (rad).
        move_duration: time of each of the five moves (s); a min-jerk move of length D in T
            peaks near ``5.8 D / T^2`` of acceleration (``docs/trajectories.md``).
        dwell: hold at the start at the end (s), before the transfer.

    Returns:
        Five waypoints: four passed through, the last a stop at ``start``. The manoeuvre takes
        ``5 move_duration + dwell`` seconds.
    """
    if amplitude <= 0 or move_duration <= 0 or dwell < 0:
        raise ValueError("amplitude and move_duration must be > 0 and dwell >= 0")
    x0, y0, z0 = (float(c) for c in start)
    out = []
    for k, (ux, uy, uz, uyaw) in enumerate(PATTERN):
        out.append(
            WaypointConfig(
                position=(x0 + amplitude * ux, y0 + amplitude * uy, z0 + amplitude * uz),
                yaw=start_yaw + yaw_amplitude * uyaw,
                dwell=dwell if k == len(PATTERN) - 1 else 0.0,
                duration=move_duration,
            )
        )
    return tuple(out)


def excitation_duration(move_duration: float = 1.5, dwell: float = 1.0) -> float:
    """How long :func:`excitation_waypoints` takes (s)."""
    return len(PATTERN) * move_duration + dwell


def with_excitation(sc: Scenario, extend_duration: bool = True, **kwargs: Any) -> Scenario:
    """The scenario with the excitation manoeuvre flown first, then its transfer.

    Args:
        sc: the scenario (a fixed goal, or a trajectory whose waypoints follow).
        extend_duration: lengthen ``duration`` by the manoeuvre's time.
        **kwargs: passed to :func:`excitation_waypoints` (``amplitude``, ``yaw_amplitude``,
            ``move_duration``, ``dwell``).

    Returns:
        A validated scenario; its goal is unchanged (the last waypoint).
    """
    ini = sc.initial_state
    pre = excitation_waypoints(ini.position, ini.euler_zxy[2], **kwargs)
    transfer = sc.trajectory.waypoints or (
        WaypointConfig(position=sc.goal.position, yaw=sc.goal.yaw),
    )
    traj: TrajectoryConfig = dataclasses.replace(sc.trajectory, waypoints=(*pre, *transfer))
    extra = (
        excitation_duration(kwargs.get("move_duration", 1.5), kwargs.get("dwell", 1.0))
        if extend_duration
        else 0.0
    )
    return dataclasses.replace(sc, trajectory=traj, duration=sc.duration + extra)


def excitation_yaml(waypoints: Sequence[WaypointConfig]) -> list[dict[str, Any]]:
    """Waypoints as the plain data of a scenario's ``trajectory.waypoints`` (for YAML)."""
    return [
        {"position": list(w.position), "yaw": w.yaw, "dwell": w.dwell, "duration": w.duration}
        for w in waypoints
    ]
