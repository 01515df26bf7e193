"""Chapter 5's figures of a run (PNG), like the dissertation's 5.4, 5.7, 5.8 and 5.9, from its log.

==========  ==============================================================  ================
figure      panels                                                          scenarios
==========  ==============================================================  ================
fig_5_4     z^t and z_d^t of the tip (mm); F_d = K_z (z^t - z_d^t) and the  contact-force
            board's F/T push F_c (N); roll phi and phi_d (deg); the touch
fig_5_7     the target point relative to the tool tip in {t} (mm: x, y, z   drill, screw
            of -tip^t), each flight from its transit to its touch; the
            trigger (the switch to the impedance law) marked
fig_5_8     F_d^t along Z^t (N) and the measured push, each flight, the     drill, screw
            touch marked
fig_5_9     where each hole (screw) went on the board, relative to its      drill, screw
            mark (mm), with the aim's 1 mm and the seed's 2.5 mm circles
==========  ==============================================================  ================
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

from ..figure_io import plt
from ..figure_io import save as _save
from .mission import Phase


def _work(log):
    t = log.t("ground_work")
    return t, {k: log.scalar("ground_work", k) for k in ("flight", "phase", "force_cmd", "force_law", "roll_d")}, \
        log.vec("ground_work", "tip_t", 3), log.vec("ground_work", "tip_d_t", 3)


def _touches(t, cols) -> list[float]:
    """The first WORK sample of each flight."""
    out = []
    for k in np.unique(cols["flight"]):
        w = np.flatnonzero((cols["flight"] == k) & (cols["phase"] == int(Phase.WORK)))
        if w.size:
            out.append(float(t[w[0]]))
    return out


def _push(log):
    if not log.has("board_wrench"):
        return np.zeros(0), np.zeros(0)
    return log.t("board_wrench"), -log.scalar("board_wrench", "force[2]")


def fig_5_4(log, truth, exp, sitl, path: Path) -> Path:
    t, cols, tip, tip_d = _work(log)
    law = cols["phase"] >= int(Phase.APPROACH)
    t_ft, push = _push(log)
    fig, axes = plt.subplots(3, 1, sharex=True, figsize=(7, 8))
    axes[0].plot(t, tip[:, 2] * 1e3, "b-", lw=1.0, label="z^t (tip)")
    axes[0].plot(t[law], tip_d[law, 2] * 1e3, "r--", lw=1.0, label="z_d^t")
    axes[0].set_ylabel("Z^t (mm)")
    axes[0].set_ylim(min(-700.0, float(np.nanmin(tip_d[law, 2])) * 1e3 - 50) if law.any() else -100, 120)
    axes[1].plot(t_ft, push, color="0.5", lw=0.6, label="F_c measured (F/T)")
    axes[1].plot(t[law], cols["force_law"][law], "r-", lw=1.2, label="F_d = K_z (z^t - z_d^t)")
    axes[1].set_ylabel("force along -Z^t (N)")
    tt = truth.t_us * 1e-6
    axes[2].plot(tt, np.degrees(truth.eta[:, 0]), "b-", lw=1.0, label="phi")
    axes[2].plot(t, np.degrees(cols["roll_d"]), "r--", lw=1.0, label="phi_d")
    axes[2].set_ylabel("roll (deg)")
    for ax in axes:
        for tc in _touches(t, cols):
            ax.axvline(tc, color="k", ls=":", lw=1.0)
        ax.grid(True, lw=0.3)
        ax.legend(fontsize=8, loc="best")
    axes[0].set_title(f"{exp.name}: impedance and attitude in contact (cf. Fig. 5.4)\ndotted: touch point")
    axes[-1].set_xlabel("t (s)")
    return _save(fig, path)


def fig_5_7(log, truth, exp, sitl, path: Path) -> Path:
    t, cols, tip, _ = _work(log)
    fig, axes = plt.subplots(3, 1, sharex=False, figsize=(7, 8))
    for k in np.unique(cols["flight"]):
        sel = (cols["flight"] == k) & (cols["phase"] >= int(Phase.TRANSIT)) & (cols["phase"] <= int(Phase.APPROACH))
        if not sel.any():
            continue
        trig = np.flatnonzero(sel & (cols["phase"] == int(Phase.APPROACH)))
        t0 = t[trig[0]] if trig.size else t[sel][0]
        for i, ax in enumerate(axes):
            ax.plot(t[sel] - t0, -tip[sel, i] * 1e3, lw=1.0, label=exp.mission.ops[k].mark)
    for ax, name in zip(axes, ("x^t", "y^t", "z^t")):
        ax.axvline(0.0, color="k", ls=":", lw=1.0)
        ax.set_ylabel(f"target - tip, {name} (mm)")
        ax.grid(True, lw=0.3)
    axes[0].legend(fontsize=8)
    axes[0].set_title(f"{exp.name}: target point w.r.t. the tool tip in {{t}} (cf. Fig. 5.7); 0: trigger")
    axes[-1].set_xlabel("t from the trigger (s)")
    return _save(fig, path)


def fig_5_8(log, truth, exp, sitl, path: Path) -> Path:
    t, cols, _, _ = _work(log)
    t_ft, push = _push(log)
    flights = [k for k in np.unique(cols["flight"]) if (cols["flight"] == k).any()]
    fig, axes = plt.subplots(len(flights), 1, figsize=(7, 2.6 * len(flights)), squeeze=False)
    for ax, k in zip(axes[:, 0], flights):
        sel = (cols["flight"] == k) & (cols["phase"] >= int(Phase.APPROACH)) & (cols["phase"] <= int(Phase.RETRACT))
        if not sel.any():
            continue
        a, b = t[sel][0], t[sel][-1]
        near = (t_ft >= a) & (t_ft <= b)
        ax.plot(t_ft[near], push[near], color="0.6", lw=0.6, label="measured push (F/T)")
        ax.plot(t[sel], cols["force_cmd"][sel], "b-", lw=1.2, label="F_d^t command")
        for tc in _touches(t[sel], {k2: v[sel] for k2, v in cols.items()}):
            ax.axvline(tc, color="k", ls=":", lw=1.0)
        ax.set_ylabel(f"{exp.mission.ops[k].mark} (N)")
        ax.grid(True, lw=0.3)
    axes[0, 0].legend(fontsize=8)
    axes[0, 0].set_title(f"{exp.name}: force command along Z^t (cf. Fig. 5.8); dotted: touch point")
    axes[-1, 0].set_xlabel("t (s)")
    return _save(fig, path)


def fig_5_9(log, truth, exp, sitl, path: Path) -> Path:
    records = (sitl.get("work") or {}).get("records", [])
    marks = {m.name: np.array(m.position) for m in (exp.mission.source.board.marks or ())}
    fig, ax = plt.subplots(figsize=(5, 5))
    for r in records:
        if r.get("mark") in marks:
            d = (np.array(r["position_uv_m"]) - marks[r["mark"]]) * 1e3
            ax.plot(d[0], d[1], "o", ms=8, label=f"{r['mark']} ({r['position_error_mm']:.2f} mm)")
    for radius, style in ((1.0, "g--"), (2.5, "r:")):
        a = np.linspace(0, 2 * np.pi, 200)
        ax.plot(radius * np.cos(a), radius * np.sin(a), style, lw=1.0, label=f"{radius:g} mm")
    ax.axhline(0, color="k", lw=0.5)
    ax.axvline(0, color="k", lw=0.5)
    ax.set(xlim=(-3, 3), ylim=(-3, 3), aspect="equal", xlabel="u - u_mark (mm)", ylabel="v - v_mark (mm)",
           title=f"{exp.name}: accuracy on the board (cf. Fig. 5.9)")
    ax.grid(True, lw=0.3)
    ax.legend(fontsize=7, loc="upper right")
    return _save(fig, path)


FIGURES = {"contact-force": (fig_5_4,), "drill": (fig_5_7, fig_5_8, fig_5_9), "screw": (fig_5_7, fig_5_8, fig_5_9),
           "drill-vision": (fig_5_7, fig_5_8, fig_5_9)}
