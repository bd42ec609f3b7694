"""The fused loop: one control step as one compiled call around the Pinocchio calls.

The staged loop (:meth:`ct_pin.sim.run.Simulation.control_step`) calls each pipeline stage
from Python: about ten Pinocchio calls, half a dozen kernels and as many result dataclasses per
step, and that glue costs several times the arithmetic. The fused loop runs the same arithmetic
with the per-step Python reduced to

    pin.aba (the acceleration the F/T sensors feel)  ->  fused_kernels.fused_sense (object state,
    F/T readings, reference, F_o^d, allocation, drones, motors, root-joint wrench, statistics)
    ->  Plant.integrate_held (4 pin.aba + 4 pin.integrate)  ->  fused_kernels.state_check

With ``qp`` and ``allocator.solver: structured`` the QP is compiled into the same call
(``fused_sense_qp``, :mod:`.qp_structured`); with any other QP solver the allocation runs in
Python between ``fused_sense`` and ``fused_act``. Pinocchio keeps the dynamics (``aba``) and
the Lie-group integration; the object wrench is Pinocchio's RNEA for a free-flyer written
out (``tests/test_fused.py`` checks it against ``pin.rnea``, and whole runs against the
staged loop, to round-off).

It applies when numba is available, the controllers are compiled (``controller.implementation:
compiled``, FL surface or linear) and the scenario has no faults; otherwise ``run`` uses the
staged loop. ``loop: staged`` forces the staged loop (per-stage timings, allocation times).
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from ct_pin.control.allocation import PinvAllocator, QpAllocator, WeightedPinvAllocator
from ct_pin.control.drone import DroneOutputs
from ct_pin.control.reference import Reference
from ct_pin.sim import step as K  # noqa: N812 - the segment constants read as K.P_*, K.O_*
from ct_pin.spatial import FloatArray

if TYPE_CHECKING:
    from ct_pin.sim.run import Simulation, StepRecord

EXIT_CODES = ("", "non_finite", "tilt", "below_ground")


def fused_applies(sim: Simulation) -> tuple[bool, str]:
    """Whether the fused loop can run this simulation, and if not, why (one phrase)."""
    sc = sim.sc
    if not K.AVAILABLE:
        return False, "numba is not installed"
    if sc.loop != "fused":
        return False, "loop: staged was asked for"
    if sc.faults:
        return False, "the scenario has faults"
    if not sim.controllers._use_kernel:
        return False, "the controllers run the numpy or exact-Mamdani path"
    if sc.integrator != "rk4" or not sim.plant._compiled:
        return False, "the plant runs the numpy or Euler path"
    return True, ""


class _Packer:
    """Concatenates float arrays into one flat array and records each segment's offset."""

    def __init__(self, off: np.ndarray) -> None:
        self.parts: list[np.ndarray] = []
        self.size = 0
        self.off = off

    def add(self, segment: int, arr: FloatArray | float | list[float]) -> None:
        a = np.ascontiguousarray(np.asarray(arr, dtype=np.float64).ravel())
        self.off[segment] = self.size
        self.parts.append(a)
        self.size += a.size

    def build(self) -> FloatArray:
        return np.concatenate(self.parts) if self.parts else np.zeros(0)


class FusedLoop:
    """The compiled per-step path of one :class:`~ct_pin.sim.run.Simulation`.

    It takes over the simulation's state (plant pose and velocity, drone integrals, reference
    integrator, motor state) at construction and writes it back with :meth:`sync`.

    Args:
        sim: a freshly built simulation (``fused_applies(sim)`` must hold).
    """

    def __init__(self, sim: Simulation) -> None:
        ok, why = fused_applies(sim)
        if not ok:
            raise ValueError(f"the fused loop does not apply: {why}")
        self.sim = sim
        sc = sim.sc
        n = self.n = sim.am.n
        s, c, r, ow, al = (
            sim.sensors,
            sim.controllers,
            sim.reference,
            sim.object_wrench,
            sim.allocator,
        )
        self.off = np.zeros(K.N_SEGMENTS, dtype=np.int64)
        par = _Packer(self.off)
        par.add(K.P_INERTIA, s._inertia_n)
        par.add(K.P_GRAVITY, s._gravity_n)
        par.add(K.P_ROTOR, s.rotor_stack)
        par.add(K.P_PMOUNT, s._p_mount)
        par.add(K.P_RBS, s.R_body_sensor)
        par.add(K.P_REFPAR, r._params)
        par.add(K.P_IINV, r._inertia_inv_body)
        par.add(K.P_OBJI, ow.model.inertias[1].matrix())
        par.add(K.P_OBJC, ow.p_body_cg)
        self._qp: tuple[np.ndarray, ...] | None = None
        if isinstance(al, PinvAllocator | WeightedPinvAllocator):
            par.add(K.P_K, al._M[: 6 * n, :6])
            mode = 0
        elif isinstance(al, QpAllocator) and al._kernel is not None:
            # the compiled QP in the same call; its fallback is the weighted pseudo-inverse
            par.add(K.P_K, al._model.wpinv)
            k = al._kernel
            self.qp_thrusts = np.zeros((n, 4))
            self.qp_active = np.zeros((n, 4), dtype=np.int8)
            self.qp_info = np.zeros(4, dtype=np.int64)
            self._qp = (
                k.rows, k.limits, k.drone, k.params, k.ws_f, k.ws_i, k.ws_b, k.scratch,
                self.qp_thrusts, self.qp_active, self.qp_info,
            )  # fmt: skip
            mode = 2
        else:
            par.add(K.P_K, np.zeros(36 * n))
            mode = 1
        par.add(K.P_DBODY, c.d_body)
        par.add(K.P_MIXERS, c.mixers)
        par.add(K.P_MI, c.m_i)
        par.add(K.P_MSHARE, c.m_share)
        par.add(K.P_GAINS, c._gains)
        par.add(K.P_SURF, c._surface_values)
        par.add(K.P_SRANGE, c._surface_range)
        par.add(K.P_BJOINT, sim.plant.B_joint)
        par.add(K.P_GOAL, sim.goal)
        rot = sim.plant.rotors
        par.add(
            K.P_SCAL,
            [
                sc.goal.yaw,
                sim.control_dt,
                rot.thrust_min,
                rot.thrust_max,
                sim.plant._lag,
                c._ft_alpha,
            ],
        )
        par.add(K.P_EFF, sim.plant.effectiveness)
        par.add(K.P_GVEC, ow.model.gravity.linear)
        self.par = par.build()
        st = _Packer(self.off)
        st.add(K.S_THRUST, sim.plant.thrusts)
        st.add(K.S_ACTUAL, sim.plant.actual_thrusts)
        st.add(K.S_ETAF, c.eta_F)
        st.add(K.S_RDOTOR, r.rdot_or)
        st.add(K.S_LASTFT, np.full((n, 6), np.nan))
        st.add(K.S_FILT, np.zeros((n, 6)))
        st.add(K.S_PREV, np.zeros((n, 6)))
        st.add(K.S_STATS, np.zeros(K.N_STATS))
        self.st = st.build()
        out = _Packer(self.off)
        # The outputs' layout, one table: name (None: the kernels' own buffers), segment, shape.
        layout = (
            ("state", K.O_STATE, (21,)),
            ("ref", K.O_REF, (24,)),
            ("F_o_d", K.O_FOD, (6,)),
            ("F_des", K.O_FDES, (n, 6)),
            ("F_meas", K.O_FMEAS, (n, 6)),
            ("F_true", K.O_FTRUE, (n, 6)),
            ("thrust_cmd", K.O_CMD, (n, 4)),
            ("u", K.O_U, (n, 6)),
            ("fl_inputs", K.O_FLIN, (n, 4)),
            ("attitude_des", K.O_ATT, (n, 2)),
            ("rddot_z_des", K.O_RZ, (n,)),
            ("collective", K.O_COLL, (n,)),
            ("saturated", K.O_SAT, (n,)),
            ("ft_held", K.O_HELD, (n,)),
            ("unallocated", K.O_UNALLOC, (6,)),
            (None, K.O_FBODY, (n, 6)),
            (None, K.O_FUSE, (n, 6)),
        )
        for _, seg, shape in layout:
            out.add(seg, np.zeros(shape))
        self.out = out.build()
        noise = s.noise
        self._noisy = bool(s._std.any() or s._bias.any())
        self.flags = np.array(
            [
                n, c._surface_values.shape[0], mode, self._noisy, noise.delay_steps > 0,
                r.mode == "integral", c.cfg.type == "linear", c.cfg.thrust_law == "feedforward",
            ],
            dtype=np.int64,
        )  # fmt: skip
        self._err = np.zeros((n, 6))
        self._limits = np.array([sim._max_tilt, sc.limits.ground_z])
        self.stats = self._seg(self.st, K.S_STATS, K.N_STATS)
        self.views = {
            name: self._seg(self.out, seg, int(np.prod(shape))).reshape(shape)
            for name, seg, shape in layout
            if name is not None
        }
        self.qp_status = 0
        # Allocation times exist only when the allocator runs from Python.
        self._alloc_time = 0.0 if mode == 1 else float("nan")
        self.alloc_time_sum = self._alloc_time
        self.alloc_time_max = self._alloc_time
        self.t = sim.plant.t  # time at the start of the last step
        self._q = sim.plant.q
        self._n6 = (n, 6)
        self._extra_substeps = sc.substeps - 1
        # Hand the state over: the components' state arrays become views of the loop's, so
        # both paths see one state (and the plant's motors keep working for extra substeps).
        p = self._plant = sim.plant
        p.thrusts = self._seg(self.st, K.S_THRUST, 4 * n).reshape(n, 4)
        p._actual = self._seg(self.st, K.S_ACTUAL, 4 * n).reshape(n, 4)
        c.eta_F = self._seg(self.st, K.S_ETAF, 6 * n).reshape(n, 6)
        r.rdot_or = self._seg(self.st, K.S_RDOTOR, 3)
        self._fext = p.fext_vector
        self._fext[:] = p.B_joint @ p._actual.reshape(-1)  # the force acting now
        import pinocchio as pin

        self._aba = pin.aba

    def _seg(self, arr: FloatArray, seg: int, size: int) -> FloatArray:
        o = int(self.off[seg])
        return arr[o : o + size]

    def step(self) -> int:
        """One control period; returns the divergence code of the new state.

        Codes: 0 fine, 1 non-finite state, 2 tilt beyond the limit, 3 below the ground plane
        (the checks of ``Simulation.check``).
        """
        p = self._plant
        q, v = p.q, p.v
        self._q = q
        self.t = p.t
        a = self._aba(p.model, p.data, q, v, p._tau0, p._fext)
        if self._noisy:
            s = self.sim.sensors
            self._err = s.rng.standard_normal(self._n6) * s._std + s._bias
        if self._qp is not None:
            self.qp_status = K.fused_sense_qp(
                q, v, a, self._err, self.par, self.st, self.out, self.off, self.flags,
                self._fext, *self._qp,
            )  # fmt: skip
        else:
            K.fused_sense(
                q, v, a, self._err, self.par, self.st, self.out, self.off, self.flags, self._fext
            )
            if self.flags[K.F_MODE] == 1:
                self._allocate()
                K.fused_act(self.par, self.st, self.out, self.off, self.flags, self._fext)
        p.integrate_held()
        for _ in range(self._extra_substeps):
            p.apply_command(self.views["thrust_cmd"])
            p.integrate_held()
        return int(K.state_check(p.q, p.v, self._limits, self.stats))

    def _allocate(self) -> None:
        R = self.views["state"][:9].reshape(3, 3)
        res = self.sim.allocator.allocate(R, self.views["F_o_d"])
        self.views["F_des"][:] = res.wrenches_world
        self.views["unallocated"][:] = res.unallocated_world
        self._alloc_time = res.solve_time_s
        self.alloc_time_sum += res.solve_time_s
        self.alloc_time_max = max(self.alloc_time_max, res.solve_time_s)

    def record(self, copy: bool = False) -> StepRecord:
        """The last step as a :class:`~ct_pin.sim.run.StepRecord`.

        Views of the loop's buffers (valid until the next step) unless ``copy``.
        """
        from ct_pin.sim.run import StepRecord  # ct_pin.sim.run imports this module

        w = {k: x.copy() for k, x in self.views.items()} if copy else self.views
        st, ref = w["state"], w["ref"]
        return StepRecord(
            t=self.t,
            q=self._q,
            v_world=st[12:15],
            omega_world=st[15:18],
            eta=st[9:12],
            ref=Reference(
                ref[0:3], ref[3:6], ref[6:9], ref[9:12], np.zeros(3), ref[12:18], ref[21:24]
            ),
            wrench_des_obj=w["F_o_d"],
            unallocated=w["unallocated"],
            F_des=w["F_des"],
            F_meas=w["F_meas"],
            F_true=w["F_true"],
            out=DroneOutputs(
                thrust_cmd=w["thrust_cmd"],
                u=w["u"],
                fl_inputs=w["fl_inputs"],
                attitude_des=w["attitude_des"],
                rddot_z_des=w["rddot_z_des"],
                collective=w["collective"],
                saturated=w["saturated"] > 0.5,
                ft_held=w["ft_held"] > 0.5,
            ),
            thrusts=w["thrust_cmd"],
            alloc_time=self._alloc_time,
        )
