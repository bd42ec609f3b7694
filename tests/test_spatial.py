"""Pure spatial algebra against closed forms and Pinocchio."""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from ct_pin.spatial import (
    cross,
    euler_zxy,
    rotation_from_quat_xyzw,
    rotation_zxy,
    skew,
    tilt_angle,
    transport_wrench,
)

rng = np.random.default_rng(21)


def test_skew_and_cross() -> None:
    a, b = rng.normal(size=(5, 3)), rng.normal(size=(5, 3))
    np.testing.assert_allclose(cross(a, b), np.cross(a, b), atol=1e-14)
    np.testing.assert_allclose(skew(a[0]) @ b[0], np.cross(a[0], b[0]), atol=1e-14)


def test_zxy_euler_round_trip_and_eq4_signs() -> None:
    for _ in range(100):
        psi, phi, theta = (
            rng.uniform(-np.pi, np.pi),
            rng.uniform(-1.5, 1.5),
            rng.uniform(-np.pi, np.pi),
        )
        R = rotation_zxy(psi, phi, theta)
        np.testing.assert_allclose(R @ R.T, np.eye(3), atol=1e-12)
        np.testing.assert_allclose(euler_zxy(R), [phi, theta, psi], atol=1e-9)
    # eq. 4 is Rz(psi) Rx(phi) Ry(theta); +theta tilts the body z towards +x, +phi towards -y
    np.testing.assert_allclose(
        rotation_zxy(0.3, -0.2, 0.5),
        pin.utils.rotate("z", 0.3) @ pin.utils.rotate("x", -0.2) @ pin.utils.rotate("y", 0.5),
        atol=1e-14,
    )
    assert rotation_zxy(0, 0, 0.1)[0, 2] > 0 and rotation_zxy(0, 0.1, 0)[1, 2] < 0
    assert abs(tilt_angle(rotation_zxy(0.7, 0.0, 0.25)) - 0.25) < 1e-12


def test_quaternion_matrices_match_pinocchio() -> None:
    q = rng.normal(size=(20, 4))
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    R = rotation_from_quat_xyzw(q)
    for qi, Ri in zip(q, R, strict=True):
        np.testing.assert_allclose(
            Ri, pin.Quaternion(qi[3], qi[0], qi[1], qi[2]).toRotationMatrix(), atol=1e-12
        )


def test_wrench_transport_matches_pinocchio_force_action() -> None:
    w = rng.normal(size=6)
    p = rng.normal(size=3)  # point A relative to B
    # a force at A seen from B: pin.SE3(I, p).act moves a wrench from frame A (at p) to B
    expected = pin.SE3(np.eye(3), p).act(pin.Force(w)).vector
    np.testing.assert_allclose(transport_wrench(w, p), expected, atol=1e-12)
