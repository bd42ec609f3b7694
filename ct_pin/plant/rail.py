"""A payload with a moving mass: the 7-DoF plant (free flyer + prismatic rail) and its motion.

The rail (a prismatic joint ``payload_rail``, ``docs/urdf.md``) carries a mass along a line of
the payload. Its motion is prescribed (:class:`RailMotion`: a ramp or a slosh-like sine) and
enforced by a **computed-torque actuator** in the joint: at every integrator stage the joint
force ``tau`` is the one for which Pinocchio's forward dynamics (``pin.aba`` on the 7-DoF
model) gives the rail the acceleration

    s_ddot_cmd = s_ddot_d + k_d (s_dot_d - s_dot) + k_p (s_d - s)

(``aba`` is affine in ``tau``: ``a = a_0 + M^-1[:, 7th] tau``, with ``M^-1`` from
``pin.computeMinverse``). The feedforward is exact; the feedback only pulls back the
integrator's error, which RKMK4 keeps to ~1e-6 m where a ramp's acceleration steps (inside a
step) and far below where the motion is smooth. Why a joint force and not the motion
imposed on the state: a force in the joint is internal, equal and opposite on the mass and on
the payload, so the reaction the drones feel comes out of Pinocchio and momentum is exact
(the composite CG falls at g with the rotors off; ``tests/test_moving_cg.py``). Writing
``s`` and ``s_dot`` into the state would instead create momentum from nothing at every step.

The plant's state keeps the rigid plant's shape for the rest of the loop: ``q`` (7,) and
``v`` (6,) are the payload frame B's (the rigid part's, on which the drones sit), and the rail's
position and velocity are :attr:`RailPlant.rail_q`, :attr:`RailPlant.rail_v` (m, m/s).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from ct_pin.config.scenario import RailConfig
from ct_pin.model.urdf import AssemblyModel
from ct_pin.plant.dynamics import Motors, Plant, RotorParams, rkmk_stage
from ct_pin.spatial import FloatArray

#: Bandwidth of the rail actuator's feedback (rad/s): critically damped, k_p = w^2, k_d = 2 w.
#: It corrects integration round-off only (the feedforward is exact); w h = 0.05 at 1 kHz.
RAIL_BANDWIDTH = 50.0


@dataclass(frozen=True)
class RailMotion:
    """A prescribed rail position s(t) (m) and its first two derivatives.

    Attributes:
        kind: ``none`` (s = 0), ``ramp`` or ``sine`` (see
            :class:`ct_pin.config.scenario.RailConfig`), or ``free``: no actuator, the mass
            slides as the dynamics take it (the plant only: a rail has no end stops, so a
            scenario cannot ask for it; the momentum and energy checks use it).
        distance: ramp travel, sine peak-to-peak (m, signed).
        speed: ramp cruise speed (m/s).
        acceleration: ramp acceleration and braking (m/s^2).
        period: sine period (s).
        start: start time (s).
    """

    kind: str = "none"
    distance: float = 0.0
    speed: float = 0.02
    acceleration: float = 0.2
    period: float = 2.0
    start: float = 0.0

    @classmethod
    def from_config(cls, rc: RailConfig) -> RailMotion:
        """The motion a scenario's ``payload.rail`` prescribes."""
        return cls(rc.motion, rc.distance, rc.speed, rc.acceleration, rc.period, rc.start)

    @property
    def _ramp(self) -> tuple[float, float, float]:
        """Ramp phases: acceleration time (s), cruise time (s), peak speed (m/s)."""
        d, a = abs(self.distance), self.acceleration
        if d >= self.speed**2 / a:
            return self.speed / a, d / self.speed - self.speed / a, self.speed
        ta = math.sqrt(d / a)  # too short to reach the cruise speed: a triangle
        return ta, 0.0, a * ta

    @property
    def end(self) -> float:
        """When the mass comes to rest for good (s); inf for a sine."""
        if self.kind in ("none", "free"):
            return 0.0 if self.kind == "none" else math.inf
        if self.kind == "sine":
            return math.inf
        ta, tc, _ = self._ramp
        return self.start + 2.0 * ta + tc

    @property
    def span(self) -> tuple[float, float]:
        """The lowest and highest rail positions the motion visits (m)."""
        return min(0.0, self.distance), max(0.0, self.distance)

    def at(self, t: float) -> tuple[float, float, float]:
        """The rail position s (m), s_dot (m/s) and s_ddot (m/s^2) at time ``t`` (s)."""
        tau = t - self.start
        if self.kind in ("none", "free") or tau <= 0.0:
            return 0.0, 0.0, 0.0
        if self.kind == "sine":
            w = 2.0 * math.pi / self.period
            half = 0.5 * self.distance
            return (
                half * (1.0 - math.cos(w * tau)),
                half * w * math.sin(w * tau),
                (half * w * w * math.cos(w * tau)),
            )
        sign = math.copysign(1.0, self.distance)
        ta, tc, vp = self._ramp
        a, d = self.acceleration, abs(self.distance)
        if tau < ta:
            s, sd, sdd = 0.5 * a * tau * tau, a * tau, a
        elif tau < ta + tc:
            s, sd, sdd = 0.5 * a * ta * ta + vp * (tau - ta), vp, 0.0
        elif tau < 2.0 * ta + tc:
            r = 2.0 * ta + tc - tau
            s, sd, sdd = d - 0.5 * a * r * r, a * r, -a
        else:
            s, sd, sdd = d, 0.0, 0.0
        return sign * s, sign * sd, sign * sdd


class RailPlant(Plant):
    """The assembly with its moving mass free on the rail, driven along a :class:`RailMotion`.

    As :class:`~ct_pin.plant.dynamics.Plant` (rotors, faults, RKMK4 or semi-implicit Euler),
    integrated on the 7-DoF model ``am.rail.model`` (SE(3) x R). :attr:`model` stays the rigid
    assembly (the rail frozen at s = 0) that the rotor wrench matrix is built on: the drones
    sit on the rigid part, so their wrench on the root joint is the same in both models.

    Args:
        am: an assembly with a rail (``am.rail`` not None).
        rotors, dt, integrator, motors: as for :class:`~ct_pin.plant.dynamics.Plant`.
        motion: the rail's prescribed motion.
        bandwidth: the rail actuator's feedback bandwidth (rad/s).

    Attributes:
        rail_q: rail position s (m); ``rail_v`` its velocity (m/s).
        rail_force: the actuator's force on the mass along the rail at the last evaluation (N).
    """

    def __init__(
        self,
        am: AssemblyModel,
        rotors: RotorParams,
        dt: float,
        integrator: str = "rk4",
        motors: Motors | None = None,
        motion: RailMotion | None = None,
        bandwidth: float = RAIL_BANDWIDTH,
    ) -> None:
        if am.rail is None:
            raise ValueError(f"{am.urdf_path} has no rail: use Plant")
        super().__init__(am, rotors, dt, integrator, motors)
        self.rail = am.rail
        self.full = am.rail.model
        self.full_data = self.full.createData()
        self.motion = motion or RailMotion()
        self.kp, self.kd = bandwidth**2, 2.0 * bandwidth
        # external forces per joint of the 7-DoF model; the root joint's is the rotors' wrench
        self.fext = pin.StdVec_Force()
        for _ in range(self.full.njoints):
            self.fext.append(pin.Force.Zero())
        self.fext_vector = self.fext[1].vector
        self.tau_full = np.zeros(self.full.nv)
        self._ws = np.zeros((9, self.full.nv))
        self.rail_q, self.rail_v, _ = self.motion.at(0.0)
        self.rail_force = 0.0

    def set_state(self, q: FloatArray, v: FloatArray, t: float = 0.0) -> None:
        """Payload configuration (7,), local velocity (6,) and time; the rail where it is due."""
        super().set_state(q, v, t)
        self.rail_q, self.rail_v, _ = self.motion.at(self.t)

    @property
    def q_full(self) -> FloatArray:
        """The 7-DoF configuration ``[q; s]`` (8,)."""
        return np.append(self.q, self.rail_q)

    @property
    def v_full(self) -> FloatArray:
        """The 7-DoF velocity ``[v; s_dot]`` (7,)."""
        return np.append(self.v, self.rail_v)

    def _acc(self, q: FloatArray, v: FloatArray, t: float) -> FloatArray:
        """The 7-DoF acceleration at ``(q, v)`` and time ``t`` under the rail actuator, (7,)."""
        model, data = self.full, self.full_data
        a0 = pin.aba(model, data, q, v, self.tau_full, self.fext)
        if self.motion.kind == "free":  # no force in the joint
            self.rail_force = 0.0
            return np.asarray(a0, dtype=np.float64)
        s_d, sd_d, sdd_d = self.motion.at(t)
        cmd = sdd_d + self.kd * (sd_d - v[6]) + self.kp * (s_d - q[7])
        col = pin.computeMinverse(model, data, q)[:, 6]  # column 7 lies in the filled upper half
        tau = (cmd - a0[6]) / col[6]
        self.rail_force = float(tau)
        return np.asarray(a0 + col * tau, dtype=np.float64)

    def acceleration(self) -> FloatArray:
        """Spatial acceleration of the root joint (B, local axes) under the forces now, (6,)."""
        return self._acc(self.q_full, self.v_full, self.t)[:6].copy()

    def _split(self, q: FloatArray, v: FloatArray) -> None:
        self.q, self.rail_q = q[:7].copy(), float(q[7])
        self.v, self.rail_v = v[:6].copy(), float(v[6])

    def _integrate_rk4(self) -> None:
        """One RKMK4 step on SE(3) x R (the stage arithmetic of the rigid plant)."""
        model, h, t = self.full, self.dt, self.t
        q, v, ws = self.q_full, self.v_full, self._ws
        th, vs = ws[0], ws[1]
        integrate, acc = pin.integrate, self._acc
        rkmk_stage(1, h, v, acc(q, v, t), ws)
        rkmk_stage(2, h, v, acc(integrate(model, q, th), vs, t + 0.5 * h), ws)
        rkmk_stage(3, h, v, acc(integrate(model, q, th), vs, t + 0.5 * h), ws)
        rkmk_stage(4, h, v, acc(integrate(model, q, th), vs, t + h), ws)
        self._split(integrate(model, q, ws[7]), ws[8])
        self.t += h

    def _integrate_euler(self) -> None:
        """One semi-implicit Euler step on SE(3) x R."""
        q, v = self.q_full, self.v_full
        v = v + self.dt * self._acc(q, v, self.t)
        self._split(pin.integrate(self.full, q, v * self.dt), v)
        self.t += self.dt

    # ------------------------------------------------------------------ what it carries
    @property
    def payload_cg(self) -> FloatArray:
        """The whole payload's true CG in B now (m), (3,)."""
        return self.rail.payload_cg(self.rail_q)
