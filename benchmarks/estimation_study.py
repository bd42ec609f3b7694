"""On-line payload estimation (issue 18 items 4-5): known | believed wrong | estimated.

    python benchmarks/estimation_study.py [--out FILE] [--figure FILE] [--cost-repeats N]
                                          [--moving-only | --cost-only | --drift-only |
                                           --qp-only]

Flies each scenario of ``configs/estimation/`` (``cg_wrong_10cm``, ``mass_wrong_30``,
``both_wrong``: the tuned preset, feedforward thrust law, the excitation manoeuvre, then the
transfer) four ways:

- ``known``: the controllers believe the URDF's payload (``belief:`` cleared), no estimation;
- ``believed wrong``: the scenario's wrong belief, no estimation;
- ``estimated (decentralised)``: as shipped: each drone estimates from its own F/T reading
  (``like_me``, mass and horizontal CG); the mean of the drones' estimates is fed back;
- ``estimated (centralised)``: one reference estimator on every drone's reading (all ten
  parameters), fed back as the shared belief;
- ``estimated (decentralised, own belief)``: ``per_drone_belief``: each drone flies on its own
  estimate (its own object wrench, allocation rows, lever, share and gains), with the
  agreement pull (``agreement_pull``, ``agreement_s``): no communication at all;
- ``estimated (decentralised, own belief, no pull)``: the same with ``agreement_pull: 0``.

Then flies ``moving_mass`` (a 0.1 kg mass on a rail moving the payload's CG 10 cm at 2 cm/s
during the transfer; docs/estimation.md, "Moving CG") with the decentralised estimator and its
forgetting factor, and reports how the CG estimate tracks the true moving CG (:func:`moving`):
the time shift of the estimate that minimises its RMS error against the truth over the motion
and 2 s after it, the time after the motion ends until every drone's estimate is within 1 cm
of the truth for good, and the flight's final position error (``--moving-only`` flies that
alone). ``--drift-only`` flies it eight ways (:func:`drift`: estimated and fed back, the same
under the paper's Table 1 (whose dead zone made the excursion), centralised, not fed back, no
estimation, the true CG fed back at once and 1 s late, the rail locked) and reports the
distance from the goal over the flight. Then flies ``upper_bound_cg_wrong`` (the upper rotor
bound binding, the CG believed 10 cm off) with the qp and clipped weighted_pinv, each known,
believed wrong and estimated (decentralised and centralised, fed back: the QP's model is
rebuilt for the belief; :func:`qp_study`, ``--qp-only`` alone), and measures what estimation
adds to a QP step (:func:`qp_cost`).

Writes a Markdown table (default ``benchmarks/results/estimation_study.md``) and prints it, and
a figure of each drone's estimate against the truth (default ``docs/estimation_study.png``).
Then measures the estimator's cost per control step on ``both_wrong`` (``--cost-only``: that
alone): the same scenario without estimation and with the bank (no feedback, so both fly the
same states) in rounds of 2000 steps, the two in turn (``--cost-repeats`` rounds, the median
of the rounds' ratios of the thread's CPU time), and the feedback timed over the whole fed-back flight (run with
``CT_PIN_JIT=full``, the default).
Runs one simulation at a time.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

from ct_pin.config.scenario import Scenario, load_scenario, replace_field
from ct_pin.io import write_text
from ct_pin.sim.run import RunResult, run

sys.path.insert(0, str(Path(__file__).resolve().parent))
from bench import flight_cpu_us  # one flight's CPU time per step, as bench pairs it

ROOT = Path(__file__).resolve().parent.parent
SCENARIOS = ("cg_wrong_10cm", "mass_wrong_30", "both_wrong")
VARIANTS = (
    "known",
    "believed wrong",
    "estimated (decentralised)",
    "estimated (centralised)",
    "estimated (decentralised, own belief)",
    "estimated (decentralised, own belief, no pull)",
)


def variant(sc: Scenario, name: str) -> Scenario:
    """The scenario flown as one of :data:`VARIANTS`."""
    if name == "known":
        sc = replace_field(sc, "belief.payload_mass", 0.0)
        sc = replace_field(sc, "belief.cg_error", (0.0, 0.0, 0.0))
        return replace_field(sc, "estimation.type", "none")
    if name == "believed wrong":
        return replace_field(sc, "estimation.type", "none")
    if name in (VARIANTS[4], VARIANTS[5]):
        sc = replace_field(sc, "estimation.type", "decentralised")
        sc = replace_field(sc, "estimation.per_drone_belief", True)
        return replace_field(sc, "estimation.agreement_pull", 0.0) if name == VARIANTS[5] else sc
    if name == "estimated (centralised)":
        sc = replace_field(sc, "estimation.type", "centralised")
        return replace_field(sc, "estimation.parameters", "all")
    return replace_field(sc, "estimation.type", "decentralised")


def _fmt(x: float | None, spec: str = ".3g") -> str:
    return "-" if x is None or not np.isfinite(x) else format(x, spec)


def row(scenario: str, name: str, res: RunResult) -> str:
    """One table row: final error, contact-wrench RMS errors, estimate errors, convergence."""
    s = res.summary
    rms = s["contact_wrench_rms_error_last_5s"]
    est = s.get("estimation")
    if est is None:
        m_err = c_err = t_conv = "-"
    else:
        m_err = _fmt(100 * max(est["mass_error_relative"]), ".2f")
        c_err = _fmt(1000 * max(est["cg_error_m"]), ".2f")
        times = est["time_to_converge_s"]
        t_conv = "never" if any(t is None for t in times) else _fmt(max(times), ".2f")
    status = "" if s["exit_status"] == "completed" else f" ({s['exit_status']})"
    cells = [
        scenario, name, _fmt(s["final_position_error_m"]) + status,
        _fmt(rms["force_N"]), _fmt(rms["torque_Nm"]), m_err, c_err, t_conv,
    ]  # fmt: skip
    return "| " + " | ".join(cells) + " |"


HEADER = (
    "| scenario | payload | final error [m] | contact force RMS error [N] | contact torque "
    "RMS error [N m] | mass error, worst drone [%] | CG error, worst drone [mm] | time to "
    "within 5 % and 1 cm, last drone [s] |\n|---|---|---|---|---|---|---|---|"
)


def figure(results: dict[str, dict[str, RunResult]], path: Path) -> None:
    """Each drone's mass and CG estimate against the truth, per scenario (decentralised, each
    drone on its own estimate; the centralised estimate dashed)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(len(results), 3, figsize=(13, 3.0 * len(results)), sharex=True)
    for r, (scenario, runs) in enumerate(results.items()):
        dec, cen = runs[VARIANTS[4]], runs[VARIANTS[3]]
        est = dec.summary["estimation"]
        truth = [est["true_mass_kg"], *est["true_cg_m"][:2]]
        for c, (label, unit, factor) in enumerate(
            (("mass", "kg", 1.0), ("CG x", "mm", 1000.0), ("CG y", "mm", 1000.0))
        ):
            ax = axes[r, c]
            for res, style in ((dec, "-"), (cen, "--")):
                t = res.log["t"]
                values = res.log["estimate_mass"] if c == 0 else res.log["estimate_cg"][..., c - 1]
                n = values.shape[1] if res is dec else 1
                for i in range(n):
                    who = f"drone {i + 1}" if res is dec else "centralised"
                    ax.plot(t, factor * values[:, i], style, lw=1, label=who)
            ax.axhline(factor * truth[c], color="k", lw=0.8, ls=":", label="truth")
            ax.set_ylabel(f"{label} [{unit}]")
            ax.set_title(f"{scenario}: {label}", fontsize=9)
            lo, hi = factor * truth[c] * 0.8, factor * truth[c] * 1.35
            ax.set_ylim(min(lo, hi), max(lo, hi))
    for ax in axes[-1]:
        ax.set_xlabel("t [s]")
    axes[0, 0].legend(fontsize=7, ncol=2)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)


def _bank_cost(sc: Scenario, rounds: int, steps: int = 2000) -> tuple[float, float, float]:
    """CPU time per control step (s) without and with the bank, in alternating rounds.

    Two Simulations of ``sc`` without the feedback, so they fly the same states: one without
    estimation (``estimation.type: none``: the whole-step kernel ``step_pinv``), one with the
    bank (``step_pinv_estimate``). Rounds of ``steps`` steps, the two sides in turn and the
    order swapped every round, timed by the thread's CPU time (``time.thread_time``: the other
    jobs of a shared machine are not counted, their contention is). Returns the median of
    each side and the median of the rounds' ratios (with the bank over without): a slow
    stretch of a shared machine then falls on both sides of most ratios. The flights start
    again before their end.
    """
    from ct_pin.sim.layout import Stat
    from ct_pin.sim.loop import Simulation

    beliefs = sc.estimation.feed_back and sc.estimation.per_drone_belief

    def pair() -> list[Simulation]:
        sims = [
            Simulation(replace_field(sc, "estimation.type", "none")),
            # per-drone beliefs: their allocation stage runs, their rebuild does not (the
            # beliefs stay the prior, as the shared one does)
            Simulation(sc if beliefs else replace_field(sc, "estimation.feed_back", False)),
        ]
        if beliefs:
            sims[1]._feed_back = None
        for sim in sims:
            sim.compile()
            for _ in range(1000):
                sim.step()
        return sims

    sims = pair()
    last = round(sc.duration * sc.rates.control_hz) - steps
    times: list[list[float]] = [[], []]
    for r in range(rounds):
        if round(sims[0].stats[Stat.STEPS]) > last:  # the flight's end is near
            sims = pair()
        for side in (0, 1) if r % 2 == 0 else (1, 0):
            sim = sims[side]
            t0 = time.thread_time()
            for _ in range(steps):
                sim.step()
            times[side].append((time.thread_time() - t0) / steps)
    ratio = float(np.median(np.divide(times[1], times[0])))
    return float(np.median(times[0])), float(np.median(times[1])), ratio


def _feedback_cost(sc: Scenario) -> tuple[int, int, int, float]:
    """The feedback over ``sc``'s whole flight: control steps, calls (one per solve), rebuilds
    of the belief, and its total CPU time (s). One Simulation, stepped without logging."""
    from ct_pin.sim.loop import Simulation

    sim = Simulation(sc)
    sim.compile()
    assert sim.estimation is not None and sim._feed_back is not None
    feed_back = sim._feed_back
    spent = [0.0, 0.0]  # CPU time (s), calls

    def timed() -> None:
        t0 = time.thread_time()
        feed_back()
        spent[0] += time.thread_time() - t0
        spent[1] += 1

    sim._feed_back = timed
    steps = round(sc.duration * sc.rates.control_hz)
    for _ in range(steps):
        sim.step()
    return steps, int(spent[1]), sim.estimation.feedbacks, spent[0]


def cost(rounds: int) -> str:
    """The estimator's cost per control step, as Markdown lines (both_wrong)."""
    base = load_scenario(ROOT / "configs" / "estimation" / "both_wrong.yaml")
    lines = [
        "| estimator | us per step without estimation | with the bank | bank | feedback, "
        "flight average | total |",
        "|---|---|---|---|---|---|",
    ]
    own = variant(base, VARIANTS[4])
    steps, calls, rebuilds, spent = _feedback_cost(base)
    fb = spent / steps  # s per control step, on average over the flight
    own_steps, own_calls, own_rebuilds, own_spent = _feedback_cost(own)
    rows: list[tuple[str, Scenario, float | None]] = [  # the feedback's s per control step
        ("decentralised bank (3 drones, mass_cg_xy)", base, fb),
        ("decentralised, own belief (3 drones, mass_cg_xy)", own, own_spent / own_steps),
        ("centralised (all 10)", variant(base, VARIANTS[3]), None),
    ]
    for label, sc, fb_sc in rows:
        e = sc.estimation
        label += (
            f", sample at {e.sample_hz or sc.rates.control_hz:g} Hz (control "
            f"{sc.rates.control_hz:g} Hz), solve at {e.rate_hz:g} Hz"
        )
        off, on, ratio = _bank_cost(sc, rounds)
        fb_cell = "-" if fb_sc is None else f"{100 * fb_sc / off:+.1f} %"
        total = ratio - 1.0 + (fb_sc or 0.0) / off
        lines.append(
            f"| {label} | {1e6 * off:.2f} | {1e6 * on:.2f} | {100 * (ratio - 1):+.1f} % | "
            f"{fb_cell} | {100 * total:+.1f} % |"
        )
    lines += [
        "",
        f"Feedback (after each solve; decentralised, fed back): {calls} calls in the "
        f"{base.duration:g} s flight ({steps} control steps), {rebuilds} of them rebuilding the "
        f"belief; {1e3 * spent:.1f} ms CPU in all, {1e6 * spent / max(rebuilds, 1):.0f} us per "
        f"rebuild, {1e6 * fb:.3f} us per control step on average. Own beliefs: "
        f"{own_calls} calls, {own_rebuilds} rebuilding some drone's belief; "
        f"{1e3 * own_spent:.1f} ms CPU in all, {1e6 * own_spent / own_steps:.3f} us per "
        "control step on average.",
    ]
    return "\n".join(lines)


def tracking_lag(t: np.ndarray, estimate: np.ndarray, truth: np.ndarray, window: np.ndarray,
                 max_shift: float = 5.0) -> tuple[float, float]:  # fmt: skip
    """The time shift (s) of ``estimate`` that best matches ``truth`` over ``window``, and the
    RMS error (m) at that shift.

    ``estimate`` and ``truth`` (T, d) are sampled at ``t`` (T,), uniform; ``window`` (T,) bool
    marks the samples of the truth compared. The estimate at ``t + shift`` is compared with
    the truth at ``t``, for shifts of 0 to ``max_shift`` s, one sample apart.
    """
    dt = float(t[1] - t[0])
    idx = np.nonzero(window)[0]
    best = (0.0, np.inf)
    for k in range(int(max_shift / dt) + 1):
        j = idx + k
        j = j[j < len(t)]
        err = estimate[j] - truth[j - k]
        rms = float(np.sqrt(np.mean(np.sum(err**2, axis=1))))
        if rms < best[1]:
            best = (k * dt, rms)
    return best


def moving() -> str:
    """The moving-CG scenario: lag and settling of the CG estimate, final error (Markdown)."""
    from ct_pin.plant.rail import RailMotion

    sc = load_scenario(ROOT / "configs" / "estimation" / "moving_mass.yaml")
    motion = RailMotion.from_config(sc.payload.rail)
    lines = [
        "| estimator | forgetting | lag, worst drone [s] | RMS error at that lag [mm] | RMS "
        "error, no shift [mm] | within 1 cm after the motion ends, last drone [s] | final "
        "CG error, worst drone [mm] | final position error [m] |",
        "|---|---|---|---|---|---|---|---|",
    ]
    own = replace_field(sc, "estimation.per_drone_belief", True)
    scaled = load_scenario(ROOT / "configs" / "estimation" / "moving_mass_own_belief.yaml")
    residual = scaled.estimation.forgetting_residual
    for label, v in (("decentralised (like_me, mass_cg_xy)", sc),
                     ("decentralised, no forgetting", replace_field(sc, "estimation.forgetting", 1.0)),
                     ("decentralised, own belief", own),
                     ("decentralised, own belief, 60 s", replace_field(own, "duration", 60.0)),
                     (f"decentralised, own belief, forgetting scaled by the residual ({residual:g} N;"
                      " moving_mass_own_belief.yaml)", scaled),
                     ("the same, 60 s", replace_field(scaled, "duration", 60.0)),
                     ("centralised (all 10)", variant(sc, VARIANTS[3]))):  # fmt: skip
        res = run(v)
        log, s = res.log, res.summary
        t, truth, est = log["t"], log["cg_true"][:, :2], log["estimate_cg"][..., :2]
        window = (t >= motion.start) & (t <= motion.end + 2.0)
        k = len(s["estimation"]["samples"])  # 1 centralised, n decentralised
        lags = [tracking_lag(t, est[:, i], truth, window) for i in range(k)]
        rms0 = max(float(np.sqrt(np.mean(np.sum((est[window, i] - truth[window]) ** 2, 1))))
                   for i in range(k))  # fmt: skip
        after = t >= motion.end
        err = np.linalg.norm(est[:, :k] - truth[:, None], axis=2)  # (T, k)
        outside = np.nonzero(after[:, None] & (err > 0.01))[0]
        settle = (
            0.0 if len(outside) == 0 or t[outside[-1]] < motion.end
            else float(t[min(outside[-1] + 1, len(t) - 1)] - motion.end)
        )  # fmt: skip
        cells = [
            label, f"{v.estimation.forgetting:g}", _fmt(max(x[0] for x in lags), ".2f"),
            _fmt(1000 * max(x[1] for x in lags), ".2f"), _fmt(1000 * rms0, ".2f"),
            _fmt(settle, ".2f"), _fmt(1000 * max(s["estimation"]["cg_error_m"]), ".2f"),
            _fmt(s["final_position_error_m"], ".4f")
            + ("" if s["exit_status"] == "completed" else f" ({s['exit_status']})"),
        ]  # fmt: skip
        lines.append("| " + " | ".join(cells) + " |")
        print(lines[-1], file=sys.stderr)
    head = (
        f"moving_mass: {sc.duration:g} s; the mass moves {sc.payload.rail.distance:g} m at "
        f"{sc.payload.rail.speed:g} m/s from t = {motion.start:g} s to {motion.end:g} s (the CG "
        "half of it). Lag: the time shift of each drone's CG estimate (x, y) minimising its RMS "
        f"error against the true CG over [{motion.start:g}, {motion.end + 2:g}] s."
    )
    return "\n".join([head, "", *lines])


def _fly_drift(sc: Scenario, true_cg_lag_s: float | None) -> tuple[dict[float, float], float, int]:
    """Fly ``sc`` by hand: distance (m) of the payload from the goal at :data:`DRIFT_TIMES`,
    the reference velocity's x at the end (m/s), and the feedbacks.

    ``true_cg_lag_s``: instead of the estimators' solves, feed back the true payload (its mass,
    the moving mass's CG as it was that many seconds ago) after every step, through the same
    feedback (``OnlineEstimation.feed_back``, which rebuilds when it moved 0.1 mm).
    """
    from ct_pin.sim.layout import Seg
    from ct_pin.sim.loop import Simulation

    sim = Simulation(sc)
    sim.compile()
    goal = np.array(sc.goal.position)
    hz = sc.rates.control_hz
    marks = {round(t * hz): t for t in DRIFT_TIMES}
    V, est, rail = sim.views, sim.estimation, sim.am.rail
    history: list[np.ndarray] = []
    out: dict[float, float] = {}
    for k in range(1, round(sc.duration * hz) + 1):
        if sim.step():
            break
        if true_cg_lag_s is not None and est is not None and rail is not None:
            history.append(rail.payload_cg(sim.plant.rail_q))  # type: ignore[attr-defined]
            cg = history[max(0, len(history) - 1 - round(true_cg_lag_s * hz))]
            m = sim.am.geometry.payload_mass
            V[Seg.EST_THETA][: est.k, 0] = m
            V[Seg.EST_THETA][: est.k, 1:4] = m * cg
            est.feed_back()
        if k in marks:
            out[marks[k]] = float(np.linalg.norm(sim.plant.q[:3] - goal))
    return out, float(V[Seg.REF_VEL][0]), 0 if est is None else est.feedbacks


#: When :func:`drift` reports the distance from the goal (s).
DRIFT_TIMES = (15.0, 17.2, 20.0, 22.0, 24.0, 25.0, 28.0, 30.0)


#: The QP with the belief fed back where its bounds bind (``--qp-only``).
QP_SCENARIO = "upper_bound_cg_wrong"
QP_VARIANTS = VARIANTS[:4]  # a QP allocates for every drone at once: no per-drone beliefs


def qp_study() -> str:
    """``upper_bound_cg_wrong`` with the qp and clipped weighted_pinv, each as known, believed
    wrong and estimated (decentralised, centralised; the estimates fed back): the table rows
    with the steps with a rotor saturated and the feedbacks."""
    sc = load_scenario(ROOT / "configs" / "estimation" / f"{QP_SCENARIO}.yaml")
    lines = [
        f"{QP_SCENARIO} ({sc.duration:g} s; rotors <= {sc.rotors.thrust_max:g} N): the RMS "
        "errors over the last 5 s, of the true contact wrench against the allocated one.",
        "",
        HEADER.replace("| scenario |", "| allocator |").replace(
            " [s] |\n|---|", " [s] | steps with a rotor saturated [%] | feedbacks |\n|---|---|---|"
        ),
    ]
    for allocator in ("qp", "weighted_pinv"):
        for name in QP_VARIANTS:
            res = run(variant(replace_field(sc, "allocator.type", allocator), name))
            est = res.summary.get("estimation")
            feedbacks = "-" if est is None else str(est["feedbacks"])
            sat = _fmt(100 * res.summary["saturated_fraction"], ".1f")
            lines.append(row(allocator, name, res) + f" {sat} | {feedbacks} |")
            print(lines[-1], file=sys.stderr)
    lines += ["", qp_cost()]
    return "\n".join(lines)


def qp_cost(rounds: int = 15) -> str:
    """A QP step without estimation and with the bank and its feedback, on
    ``upper_bound_cg_wrong`` and on ``both_wrong`` with the qp, measured two ways:

    - as section 6 measures pinv's (:func:`cost`): the bank on the same states (its feedback
      off, ``rounds`` alternating rounds of 2000 steps) plus the feedback timed over the whole
      fed-back flight, per control step;
    - whole flights: ``rounds`` rounds of the flight without estimation (the wrong belief),
      the fed-back one and the known payload's without estimation, each first in turn; the
      medians of each side and of the rounds' ratios (a slow minute of a shared machine then
      falls on both sides of most ratios). This also counts what the QP's own work changes
      because the fed-back flight flies other states (other bounds active, a warm start
      dropped at every rebuild); the known payload's flight, which the fed-back one converges
      to, shows how much of that is the belief's and not the estimator's.
    """
    lines = [
        "Cost with the qp (thread CPU time per control step). Bank and feedback as section 6 "
        f"measures them ({rounds} alternating rounds of 2000 steps on the same states, the "
        "median of their ratios; the "
        "feedback over the fed-back flight), then whole flights (the believed-wrong flight "
        "without estimation, the fed-back one and the known payload's without estimation, "
        f"each first in turn, {rounds} rounds; the median of each side and of the rounds' "
        "ratios):",
        "",
        "| scenario | no estimation [us] | bank | feedback: rebuilds, ms in all | feedback, "
        "flight average | total | whole flights: no estimation / fed back / known payload [us] "
        "| added | fed back over known |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for name in (QP_SCENARIO, "both_wrong"):
        sc = replace_field(
            load_scenario(ROOT / "configs" / "estimation" / f"{name}.yaml"), "allocator.type", "qp"
        )
        off, _, bank = _bank_cost(sc, rounds)
        steps, _, rebuilds, spent = _feedback_cost(sc)
        fb = spent / steps
        plain = replace_field(sc, "estimation.type", "none")
        flights = {"plain": plain, "estimated": sc, "known": variant(sc, "known")}
        times: dict[str, list[float]] = {side: [] for side in flights}
        order = list(flights)
        for k in range(rounds):
            for side in order[k % 3 :] + order[: k % 3]:  # each side first in turn
                times[side].append(flight_cpu_us(flights[side])[0])
        p, e, known = (float(np.median(times[k])) for k in ("plain", "estimated", "known"))
        ratio = float(np.median(np.divide(times["estimated"], times["plain"])))
        over_known = float(np.median(np.divide(times["estimated"], times["known"])))
        lines.append(
            f"| {name} | {1e6 * off:.1f} | {100 * (bank - 1):+.1f} % | {rebuilds}, "
            f"{1e3 * spent:.1f} | {100 * fb / off:+.1f} % | "
            f"{100 * (bank - 1 + fb / off):+.1f} % | {p:.1f} / {e:.1f} / {known:.1f} | "
            f"{100 * (ratio - 1):+.0f} % | {100 * (over_known - 1):+.0f} % |"
        )
        print(lines[-1], file=sys.stderr)
    return "\n".join(lines)


def drift() -> str:
    """The moving-CG scenario's excursion after the motion, flown eight ways (Markdown)."""
    sc = load_scenario(ROOT / "configs" / "estimation" / "moving_mass.yaml")
    none = replace_field(sc, "estimation.type", "none")
    table1 = replace_field(sc, "controller.fuzzy.rules", "paper")  # the dead zone (the doc)
    variants: tuple[tuple[str, Scenario, float | None], ...] = (
        ("estimated (decentralised, fed back: as shipped)", sc, None),
        ("the same under Table 1 (the paper's rules)", table1, None),
        ("estimated (centralised, all 10, fed back)", variant(sc, VARIANTS[3]), None),
        ("estimated, not fed back", replace_field(sc, "estimation.feed_back", False), None),
        ("no estimation (belief: the mass at s = 0)", none, None),
        ("true CG fed back", sc, 0.0),
        ("true CG fed back 1 s late", sc, 1.0),
        ("rail locked, no estimation", replace_field(none, "payload.rail.motion", "none"), None),
    )
    lines = [
        "| belief | "
        + " | ".join(f"{t:g} s" for t in DRIFT_TIMES)
        + " | reference velocity x at the end [m/s] | feedbacks |",
        "|---|" + "---|" * (len(DRIFT_TIMES) + 2),
    ]
    for label, v, lag in variants:
        out, ref_vx, fb = _fly_drift(v, lag)
        cells = [label, *(_fmt(out.get(t), ".4f") for t in DRIFT_TIMES), f"{ref_vx:+.2f}", str(fb)]
        lines.append("| " + " | ".join(cells) + " |")
        print(lines[-1], file=sys.stderr)
    head = "moving_mass: distance of the payload from the goal (m)."
    return "\n".join([head, "", *lines])


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, default=ROOT / "benchmarks/results/estimation_study.md")
    ap.add_argument("--figure", type=Path, default=ROOT / "docs/estimation_study.png")
    ap.add_argument("--cost-repeats", type=int, default=15)
    ap.add_argument("--moving-only", action="store_true", help="fly moving_mass alone")
    ap.add_argument("--cost-only", action="store_true", help="measure the cost alone")
    ap.add_argument("--drift-only", action="store_true", help="the moving CG's excursion")
    ap.add_argument("--qp-only", action="store_true", help="the QP with the belief fed back")
    args = ap.parse_args(argv)
    for only, part, suffix in (
        (args.drift_only, drift, "_drift"),
        (args.cost_only, lambda: cost(args.cost_repeats), "_cost"),
        (args.moving_only, moving, "_moving"),
        (args.qp_only, qp_study, "_qp"),
    ):
        if only:  # one part alone, into its own report
            text = part() + "\n"
            out = args.out.with_name(args.out.stem + suffix + ".md")
            out.parent.mkdir(parents=True, exist_ok=True)
            write_text(out, text)
            print(text)
            return 0
    results: dict[str, dict[str, RunResult]] = {}
    rows = []
    for scenario in SCENARIOS:
        sc = load_scenario(ROOT / "configs" / "estimation" / f"{scenario}.yaml")
        results[scenario] = {}
        for name in VARIANTS:
            res = run(variant(sc, name))
            results[scenario][name] = res
            rows.append(row(scenario, name, res))
            print(rows[-1], file=sys.stderr)
    figure(results, args.figure)
    parts = [
        f"Each scenario {load_scenario(ROOT / 'configs/estimation/both_wrong.yaml').duration:g} "
        "s, the 8.5 s excitation manoeuvre then the transfer to (1, 1, 1) m; the RMS errors "
        "over the last 5 s, of the true contact wrench against the allocated one.",
        "",
        HEADER,
        *rows,
        "",
        moving(),
        "",
        qp_study(),
    ]
    if args.cost_repeats > 0:
        parts += ["", "Cost (both_wrong, the median ratio of alternating rounds of 2000 steps):",
                  "",
                  cost(args.cost_repeats)]  # fmt: skip
    text = "\n".join(parts) + "\n"
    args.out.parent.mkdir(parents=True, exist_ok=True)
    write_text(args.out, text)
    print(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())


__all__: list[Any] = ["main", "variant"]
