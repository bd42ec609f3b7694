"""Fault injection: rotor and drone failures and F/T sensor faults, switched on at given times.

Faults come from the scenario's ``faults`` list (:class:`ct_pin.config.scenario.FaultConfig`). Each
control step :meth:`FaultInjector.update` sets the plant's rotor effectiveness and stuck rotors
and the sensors' extra bias, noise and dropout; with ``fault_detection.inform_allocator`` the
allocator learns the remaining rotor effectiveness ``fault_detection.delay`` seconds after a
rotor or drone fault starts (or ends). A stuck rotor is not reported: it keeps producing its
fixed thrust, which the allocator's rotor-effectiveness model cannot describe.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ct_pin.config.scenario import FaultConfig, FaultDetection
from ct_pin.control.allocation import Allocator
from ct_pin.errors import ConfigError
from ct_pin.plant.dynamics import Plant
from ct_pin.plant.sensors import FtSensors
from ct_pin.spatial import FloatArray

ROTOR_KINDS = ("rotor_effectiveness", "rotor_stuck", "drone_lost")


@dataclass
class FaultEvent:
    """A fault switching on or off (for the run's summary)."""

    t: float
    description: str


@dataclass
class FaultInjector:
    """Applies the scenario's faults to the plant, the sensors and (optionally) the allocator.

    Args:
        faults: the faults.
        detection: whether and when the allocator is told.
        plant: the plant (rotor effectiveness and stuck rotors).
        sensors: the F/T sensors (bias, noise, dropout).
        allocator: the allocator to inform.
        source: the scenario file, for error messages.
    """

    faults: tuple[FaultConfig, ...]
    detection: FaultDetection
    plant: Plant
    sensors: FtSensors
    allocator: Allocator
    source: str = ""
    events: list[FaultEvent] = field(default_factory=list)

    def __post_init__(self) -> None:
        n = self.plant.n
        for i, f in enumerate(self.faults):
            if f.drone > n:
                raise ConfigError(
                    f"drone {f.drone} does not exist: the URDF has drones 1..{n}",
                    self.source,
                    f"faults[{i}].drone",
                )
        self._active = [False] * len(self.faults)
        self._informed_health = np.ones((n, 4))

    @staticmethod
    def _on(f: FaultConfig, t: float) -> bool:
        return t >= f.at and (f.duration <= 0 or t < f.at + f.duration)

    def health(self, t: float) -> FloatArray:
        """Rotor effectiveness at time t (stuck rotors count as healthy), shape (n, 4)."""
        eff = np.ones((self.plant.n, 4))
        for f in self.faults:
            if not self._on(f, t):
                continue
            if f.kind == "rotor_effectiveness":
                eff[f.drone - 1, f.rotor - 1] = min(eff[f.drone - 1, f.rotor - 1], f.effectiveness)
            elif f.kind == "drone_lost":
                eff[f.drone - 1, :] = 0.0
        return eff

    def update(self, t: float) -> None:
        """Apply the faults that are on at time t (s)."""
        if not self.faults:
            return
        n = self.plant.n
        changed = False
        for k, f in enumerate(self.faults):
            on = self._on(f, t)
            if on != self._active[k]:
                self._active[k] = on
                changed = True
                what = f"{f.kind} drone {f.drone}" + (
                    f" rotor {f.rotor}" if f.kind.startswith("rotor") else ""
                )
                self.events.append(FaultEvent(t, f"{what} {'on' if on else 'off'}"))
        if changed or any(f.kind == "sensor_drift" for f in self.faults):
            self.plant.effectiveness = self.health(t)
            self.plant.stuck = {
                (f.drone - 1, f.rotor - 1): f.thrust
                for f, on in zip(self.faults, self._active, strict=True)
                if on and f.kind == "rotor_stuck"
            }
            bias = np.zeros((n, 6))
            std = np.zeros((n, 6))
            dropout = np.zeros(n, dtype=bool)
            for f, on in zip(self.faults, self._active, strict=True):
                if not on:
                    continue
                i = f.drone - 1
                if f.kind == "sensor_bias":
                    bias[i] += np.concatenate([f.force, f.torque])
                elif f.kind == "sensor_drift":
                    bias[i] += (t - f.at) * np.concatenate([f.force, f.torque])
                elif f.kind == "sensor_noise":
                    std[i] += [f.force_std] * 3 + [f.torque_std] * 3
                elif f.kind == "sensor_dropout":
                    dropout[i] = True
            self.sensors.set_faults(bias, std, dropout)
        if self.detection.inform_allocator:
            known = self.health(t - self.detection.delay)
            if not np.array_equal(known, self._informed_health):
                self._informed_health = known
                self.allocator.set_drone_health(known)
                self.events.append(FaultEvent(t, "allocator informed of rotor health"))
