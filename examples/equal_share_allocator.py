"""A plug-in allocator: every drone carries an equal share of the object wrench.

Each drone gets the same contact force ``f_i = f_o / n``; the contact torques take what the
forces' moments about the CG leave: ``tau_i = (tau_o - d_mean x f_o) / n`` with ``d_mean`` the
mean of the CG -> mount vectors. Then ``sum_i (d_i x f_i + tau_i) = tau_o`` exactly, so
``W F = F_o^d``: the allocation is exact, but (like the pseudo-inverse) it puts the CG moment
into contact torques instead of thrust differences across the payload.

Fly it (``docs/api.md``)::

    ct-pin run configs/paper_triangle_tuned.yaml \
        --set allocator.type=examples/equal_share_allocator.py:EqualShareAllocator
    ct-pin compare configs/paper_triangle_tuned.yaml \
        --allocators pinv,qp,examples/equal_share_allocator.py:EqualShareAllocator

With on-line estimation fed back, ``set_believed_payload`` gets the estimated payload::

    ct-pin run configs/estimation/both_wrong.yaml \
        --set allocator.type=examples/equal_share_allocator.py:EqualShareAllocator
"""

from __future__ import annotations

import time

import numpy as np

from ct_pin import AllocationLimits, AllocationResult, AssemblyGeometry


class EqualShareAllocator:
    """Equal shares of the desired object wrench (the same interface as the built-ins).

    Args:
        geometry: the believed assembly (mount points relative to the CG, in B).
        limits: the scenario's allocation limits (unused here: no bound is enforced).
    """

    name = "equal_share"

    def __init__(self, geometry: AssemblyGeometry, limits: AllocationLimits) -> None:
        self.n = geometry.n
        self.d_mean_body = geometry.d_body_cg_mounts.mean(axis=0)  # (3,), B axes

    def set_believed_payload(self, geometry: AssemblyGeometry) -> None:
        """Plan for the believed payload ``geometry`` from now on.

        On-line estimation's feedback (``estimation.feed_back``) calls it: the mounts
        relative to the believed CG change.
        """
        self.d_mean_body = geometry.d_body_cg_mounts.mean(axis=0)

    def allocate(
        self, R_world_body: np.ndarray, wrench_world_at_cg: np.ndarray
    ) -> AllocationResult:
        """Per-drone contact wrenches at the mounts, world axes, shape (n, 6)."""
        t0 = time.perf_counter()
        f_o, tau_o = wrench_world_at_cg[:3], wrench_world_at_cg[3:]
        d_mean = R_world_body @ self.d_mean_body  # world axes
        wrench = np.concatenate([f_o, tau_o - np.cross(d_mean, f_o)]) / self.n
        return AllocationResult.from_wrenches(
            np.tile(wrench, (self.n, 1)), solve_time_s=time.perf_counter() - t0
        )
