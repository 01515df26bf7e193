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

A step in which the vehicle cannot touch anything skips PyBullet's query (about 3 us of a
~20 us step): given the base's CoM, the monitor knows the query would return no point when
the vehicle's bounding sphere (:func:`vehicle_reach`) plus :data:`QUERY_MARGIN_M` is above
every ground plane and outside the box around the static bodies (:class:`_Surroundings`).
Any other body in the world (a dynamic one, a jointed one, a tilted plane) keeps the query
in every step.
"""
from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass, field
from typing import Iterable

import pybullet as pb

from .scene import Scene

EVENT_LOG_MAX = 200   # events kept in the summary's log; the counts include all
#: how much farther than its bounding sphere the vehicle must be from every body for a step's
#: contact query to be known empty: PyBullet keeps manifold points up to its contact breaking
#: threshold (0.02 m) beyond contact, shapes carry a collision margin of a few cm, and the vehicle
#: moves a few mm in a step (from the previous step's positions, where the points are found)
QUERY_MARGIN_M = 0.2
_REVOLUTE_OR_FIXED = (pb.JOINT_REVOLUTE, pb.JOINT_FIXED)
_NOTHING: frozenset = frozenset()


def _corner_reach(client_id: int, body: int, link: int, centre) -> float:
    """The farthest corner of a link's AABB from ``centre`` (m): no point of the link is farther."""
    lo, hi = pb.getAABB(body, link, physicsClientId=client_id)
    return math.sqrt(sum(max(abs(l - c), abs(h - c)) ** 2 for l, h, c in zip(lo, hi, centre)))


def vehicle_reach(client_id: int, body: int) -> float | None:
    """A bound (m) on the distance of every point of a multibody from its base's CoM, whatever
    its revolute joints' angles (None with a prismatic or other joint).

    The base's points keep their distance from the CoM; a link's points turn about its joint,
    so they keep theirs from the joint's pivot, which is at most its parent's pivot bound plus
    the pivots' distance from the CoM."""
    com = pb.getBasePositionAndOrientation(body, physicsClientId=client_id)[0]
    reach = _corner_reach(client_id, body, -1, com)
    pivot_bound = {-1: (com, 0.0)}     # link -> (its pivot now, bound on its distance from the CoM)
    for j in range(pb.getNumJoints(body, physicsClientId=client_id)):
        info = pb.getJointInfo(body, j, physicsClientId=client_id)
        if info[2] not in _REVOLUTE_OR_FIXED:
            return None
        parent_pivot, parent_bound = pivot_bound[info[16]]
        pivot = pb.getLinkState(body, j, computeForwardKinematics=True, physicsClientId=client_id)[4]
        bound = parent_bound + math.dist(parent_pivot, pivot)
        pivot_bound[j] = (pivot, bound)
        reach = max(reach, bound + _corner_reach(client_id, body, j, pivot))
    return reach


class _Surroundings:
    """Where the vehicle's CoM may be for it to touch nothing: above the ground planes (z up,
    through their base position) and outside the box around the static single-link bodies,
    both by the vehicle's reach plus :data:`QUERY_MARGIN_M`.  ``free`` is None when a body of
    another kind is in the world (then every step queries)."""

    def __init__(self, client_id: int, vehicle: int, reach: float | None):
        self.n_bodies = pb.getNumBodies(physicsClientId=client_id)
        self.free = None
        if reach is None:
            return
        clear = reach + QUERY_MARGIN_M
        floor, lo, hi = -math.inf, [math.inf] * 3, [-math.inf] * 3
        for i in range(self.n_bodies):
            body = pb.getBodyUniqueId(i, physicsClientId=client_id)
            if body == vehicle:
                continue
            shapes = pb.getCollisionShapeData(body, -1, physicsClientId=client_id)
            if not shapes:
                continue   # nothing to collide with
            if pb.getNumJoints(body, physicsClientId=client_id) or pb.getDynamicsInfo(
                    body, -1, physicsClientId=client_id)[0] != 0.0:
                return     # jointed or dynamic: it may come to the vehicle
            pos, orn = pb.getBasePositionAndOrientation(body, physicsClientId=client_id)
            if any(s[2] == pb.GEOM_PLANE for s in shapes):
                if len(shapes) != 1 or tuple(shapes[0][3]) != (0.0, 0.0, 1.0) or tuple(shapes[0][5]) != (0.0, 0.0, 0.0) \
                        or tuple(shapes[0][6]) != (0.0, 0.0, 0.0, 1.0) or tuple(orn) != (0.0, 0.0, 0.0, 1.0):
                    return     # only level ground planes are known here
                floor = max(floor, pos[2] + clear)
                continue
            b_lo, b_hi = pb.getAABB(body, -1, physicsClientId=client_id)
            lo = [min(a, b - clear) for a, b in zip(lo, b_lo)]
            hi = [max(a, b + clear) for a, b in zip(hi, b_hi)]
        self.free = (floor, tuple(lo), tuple(hi))

    def clear_of(self, com) -> bool:
        """True if a vehicle whose CoM is at ``com`` touches nothing."""
        floor, lo, hi = self.free
        x, y, z = com
        return z > floor and not (lo[0] < x < hi[0] and lo[1] < y < hi[1] and lo[2] < z < hi[2])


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
        self._touching: frozenset[int] = _NOTHING
        self._t_prev: float | None = None
        self._bodies: dict[str, _BodyContacts] = {}
        self._log: list[dict] = []
        self._first: dict[bool, float | None] = {True: None, False: None}
        self._velocities: deque = deque(maxlen=4)       # the vehicle's linear velocity, the last steps
        self._reach = vehicle_reach(client_id, vehicle_body_id)
        self._around = _Surroundings(client_id, vehicle_body_id, self._reach)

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

    def update(self, t: float, velocity=None, com=None) -> None:
        """Read this step's contact points (sim time ``t``, s, at the end of the step just taken);
        ``velocity``: the vehicle's base velocity now, if the caller has read it (the plant's
        snapshot, which its next step reuses), else it is read here; ``com``: its base's CoM now,
        if known (then a step clear of every body skips the query, see the module docstring)."""
        if velocity is None:
            velocity = pb.getBaseVelocity(self._vehicle, physicsClientId=self._cid)[0]
        self._velocities.append(velocity)
        if com is not None and self._clear(com):   # no point to read: nothing touches
            self._touching = _NOTHING
            self._t_prev = t
            return
        touching: dict[int, list] = {}
        for point in pb.getContactPoints(bodyA=self._vehicle, physicsClientId=self._cid):
            if point[2] == self._vehicle or (point[8] > 0.0 and point[9] <= 0.0):
                continue
            touching.setdefault(point[2], []).append(point)
        for body_id, points in touching.items():
            self._record(body_id, points, t)
        self._touching = frozenset(touching)
        self._t_prev = t

    def _clear(self, com) -> bool:
        """True if the vehicle, its base's CoM at ``com``, can touch no body (the bodies are re-read
        when their number changes)."""
        around = self._around
        if pb.getNumBodies(self._cid) != around.n_bodies:
            around = self._around = _Surroundings(self._cid, self._vehicle, self._reach)
        return around.free is not None and around.clear_of(com)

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
