"""Experiment 2.5 without the programs: the vector-thrust plant (PyBullet, DIRECT), the ARC of
(2.19)-(2.28) and the minimum-power allocation in one process, on the seed's spiral.

The ARC runs at 300 Hz on the attitude and rates of that instant and on the position and
velocity of the last 120 Hz mocap sample (held), each with white noise of the stated size:
where the data are on the vehicle (docs/vector_thrust.md).  The seed's simulation has no
ground: the plant has none either, and the spiral is flown Z_OFFSET above the seed's numbers
(a plain shift of z, which changes nothing in the dynamics).

The programs fly the same in the stack (`make sitl VEHICLE=vt3 SCENARIO=spiral`, tests/test_vt_stack.py);
this harness is the controller's and allocation's own closed loop without links or processes
(tests/test_vt_closed_loop.py), and the figure the gains were tuned on:

    python -m tests.vt_spiral_harness [--vehicle vt3] [--duration 40]
"""
from __future__ import annotations

import argparse
import json
import math

import numpy as np

import params
from firmware.allocation.power import one_axis_matrix, one_axis_power, power_figures
from firmware.allocation.vector_thrust import VectorThrustAllocator
from firmware.control.vt_arc import VectorThrustARC, spiral_reference
from firmware.frames import euler_from_rot, rot_from_quat
from ground.vt_summary import estimate_metrics
from params.vt_gain_schema import load_vt_gains
from sitl.vt_plant import VectorThrustPlant

CONTROL_HZ, MOCAP_HZ, PHYSICS_HZ = 300.0, 120.0, 1200.0
Z_OFFSET = 1.0
START = {"position": (0.5, 0.5, 0.5), "eta": (0.5, 0.5, 0.5)}     # seed 2.5 initial state


def run(vehicle: str = "vt3", duration: float = 40.0, score_from: float = 10.0, noise: bool = True,
        seed: int = 1, seed_start: bool = True, on_physics_step=None) -> dict:
    """Fly the spiral; ``seed_start`` from the seed's initial state, else on the reference;
    ``on_physics_step(plant)`` is called after every physics step (a test's probe)."""
    v = params.load_vehicle(vehicle)
    gains = load_vt_gains(vehicle).arc
    rng = np.random.default_rng(seed)
    arc = VectorThrustARC.from_gains(gains, gains.theta0, wrench_lag_s=v.rotors.time_constant, period=1.0 / CONTROL_HZ)
    alloc = VectorThrustAllocator.from_vehicle(v)
    A2 = one_axis_matrix(alloc.geometry.positions, alloc.geometry.gamma, alloc.geometry.spin_dirs,
                         alloc.geometry.k) if v.geometry.arms == 3 else None
    sd_pos, sd_vel, sd_att, sd_rate = (0.0005, 0.005, math.radians(0.1), math.radians(0.5)) if noise else (0, 0, 0, 0)
    from firmware.frames import quat_from_rot, rot_be
    log = {k: [] for k in ("t", "e_pos", "e_att", "theta", "e1", "e2", "saturated")}
    with VectorThrustPlant(v, physics_hz=PHYSICS_HZ, ground=False) as plant:
        if seed_start:
            plant.set_pose(np.array(START["position"]) + [0, 0, Z_OFFSET], quat_from_rot(rot_be(*START["eta"])))
        else:
            chi0, dchi0, _ = spiral_reference(0.0)
            plant.set_pose(chi0[:3] + [0, 0, Z_OFFSET], quat_from_rot(rot_be(*chi0[3:])), velocity=dchi0[:3])
        steps_per_control = round(PHYSICS_HZ / CONTROL_HZ)
        n_control = round(duration * CONTROL_HZ)
        mocap = None
        next_mocap = 0.0
        saturated = False
        for k in range(n_control):
            t = k / CONTROL_HZ
            s = plant.state()
            if t >= next_mocap - 1e-12:      # a mocap sample (scheduled by time: 300/120 is not an integer)
                mocap = (s.position + rng.normal(0, sd_pos, 3) if noise else s.position.copy(),
                         s.velocity + rng.normal(0, sd_vel, 3) if noise else s.velocity.copy())
                next_mocap += 1.0 / MOCAP_HZ
            eta = euler_from_rot(rot_from_quat(s.quat)) + (rng.normal(0, sd_att, 3) if noise else 0)
            omega = s.body_rates + (rng.normal(0, sd_rate, 3) if noise else 0)
            chi_d, dchi_d, ddchi_d = spiral_reference(t)
            chi_d = chi_d + [0, 0, Z_OFFSET, 0, 0, 0]
            B = arc.step(mocap[0], eta, mocap[1], omega, chi_d, dchi_d, ddchi_d, 1.0 / CONTROL_HZ,
                         adapt_on=not saturated)          # frozen while the allocation saturates
            a = alloc.allocate(B)
            saturated = a.saturated
            arc.realised(a.wrench)
            plant.command(a.thrust, a.alpha, a.beta)
            true_eta = euler_from_rot(rot_from_quat(s.quat))
            log["t"].append(t)
            log["e_pos"].append(s.position - chi_d[:3])
            log["e_att"].append([math.remainder(x - y, 2 * math.pi) for x, y in zip(true_eta, chi_d[3:])])
            log["theta"].append(arc.theta_hat.copy())
            log["e1"].append(a.power)
            log["e2"].append(one_axis_power(A2, a.wrench) if A2 is not None else math.nan)
            log["saturated"].append(a.saturated)
            for _ in range(steps_per_control):
                plant.step()
                if on_physics_step is not None:
                    on_physics_step(plant)
    t = np.array(log["t"])
    use = t >= score_from
    e_pos, e_att = np.array(log["e_pos"])[use], np.array(log["e_att"])[use]
    th = np.array(log["theta"])[-1]
    out = {
        "vehicle": vehicle, "sim_s": duration, "score_from_s": score_from,
        "position_rms_m": float(np.sqrt(np.mean(np.sum(e_pos ** 2, axis=1)))),
        "attitude_rms_deg": dict(zip(("roll", "pitch", "yaw"), np.degrees(np.sqrt(np.mean(e_att ** 2, axis=0))).tolist())),
        **estimate_metrics(th, v),
        "saturated_fraction": float(np.mean(log["saturated"])),
        "saturated_fraction_scored": float(np.mean(np.array(log["saturated"])[use])),
    }
    if A2 is not None:
        out.update(power_figures(t[use], np.array(log["e1"])[use], np.array(log["e2"])[use]))
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m tests.vt_spiral_harness", description=__doc__.split("\n\n")[0])
    ap.add_argument("--vehicle", default="vt3")
    ap.add_argument("--duration", type=float, default=40.0)
    ap.add_argument("--no-noise", action="store_true")
    args = ap.parse_args(argv)
    print(json.dumps(run(args.vehicle, args.duration, noise=not args.no_noise), indent=2))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
