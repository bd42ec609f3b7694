"""The paper's figures (Fig. 3-6) and an overview, as PNG files in a run directory."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from ct_pin.errors import CtPinError
from ct_pin.spatial import rotation_from_quat_xyzw


def _plt() -> Any:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def load_run(run_dir: str | Path) -> tuple[dict[str, np.ndarray], dict[str, Any], dict[str, Any]]:
    """Read ``log.npz``, ``summary.json`` and ``config.yaml`` of a run directory."""
    import json

    import yaml

    d = Path(run_dir)
    try:
        with np.load(d / "log.npz") as z:
            log = {k: z[k] for k in z.files}
    except FileNotFoundError:
        raise CtPinError(f"{d}: not a run directory (no log.npz)") from None
    except Exception as exc:
        raise CtPinError(f"{d / 'log.npz'}: unreadable ({exc})") from None
    summary = json.loads((d / "summary.json").read_text()) if (d / "summary.json").exists() else {}
    config = yaml.safe_load((d / "config.yaml").read_text()) if (d / "config.yaml").exists() else {}
    return log, summary, config


def _mount_offsets(config: dict[str, Any]) -> np.ndarray | None:
    try:
        from ct_pin.model.urdf import AssemblyModel

        am = AssemblyModel(config["urdf"])
        return np.array([d.p_body_sensor for d in am.geometry.drones])
    except Exception:
        return None


def _quat_to_R(q: np.ndarray) -> np.ndarray:
    """Rotations (T, 3, 3) of free-flyer poses ``[x y z qx qy qz qw]`` (T, 7)."""
    return rotation_from_quat_xyzw(q[..., 3:7])


def fig4_pose(
    log: dict[str, np.ndarray], mounts: np.ndarray | None, path: Path, drone: int = 0
) -> None:
    """Fig. 4: position and orientation of drone 1, desired (red dashed) vs actual (blue)."""
    plt = _plt()
    t = log["t"]
    goal = log["goal"]
    if mounts is not None:
        R = _quat_to_R(log["q"])
        pos = log["position"] + np.einsum("tij,j->ti", R, mounts[drone])
        des = np.broadcast_to(goal + mounts[drone], pos.shape)
    else:
        pos, des = log["position"], np.broadcast_to(goal, log["position"].shape)
    fig, axes = plt.subplots(2, 3, figsize=(12, 6), sharex=True)
    for k, name in enumerate("xyz"):
        ax = axes[0, k]
        ax.plot(t, des[:, k], "r--", label="desired")
        ax.plot(t, pos[:, k], "b-", label="actual")
        ax.set_ylabel(f"{name} [m]")
        ax.grid(alpha=0.3)
    for k, name in enumerate(["roll $\\phi$", "pitch $\\theta$", "yaw $\\psi$"]):
        ax = axes[1, k]
        ax.plot(t, np.rad2deg(log["ref_euler"][:, k]), "r--", label="reference")
        ax.plot(t, np.rad2deg(log["euler_zxy"][:, k]), "b-", label="actual")
        ax.set_ylabel(f"{name} [deg]")
        ax.set_xlabel("t [s]")
        ax.grid(alpha=0.3)
    axes[0, 0].legend()
    fig.suptitle(f"Drone {drone + 1}: position and orientation")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def fig5_fl(log: dict[str, np.ndarray], path: Path, drone: int = 0) -> None:
    """Fig. 5: FL inputs and outputs (x, y) and the z controller of drone 1."""
    plt = _plt()
    t = log["t"]
    u = log["u"][:, drone]
    att = np.rad2deg(log["attitude_des"][:, drone])
    fig, axes = plt.subplots(3, 3, figsize=(12, 8), sharex=True)
    rows = [
        (
            u[:, 0],
            "$u_{f_x}$ [N]",
            u[:, 4],
            "$u_{\\tau_\\theta}$ [N m]",
            att[:, 1],
            "$\\theta^d$ [deg]",
        ),
        (
            u[:, 1],
            "$u_{f_y}$ [N]",
            u[:, 3],
            "$u_{\\tau_\\phi}$ [N m]",
            att[:, 0],
            "$\\phi^d$ [deg]",
        ),
        (
            u[:, 2],
            "$u_{f_z}$ [N]",
            log["ft_des"][:, drone, 2],
            "$F_{iz}^d$ [N]",
            log["rddot_z_des"][:, drone],
            "$\\ddot r_{iz}^d$ [m/s$^2$]",
        ),
    ]
    for r, row in enumerate(rows):
        for c in range(3):
            ax = axes[r, c]
            ax.plot(t, row[2 * c], color="C0" if c < 2 else "C3")
            ax.set_ylabel(row[2 * c + 1])
            ax.grid(alpha=0.3)
    for ax in axes[-1]:
        ax.set_xlabel("t [s]")
    fig.suptitle(
        f"Drone {drone + 1}: FL inputs (left, middle) and outputs (right); z controller (bottom)"
    )
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def fig6_contact(log: dict[str, np.ndarray], path: Path, drone: int = 0) -> None:
    """Fig. 6: desired (red dashed) and actual (blue) contact forces and torques of drone 1."""
    plt = _plt()
    t = log["t"]
    des, act = log["ft_des"][:, drone], log["ft_true"][:, drone]
    labels = [
        "$f_x$ [N]",
        "$f_y$ [N]",
        "$f_z$ [N]",
        "$\\tau_x$ [N m]",
        "$\\tau_y$ [N m]",
        "$\\tau_z$ [N m]",
    ]
    fig, axes = plt.subplots(2, 3, figsize=(12, 6), sharex=True)
    for k in range(6):
        ax = axes[k // 3, k % 3]
        ax.plot(t, des[:, k], "r--", label="desired")
        ax.plot(t, act[:, k], "b-", lw=0.8, label="actual")
        ax.set_ylabel(labels[k])
        ax.grid(alpha=0.3)
    for ax in axes[-1]:
        ax.set_xlabel("t [s]")
    axes[0, 0].legend()
    fig.suptitle(f"Drone {drone + 1}: desired and actual contact wrench (world axes)")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def fig3_surface(rule_base: Any, path: Path) -> None:
    """Fig. 3: membership functions and the FL control surface (pitch)."""
    plt = _plt()
    from ct_pin.control.fuzzy import mamdani_exact

    x = np.linspace(rule_base.input_universe[0], rule_base.input_universe[1], 401)
    y = np.linspace(rule_base.output_universe[0], rule_base.output_universe[1], 401)
    fig = plt.figure(figsize=(12, 8))
    for idx, (title, grid, mfs) in enumerate(
        [
            ("input $u_{f_x}$ (normalised)", x, rule_base.input_mfs),
            ("input $u_{\\tau_\\theta}$ (normalised)", x, rule_base.input_mfs),
            ("output $\\theta^d / \\theta_{max}$", y, rule_base.output_mfs),
        ]
    ):
        ax = fig.add_subplot(2, 2, idx + 1)
        for mf in mfs:
            ax.plot(grid, mf(grid), label=mf.label)
        ax.set_title(title)
        ax.set_ylim(-0.05, 1.05)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8, ncol=5)
    g = np.linspace(rule_base.input_universe[0], rule_base.input_universe[1], 61)
    F, T = np.meshgrid(g, g)
    Z = mamdani_exact(rule_base, F, T)
    ax3 = fig.add_subplot(2, 2, 4, projection="3d")
    ax3.plot_surface(F, T, Z, cmap="viridis", linewidth=0)
    ax3.set_xlabel("$u_{f_x}$")
    ax3.set_ylabel("$u_{\\tau_\\theta}$")
    ax3.set_zlabel("$\\theta^d/\\theta_{max}$")
    ax3.set_title("control surface (Table 1)")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def overview(log: dict[str, np.ndarray], summary: dict[str, Any], path: Path) -> None:
    """Position error, tilt, rotor thrusts and unallocated wrench of all drones."""
    plt = _plt()
    t = log["t"]
    err = np.linalg.norm(log["position"] - log["goal"], axis=1)
    R = _quat_to_R(log["q"])
    tilt = np.rad2deg(np.arccos(np.clip(R[:, 2, 2], -1, 1)))
    thrust = log["thrust"]
    fig, axes = plt.subplots(2, 2, figsize=(12, 7), sharex=True)
    axes[0, 0].semilogy(t, np.maximum(err, 1e-6))
    axes[0, 0].axhline(0.05, color="k", ls=":", label="5 cm")
    axes[0, 0].set_ylabel("position error [m]")
    axes[0, 0].legend()
    axes[0, 1].plot(t, tilt)
    axes[0, 1].set_ylabel("tilt [deg]")
    for i in range(thrust.shape[1]):
        axes[1, 0].plot(t, thrust[:, i].max(axis=1), lw=0.8, label=f"drone {i + 1} max")
        axes[1, 0].plot(t, thrust[:, i].min(axis=1), lw=0.8, ls="--", color=f"C{i}")
    lim = summary.get("rotor_thrust_max_N")
    if lim is not None:
        axes[1, 0].axhline(lim, color="r", ls=":", label="limit")
    axes[1, 0].set_ylabel("rotor thrust max/min [N]")
    axes[1, 0].legend(fontsize=7, ncol=2)
    axes[1, 1].plot(t, np.linalg.norm(log["unallocated"][:, :3], axis=1), label="force [N]")
    axes[1, 1].plot(t, np.linalg.norm(log["unallocated"][:, 3:], axis=1), label="torque [N m]")
    axes[1, 1].set_ylabel("unallocated wrench")
    axes[1, 1].legend()
    for ax in axes.ravel():
        ax.grid(alpha=0.3)
    for ax in axes[-1]:
        ax.set_xlabel("t [s]")
    fig.suptitle(
        f"{summary.get('scenario', '')} [{summary.get('allocator', '')}]: "
        f"{summary.get('exit_status', '')}"
    )
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def plot_run(run_dir: str | Path) -> list[Path]:
    """Write every figure of a run into ``RUN_DIR/plots/``; returns the files."""
    d = Path(run_dir)
    log, summary, config = load_run(d)
    out = d / "plots"
    out.mkdir(exist_ok=True)
    if len(log["t"]) == 0:
        return []
    mounts = _mount_offsets(config)
    files = [
        out / "overview.png",
        out / "fig4_pose_drone1.png",
        out / "fig5_fl_drone1.png",
        out / "fig6_contact_drone1.png",
        out / "fig3_fl_surface.png",
    ]
    overview(log, summary, files[0])
    fig4_pose(log, mounts, files[1])
    fig5_fl(log, files[2])
    fig6_contact(log, files[3])
    from ct_pin.control.fuzzy import load_rule_base, paper_rule_base

    rules = (config.get("controller", {}).get("fuzzy", {}) or {}).get("rules", "paper")
    rb = (
        paper_rule_base()
        if rules == "paper"
        else load_rule_base(Path(config.get("_source_dir", ".")) / rules)
    )
    fig3_surface(rb, files[4])
    return files


def plot_comparison(runs: dict[str, Path], out_dir: Path) -> list[Path]:
    """Overlay position error, tilt and peak rotor thrust vs time, one line per allocator."""
    plt = _plt()
    out_dir.mkdir(parents=True, exist_ok=True)
    fig, axes = plt.subplots(3, 1, figsize=(10, 9), sharex=True)
    limit = None
    for name, d in runs.items():
        log, summary, _ = load_run(d)
        if len(log["t"]) == 0:
            continue
        t = log["t"]
        err = np.linalg.norm(log["position"] - log["goal"], axis=1)
        R = _quat_to_R(log["q"])
        tilt = np.rad2deg(np.arccos(np.clip(R[:, 2, 2], -1, 1)))
        label = f"{name} ({summary.get('exit_status', '')})"
        axes[0].semilogy(t, np.maximum(err, 1e-6), label=label)
        axes[1].plot(t, tilt, label=label)
        axes[2].plot(t, log["thrust"].reshape(len(t), -1).max(axis=1), label=label)
        limit = summary.get("rotor_thrust_max_N", limit)
    axes[0].axhline(0.05, color="k", ls=":", lw=0.8)
    axes[0].set_ylabel("position error [m]")
    axes[1].set_ylabel("tilt [deg]")
    axes[2].set_ylabel("peak rotor thrust [N]")
    if limit is not None:
        axes[2].axhline(limit, color="r", ls=":", label="thrust limit")
    axes[2].set_xlabel("t [s]")
    for ax in axes:
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)
    fig.suptitle("allocators compared")
    fig.tight_layout()
    path = out_dir / "comparison.png"
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return [path]
