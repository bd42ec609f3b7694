"""Payload mass and CG estimators: a centralised reference and one decentralised law per drone.

Both fit ``theta = [m, m r_G, I_o]`` (:mod:`ct_pin.estimation.regressor`) by recursive least
squares in information form, with an optional forgetting factor (``docs/estimation.md``):

- :class:`CentralisedRLS` regresses the *sum* of every drone's contact wrench on the payload's
  Newton-Euler regressor ``Y``: what a system with communication could do. On exact wrenches
  and accelerations it is exact.
- :class:`DecentralisedEstimator` (one per drone) regresses drone i's *own* reading on its
  allocated share of the same equation, ``F_i = A_i Y theta``, where ``A_i`` is drone i's rows
  of the allocation (known to every drone, ``docs/design.md`` section 2.2). No drone uses
  another drone's reading; the estimates may differ between drones.

Every estimator has the same interface: ``update(t, motion, wrenches_world) -> PayloadEstimate``
with the broadcast :class:`PayloadMotion` and the contact wrench(es) it may read, world axes, at
the mounts.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Protocol

import numpy as np

from ct_pin.estimation.regressor import (
    N_MASS_CG,
    N_PARAMS,
    body_motion,
    body_regressor,
    inertia_from_theta,
    theta_from_inertia,
    wrenches_to_body,
)
from ct_pin.jit import njit
from ct_pin.model.geometry import AssemblyGeometry
from ct_pin.model.grasp import grasp_matrix, pseudo_inverse
from ct_pin.spatial import FloatArray, skew

#: Above this condition number of the information matrix (physical scaling) an estimate is
#: reported as not identifiable (``PayloadEstimate.identifiable``): its worst-excited
#: direction carries less than 1e-4 of the best's information, so a wrench error of 1 % of
#: the payload's weight can move it by the payload's size (``docs/estimation.md`` section 3).
CONDITION_LIMIT = 1e4
#: Relative eigenvalue below which a direction counts as unexcited (the belief is kept there).
_NULL_TOL = 1e-12


@dataclass(frozen=True)
class PayloadMotion:
    """The broadcast motion of the payload, in B axes, with its accelerations.

    Attributes:
        R_world_body: attitude, rotation W <- B, (3, 3).
        omega_body: angular velocity, B axes (rad/s), (3,).
        alpha_body: angular acceleration, B axes (rad/s^2), (3,).
        acc_body: classical acceleration of B's origin, B axes (m/s^2), (3,).
    """

    R_world_body: FloatArray
    omega_body: FloatArray
    alpha_body: FloatArray
    acc_body: FloatArray

    @classmethod
    def from_pinocchio(cls, q: FloatArray, v: FloatArray, a: FloatArray) -> PayloadMotion:
        """From the free-flyer ``q`` (7,), local ``v`` (6,) and spatial acceleration ``a`` (6,)."""
        return cls(*body_motion(q, v, a))

    @classmethod
    def from_world(
        cls,
        R_world_body: FloatArray,
        omega_world: FloatArray,
        alpha_world: FloatArray,
        acc_world: FloatArray,
    ) -> PayloadMotion:
        """From world-axes rates: omega (rad/s), alpha (rad/s^2), B's origin's acceleration."""
        Rt = np.asarray(R_world_body).T
        return cls(np.asarray(R_world_body), Rt @ omega_world, Rt @ alpha_world, Rt @ acc_world)


@dataclass(frozen=True)
class PayloadEstimate:
    """One estimator's belief of the payload after an update.

    Attributes:
        t: time of the last sample (s).
        mass: payload mass (kg).
        p_body_cg: CG r_G in B (m), (3,).
        inertia_cg: rotational inertia about the CG, B axes (kg m^2), (3, 3); None when the
            estimator keeps the believed inertia.
        theta: the estimated parameters ``[m, m r_G, (I_o)]``, (10,) or (4,).
        condition: condition number of the information matrix ``sum Y^T Y`` of the fitted
            parameters in physical scaling (section 3 of ``docs/estimation.md``; inf while
            some direction has no information).
        min_eigenvalue: its smallest eigenvalue (N^2 summed over the samples, in the scaled
            units; 0: a direction without information).
        samples: number of samples used.
    """

    t: float
    mass: float
    p_body_cg: FloatArray
    inertia_cg: FloatArray | None
    theta: FloatArray
    condition: float
    min_eigenvalue: float
    samples: int

    @property
    def identifiable(self) -> bool:
        """Whether the information matrix is well enough conditioned to trust the estimate."""
        return self.condition < CONDITION_LIMIT


class PayloadEstimator(Protocol):
    """What every estimator offers (``docs/estimation.md``)."""

    def update(
        self,
        t: float,
        motion: PayloadMotion,
        wrenches_world: FloatArray,
        wrenches_des_world: FloatArray | None = None,
    ) -> PayloadEstimate:
        """Add one sample and solve.

        ``wrenches_world``: the wrench(es) it may read, world, at mounts; ``wrenches_des_world``:
        every drone's allocated wrench F^d (n, 6), computable by every drone.
        """
        ...

    def estimate(self, t: float) -> PayloadEstimate:
        """The estimate from the samples so far."""
        ...


@njit(cache=True, fastmath=False)
def rls_gram(
    Y: np.ndarray,  # (r, p) a sample's regressor
    gram: np.ndarray,  # (p, p) out: Y^T Y
) -> None:
    """``gram <- Y^T Y``: the sample's rank-r update of the information matrix.

    Its own kernel so that estimators fed the same regressor (a ``like_me`` bank: every drone
    samples the same payload motion) form it once (:func:`rls_accumulate_gram`).
    """
    p = gram.shape[0]
    for j in range(p):
        for k in range(j, p):
            s = 0.0
            for r in range(Y.shape[0]):
                s += Y[r, j] * Y[r, k]
            gram[j, k] = s
            gram[k, j] = s


@njit(cache=True, fastmath=False)
def rls_accumulate_gram(
    info: np.ndarray,  # (k, P, P) information matrices sum Y^T Y; row e's leading p x p, in place
    vec: np.ndarray,  # (k, P) sum Y^T b; row e's leading p, in place
    e: int,  # the estimator (row) to update
    gram: np.ndarray,  # (p, p) this sample's Y^T Y (rls_gram)
    Y: np.ndarray,  # (r, p) this sample's regressor
    b: np.ndarray,  # (r,) this sample's target
    forgetting: float,  # lambda in (0, 1]; 1: no forgetting
) -> None:
    """``info[e] <- lambda info[e] + gram``, ``vec[e] <- lambda vec[e] + Y^T b``.

    Indexes row ``e`` in place rather than taking views of it: a bank of estimators updates
    every row every control step, and each view costs a reference count.
    """
    p = gram.shape[0]
    for j in range(p):
        s = 0.0
        for r in range(Y.shape[0]):
            s += Y[r, j] * b[r]
        vec[e, j] = forgetting * vec[e, j] + s
        for k in range(j, p):
            info[e, j, k] = forgetting * info[e, j, k] + gram[j, k]
            info[e, k, j] = info[e, j, k]


@njit(cache=True, fastmath=False)
def sample_forgetting(
    Y: np.ndarray,  # (6, 10) this sample's full regressor
    b: np.ndarray,  # (6,) its target (N, N m)
    theta: np.ndarray,  # (10,) the last solved estimate (full, fixed entries at the belief)
    row_scale: np.ndarray,  # (6,) the rows' weights (1 for forces, 1 / L for torques)
    forgetting: float,  # lambda in (0, 1]
    residual_ref: float,  # r_ref (N); 0: every sample forgets lambda
) -> float:
    """This sample's forgetting factor: ``lambda`` scaled by how badly the last estimate fits it.

    ``lambda_k = 1 - (1 - lambda) min(1, |r|^2 / r_ref^2)`` with ``r = row_scale (b - Y
    theta)`` the sample's prediction error in N (torques over the lever L): a sample the last
    estimate predicts forgets nothing, one off by ``r_ref`` or more forgets ``lambda``. The
    information then decays only while the data disagree with the estimate (a moving CG),
    not while they agree (a scheme of the variable-forgetting family: Fortescue, Kershenbaum
    and Ydstie, Automatica 1981). Why: docs/estimation.md, "Moving CG".
    """
    if residual_ref <= 0.0 or forgetting >= 1.0:
        return forgetting
    e2 = 0.0
    for r in range(6):
        pred = 0.0
        for j in range(Y.shape[1]):
            pred += Y[r, j] * theta[j]
        d = (b[r] - pred) * row_scale[r]
        e2 += d * d
    return 1.0 - (1.0 - forgetting) * min(1.0, e2 / (residual_ref * residual_ref))


@njit(cache=True, fastmath=False)
def rls_accumulate(
    info: np.ndarray,  # (p, p) information matrix sum Y^T Y, in place
    vec: np.ndarray,  # (p,) sum Y^T b, in place
    Y: np.ndarray,  # (r, p) this sample's regressor
    b: np.ndarray,  # (r,) this sample's target
    forgetting: float,  # lambda in (0, 1]; 1: no forgetting
) -> None:
    """``info <- lambda info + Y^T Y``, ``vec <- lambda vec + Y^T b`` (C-contiguous arrays)."""
    p = info.shape[0]
    gram = np.empty((p, p))
    rls_gram(Y, gram)
    rls_accumulate_gram(info.reshape((1, p, p)), vec.reshape((1, p)), 0, gram, Y, b, forgetting)


@njit(cache=True, fastmath=False)
def rls_solve(
    info: np.ndarray,  # (p, p) information matrix (scaled parameters)
    vec: np.ndarray,  # (p,) information vector
    theta0: np.ndarray,  # (p,) the prior (the belief)
    prior_weight: float,  # weight of the prior, in the units of info
    theta: np.ndarray,  # (p,) out: the estimate
    excitation: np.ndarray,  # (2,) out: condition number, smallest eigenvalue of info
) -> None:
    """The regularised least-squares estimate ``theta0 + (info + w 1)^+ (vec - info theta0)``.

    Solved by a symmetric eigen-decomposition; directions whose eigenvalue is below
    ``_NULL_TOL`` of the largest carry no information and keep the prior.
    """
    p = info.shape[0]
    S = np.empty((p, p))
    rhs = np.empty(p)
    for j in range(p):
        s = vec[j]
        for k in range(p):
            s -= info[j, k] * theta0[k]
            S[j, k] = info[j, k] + (prior_weight if j == k else 0.0)
        rhs[j] = s
    lam, V = np.linalg.eigh(S)
    top = lam[p - 1]
    for j in range(p):
        theta[j] = theta0[j]
    for e in range(p):
        if top > 0.0 and lam[e] > _NULL_TOL * top:
            c = 0.0
            for j in range(p):
                c += V[j, e] * rhs[j]
            c /= lam[e]
            for j in range(p):
                theta[j] += V[j, e] * c
    excitation[0] = top / lam[0] if lam[0] > 0.0 else math.inf
    excitation[1] = max(lam[0], 0.0)


#: Which parameters of ``theta`` an estimator fits (the others keep the belief):
#: ``all`` (m, m r_G, I_o), ``mass_cg`` (m, m r_G) or ``mass_cg_xy`` (m, m r_G,x, m r_G,y:
#: the vertical CG needs tilts or horizontal accelerations to be seen, section 3).
PARAMETER_SETS: dict[str, tuple[int, ...]] = {
    "all": tuple(range(N_PARAMS)),
    "mass_cg": tuple(range(N_MASS_CG)),
    "mass_cg_xy": (0, 1, 2),
}


class _Rls:
    """Information-form RLS over the chosen parameters of ``theta``, in physical scaling.

    Each parameter is scaled by its believed size (m_o, m_o L, m_o L^2 with L the largest
    mount distance from B's origin) and the torque rows by 1/L, so that the information
    matrix is dimensionless and its condition number compares directions fairly
    (``docs/estimation.md`` section 3).

    Args:
        geometry: the believed assembly (the prior: mass, CG and inertia about the CG).
        parameters: a key of :data:`PARAMETER_SETS`.
        forgetting: lambda in (0, 1]; the information decays by lambda per sample.
        prior_weight: weight of the belief, in the scaled units (0: none; directions without
            information keep the belief regardless).
        forgetting_residual: r_ref (N) of :func:`sample_forgetting`: a sample forgets lambda
            in proportion to the squared error of the last :meth:`estimate`'s prediction of
            it, fully from r_ref on; 0: every sample forgets lambda.
    """

    def __init__(
        self,
        geometry: AssemblyGeometry,
        parameters: str,
        forgetting: float,
        prior_weight: float,
        forgetting_residual: float = 0.0,
    ) -> None:
        if parameters not in PARAMETER_SETS:
            raise ValueError(
                f"parameters must be one of {sorted(PARAMETER_SETS)}, got {parameters!r}"
            )
        if not 0.0 < forgetting <= 1.0:
            raise ValueError(f"forgetting must lie in (0, 1], got {forgetting}")
        if not prior_weight >= 0.0:
            raise ValueError(f"prior_weight must be >= 0, got {prior_weight}")
        if not forgetting_residual >= 0.0:
            raise ValueError(f"forgetting_residual must be >= 0 (N), got {forgetting_residual}")
        self.theta_belief = theta_from_inertia(
            geometry.payload_mass, geometry.p_body_cg, geometry.payload_inertia_cg
        )
        self.parameters = parameters
        free = self.free = np.array(PARAMETER_SETS[parameters])
        self.fixed = np.array([j for j in range(N_PARAMS) if j not in free], dtype=np.int64)
        p = self.p = free.size
        L = max(
            float(np.max(np.linalg.norm([d.p_body_sensor for d in geometry.drones], axis=1))), 1e-3
        )
        m0 = geometry.payload_mass
        #: the size of every parameter of theta (kg, kg m, kg m^2), (10,)
        self.scale_full = np.array([m0, *([m0 * L] * 3), *([m0 * L * L] * 6)])
        self.scale = self.scale_full[free]
        self.row_scale = np.array([1.0, 1.0, 1.0, 1 / L, 1 / L, 1 / L])
        self.forgetting = float(forgetting)
        self.forgetting_residual = float(forgetting_residual)
        self.prior_weight = float(prior_weight)
        self.gravity_world = np.array([0.0, 0.0, -geometry.gravity])
        self.info = np.zeros((p, p))
        self.vec = np.zeros(p)
        self._prior = self.theta_belief[free] / self.scale
        self._theta = self._prior.copy()
        self._theta_last = self.theta_belief.copy()  # the last estimate, full (10,)
        self.excitation = np.array([math.inf, 0.0])
        self.samples = 0
        self._Y = np.zeros((6, N_PARAMS))

    def regressor(self, motion: PayloadMotion) -> FloatArray:
        """The payload's full regressor (6, 10) at this sample (a view, reused)."""
        g_body = motion.R_world_body.T @ self.gravity_world
        body_regressor(motion.omega_body, motion.alpha_body, motion.acc_body, g_body, self._Y)
        return self._Y

    def add(self, Y: FloatArray, b: FloatArray) -> None:
        """One sample of ``Y theta = b`` with Y (6, 10): the fixed parameters moved to ``b``."""
        forgetting = sample_forgetting(
            Y, b, self._theta_last, self.row_scale, self.forgetting, self.forgetting_residual
        )
        if self.fixed.size:
            b = b - Y[:, self.fixed] @ self.theta_belief[self.fixed]
        Ys = Y[:, self.free] * self.row_scale[:, None] * self.scale[None, :]
        rls_accumulate(self.info, self.vec, Ys, b * self.row_scale, forgetting)
        self.samples += 1

    def estimate(self, t: float) -> PayloadEstimate:
        """Solve for the estimate now."""
        rls_solve(
            self.info, self.vec, self._prior, self.prior_weight, self._theta, self.excitation,
        )  # fmt: skip
        full = self.theta_belief.copy()
        full[self.free] = self._theta * self.scale
        self._theta_last = full.copy()
        mass, cg, inertia = inertia_from_theta(full)
        return PayloadEstimate(
            t=t,
            mass=mass,
            p_body_cg=cg,
            inertia_cg=inertia if self.parameters == "all" else None,
            theta=full,
            condition=float(self.excitation[0]),
            min_eigenvalue=float(self.excitation[1]),
            samples=self.samples,
        )


class _RlsEstimator:
    """What both estimators share: the RLS, the mounts, the work arrays, ``update``/``estimate``.

    A subclass adds one sample in :meth:`add`; :meth:`update` adds and solves.
    """

    def __init__(
        self,
        geometry: AssemblyGeometry,
        parameters: str,
        forgetting: float,
        prior_weight: float,
        forgetting_residual: float = 0.0,
    ) -> None:
        self._rls = _Rls(geometry, parameters, forgetting, prior_weight, forgetting_residual)
        self.p_body_mounts = np.array([d.p_body_sensor for d in geometry.drones])
        self._at_mount = np.zeros((geometry.n, 6))
        self._at_origin = np.zeros(6)

    def add(
        self,
        motion: PayloadMotion,
        wrenches_world: FloatArray,
        wrenches_des_world: FloatArray | None = None,
    ) -> None:
        """Add one sample without solving (:meth:`estimate` solves)."""
        raise NotImplementedError

    def update(
        self,
        t: float,
        motion: PayloadMotion,
        wrenches_world: FloatArray,
        wrenches_des_world: FloatArray | None = None,
    ) -> PayloadEstimate:
        """Add one sample (:meth:`add`, whose arguments these are; ``t`` in s) and solve."""
        self.add(motion, wrenches_world, wrenches_des_world)
        return self._rls.estimate(t)

    def estimate(self, t: float) -> PayloadEstimate:
        """The estimate from the samples so far."""
        return self._rls.estimate(t)


class CentralisedRLS(_RlsEstimator):
    """Recursive least squares on the summed contact wrench (a system with communication).

    ``sum_i G_i F_i = Y theta``: every drone's reading moved to B's origin and summed, against
    the payload's regressor. Exact for exact wrenches and accelerations.

    Args:
        geometry: the believed assembly: the mounts (``p_body_sensor``), the prior.
        parameters: which parameters to fit (:data:`PARAMETER_SETS`; default all ten).
        forgetting: forgetting factor lambda in (0, 1] per sample (1: none).
        prior_weight: weight of the believed parameters (0: none).
        forgetting_residual: r_ref (N): each sample forgets by how badly the last estimate
            predicts it (:func:`sample_forgetting`); 0: every sample forgets lambda.
    """

    law = "centralised"

    def __init__(
        self,
        geometry: AssemblyGeometry,
        parameters: str = "all",
        forgetting: float = 1.0,
        prior_weight: float = 0.0,
        forgetting_residual: float = 0.0,
    ) -> None:
        super().__init__(geometry, parameters, forgetting, prior_weight, forgetting_residual)

    def add(
        self,
        motion: PayloadMotion,
        wrenches_world: FloatArray,
        wrenches_des_world: FloatArray | None = None,
    ) -> None:
        """Add one sample without solving (:meth:`estimate` solves).

        Args:
            motion: the payload's motion.
            wrenches_world: every drone's contact wrench at its mount, world (N, N m), (n, 6).
            wrenches_des_world: unused (the interface's allocated wrenches).
        """
        wrenches_to_body(
            motion.R_world_body, np.ascontiguousarray(wrenches_world, dtype=np.float64),
            self.p_body_mounts, self._at_mount, self._at_origin,
        )  # fmt: skip
        self._rls.add(self._rls.regressor(motion), self._at_origin)


#: The decentralised laws (``docs/estimation.md`` section 2): what drone i assumes of the
#: contact wrenches it cannot read.
DECENTRALISED_LAWS = ("like_me", "share")


def share_maps(geometry: AssemblyGeometry, K_body: FloatArray | None = None) -> FloatArray:
    """Each drone's share of a wrench at B's origin: ``A_i = K_i T^-1``, shape (n, 6, 6), B axes.

    Args:
        geometry: the believed assembly (its CG c and mounts).
        K_body: the allocation (6n, 6) from a wrench about the believed CG to the drones'
            wrenches at their mounts, B axes (the allocators' ``K_body``); default the
            pseudo-inverse of eq. 22.

    ``T = [[1, 0], [hat(c), 1]]`` moves a wrench from the CG to B's origin, so that
    ``sum_i G_i A_i = 1`` with ``G_i`` moving drone i's wrench from its mount to the origin.
    """
    n = geometry.n
    K = pseudo_inverse(grasp_matrix(geometry.d_body_cg_mounts)) if K_body is None else K_body
    K = np.asarray(K, dtype=np.float64)
    if K.shape != (6 * n, 6):
        raise ValueError(f"K_body must have shape ({6 * n}, 6), got {K.shape}")
    T_inv = np.eye(6)
    T_inv[3:, :3] = -skew(geometry.p_body_cg)
    return np.stack([K[6 * i : 6 * i + 6] @ T_inv for i in range(n)])


class DecentralisedEstimator(_RlsEstimator):
    """Drone i's estimator: its own F/T reading and the broadcast state, no inter-drone data.

    Drone i reads only its own contact wrench F_i. Every drone can compute every drone's
    allocated wrench F_j^d from broadcast data (the allocation is known and deterministic,
    ``docs/design.md`` section 2.2), so F^d is an input. What drone i cannot know is the
    others' tracking errors ``F_j - F_j^d``; the law says what it assumes of them:

    - ``like_me`` (default): every drone misses its allocated wrench as drone i does (same
      controller, same shared errors): ``sum_j G_j (F_j^d + F_i - F_i^d) = Y theta``;
    - ``share``: the wrenches follow the allocation, ``F_i = A_i Y theta``
      (:func:`share_maps`; F^d is not used).

    Args:
        index: the drone (0-based).
        geometry: the believed assembly (the prior; the allocation's CG; the mounts).
        law: a member of :data:`DECENTRALISED_LAWS`.
        share_map: ``A_i`` (6, 6) for ``share`` (default from :func:`share_maps`).
        parameters: which parameters to fit (:data:`PARAMETER_SETS`; default ``mass_cg_xy``).
        forgetting: forgetting factor in (0, 1] per sample.
        prior_weight: weight of the belief (0: none).
        forgetting_residual: r_ref (N) of :func:`sample_forgetting`; 0: every sample forgets
            lambda.
    """

    def __init__(
        self,
        index: int,
        geometry: AssemblyGeometry,
        law: str = "like_me",
        share_map: FloatArray | None = None,
        parameters: str = "mass_cg_xy",
        forgetting: float = 1.0,
        prior_weight: float = 0.0,
        forgetting_residual: float = 0.0,
    ) -> None:
        if law not in DECENTRALISED_LAWS:
            raise ValueError(f"law must be one of {DECENTRALISED_LAWS}, got {law!r}")
        super().__init__(geometry, parameters, forgetting, prior_weight, forgetting_residual)
        self.index = index
        self.law = law
        A = share_maps(geometry)[index] if share_map is None else np.asarray(share_map)
        self.share_map = np.ascontiguousarray(A, dtype=np.float64)
        self._assumed = np.zeros((geometry.n, 6))

    def add(
        self,
        motion: PayloadMotion,
        wrenches_world: FloatArray,
        wrenches_des_world: FloatArray | None = None,
    ) -> None:
        """Add one sample without solving (:meth:`estimate` solves).

        Args:
            motion: the broadcast motion.
            wrenches_world: this drone's own contact wrench at its mount, world (N, N m), (6,).
            wrenches_des_world: every drone's allocated wrench F^d at its mount, world,
                (n, 6) (required by ``like_me``).
        """
        i = self.index
        own = np.asarray(wrenches_world, dtype=np.float64).reshape(6)
        Y = self._rls.regressor(motion)
        if self.law == "like_me":
            if wrenches_des_world is None:
                raise ValueError("the like_me law needs every drone's allocated wrench F^d")
            F_des = np.asarray(wrenches_des_world, dtype=np.float64)
            np.add(F_des, own - F_des[i], out=self._assumed)
            wrenches_to_body(
                motion.R_world_body, self._assumed, self.p_body_mounts, self._at_mount,
                self._at_origin,
            )  # fmt: skip
            self._rls.add(Y, self._at_origin)
        else:
            self._assumed[0] = own
            wrenches_to_body(
                motion.R_world_body, self._assumed[:1], self.p_body_mounts[i : i + 1],
                self._at_mount[:1], self._at_origin,
            )  # fmt: skip
            self._rls.add(self.share_map @ Y, self._at_mount[0])


def decentralised_estimators(
    geometry: AssemblyGeometry,
    law: str = "like_me",
    K_body: FloatArray | None = None,
    parameters: str = "mass_cg_xy",
    forgetting: float = 1.0,
    prior_weight: float = 0.0,
    forgetting_residual: float = 0.0,
) -> list[DecentralisedEstimator]:
    """One :class:`DecentralisedEstimator` per drone (``K_body``: the allocation, for ``share``)."""
    A = share_maps(geometry, K_body)
    return [
        DecentralisedEstimator(
            i, geometry, law, A[i], parameters, forgetting, prior_weight, forgetting_residual
        )
        for i in range(geometry.n)
    ]
