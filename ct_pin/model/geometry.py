"""Static geometry and mass data of an assembly, as plain frozen dataclasses (pure numpy).

Produced from a URDF by :mod:`ct_pin.model.urdf`; consumed by allocation, mixers and controllers,
which therefore never touch Pinocchio state. Frames: B is the payload frame (geometric
centre), S_i is drone i's F/T sensor frame, whose origin is the mount point.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

from ct_pin.spatial import FloatArray, skew


def _frozen(a: FloatArray | list[float], shape: tuple[int, ...], name: str) -> FloatArray:
    arr = np.array(a, dtype=np.float64)
    if arr.shape != shape:
        raise ValueError(f"{name} must have shape {shape}, got {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} must be finite")
    arr.setflags(write=False)
    return arr


@dataclass(frozen=True)
class DroneGeometry:
    """One quadrotor, described in its sensor frame S (origin at the mount point).

    Attributes:
        name: drone name from the URDF (``drone_1``).
        mass: drone mass (kg).
        p_body_sensor: mount point in the payload frame B (m), shape (3,).
        R_body_sensor: rotation B <- S, shape (3, 3).
        p_sensor_com: drone CoM in S (m), shape (3,).
        inertia_sensor_com: rotational inertia about the CoM in S axes (kg m^2), shape (3, 3).
        p_sensor_rotors: rotor centres in S (m), shape (4, 3).
        axis_sensor_rotors: unit thrust axes of the rotors in S, shape (4, 3).
        rotor_spin: +1 if rotor k spins about +axis (its drag torque on the airframe is then
            along -axis), -1 otherwise; shape (4,).
    """

    name: str
    mass: float
    p_body_sensor: FloatArray
    R_body_sensor: FloatArray
    p_sensor_com: FloatArray
    inertia_sensor_com: FloatArray
    p_sensor_rotors: FloatArray
    axis_sensor_rotors: FloatArray
    rotor_spin: FloatArray

    def __post_init__(self) -> None:
        if not (self.mass > 0 and np.isfinite(self.mass)):
            raise ValueError(f"{self.name}: mass must be positive, got {self.mass}")
        for attr, shape in [
            ("p_body_sensor", (3,)),
            ("R_body_sensor", (3, 3)),
            ("p_sensor_com", (3,)),
            ("inertia_sensor_com", (3, 3)),
            ("p_sensor_rotors", (4, 3)),
            ("axis_sensor_rotors", (4, 3)),
            ("rotor_spin", (4,)),
        ]:
            object.__setattr__(
                self, attr, _frozen(getattr(self, attr), shape, f"{self.name}.{attr}")
            )

    @property
    def arm_length(self) -> float:
        """Mean distance (m) from the drone's CoM to its rotor centres, in the rotor plane."""
        rel = self.p_sensor_rotors - self.p_sensor_com
        return float(np.mean(np.linalg.norm(rel[:, :2], axis=1)))

    @property
    def spatial_inertia_sensor(self) -> FloatArray:
        """6x6 spatial inertia of the drone at the sensor origin, S axes, ``[linear; angular]``."""
        m, c = self.mass, self.p_sensor_com
        cx = skew(c)
        M = np.zeros((6, 6))
        M[:3, :3] = m * np.eye(3)
        M[:3, 3:] = -m * cx
        M[3:, :3] = m * cx
        M[3:, 3:] = self.inertia_sensor_com - m * cx @ cx
        return M


@dataclass(frozen=True)
class AssemblyGeometry:
    """Payload plus drones, in the payload frame B.

    Attributes:
        payload_mass: m_o (kg).
        p_body_cg: payload CG r_G in B (m), shape (3,).
        payload_inertia_cg: payload rotational inertia about its CG, B axes (kg m^2), (3, 3).
        drones: the drones, in URDF order ``drone_1 .. drone_n``.
        gravity: g (m/s^2), positive.
    """

    payload_mass: float
    p_body_cg: FloatArray
    payload_inertia_cg: FloatArray
    drones: tuple[DroneGeometry, ...]
    gravity: float = 9.81
    _cache: dict[str, Any] = field(default_factory=dict, compare=False, repr=False)

    def __post_init__(self) -> None:
        object.__setattr__(self, "p_body_cg", _frozen(self.p_body_cg, (3,), "p_body_cg"))
        object.__setattr__(
            self,
            "payload_inertia_cg",
            _frozen(self.payload_inertia_cg, (3, 3), "payload_inertia_cg"),
        )
        if not self.drones:
            raise ValueError("an assembly needs at least one drone")

    def with_payload(self, payload_mass: float, p_body_cg: FloatArray) -> AssemblyGeometry:
        """The same assembly with another payload mass (kg) and CG (in B, m, (3,)): a belief.

        The payload's inertia about its CG and the drones are kept.
        """
        return replace(
            self, payload_mass=float(payload_mass),
            p_body_cg=np.array(p_body_cg, dtype=np.float64), _cache={},
        )  # fmt: skip

    @property
    def n(self) -> int:
        """Number of drones."""
        return len(self.drones)

    @property
    def d_body_cg_mounts(self) -> FloatArray:
        """Vectors from the payload CG to each mount point in B (m), shape (n, 3)."""
        return np.array([d.p_body_sensor for d in self.drones]) - self.p_body_cg

    @property
    def drone_masses(self) -> FloatArray:
        """Drone masses (kg), shape (n,)."""
        return np.array([d.mass for d in self.drones])

    @property
    def total_mass(self) -> float:
        """Payload plus drones (kg)."""
        return float(self.payload_mass + self.drone_masses.sum())
