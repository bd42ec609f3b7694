"""The plug-in points: what an allocator and a per-drone controller receive and return.

Both are small duck-typed interfaces (``docs/api.md``), flown by the same run loop as the
built-ins:

- An **allocator** is constructed as ``cls(geometry, limits)`` (the believed
  :class:`~ct_pin.model.geometry.AssemblyGeometry` and the scenario's
  :class:`~ct_pin.control.allocation.AllocationLimits`) and has
  ``allocate(R_world_body, wrench_world_at_cg) -> AllocationResult``: the broadcast attitude and
  the desired object wrench in, per-drone wrenches and diagnostics out. It may have
  ``set_drone_health(effectiveness)`` to learn of rotor faults. The built-ins
  (:class:`~ct_pin.control.allocation.PinvAllocator` and the others) are such objects.
- A **per-drone controller** is constructed once per drone as ``cls(knowledge)`` with that
  drone's :class:`DroneKnowledge` only, and each control step its ``step(observation)`` gets
  that drone's :class:`DroneObservation` only and returns the drone's four rotor thrust
  commands. Nothing in either object refers to another drone's reading or command, so a
  plug-in cannot reach them (``tests/test_plugins.py`` checks it).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol, runtime_checkable

from ct_pin.config.scenario import ControllerConfig
from ct_pin.control.reference import Reference
from ct_pin.model.geometry import AssemblyGeometry, DroneGeometry
from ct_pin.signals import ObjectState
from ct_pin.spatial import FloatArray


@dataclass(frozen=True)
class DroneKnowledge:
    """What drone i knows before the flight (static knowledge, the same for every run).

    Attributes:
        index: the drone's index, 0-based (drone ``index + 1`` in the URDF and the logs).
        n_drones: how many drones carry the payload.
        geometry: the believed assembly: every mount point, the payload's believed mass, CG and
            inertia (static knowledge every drone has; no measurement).
        drone: this drone's own geometry (mount, rotor layout, mass), sensor frame S.
        mixer: ``[collective (N), torque_x, torque_y, torque_z (N m, sensor axes)]`` -> the
            four rotor thrusts (N), shape (4, 4).
        thrust_min: lowest rotor thrust (N).
        thrust_max: highest rotor thrust (N).
        control_dt: control period (s).
        config: the scenario's controller section (gains, thrust law, ...).
    """

    index: int
    n_drones: int
    geometry: AssemblyGeometry
    drone: DroneGeometry
    mixer: FloatArray
    thrust_min: float
    thrust_max: float
    control_dt: float
    config: ControllerConfig


@dataclass(frozen=True)
class DroneObservation:
    """What drone i receives at one control step (copies: writing them changes nothing).

    Attributes:
        t: time at the start of the step (s).
        state: the broadcast object state (one GPS/IMU on the payload).
        reference: the broadcast reference (eq. 14-19; every drone computes the same).
        wrench_des_world: this drone's allocated contact wrench ``F_i^d`` at its mount, world
            axes (N, N m), shape (6,).
        ft_world: this drone's own F/T reading at its mount, world axes (N, N m), shape (6,),
            after the built-in hold of non-finite readings and the optional low-pass filter.
    """

    t: float
    state: ObjectState
    reference: Reference
    wrench_des_world: FloatArray
    ft_world: FloatArray


@runtime_checkable
class DroneController(Protocol):
    """A per-drone controller plug-in (constructed as ``cls(knowledge: DroneKnowledge)``)."""

    def step(self, observation: DroneObservation) -> FloatArray:
        """The drone's four rotor thrust commands (N), shape (4,); the loop clips them."""
        ...
