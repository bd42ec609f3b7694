"""Gains that scale with the payload (``controller.gain_scaling``; ``docs/controller.md``).

The gains a scenario writes (``controller.gains``, ``controller.attitude``, the FL scales) are
tuned for one payload. With ``gain_scaling: payload`` they are read as the gains for a
*reference payload*: the believed payload (same shape, same CG, same mass distribution) at the
mass ``controller.reference_mass``. :func:`payload_scaled_gains` rescales them to the payload
the controllers believe in (the derivation and the measurements are in ``docs/controller.md``,
"Gain scaling"). Two factors:

- ``rho_m = m_o / m_ref``, the believed payload mass over the reference mass;
- ``rho_J[k] = J_kk / J_ref,kk`` per body axis (roll, pitch, yaw), ``J`` the whole assembly's
  rotational inertia about its CG (payload and drones), which the drones' attitude PDs turn.

The rule:

- **Everything that forms the FL's inputs is homogeneous of degree one in m_o.** Every gain
  that makes a force or a torque demand (``K`` in N s/m and N m s/rad, eq. 18's ``k_p,eta``
  and ``k_d,eta``, an explicit FL force or torque scale) is multiplied by ``rho_m``; every gain
  that turns a wrench back into a velocity or an acceleration (``Omega``, ``Psi``, ``k_pz`` in
  1/kg) is divided by it. The demands themselves (eq. 20: ``m_o`` times the reference
  acceleration, and the CG moment ``m_o g x r_G``) are proportional to ``m_o``, and the
  automatic FL scales ``(m_o/n) g theta_max`` and ``kp_att theta_max`` are too. So for the same
  motion every drone's FL sees the same normalised inputs, at the same operating point of
  Table 1 (which is nonlinear and not odd-symmetric, so the operating point matters), and
  commands the same tilt.
- **The attitude PD**: ``kp_att`` times ``rho_m`` (it must stay ``t_s / theta_max``, so that
  the PD returns the torque demand as torque, now that the torque demands grow with ``m_o``);
  ``kd_att`` times ``sqrt(rho_m rho_J)``, which keeps the damping ratio
  ``n kd / (2 sqrt(n kp J))`` of the inner loop on the assembly inertia.
- ``k_p``, ``k_d`` (eq. 14) and ``Lambda`` are accelerations and velocities per metre of
  error: they are kept.

Every function here is pure: the rule can be evaluated again whenever the belief changes (an
on-line estimate of the payload's mass, CG and inertia), from the same reference gains. At the
reference payload every factor is exactly 1, so the gains are the written ones, bit for bit.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from ct_pin.config.scenario import ControllerConfig
from ct_pin.errors import ConfigError
from ct_pin.jit import register_jitable
from ct_pin.model.geometry import AssemblyGeometry
from ct_pin.spatial import FloatArray

__all__ = [
    "ControllerGains",
    "DroneBodies",
    "PayloadScales",
    "assembly_inertia_cg",
    "controller_gains",
    "drone_bodies",
    "payload_scaled_gains",
    "payload_scales",
    "scale_gains",
]


def _vec(x: object, n: int) -> FloatArray:
    a = np.array(x, dtype=np.float64).reshape(n)
    a.setflags(write=False)
    return a


@dataclass(frozen=True)
class ControllerGains:
    """Every gain of the reference model and the drone controllers, SI units.

    Attributes:
        kp: eq. 14 position gain per world axis (1/s^2), shape (3,).
        kd: eq. 14 velocity gain (1/s), shape (3,).
        kp_eta: eq. 18 orientation gain per axis (roll, pitch, yaw) (N m/rad), shape (3,).
        kd_eta: eq. 18 angular-rate gain (N m s/rad), shape (3,).
        lam: reference-velocity gain Lambda (1/s), shape (3,).
        kpz: eq. 26 vertical gain (1/kg: m/s^2 per N).
        K: eq. 24 feedback gain, ``[force (N s/m); torque (N m s/rad)]``, shape (6,).
        Omega: eq. 23 contact-error gain, ``[(m/s)/N; (rad/s)/(N m)]``, shape (6,).
        Psi: eq. 23 contact-error integral gain, ``[(m/s)/(N s); (rad/s)/(N m s)]``, (6,).
        kp_att: attitude PD per body axis (roll, pitch, yaw) (N m/rad), shape (3,).
        kd_att: attitude PD (N m s/rad), shape (3,).
        force_scale: FL force input scale (N); 0 means auto, ``(m_o/n) g theta_max``.
        torque_scale: FL torque input scale per axis (roll, pitch) (N m), shape (2,); 0 means
            auto, ``kp_att theta_max``.
    """

    kp: FloatArray
    kd: FloatArray
    kp_eta: FloatArray
    kd_eta: FloatArray
    lam: FloatArray
    kpz: float
    K: FloatArray
    Omega: FloatArray
    Psi: FloatArray
    kp_att: FloatArray
    kd_att: FloatArray
    force_scale: float
    torque_scale: FloatArray

    def __post_init__(self) -> None:
        for name, n in (
            ("kp", 3), ("kd", 3), ("kp_eta", 3), ("kd_eta", 3), ("lam", 3), ("K", 6),
            ("Omega", 6), ("Psi", 6), ("kp_att", 3), ("kd_att", 3), ("torque_scale", 2),
        ):  # fmt: skip
            object.__setattr__(self, name, _vec(getattr(self, name), n))
        object.__setattr__(self, "kpz", float(self.kpz))
        object.__setattr__(self, "force_scale", float(self.force_scale))

    @classmethod
    def from_config(cls, cfg: ControllerConfig) -> ControllerGains:
        """The gains exactly as a controller configuration writes them (no scaling)."""
        g, a, fz = cfg.gains, cfg.attitude, cfg.fuzzy

        def v(x: tuple[float, ...]) -> FloatArray:
            return np.array(x, dtype=np.float64)

        return cls(
            kp=v(g.kp), kd=v(g.kd), kp_eta=v(g.kp_eta), kd_eta=v(g.kd_eta), lam=v(g.lam),
            kpz=g.kpz, K=v(g.K), Omega=v(g.Omega), Psi=v(g.Psi), kp_att=v(a.kp),
            kd_att=v(a.kd), force_scale=fz.force_scale,
            torque_scale=v((fz.torque_scale, fz.torque_scale)),
        )  # fmt: skip

    def packed(self) -> FloatArray:
        """The gains as one vector in :data:`GAIN_PACK`'s order (43,), what the kernels read."""
        out = np.empty(GAIN_PACK_SIZE)
        for name, (start, size) in _PACK_SLICES.items():
            out[start : start + size] = getattr(self, name)
        return out

    @classmethod
    def from_packed(cls, packed: FloatArray) -> ControllerGains:
        """The gains from a vector in :data:`GAIN_PACK`'s order (the inverse of :meth:`packed`)."""
        p = np.asarray(packed, dtype=np.float64)
        fields: dict[str, Any] = {
            name: p[start : start + size] for name, (start, size) in _PACK_SLICES.items()
        }
        fields["kpz"], fields["force_scale"] = float(p[G_KPZ]), float(p[G_FORCE_SCALE])
        return cls(**fields)


#: :class:`ControllerGains` as one vector: each field's name and length, in order. It begins
#: with the reference model's gains in :func:`~ct_pin.control.reference.reference_params`'
#: order (``kp kd kp_eta kd_eta lam``), so their 15 entries are one slice of it.
GAIN_PACK: tuple[tuple[str, int], ...] = (
    ("kp", 3), ("kd", 3), ("kp_eta", 3), ("kd_eta", 3), ("lam", 3), ("kpz", 1), ("K", 6),
    ("Omega", 6), ("Psi", 6), ("kp_att", 3), ("kd_att", 3), ("force_scale", 1),
    ("torque_scale", 2),
)  # fmt: skip
_PACK_SLICES: dict[str, tuple[int, int]] = {}  # name: (start, length)
for _name, _size in GAIN_PACK:
    _PACK_SLICES[_name] = (sum(size for _, size in _PACK_SLICES.values()), _size)
GAIN_PACK_SIZE = sum(size for _, size in GAIN_PACK)
# the offsets the kernels index with (numba reads module constants as compile-time values)
(G_KP, G_KD, G_KP_ETA, G_KD_ETA, G_LAM, G_KPZ, G_K, G_OMEGA, G_PSI, G_KP_ATT, G_KD_ATT,
 G_FORCE_SCALE, G_TORQUE_SCALE) = (start for start, _ in _PACK_SLICES.values())  # fmt: skip


@dataclass(frozen=True)
class PayloadScales:
    """The factors of the rule: believed payload over reference payload.

    Attributes:
        mass: ``rho_m = m_o / m_ref`` (1).
        inertia: ``rho_J = J_kk / J_ref,kk`` per body axis (roll, pitch, yaw), shape (3,), J the
            assembly's rotational inertia about its CG.
    """

    mass: float
    inertia: FloatArray

    def __post_init__(self) -> None:
        object.__setattr__(self, "mass", float(self.mass))
        object.__setattr__(self, "inertia", _vec(self.inertia, 3))


#: The drones as rigid bodies: masses (kg, (n,)), CoMs in B (m, (n, 3)), rotational inertias
#: about their CoMs in B axes (kg m^2, (n, 3, 3)).
DroneBodies = tuple[FloatArray, FloatArray, FloatArray]


def drone_bodies(geometry: AssemblyGeometry) -> DroneBodies:
    """``geometry``'s drones as rigid bodies in B (:data:`DroneBodies`); its payload unused."""
    drones = geometry.drones
    masses = np.array([d.mass for d in drones], dtype=np.float64)
    coms = np.array([d.p_body_sensor + d.R_body_sensor @ d.p_sensor_com for d in drones])
    inertias = np.array(
        [d.R_body_sensor @ d.inertia_sensor_com @ d.R_body_sensor.T for d in drones]
    )
    return masses, coms, inertias


@register_jitable
def assembly_inertia_into(
    payload_mass: float,
    p_body_cg: np.ndarray,  # (3,) the payload's CG in B (m)
    payload_inertia_cg: np.ndarray,  # (3, 3) the payload's inertia about its CG, B axes
    m_d: np.ndarray,  # (n,) the drones' masses (kg)
    c_d: np.ndarray,  # (n, 3) their CoMs in B (m)
    I_d: np.ndarray,  # (n, 3, 3) their inertias about their CoMs, B axes
    J: np.ndarray,  # (3, 3) out
) -> None:
    """:func:`assembly_inertia_cg`'s arithmetic (plain Python, or inline in a kernel)."""
    n = m_d.shape[0]
    m = payload_mass
    cg = np.empty(3)
    for k in range(3):
        cg[k] = payload_mass * p_body_cg[k]
    for b in range(n):
        m += m_d[b]
        for k in range(3):
            cg[k] += m_d[b] * c_d[b, k]
    for k in range(3):
        cg[k] /= m
    for j in range(3):
        for k in range(3):
            J[j, k] = payload_inertia_cg[j, k]
    for b in range(n + 1):  # the payload first, then the drones
        mb = payload_mass if b == 0 else m_d[b - 1]
        r0, r1, r2 = (p_body_cg[0], p_body_cg[1], p_body_cg[2]) if b == 0 else (
            c_d[b - 1, 0], c_d[b - 1, 1], c_d[b - 1, 2])  # fmt: skip
        r0, r1, r2 = r0 - cg[0], r1 - cg[1], r2 - cg[2]
        rr = r0 * r0 + r1 * r1 + r2 * r2
        r = (r0, r1, r2)
        for j in range(3):
            for k in range(3):
                J[j, k] += mb * ((rr if j == k else 0.0) - r[j] * r[k])
                if b > 0:
                    J[j, k] += I_d[b - 1, j, k]


@register_jitable
def payload_scales_into(
    payload_mass: float,  # m_o, the believed payload's mass (kg, > 0)
    reference_mass: float,  # m_ref (kg, > 0)
    p_body_cg: np.ndarray,  # (3,) its CG in B (m)
    payload_inertia_cg: np.ndarray,  # (3, 3) its inertia about the CG, B axes (kg m^2)
    m_d: np.ndarray,  # (n,) :data:`DroneBodies`
    c_d: np.ndarray,  # (n, 3)
    I_d: np.ndarray,  # (n, 3, 3)
    rho_J: np.ndarray,  # (3,) out: J_kk / J_ref,kk
) -> float:
    """:func:`payload_scales`' arithmetic; returns ``rho_m = m_o / m_ref``."""
    J = np.empty((3, 3))
    J_ref = np.empty((3, 3))
    assembly_inertia_into(payload_mass, p_body_cg, payload_inertia_cg, m_d, c_d, I_d, J)
    I_ref = np.empty((3, 3))  # the same mass distribution at m_ref
    ratio = reference_mass / payload_mass
    for j in range(3):
        for k in range(3):
            I_ref[j, k] = payload_inertia_cg[j, k] * ratio
    assembly_inertia_into(reference_mass, p_body_cg, I_ref, m_d, c_d, I_d, J_ref)
    for k in range(3):
        rho_J[k] = J[k, k] / J_ref[k, k]
    return payload_mass / reference_mass


@register_jitable
def scale_packed(
    reference: np.ndarray,  # (43,) the reference gains, packed (:data:`GAIN_PACK`)
    rho_m: float,  # m_o / m_ref
    rho_J: np.ndarray,  # (3,) J_kk / J_ref,kk
    out: np.ndarray,  # (43,) out: the gains for the payload, packed
) -> None:
    """:func:`scale_gains`' rule on packed gains (plain Python, or inline in a kernel)."""
    for k in range(GAIN_PACK_SIZE):
        out[k] = reference[k]
    for k in range(3):
        out[G_KP_ETA + k] = reference[G_KP_ETA + k] * rho_m
        out[G_KD_ETA + k] = reference[G_KD_ETA + k] * rho_m
        out[G_KP_ATT + k] = reference[G_KP_ATT + k] * rho_m
        out[G_KD_ATT + k] = reference[G_KD_ATT + k] * np.sqrt(rho_m * rho_J[k])
    out[G_KPZ] = reference[G_KPZ] / rho_m
    for k in range(6):
        out[G_K + k] = reference[G_K + k] * rho_m
        out[G_OMEGA + k] = reference[G_OMEGA + k] / rho_m
        out[G_PSI + k] = reference[G_PSI + k] / rho_m
    out[G_FORCE_SCALE] = reference[G_FORCE_SCALE] * rho_m
    for k in range(2):
        out[G_TORQUE_SCALE + k] = reference[G_TORQUE_SCALE + k] * rho_m


def assembly_inertia_cg(
    payload_mass: float,
    p_body_cg: FloatArray,
    payload_inertia_cg: FloatArray,
    geometry: AssemblyGeometry,
    drones: DroneBodies | None = None,
) -> FloatArray:
    """The whole assembly's rotational inertia about its own CG, B axes (kg m^2), (3, 3).

    The payload (``payload_mass`` in kg, CG ``p_body_cg`` in B in m, inertia about that CG in
    B axes ``payload_inertia_cg``) plus ``geometry``'s drones (their masses, CoMs and
    inertias; ``drones``: :func:`drone_bodies` of ``geometry``, when the caller has them);
    ``geometry``'s own payload is not used. Parallel-axis theorem, ``sum_b I_b + m_b (|r_b|^2 1
    - r_b r_b^T)`` over the bodies, r_b from the assembly CG to body b's CoM. The arithmetic
    is :func:`assembly_inertia_into`'s (compiled inline by estimation's feedback, the same
    result to the bit: tested).
    """
    m_d, c_d, I_d = drone_bodies(geometry) if drones is None else drones
    J = np.empty((3, 3))
    assembly_inertia_into(
        float(payload_mass), np.asarray(p_body_cg, dtype=np.float64),
        np.asarray(payload_inertia_cg, dtype=np.float64), m_d, c_d, I_d, J,
    )  # fmt: skip
    return J


def payload_scales(
    geometry: AssemblyGeometry, reference_mass: float, drones: DroneBodies | None = None
) -> PayloadScales:
    """The factors of the rule for the payload ``geometry`` describes (the believed one).

    The reference payload is that payload at ``reference_mass`` (kg): same CG, inertia about
    the CG scaled by ``reference_mass / m_o`` (same mass distribution). At ``m_o ==
    reference_mass`` both factors are exactly 1. ``drones``: :func:`drone_bodies` of
    ``geometry``, when the caller keeps them (they do not depend on the payload).

    Raises:
        ConfigError: ``reference_mass`` or the payload mass not a positive number.
    """
    m_o = float(geometry.payload_mass)
    m_ref = float(reference_mass)
    if not (np.isfinite(m_ref) and m_ref > 0.0):
        raise ConfigError(
            f"must be a positive payload mass (kg) with gain_scaling: payload, got {m_ref!r}",
            field="controller.reference_mass",
        )
    if not (np.isfinite(m_o) and m_o > 0.0):
        raise ConfigError(
            f"gain_scaling: payload needs a positive believed payload mass, got {m_o!r} kg",
            field="controller.gain_scaling",
        )
    m_d, c_d, I_d = drone_bodies(geometry) if drones is None else drones
    rho_J = np.empty(3)
    rho_m = payload_scales_into(
        m_o, m_ref, geometry.p_body_cg, geometry.payload_inertia_cg, m_d, c_d, I_d, rho_J
    )
    return PayloadScales(mass=rho_m, inertia=rho_J)


def scale_gains(reference: ControllerGains, scales: PayloadScales) -> ControllerGains:
    """The rule itself: ``reference`` gains rescaled by ``scales`` (see the module docstring).

    ``K``, ``kp_eta``, ``kd_eta``, ``kp_att`` and the FL scales times ``rho_m``; ``Omega``,
    ``Psi`` and ``kpz`` divided by ``rho_m``; ``kd_att`` times ``sqrt(rho_m rho_J)`` per axis;
    ``kp``, ``kd``, ``lam`` unchanged. An automatic FL scale (0) stays automatic: the
    automatic values already follow the believed payload and the scaled ``kp_att``. The
    arithmetic is :func:`scale_packed`'s.
    """
    out = np.empty(GAIN_PACK_SIZE)
    scale_packed(reference.packed(), scales.mass, np.asarray(scales.inertia), out)
    return ControllerGains.from_packed(out)


def payload_scaled_gains(
    reference: ControllerGains,
    geometry: AssemblyGeometry,
    reference_mass: float,
    drones: DroneBodies | None = None,
) -> ControllerGains:
    """The gains for the believed payload in ``geometry``, from gains tuned at ``reference_mass``.

    Args:
        reference: the gains tuned for the reference payload (kg, m, s units as in
            :class:`ControllerGains`).
        geometry: the believed assembly: payload mass (kg), CG (m, B) and inertia about the CG
            (kg m^2, B axes), drone masses and inertias, mounts.
        reference_mass: the payload mass the reference gains were tuned for (kg).
        drones: :func:`drone_bodies` of ``geometry``, when the caller keeps them.
    """
    return scale_gains(reference, payload_scales(geometry, reference_mass, drones))


def controller_gains(
    cfg: ControllerConfig,
    geometry: AssemblyGeometry,
    written: ControllerGains | None = None,
    drones: DroneBodies | None = None,
) -> ControllerGains:
    """The gains a scenario's controllers use for the believed ``geometry``.

    ``gain_scaling: none``: the configuration's numbers unchanged. ``payload``:
    :func:`payload_scaled_gains` with ``controller.reference_mass``. ``written``:
    ``ControllerGains.from_config(cfg)`` and ``drones``: :func:`drone_bodies` of ``geometry``,
    when the caller keeps them (an estimator's feedback rebuilds the gains often).
    """
    if written is None:
        written = ControllerGains.from_config(cfg)
    if cfg.gain_scaling == "none":
        return written
    return payload_scaled_gains(written, geometry, cfg.reference_mass, drones)
