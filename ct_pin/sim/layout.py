"""The run loop's packed state, declared once: named segments of one float64 array.

A control step passes about forty arrays between its stages. Passing them one by one from
Python to compiled code costs about 0.1 us per argument and call, more than the arithmetic of a
whole step for n = 3, so the loop keeps them in one flat array ``buf`` and hands the compiled
step ``buf`` with a table of offsets ``off`` (``docs/design.md`` section 5.2).

The table :data:`SEGMENTS` below is the only place that says what lives where: each entry is a
segment's name, its shape as a function of the drone count ``n`` and the FL surface size ``m``
(and, for the trajectory's coefficients, its piece count ``p``), and its meaning. :class:`Seg`
numbers the segments in the table's order (the compiled step reads ``off[Seg.NAME]``, a
compile-time constant), and :class:`Layout` computes the offsets for a given ``n``, ``m`` and
``p``. Components write their segments in place through :meth:`Layout.view`; a
component never replaces an array the loop holds a view of (it would silently detach).

Integer switches live in a separate ``int64`` array indexed by :class:`Flag`; run statistics in
the ``STATS`` segment indexed by :class:`Stat`.
"""

from __future__ import annotations

import enum
from collections.abc import Callable

import numpy as np
import numpy.typing as npt

from ct_pin.control.trajectory import PIECE
from ct_pin.estimation.online import work_size
from ct_pin.spatial import FloatArray


class Stat(enum.IntEnum):
    """Entries of the ``STATS`` segment."""

    STEPS = 0  #: control steps taken
    SATURATED_STEPS = enum.auto()  #: steps with any rotor at a bound
    MAX_ABS_YAW = enum.auto()  #: rad
    PEAK_THRUST = enum.auto()  #: largest commanded rotor thrust (N)
    HELD = enum.auto()  #: readings held (drone-steps)
    FILTER_STARTED = enum.auto()  #: 1 once the F/T filters hold a value
    DELAY_STARTED = enum.auto()  #: 1 once a previous reading exists
    MAX_TILT = enum.auto()  #: rad
    BOUND_STEPS = enum.auto()  #: steps whose allocation asks a rotor for a thrust at or beyond
    #: the allocator's thrust box (ALLOC_BOX; a QP's active bound, a pinv's violated one)
    MAX_BOUND_VIOLATION = enum.auto()  #: largest distance (N) of an implied rotor thrust outside
    #: the physical box EFFECTIVENESS * ROTOR_BOUNDS (each rotor's own), over the run


#: entries of the STATS segment (a plain int: the compiled step needs a constant)
N_STATS = len(Stat)

#: A segment's shape from n and m, or from n, m and the trajectory's piece count p.
Shape = Callable[[int, int], tuple[int, ...]] | Callable[[int, int, int], tuple[int, ...]]

#: name, shape(n, m) (or shape(n, m, p)), meaning (frames and units); in the order of :class:`Seg`.
SEGMENTS: tuple[tuple[str, Shape, str], ...] = (
    # -- static parameters: written once when the loop is built (faults rewrite some in place)
    ("DRONE_INERTIA", lambda n, m: (n, 6, 6), "drone spatial inertia at B's origin, B axes"),
    ("DRONE_GRAVITY", lambda n, m: (n, 6, 3), "drone weight wrench at B's origin per unit down"),
    ("ROTOR_WRENCH", lambda n, m: (n, 6, 4), "rotor wrench at B's origin per unit thrust"),
    ("P_MOUNT", lambda n, m: (n, 3), "mount (sensor origin) points in B (m)"),
    ("R_BODY_SENSOR", lambda n, m: (n, 3, 3), "sensor axes in B"),
    ("REF_PARAMS", lambda n, m: (16,), "reference model: kp kd kp_eta kd_eta lam (3 each), g"),
    ("INERTIA_INV_BODY", lambda n, m: (3, 3), "believed payload inertia about the CG, inverse"),
    ("OBJ_INERTIA", lambda n, m: (6, 6), "believed payload spatial inertia at B's origin"),
    ("OBJ_CG", lambda n, m: (3,), "believed CG in B (m)"),
    ("GRAVITY_VEC", lambda n, m: (3,), "gravity, world (m/s^2)"),
    ("PINV", lambda n, m: (6 * n, 6), "body-frame (weighted) pseudo-inverse of the grasp matrix"),
    ("PINV_UP", lambda n, m: (6 * n, 3), "tilted mounts: allocation per unit up vector R^T e_z"),
    ("D_BODY", lambda n, m: (n, 3), "believed CG -> mount i, B axes (m)"),
    ("MIXERS", lambda n, m: (n, 4, 4), "[collective, torques] -> rotor thrusts per drone"),
    ("M_I", lambda n, m: (n,), "drone masses (kg)"),
    ("M_SHARE", lambda n, m: (n,), "m_i + m_o / n (kg)"),
    ("GAINS", lambda n, m: (n, 32), "drone i's controller gains (DroneControllers.gains)"),
    ("COUPLE", lambda n, m: (n, 2), "collective per unit roll, pitch torque as a couple (N/N m)"),
    ("SURFACE", lambda n, m: (m, m), "FL control surface [torque index, force index]"),
    ("SURFACE_RANGE", lambda n, m: (3,), "FL surface: lo, hi, 1 / grid step"),
    ("B_JOINT", lambda n, m: (6, 4 * n), "rotor thrusts -> root-joint wrench (B origin, B axes)"),
    ("MOTOR", lambda n, m: (1,), "motor lag gain per step"),
    ("ROTOR_BOUNDS", lambda n, m: (2, n, 4), "each rotor's [thrust_min; thrust_max] (N)"),
    ("GOAL", lambda n, m: (3,), "goal position, world (m)"),
    ("GOAL_YAW", lambda n, m: (1,), "goal yaw (rad)"),
    ("TRAJ", lambda n, m, p: (p, PIECE), "trajectory pieces (ct_pin.control.trajectory)"),
    ("DT", lambda n, m: (1,), "control period (s)"),
    ("FT_ALPHA", lambda n, m: (1,), "F/T low-pass gain per control step (0: no filter)"),
    # LIMITS: max tilt (rad), ground z, max distance from GOAL, workspace lower (3), upper (3) (m)
    ("LIMITS", lambda n, m: (9,), "divergence limits of state_check (rad, m)"),
    # implied static thrusts t_i = A_i F_i^B + C_i z_B (docs/allocation.md section 3)
    ("IMPLIED_THRUST_MAP", lambda n, m: (n, 4, 9), "[A_i (4x6) | C_i (4x3)] per drone"),
    # the allocator's thrust box per rotor (x EFFECTIVENESS): lo (4n), hi (4n), tolerance (N)
    ("ALLOC_BOX", lambda n, m: (8 * n + 1,), "allocator's thrust box lo, hi per rotor; tol (N)"),
    ("NOISE_STD", lambda n, m: (n, 6), "F/T noise standard deviation, sensor axes"),
    ("BIAS", lambda n, m: (n, 6), "F/T bias, sensor axes (faults write it)"),
    ("DRIFT", lambda n, m: (n, 6), "F/T bias drift per second, sensor axes (faults)"),
    ("DROPOUT", lambda n, m: (n,), "1: the sensor reports NaN (faults)"),
    ("EFFECTIVENESS", lambda n, m: (n, 4), "rotor effectiveness in [0, 1] (faults)"),
    ("STUCK", lambda n, m: (n, 4), "stuck rotor thrust (N); NaN: not stuck (faults)"),
    # -- loop state, carried from step to step
    ("MOTOR_THRUST", lambda n, m: (n, 4), "motor state after the lag, before faults (N)"),
    ("ACTUAL_THRUST", lambda n, m: (n, 4), "thrusts the rotors produce (N)"),
    ("ETA_F", lambda n, m: (n, 6), "each drone's contact-error integral"),
    ("RDOT_OR", lambda n, m: (3,), "reference-velocity integrator (m/s)"),
    ("LAST_FT", lambda n, m: (n, 6), "each drone's last finite reading; NaN before one"),
    ("FT_FILTERED", lambda n, m: (n, 6), "each drone's low-passed reading"),
    ("FT_PREVIOUS", lambda n, m: (n, 6), "the readings of the previous step (delay)"),
    ("STATS", lambda n, m: (N_STATS,), "run statistics (see Stat)"),
    ("NOISE", lambda n, m: (n, 6), "this step's standard normal draws (written by Python)"),
    # -- this step's signals
    ("R", lambda n, m: (3, 3), "payload attitude R_world_body"),
    ("ETA", lambda n, m: (3,), "Z-X-Y Euler angles [phi theta psi] (rad)"),
    ("VEL", lambda n, m: (3,), "velocity of B's origin, world (m/s)"),
    ("OMEGA", lambda n, m: (3,), "angular velocity, world (rad/s)"),
    ("REF_ACC", lambda n, m: (3,), "reference acceleration rddot_or, eq. 14 (m/s^2)"),
    ("REF_VEL", lambda n, m: (3,), "reference velocity rdot_or (m/s)"),
    ("REF_ETA", lambda n, m: (3,), "reference orientation eta_or, eq. 15-17 (rad)"),
    ("REF_ALPHA", lambda n, m: (3,), "reference angular acceleration, eq. 18 (rad/s^2)"),
    ("S_O", lambda n, m: (6,), "velocity error s_o, eq. 19"),
    ("E_O", lambda n, m: (3,), "position error r_goal - r_o (m)"),
    ("GOAL_VEL", lambda n, m: (3,), "desired velocity rdot_o^d, world (m/s; 0: fixed goal)"),
    ("GOAL_ACC", lambda n, m: (3,), "desired acceleration rddot_o^d, world (m/s^2)"),
    ("WRENCH_OBJ_DES", lambda n, m: (6,), "F_o^d about the CG, world (N, N m), eq. 20"),
    ("F_DES", lambda n, m: (n, 6), "allocated F_i^d at the mounts, world (N, N m)"),
    ("UNALLOCATED", lambda n, m: (6,), "F_o^d - W F^d, world"),
    ("F_TRUE", lambda n, m: (n, 6), "true contact wrenches at the mounts, world"),
    ("F_TRUE_BODY", lambda n, m: (n, 6), "the same in B axes"),
    ("F_MEAS", lambda n, m: (n, 6), "what the sensors report, world"),
    ("F_USED", lambda n, m: (n, 6), "each drone's reading after hold and filter, world"),
    ("THRUST_CMD", lambda n, m: (n, 4), "rotor thrust commands after clipping (N)"),
    ("U", lambda n, m: (n, 6), "eq. 24 inputs, world"),
    ("FL_INPUTS", lambda n, m: (n, 4), "normalised FL inputs [pitch f, roll f, pitch t, roll t]"),
    ("ATT_DES", lambda n, m: (n, 2), "[phi^d theta^d] (rad)"),
    ("RZ_DES", lambda n, m: (n,), "eq. 26 desired vertical acceleration (m/s^2)"),
    ("COLLECTIVE", lambda n, m: (n,), "collective thrust (N)"),
    ("SATURATED", lambda n, m: (n,), "1: a rotor of the drone at a bound"),
    ("HELD", lambda n, m: (n,), "1: the drone's reading was not finite and was held"),
    ("IMPLIED_THRUST", lambda n, m: (n, 4), "rotor thrusts the allocation implies (static, N)"),
    (
        "IMPLIED_STEP",
        lambda n, m: (1,),
        "the step (STEPS once counted) whose IMPLIED_THRUST the allocation wrote",
    ),
    # -- on-line payload estimation (ct_pin.estimation.online; estimation: in the scenario);
    #    k = n estimators (a centralised one uses row 0), theta = [m, m r_G, I_o] (10,)
    ("EST_SCALE", lambda n, m: (10,), "size of each parameter of theta (kg, kg m, kg m^2)"),
    ("EST_ROW_SCALE", lambda n, m: (6,), "row weights of the regressor: 1 (N), 1 / L (1/m)"),
    (
        "EST_CONFIG",
        lambda n, m: (5,),
        "forgetting, prior weight; feedback tolerances (1, m); forgetting residual (N)",
    ),
    ("EST_THETA_BELIEF", lambda n, m: (n, 10), "each estimator's prior theta (the belief)"),
    ("EST_INFO", lambda n, m: (n, 10, 10), "information matrix sum Y^T Y (scaled parameters)"),
    ("EST_VEC", lambda n, m: (n, 10), "information vector sum Y^T b (scaled parameters)"),
    ("EST_THETA", lambda n, m: (n, 10), "each estimator's last solved theta"),
    ("EST_EXCITATION", lambda n, m: (n, 2), "condition number, smallest eigenvalue of EST_INFO"),
    ("EST_SAMPLES", lambda n, m: (n,), "samples accumulated per estimator"),
    ("EST_SHARE", lambda n, m: (n, 6, 6), "share law: A_i, B's origin -> mount i, B axes"),
    ("EST_FED", lambda n, m: (n, 4), "each estimator's last fed-back mass (kg) and CG in B (m)"),
    ("EST_WORK", lambda n, m: (work_size(n),), "the bank's per-step scratch (online.WORK_*)"),
    # -- per-drone beliefs (decentralised feed_back): drone i's object wrench and allocation
    ("BELIEF_OBJ_INERTIA", lambda n, m: (n, 6, 6), "drone i's believed spatial inertia at B"),
    ("BELIEF_OBJ_CG", lambda n, m: (n, 3), "drone i's believed CG in B (m)"),
    ("BELIEF_PINV_ROWS", lambda n, m: (n, 6, 6), "rows 6i..6i+5 of drone i's own PINV"),
    ("BELIEF_WRENCH_OBJ_DES", lambda n, m: (n, 6), "drone i's F_o^d about its CG, world"),
    ("BELIEF_ALPHA_SCALE", lambda n, m: (n,), "drone i's eq. 18 gains over REF_PARAMS' (1)"),
)


class Seg(enum.IntEnum):
    """Segment numbers, in the order of :data:`SEGMENTS` (checked at import)."""

    DRONE_INERTIA = 0
    DRONE_GRAVITY = enum.auto()
    ROTOR_WRENCH = enum.auto()
    P_MOUNT = enum.auto()
    R_BODY_SENSOR = enum.auto()
    REF_PARAMS = enum.auto()
    INERTIA_INV_BODY = enum.auto()
    OBJ_INERTIA = enum.auto()
    OBJ_CG = enum.auto()
    GRAVITY_VEC = enum.auto()
    PINV = enum.auto()
    PINV_UP = enum.auto()
    D_BODY = enum.auto()
    MIXERS = enum.auto()
    M_I = enum.auto()
    M_SHARE = enum.auto()
    GAINS = enum.auto()
    COUPLE = enum.auto()
    SURFACE = enum.auto()
    SURFACE_RANGE = enum.auto()
    B_JOINT = enum.auto()
    MOTOR = enum.auto()
    ROTOR_BOUNDS = enum.auto()
    GOAL = enum.auto()
    GOAL_YAW = enum.auto()
    TRAJ = enum.auto()
    DT = enum.auto()
    FT_ALPHA = enum.auto()
    LIMITS = enum.auto()
    IMPLIED_THRUST_MAP = enum.auto()
    ALLOC_BOX = enum.auto()
    NOISE_STD = enum.auto()
    BIAS = enum.auto()
    DRIFT = enum.auto()
    DROPOUT = enum.auto()
    EFFECTIVENESS = enum.auto()
    STUCK = enum.auto()
    MOTOR_THRUST = enum.auto()
    ACTUAL_THRUST = enum.auto()
    ETA_F = enum.auto()
    RDOT_OR = enum.auto()
    LAST_FT = enum.auto()
    FT_FILTERED = enum.auto()
    FT_PREVIOUS = enum.auto()
    STATS = enum.auto()
    NOISE = enum.auto()
    R = enum.auto()
    ETA = enum.auto()
    VEL = enum.auto()
    OMEGA = enum.auto()
    REF_ACC = enum.auto()
    REF_VEL = enum.auto()
    REF_ETA = enum.auto()
    REF_ALPHA = enum.auto()
    S_O = enum.auto()
    E_O = enum.auto()
    GOAL_VEL = enum.auto()
    GOAL_ACC = enum.auto()
    WRENCH_OBJ_DES = enum.auto()
    F_DES = enum.auto()
    UNALLOCATED = enum.auto()
    F_TRUE = enum.auto()
    F_TRUE_BODY = enum.auto()
    F_MEAS = enum.auto()
    F_USED = enum.auto()
    THRUST_CMD = enum.auto()
    U = enum.auto()
    FL_INPUTS = enum.auto()
    ATT_DES = enum.auto()
    RZ_DES = enum.auto()
    COLLECTIVE = enum.auto()
    SATURATED = enum.auto()
    HELD = enum.auto()
    IMPLIED_THRUST = enum.auto()
    IMPLIED_STEP = enum.auto()
    EST_SCALE = enum.auto()
    EST_ROW_SCALE = enum.auto()
    EST_CONFIG = enum.auto()
    EST_THETA_BELIEF = enum.auto()
    EST_INFO = enum.auto()
    EST_VEC = enum.auto()
    EST_THETA = enum.auto()
    EST_EXCITATION = enum.auto()
    EST_SAMPLES = enum.auto()
    EST_SHARE = enum.auto()
    EST_FED = enum.auto()
    EST_WORK = enum.auto()
    BELIEF_OBJ_INERTIA = enum.auto()
    BELIEF_OBJ_CG = enum.auto()
    BELIEF_PINV_ROWS = enum.auto()
    BELIEF_WRENCH_OBJ_DES = enum.auto()
    BELIEF_ALPHA_SCALE = enum.auto()


class Flag(enum.IntEnum):
    """Integer switches of the compiled step (the ``flags`` array)."""

    N = 0  #: number of drones
    M = enum.auto()  #: FL surface grid size
    ALLOCATION = enum.auto()  #: an ALLOC_* value
    NOISY = enum.auto()  #: 1: the sensors add noise or bias (NOISE, NOISE_STD, BIAS)
    DELAY = enum.auto()  #: 1: readings arrive one control step late
    INTEGRAL = enum.auto()  #: 1: rdot_or integrates rddot_or; 0: rdot_or = Lambda e_o
    LINEAR = enum.auto()  #: 1: the linear map in the FL's place
    FEEDFORWARD = enum.auto()  #: 1: the feedforward thrust law; 0: the paper's
    DRIFTING = enum.auto()  #: 1: a sensor bias drifts (DRIFT)
    TRAJECTORY = enum.auto()  #: 1: GOAL, GOAL_YAW, GOAL_VEL, GOAL_ACC follow TRAJ in time
    ESTIMATION = enum.auto()  #: an ct_pin.estimation.online.EST_* law (0: no estimation)
    EST_PARAMS = enum.auto()  #: fitted parameters: the first p of theta (3, 4 or 10)
    EST_START = enum.auto()  #: the control step of the first sample
    EST_EVERY = enum.auto()  #: control steps between solves (control_hz / rate_hz)
    EST_SAMPLE_EVERY = enum.auto()  #: control steps between samples (control_hz / sample_hz)
    BELIEFS = enum.auto()  #: 1: each drone allocates from its own belief (BELIEF_*)
    TILTED = enum.auto()  #: 1: a mount is tilted; the pseudo-inverse adds PINV_UP
    KEEP_COLLECTIVE = enum.auto()  #: 1: a saturated drone gives up torque, not collective
    FL_FEEDBACK = enum.auto()  #: 1: planned torques 1:1, the FL reads the feedback (fl_inputs)
    COUPLE = enum.auto()  #: 1: roll and pitch torques as a couple across the payload (COUPLE)


#: Values of ``flags[Flag.ALLOCATION]``: the compiled (weighted) pseudo-inverse, an allocator
#: called from Python between the compiled calls, the compiled structured QP.
ALLOC_PINV, ALLOC_PYTHON, ALLOC_QP = 0, 1, 2


if [name for name, _, _ in SEGMENTS] != [s.name for s in Seg]:  # pragma: no cover - a typo
    raise RuntimeError("ct_pin.sim.layout: Seg and SEGMENTS disagree")


class Layout:
    """Offsets of every segment for ``n`` drones, an ``m`` x ``m`` FL surface, ``p`` pieces.

    Args:
        n: number of drones.
        m: FL surface grid size (2 when the controller has no surface).
        p: pieces of the reference trajectory (0: a fixed goal).

    Attributes:
        off: offset of each segment in the packed array, int64, indexed by :class:`Seg`, and
            the total size last (so segment ``s`` is ``buf[off[s]:off[s + 1]]``).
        size: length of the packed array.
    """

    def __init__(self, n: int, m: int, p: int = 0) -> None:
        self.n, self.m, self.p = n, m, p
        self.shapes = {
            Seg[name]: shape(*(n, m, p)[: shape.__code__.co_argcount])
            for name, shape, _ in SEGMENTS
        }
        # one entry more than segments: off[s + 1] ends segment s, off[-1] is the total size
        self.off = np.zeros(len(Seg) + 1, dtype=np.int64)
        size = 0
        for seg in Seg:
            self.off[seg] = size
            size += int(np.prod(self.shapes[seg]))
        self.off[-1] = size
        self.size = size

    def allocate(self) -> FloatArray:
        """A zeroed packed array."""
        return np.zeros(self.size)

    def view(self, buf: FloatArray, seg: Seg) -> FloatArray:
        """Segment ``seg`` of ``buf`` as an array of its shape (a view: writes go to ``buf``)."""
        o = int(self.off[seg])
        shape = self.shapes[seg]
        return buf[o : o + int(np.prod(shape))].reshape(shape)

    def write(self, buf: FloatArray, seg: Seg, value: npt.ArrayLike) -> None:
        """Write ``value`` into segment ``seg`` (shape-checked, in place)."""
        target = self.view(buf, seg)
        target[...] = np.broadcast_to(np.asarray(value, dtype=np.float64), target.shape)
