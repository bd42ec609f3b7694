"""Desired object wrench F_o^d, eq. 20, with Pinocchio's RNEA on the payload-only model."""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from ct_pin.control.reference import Reference
from ct_pin.model.urdf import AssemblyModel, payload_only_model
from ct_pin.signals import ObjectState
from ct_pin.spatial import FloatArray, cross


class ObjectWrench:
    """``F_o^d = M_o(p_o) pddot_or + C_o(p_o, pdot_o) pdot_or + g_o(p_o)`` (eq. 20).

    Args:
        am: the assembly.
        payload_inertia: the payload's inertia the controllers believe in (B frame); None for
            the URDF's.

    RNEA on the payload alone (free-flyer at the geometric centre, inertia with the CG lever)
    at the measured pose, with the reference velocity and acceleration. The result is moved to
    the CG and expressed in world axes, the frame of the grasp matrix.
    """

    def __init__(self, am: AssemblyModel, payload_inertia: pin.Inertia | None = None) -> None:
        if payload_inertia is None:
            self.model, self.data = am.payload_model, am.payload_data
            self.p_body_cg = am.geometry.p_body_cg.copy()
        else:  # the controllers' belief of the payload differs from the URDF
            self.model = payload_only_model(payload_inertia, am.model.gravity)
            self.data = self.model.createData()
            self.p_body_cg = np.array(payload_inertia.lever)

    def desired(self, q: FloatArray, state: ObjectState, ref: Reference) -> FloatArray:
        """F_o^d about the payload CG, world axes, shape (6,).

        Args:
            q: measured free-flyer configuration (7,).
            state: measured object state.
            ref: the reference model's output this step.
        """
        R = state.R_world_body
        # [x; y] @ R = [R^T x; R^T y] for both halves at once
        v_ref = (np.stack((ref.rdot_or, ref.omega_or)) @ R).ravel()
        a_ref = (np.stack((ref.rddot_or, ref.alpha_or)) @ R).ravel()
        tau = pin.rnea(self.model, self.data, q, v_ref, a_ref)  # wrench at B origin, B axes
        # In B, the moment about the CG is m_o - r_G x f; then rotate both halves to world.
        f_b = tau[:3]
        m_cg_b = tau[3:] - cross(self.p_body_cg, f_b)
        return (np.stack((f_b, m_cg_b)) @ R.T).ravel()
