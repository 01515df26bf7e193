"""Contact events between the vehicle and the scene, and the vehicle's clearance to scene bodies.

:class:`ContactMonitor` reads PyBullet's contact points of the vehicle once per
physics step.  A *contact event* is the start of contact between the vehicle
(any of its links) and one body: that body touches the vehicle in this step and
did not in the previous one.  Events with a body in the ``expected`` set at the
time they start (the ground at take-off and landing, the payload at pick-up,
the board while drilling) are *planned*; all others are *unplanned*.

Touching means a contact point with distance <= 0 or a positive normal force:
PyBullet keeps manifold points a little beyond contact (a few mm) after
separation, and those carry no force.  PyBullet's points are found by the
collision pass at the start of a step, on the state of the previous step's
end; a point already penetrating therefore means contact began by the previous
update, and the event is stamped with that time (a point that is not yet
penetrating but pushes, with the current one).  So the stamp is the end of
the physics step in which the bodies met.  Each logged event also carries the vehicle's
velocity in {e} at that step (``vz``, ``speed``, m/s): whether a contact with the ground was a
landing or a crash is the scorer's call (ground/summary.py), from the speed and the phase.
"""
from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass, field
from typing import Iterable

import pybullet as pb

from .scene import Scene

EVENT_LOG_MAX = 200   # events kept in the summary's log; the counts include all


def clearance(client_id: int, body_a: int, body_b: int, max_distance: float) -> float:
    """Minimum distance (m) between two bodies over all their links; negative when they overlap.

    math.inf when they are farther apart than ``max_distance`` (PyBullet's search radius).
    """
    points = pb.getClosestPoints(body_a, body_b, max_distance, physicsClientId=client_id)
    return min((p[8] for p in points), default=math.inf)


@dataclass
class _BodyContacts:
    planned_events: int = 0
    unplanned_events: int = 0
    first_contact_s: float | None = None
    links: set[str] = field(default_factory=set)
    max_penetration_m: float = 0.0
    max_normal_force_n: float = 0.0

    def as_dict(self) -> dict:
        return {"planned_events": self.planned_events, "unplanned_events": self.unplanned_events,
                "first_contact_s": self.first_contact_s, "links": sorted(self.links),
                "max_penetration_m": self.max_penetration_m, "max_normal_force_N": self.max_normal_force_n}


class ContactMonitor:
    """Counts and describes the vehicle's contacts with the scene; call :meth:`update` every physics step.

    ``expected``: names of scene bodies whose contacts are planned; change it as
    the experiment goes (``monitor.expected = {"ground"}``).  Per body the
    monitor keeps event counts, the first contact time, the vehicle links that
    touched it, the maximum penetration and the maximum normal force (sum over
    the contact points of one step, N).
    """

    def __init__(self, client_id: int, vehicle_body_id: int, scene: Scene, expected: Iterable[str] = ()):
        self._cid = client_id
        self._vehicle = vehicle_body_id
        self._scene = scene
        self._links = {-1: pb.getBodyInfo(vehicle_body_id, physicsClientId=client_id)[0].decode() or "base"}
        for j in range(pb.getNumJoints(vehicle_body_id, physicsClientId=client_id)):
            self._links[j] = pb.getJointInfo(vehicle_body_id, j, physicsClientId=client_id)[12].decode()
        self.expected = expected
        self._touching: frozenset[int] = frozenset()
        self._t_prev: float | None = None
        self._bodies: dict[str, _BodyContacts] = {}
        self._log: list[dict] = []
        self._first: dict[bool, float | None] = {True: None, False: None}
        self._velocities: deque = deque(maxlen=4)       # the vehicle's linear velocity, the last steps

    @property
    def expected(self) -> frozenset[str]:
        return self._expected

    @expected.setter
    def expected(self, names: Iterable[str]) -> None:
        names = frozenset([names] if isinstance(names, str) else names)
        unknown = sorted(names - set(self._scene.bodies))
        if unknown:
            raise ValueError(f"expected contact bodies {unknown} are not in scene '{self._scene.name}' "
                             f"(bodies: {sorted(self._scene.bodies)})")
        self._expected = names

    def _name(self, body_id: int) -> str:
        return self._scene.name_of(body_id) or f"body{body_id}"

    def update(self, t: float, velocity=None) -> None:
        """Read this step's contact points (sim time ``t``, s, at the end of the step just taken);
        ``velocity``: the vehicle's base velocity now, if the caller has read it (the plant's
        snapshot, which its next step reuses), else it is read here."""
        if velocity is None:
            velocity = pb.getBaseVelocity(self._vehicle, physicsClientId=self._cid)[0]
        self._velocities.append(velocity)
        touching: dict[int, list] = {}
        for point in pb.getContactPoints(bodyA=self._vehicle, physicsClientId=self._cid):
            if point[2] == self._vehicle or (point[8] > 0.0 and point[9] <= 0.0):
                continue
            touching.setdefault(point[2], []).append(point)
        for body_id, points in touching.items():
            self._record(body_id, points, t)
        self._touching = frozenset(touching)
        self._t_prev = t

    def _record(self, body_id: int, points: list, t: float) -> None:
        name = self._name(body_id)
        stats = self._bodies.setdefault(name, _BodyContacts())
        links = {self._links[p[3]] for p in points}
        stats.links |= links
        deepest = max(-p[8] for p in points)
        stats.max_penetration_m = max(stats.max_penetration_m, deepest)
        stats.max_normal_force_n = max(stats.max_normal_force_n, sum(p[9] for p in points))
        if body_id in self._touching:
            return
        t_event = self._t_prev if deepest > 0.0 and self._t_prev is not None else t
        planned = name in self._expected
        if planned:
            stats.planned_events += 1
        else:
            stats.unplanned_events += 1
        if stats.first_contact_s is None:
            stats.first_contact_s = t_event
        if self._first[planned] is None:
            self._first[planned] = t_event
        if len(self._log) < EVENT_LOG_MAX:
            # the impact velocity: the contact has already been resolved in the step just taken, so
            # the fastest of the last few steps' velocities (before it) is the one it hit with
            vz = min(v[2] for v in self._velocities)
            speed = max(math.sqrt(v[0] ** 2 + v[1] ** 2 + v[2] ** 2) for v in self._velocities)
            self._log.append({"t": t_event, "body": name, "links": sorted(links), "planned": planned,
                              "vz": round(vz, 4), "speed": round(speed, 4)})

    def in_contact(self) -> list[str]:
        """Names of the bodies touching the vehicle after the last update."""
        return sorted(self._name(b) for b in self._touching)

    def clearance(self, names: str | Iterable[str], max_distance: float = 1.0) -> float:
        """Minimum distance (m) from the vehicle to the named scene bodies (math.inf beyond max_distance)."""
        names = [names] if isinstance(names, str) else list(names)
        return min((clearance(self._cid, self._vehicle, self._scene.body(n), max_distance) for n in names),
                   default=math.inf)

    def summary(self) -> dict:
        """Counts, first times and per-body details as plain JSON-able values."""
        planned = sum(s.planned_events for s in self._bodies.values())
        unplanned = sum(s.unplanned_events for s in self._bodies.values())
        return {
            "events": planned + unplanned,
            "planned_events": planned,
            "unplanned_events": unplanned,
            "first_contact_s": min((t for t in self._first.values() if t is not None), default=None),
            "first_planned_s": self._first[True],
            "first_unplanned_s": self._first[False],
            "expected": sorted(self._expected),
            "bodies": {name: s.as_dict() for name, s in sorted(self._bodies.items())},
            "event_log": list(self._log),
            "event_log_complete": planned + unplanned <= EVENT_LOG_MAX,
        }
