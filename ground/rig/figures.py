"""Figures of the rig runs like seed 3.4's Figures 3.6-3.10 (PNG, matplotlib's Agg, no display).

==============  ===========================================================  ==================
figure          panels                                                       scenarios
==============  ===========================================================  ==================
fig_3_6         z desired and actual (m); F_z of the spring (N); one column  rig-damping,
                per run (A, B) when both are given                           rig-compensation
fig_3_7         the scripted pad: left stick (climb, yaw), right (pitch,     rig-teleop
                roll) as the mapping turned them into setpoints
fig_3_8         the vehicle's path in 3-D inside the region's box            rig-teleop
fig_3_9         the six components of the spring's wrench                    rig-teleop
fig_3_10        x, y, z (m) and roll, pitch, yaw (deg) with the region's     rig-motor-failure
                bounds and the instant the safety module stopped the rig
fig_3_storage   the storage function V = 1/2 F^T K^-1 F + ..., its rate      every rig run
                V_dot and the dissipation -D of 3.3's passivity argument
==============  ===========================================================  ==================

``arrays`` is tests.rig_harness.RigLog.arrays() (phase 2: the same names read from the log).
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

from ..figure_io import plt
from ..figure_io import save as _save


def fig_3_6(path: Path, runs: dict[str, dict]) -> Path:
    """z tracking and F_z, one column per labelled run (e.g. {"(A) damping": a, "(B) + compensation": b})."""
    fig, axes = plt.subplots(2, len(runs), figsize=(5.5 * len(runs), 6), squeeze=False, sharex=True)
    for col, (label, a) in enumerate(runs.items()):
        t = a["t"]
        axes[0, col].plot(t, a["setpoint_z"], "k--", label="desired")
        axes[0, col].plot(t, a["position"][:, 2], "b", label="actual")
        axes[0, col].set_title(label)
        axes[0, col].set_ylabel("z (m)")
        axes[0, col].legend(loc="best")
        axes[1, col].plot(t, a["force"][:, 2], "r")
        axes[1, col].set_ylabel("F_z (N)")
        axes[1, col].set_xlabel("t (s)")
        for ax in axes[:, col]:
            ax.grid(True, alpha=0.3)
    return _save(fig, path)


def fig_3_7(path: Path, t: np.ndarray, pad: np.ndarray) -> Path:
    """The scripted pad's sticks (columns lx, ly, rx, ry) against time."""
    fig, axes = plt.subplots(2, 1, figsize=(8, 5), sharex=True)
    for ax, cols, names in ((axes[0], (1, 0), ("ly: climb rate", "lx: yaw rate")),
                            (axes[1], (3, 2), ("ry: pitch", "rx: roll"))):
        for c, n in zip(cols, names):
            ax.plot(t, pad[:, c], label=n)
        ax.set_ylim(-1.05, 1.05)
        ax.legend(loc="best")
        ax.grid(True, alpha=0.3)
    axes[0].set_title("left stick")
    axes[1].set_title("right stick")
    axes[1].set_xlabel("t (s)")
    return _save(fig, path)


def fig_3_8(path: Path, a: dict, region) -> Path:
    """The 3-D path, with the region's box."""
    fig = plt.figure(figsize=(7, 6))
    ax = fig.add_subplot(projection="3d")
    p = a["position"]
    ax.plot(p[:, 0], p[:, 1], p[:, 2], "b")
    ax.scatter(*p[0], color="g", label="start")
    lo, hi = np.asarray(region.lower)[:3], np.asarray(region.upper)[:3]
    for i, j in ((0, 1), (0, 2), (1, 2)):
        k = 3 - i - j
        for a_i in (lo[i], hi[i]):
            for a_j in (lo[j], hi[j]):
                e = np.zeros((2, 3))
                e[:, i], e[:, j], e[:, k] = a_i, a_j, (lo[k], hi[k])
                ax.plot(e[:, 0], e[:, 1], e[:, 2], color="0.6", lw=0.8)
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_zlabel("z (m)")
    ax.legend(loc="best")
    return _save(fig, path)


def fig_3_9(path: Path, a: dict) -> Path:
    """The spring's wrench, six panels."""
    fig, axes = plt.subplots(2, 3, figsize=(12, 5.5), sharex=True)
    names = ("F_x (N)", "F_y (N)", "F_z (N)", "tau_x (N m)", "tau_y (N m)", "tau_z (N m)")
    w = np.hstack([a["force"], a["torque"]])
    for k, ax in enumerate(axes.flat):
        ax.plot(a["t"], w[:, k])
        ax.set_ylabel(names[k])
        ax.grid(True, alpha=0.3)
    for ax in axes[1]:
        ax.set_xlabel("t (s)")
    return _save(fig, path)


def fig_3_10(path: Path, a: dict, region, stop_t: float | None) -> Path:
    """Position and attitude during the motor failure, the region's bounds dashed."""
    fig, axes = plt.subplots(2, 3, figsize=(12, 5.5), sharex=True)
    values = np.hstack([a["position"], np.degrees(a["eta"])])
    bounds = np.vstack([region.lower, region.upper]).T
    names = ("x (m)", "y (m)", "z (m)", "roll (deg)", "pitch (deg)", "yaw (deg)")
    for k, ax in enumerate(axes.flat):
        ax.plot(a["t"], values[:, k])
        lo, hi = bounds[k] if k < 3 else np.degrees(bounds[k])
        span = values[:, k].max() - values[:, k].min()
        for b in (lo, hi):
            if values[:, k].min() - 2 * span - 0.01 <= b <= values[:, k].max() + 2 * span + 0.01:
                ax.axhline(b, color="r", ls="--", lw=0.8)
        if stop_t is not None:
            ax.axvline(stop_t, color="k", ls=":", lw=1.0)
        ax.set_ylabel(names[k])
        ax.grid(True, alpha=0.3)
    for ax in axes[1]:
        ax.set_xlabel("t (s)")
    return _save(fig, path)


def fig_3_storage(path: Path, a: dict) -> Path:
    """V, V_dot and -D of the passivity argument (3.3)."""
    fig, axes = plt.subplots(2, 1, figsize=(8, 5), sharex=True)
    axes[0].semilogy(a["t"], np.maximum(a["storage"], 1e-12) * 1e3)       # take-off dwarfs the rest
    axes[0].set_ylabel("V (mJ)")
    axes[1].plot(a["t"], a["storage_rate"], label="V_dot")
    axes[1].plot(a["t"], -a["dissipation"], label="-D = -(k_t|F|^2 + k_r|tau|^2)")
    axes[1].set_yscale("symlog", linthresh=1e-4)
    axes[1].set_ylabel("W")
    axes[1].set_xlabel("t (s)")
    axes[1].legend(loc="best")
    for ax in axes:
        ax.grid(True, alpha=0.3)
    return _save(fig, path)


def save_all(out: Path, scenario: str, a: dict, region, stop_t: float | None) -> list[Path]:
    """The figures of one scenario's run into ``out`` (the storage function's when ``a`` has the controller's
    ``storage``: the one-process harness's runs; a launched run's comes from the rig program's record,
    ground/rig/run_summary.save_rig_figures)."""
    out = Path(out)
    paths = [fig_3_storage(out / "fig_3_storage.png", a)] if "storage" in a else []
    if scenario in ("rig-damping", "rig-compensation", "rig-hover", "rig-step"):
        paths.append(fig_3_6(out / "fig_3_6.png", {scenario: a}))
    elif scenario == "rig-teleop":
        from .scenarios import scripted_pad
        pad = np.array([[(p := scripted_pad(float(t))).lx, p.ly, p.rx, p.ry] for t in a["t"]])
        paths += [fig_3_7(out / "fig_3_7.png", a["t"], pad), fig_3_8(out / "fig_3_8.png", a, region),
                  fig_3_9(out / "fig_3_9.png", a)]
    elif scenario == "rig-motor-failure":
        paths.append(fig_3_10(out / "fig_3_10.png", a, region, stop_t))
    return paths
