"""A plug-in per-drone controller: attitude PD to the broadcast reference, no force feedback.

Drone i sees only what :class:`ct_pin.DroneObservation` carries: the broadcast object state and
reference, its own allocated wrench ``F_i^d`` and its own F/T reading (unused here). It

- holds its share of the load: collective thrust ``(m_i (g + rddot_or,z) + F_iz^d) / cos(tilt)``
  (its own weight and acceleration plus its allocated vertical force);
- tilts the assembly toward the reference orientation ``eta_or`` (eq. 15-17) with a PD on the
  shared attitude, and adds its allocated contact torque ``tau_i^d`` as a feedforward;
- mixes the collective and the torques into its four rotor thrusts.

Compared with the paper's controller it lacks the contact-wrench feedback (eq. 23-24) and the
FL: a baseline to measure what those buy. Fly it (``docs/api.md``)::

    ct-pin run configs/paper_triangle_tuned.yaml \
        --set controller.type=examples/pd_drone_controller.py:PdDroneController
"""

from __future__ import annotations

import math

import numpy as np

from ct_pin import DroneKnowledge, DroneObservation


class PdDroneController:
    """Attitude PD plus load share for one drone (``cls(knowledge)``, ``step(observation)``).

    Args:
        knowledge: this drone's static knowledge (its mass, mixer, sensor axes, the gains).
    """

    def __init__(self, knowledge: DroneKnowledge) -> None:
        self.mass = knowledge.drone.mass
        self.g = knowledge.geometry.gravity
        self.mixer = knowledge.mixer  # [collective, torques in sensor axes] -> thrusts
        self.R_body_sensor = knowledge.drone.R_body_sensor
        att = knowledge.config.attitude
        self.kp, self.kd = np.asarray(att.kp), np.asarray(att.kd)

    def step(self, observation: DroneObservation) -> np.ndarray:
        """Four rotor thrust commands (N); the loop clips them to the rotor limits."""
        s, ref = observation.state, observation.reference
        R = s.R_world_body
        phi, theta, psi = s.eta
        tilt = max(math.cos(phi) * math.cos(theta), 0.5)
        f_des, tau_des = observation.wrench_des_world[:3], observation.wrench_des_world[3:]
        collective = (self.mass * (self.g + ref.rddot_or[2]) + f_des[2]) / tilt
        error = np.array([ref.eta_or[0] - phi, ref.eta_or[1] - theta, -psi])
        error[2] = (error[2] + math.pi) % (2 * math.pi) - math.pi
        omega_body = R.T @ s.omega
        torque_body = self.kp * error - self.kd * omega_body + R.T @ tau_des
        torque_sensor = self.R_body_sensor.T @ torque_body
        return self.mixer @ np.concatenate([[collective], torque_sensor])
