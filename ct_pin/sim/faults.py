"""Fault injection: rotor and drone failures and F/T sensor faults, switched on at given times.

Faults come from the scenario's ``faults`` list (:class:`ct_pin.config.scenario.FaultConfig`).
They act through segments of the run loop's packed state, written in place: rotor effectiveness
and stuck rotors (``EFFECTIVENESS``, ``STUCK``, read by the motors), and each sensor's bias, bias
drift, noise and dropout (``BIAS``, ``DRIFT``, ``NOISE_STD``, ``DROPOUT``, read by the sensors).
Nothing changes between two fault events, so the loop calls :meth:`FaultInjector.update` only
when the time reaches :attr:`FaultInjector.next_time` (one comparison per step); a drifting
bias grows inside the compiled step. With ``fault_detection.inform_allocator`` the allocator
learns the remaining rotor effectiveness ``fault_detection.delay`` seconds after a rotor or
drone fault starts (or ends). A stuck rotor is not reported: it keeps producing its fixed
thrust, which the allocator's rotor-effectiveness model cannot describe.

Noise of several sources adds in quadrature (independent Gaussians); biases add.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from ct_pin.config.scenario import FaultConfig, FaultDetection
from ct_pin.errors import ConfigError
from ct_pin.spatial import FloatArray

ROTOR_KINDS = ("rotor_effectiveness", "rotor_stuck", "drone_lost")


@dataclass
class FaultEvent:
    """A fault switching on or off (for the run's summary)."""

    t: float
    description: str


@dataclass
class FaultTargets:
    """The packed-state segments faults write (views; written in place, never replaced).

    Attributes:
        effectiveness: rotor effectiveness (n, 4).
        stuck: stuck rotor thrust (N), NaN where not stuck (n, 4).
        bias: sensor bias, sensor axes (n, 6).
        drift: sensor bias drift per second, sensor axes (n, 6).
        noise_std: sensor noise standard deviation, sensor axes (n, 6).
        dropout: 1 where the sensor reports NaN (n,).
    """

    effectiveness: FloatArray
    stuck: FloatArray
    bias: FloatArray
    drift: FloatArray
    noise_std: FloatArray
    dropout: FloatArray


def _on(f: FaultConfig, t: float) -> bool:
    return t >= f.at and (f.duration <= 0 or t < f.at + f.duration)


def rotor_health(faults: tuple[FaultConfig, ...], n: int, t: float) -> FloatArray:
    """Rotor effectiveness at time t (stuck rotors count as healthy), shape (n, 4)."""
    eff = np.ones((n, 4))
    for f in faults:
        if not _on(f, t):
            continue
        if f.kind == "rotor_effectiveness":
            eff[f.drone - 1, f.rotor - 1] = min(eff[f.drone - 1, f.rotor - 1], f.effectiveness)
        elif f.kind == "drone_lost":
            eff[f.drone - 1, :] = 0.0
    return eff


class FaultInjector:
    """Applies the scenario's faults to the packed state and (optionally) informs the allocator.

    Args:
        faults: the faults.
        detection: whether and when the allocator is told.
        n: number of drones.
        targets: the segments to write.
        base_std: the sensors' own noise standard deviation, sensor axes, shape (6,).
        base_bias: the sensors' own bias, sensor axes, shape (6,).
        allocator: the allocator to inform (anything with ``set_drone_health``, or None).
        source: the scenario file, for error messages.
    """

    def __init__(
        self,
        faults: tuple[FaultConfig, ...],
        detection: FaultDetection,
        n: int,
        targets: FaultTargets,
        base_std: FloatArray,
        base_bias: FloatArray,
        allocator: Any = None,
        source: str = "",
    ) -> None:
        for i, f in enumerate(faults):
            if f.drone > n:
                raise ConfigError(
                    f"drone {f.drone} does not exist: the URDF has drones 1..{n}",
                    source,
                    f"faults[{i}].drone",
                )
        self.faults, self.detection, self.n, self.targets = faults, detection, n, targets
        self.base_std = np.broadcast_to(np.asarray(base_std, float), (n, 6))
        self.base_bias = np.broadcast_to(np.asarray(base_bias, float), (n, 6))
        self.allocator = allocator
        self.events: list[FaultEvent] = []
        self._active = [False] * len(faults)
        self._informed = np.ones((n, 4))
        self.drifting = any(f.kind == "sensor_drift" for f in faults)
        self.noisy = any(f.kind in ("sensor_noise", "sensor_bias", "sensor_drift") for f in faults)
        # Every time at which something changes: each fault's start and end, and (if the
        # allocator is informed) the same times plus the detection delay.
        times = {f.at for f in faults} | {f.at + f.duration for f in faults if f.duration > 0}
        if detection.inform_allocator:
            times |= {x + detection.delay for x in times}
        self._times = sorted(times)
        self._k = 0
        targets.effectiveness[:] = 1.0
        targets.stuck[:] = np.nan
        targets.bias[:] = self.base_bias
        targets.drift[:] = 0.0
        targets.noise_std[:] = self.base_std
        targets.dropout[:] = 0.0

    @property
    def next_time(self) -> float:
        """The next time at which :meth:`update` has something to do (inf: never)."""
        return self._times[self._k] if self._k < len(self._times) else math.inf

    def update(self, t: float) -> None:
        """Apply the faults that are on at time t (s); call when ``t >= next_time``."""
        while self._k < len(self._times) and self._times[self._k] <= t:
            self._k += 1
        changed = False
        for k, f in enumerate(self.faults):
            on = _on(f, t)
            if on != self._active[k]:
                self._active[k] = on
                changed = True
                what = f"{f.kind} drone {f.drone}" + (
                    f" rotor {f.rotor}" if f.kind.startswith("rotor") else ""
                )
                self.events.append(FaultEvent(t, f"{what} {'on' if on else 'off'}"))
        if changed:
            self._write(t)
        if self.detection.inform_allocator and self.allocator is not None:
            known = rotor_health(self.faults, self.n, t - self.detection.delay)
            if not np.array_equal(known, self._informed):
                self._informed = known
                self.allocator.set_drone_health(known)
                self.events.append(FaultEvent(t, "allocator informed of rotor health"))

    def _write(self, t: float) -> None:
        tg, n = self.targets, self.n
        tg.effectiveness[:] = rotor_health(self.faults, n, t)
        tg.stuck[:] = np.nan
        bias = self.base_bias.copy()
        drift = np.zeros((n, 6))
        var = self.base_std**2
        dropout = np.zeros(n)
        for f, on in zip(self.faults, self._active, strict=True):
            if not on:
                continue
            i = f.drone - 1
            if f.kind == "rotor_stuck":
                tg.stuck[i, f.rotor - 1] = f.thrust
            elif f.kind == "sensor_bias":
                bias[i] += np.concatenate([f.force, f.torque])
            elif f.kind == "sensor_drift":
                rate = np.concatenate([f.force, f.torque])
                bias[i] += (t - f.at) * rate
                drift[i] += rate
            elif f.kind == "sensor_noise":
                var[i] += np.array([f.force_std] * 3 + [f.torque_std] * 3) ** 2
            elif f.kind == "sensor_dropout":
                dropout[i] = 1.0
        tg.bias[:] = bias
        tg.drift[:] = drift
        tg.noise_std[:] = np.sqrt(var)
        tg.dropout[:] = dropout
