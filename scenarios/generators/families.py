"""The scenario families. Each builder lays out a highway-env world (in its y-down frame) and returns a
:class:`WorldSpec`; ``t0_s`` is the log time of the frame that will be scored, so events (a cut-in, a pedestrian,
a light change) are placed around it. Builders draw every random choice from ``rng``.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
from highway_env.road.road import RoadNetwork

from evalkit.core.highway.spec import (
    EdgeInfo,
    ExpertSpec,
    LightSpec,
    PedestrianSpec,
    StaticSpec,
    VehicleSpec,
    WorldSpec,
)
from evalkit.core.types import AgentType
from evalkit.scenarios.generators.road_shapes import (
    DASHED,
    NO_LINE,
    SOLID,
    annulus_ring,
    arc,
    rectangle,
    right_of,
    straight,
    unit,
)

DIFFICULTIES = ("easy", "medium", "hard")
_DENSITY = {"easy": 0.6, "medium": 1.0, "hard": 1.5}
_BRAKE_TO = {"easy": (0.6, 0.8), "medium": (0.4, 0.6), "hard": (0.15, 0.4)}
"""Fraction of its speed a braking cut-in vehicle slows to, per difficulty."""
_QUEUE_SPEED = {"easy": (6.0, 10.0), "medium": (3.0, 7.0), "hard": (0.0, 3.0)}
"""Speed [m/s] of the slow queue ahead of a highway ego, per difficulty."""
_QUEUE_HEADWAY_S = {"easy": (2.5, 3.5), "medium": (2.0, 3.0), "hard": (1.5, 2.5)}
"""Time [s] at the ego's speed from the ego to the queue's tail at the scored frame, per difficulty."""
LANE_W = 4.0


def _multilane(
    net: RoadNetwork, a: str, b: str, *, x0_m: float, x1_m: float, lanes: int, speed_limit_mps: float, y0_m: float = 0.0
) -> None:
    """``lanes`` parallel straight lanes from node ``a`` to ``b`` along x (highway-env's frame), lane 0 at
    ``y0_m``, each :data:`LANE_W` wide, solid outer lines and dashed ones between."""
    for k in range(lanes):
        lines = (SOLID if k == 0 else DASHED, SOLID if k == lanes - 1 else NO_LINE)
        net.add_lane(
            a, b, straight([x0_m, y0_m + LANE_W * k], [x1_m, y0_m + LANE_W * k], LANE_W, speed_limit_mps, lines)
        )


def _stream(
    rng,
    lanes,
    *,
    s_range_m,
    gap_range_m,
    speed_range_mps,
    density,
    destination=None,
    lane_change=True,
    avoid=None,
    net=None,
) -> list[VehicleSpec]:
    """IDM vehicles along each of ``lanes`` between the arc lengths ``s_range_m`` [m], spaced by gaps drawn from
    ``gap_range_m`` [m] divided by ``density``, each at a speed drawn from ``speed_range_mps`` (its target up to 15 %
    faster), heading for ``destination``; ``avoid`` = (lane, s) keeps 15 m clear around the ego; with ``net``
    given, positions stay within each lane's length."""
    out = []
    for lane in lanes:
        s = s_range_m[0] + rng.uniform(0, gap_range_m[1])
        s_max = s_range_m[1] if net is None else min(s_range_m[1], net.get_lane(lane).length - 2.0)
        while s < s_max:
            if avoid is None or lane != avoid[0] or abs(s - avoid[1]) > 15.0:
                speed = rng.uniform(*speed_range_mps)
                out.append(
                    VehicleSpec(
                        lane,
                        s_m=float(s),
                        speed_mps=float(speed),
                        target_speed_mps=float(speed * rng.uniform(1.0, 1.15)),
                        destination=destination,
                        lane_change=lane_change,
                        length_m=float(rng.uniform(4.2, 5.2)),
                        width_m=float(rng.uniform(1.8, 2.1)),
                    )
                )
            s += rng.uniform(*gap_range_m) / density
    return out


def highway_cruise(rng, difficulty, t0_s):
    """A 3-4 lane highway at 22-28 m/s with the tail of a slow queue ahead in the ego's lane, reached within a
    few seconds of the scored frame: the expert brakes or changes lanes."""
    n = int(rng.integers(3, 5))
    net = RoadNetwork()
    _multilane(net, "a", "b", x0_m=0.0, x1_m=1500.0, lanes=n, speed_limit_mps=30.0)
    ego_lane = ("a", "b", int(rng.integers(0, n)))
    ego_s = 250.0
    speed = float(rng.uniform(22, 28))
    traffic = _stream(
        rng,
        [("a", "b", k) for k in range(n)],
        s_range_m=(60.0, 620.0),
        gap_range_m=(30.0, 60.0),
        speed_range_mps=(20.0, 29.0),
        density=_DENSITY[difficulty],
        destination="b",
        lane_change=True,
        avoid=(ego_lane, ego_s),
    )
    # gen-6: the tail of a slow queue in the ego's lane, reached within a few seconds of the scored frame at the
    # ego's speed, so the expert must brake or change lanes (the situations NAVSIM's curation keeps on highways)
    slow = float(rng.uniform(*_QUEUE_SPEED[difficulty]))
    tail_s = ego_s + speed * t0_s + speed * float(rng.uniform(*_QUEUE_HEADWAY_S[difficulty])) - slow * t0_s
    queue = [
        VehicleSpec(
            ego_lane,
            s_m=tail_s + 9.0 * i,
            speed_mps=slow,
            target_speed_mps=slow,
            destination="b",
            lane_change=False,
            length_m=4.8,
            width_m=1.9,
        )
        for i in range(3)
    ]
    traffic = [v for v in traffic if not (v.lane == ego_lane and v.s_m > ego_s)]
    expert = ExpertSpec(
        ego_lane,
        s_m=ego_s,
        speed_mps=speed,
        target_speed_mps=float(rng.uniform(25, 30)),
        destination="b",
        lane_change=True,
    )
    return WorldSpec(
        "highway_cruise",
        difficulty=difficulty,
        network=net,
        edges={},
        expert=expert,
        vehicles=queue + traffic,
        route_edges=[("a", "b")],
        tags=("queue_ahead",),
    )


def stop_and_go(rng, difficulty, t0_s):
    """A 3-lane road whose vehicles ahead of the ego alternate between a crawl and ~10 m/s in waves of 3-5 s:
    the expert follows the queue's stop-and-go."""
    net = RoadNetwork()
    _multilane(net, "a", "b", x0_m=0.0, x1_m=1000.0, lanes=3, speed_limit_mps=20.0)
    ego_lane = ("a", "b", int(rng.integers(0, 3)))
    ego_s = 200.0
    traffic = _stream(
        rng,
        [("a", "b", k) for k in range(3)],
        s_range_m=(150.0, 330.0),
        gap_range_m=(11.0, 18.0),
        speed_range_mps=(4.0, 9.0),
        density=_DENSITY[difficulty],
        destination="b",
        lane_change=False,
        avoid=(ego_lane, ego_s),
    )
    period = float(rng.uniform(3.0, 5.0))
    low, high = float(rng.uniform(0.0, 2.0)), float(rng.uniform(8.0, 12.0))
    waved = []
    for v in traffic:
        if v.s_m > ego_s:
            phase = float(rng.uniform(0, period))
            sched = tuple((phase + i * period, low if i % 2 == 0 else high) for i in range(12))
            waved.append(
                VehicleSpec(
                    v.lane,
                    s_m=v.s_m,
                    speed_mps=v.speed_mps,
                    target_speed_mps=high,
                    destination=v.destination,
                    lane_change=False,
                    speed_schedule=sched,
                    length_m=v.length_m,
                    width_m=v.width_m,
                )
            )
        else:
            waved.append(v)
    expert = ExpertSpec(
        ego_lane,
        s_m=ego_s,
        speed_mps=float(rng.uniform(4, 8)),
        target_speed_mps=12.0,
        destination="b",
        lane_change=False,
    )
    return WorldSpec(
        "stop_and_go",
        difficulty=difficulty,
        network=net,
        edges={},
        expert=expert,
        vehicles=waved,
        route_edges=[("a", "b")],
    )


def cut_in(rng, difficulty, t0_s):
    """A 3-lane road where a vehicle beside and ahead of the ego changes into its lane around the scored frame,
    then brakes (harder at higher difficulty), so the ego must brake as well."""
    net = RoadNetwork()
    _multilane(net, "a", "b", x0_m=0.0, x1_m=1200.0, lanes=3, speed_limit_mps=25.0)
    ego_lane = ("a", "b", 1)
    ego_speed = float(rng.uniform(15, 22))
    ego_s = 200.0
    side = int(rng.choice([0, 2]))
    # The cutter starts beside/ahead and changes into the ego lane around the scored frame.
    ahead = float(rng.uniform(4.0, 14.0)) if difficulty != "easy" else float(rng.uniform(14.0, 25.0))
    cutter_s = ego_s + ego_speed * t0_s + ahead - ego_speed * t0_s * 0.98
    cut_time = float(t0_s + rng.uniform(-0.5, 1.5))
    # gen-6: once in the ego's lane the cutter brakes, so the ego has to as well
    brake = ((cut_time + float(rng.uniform(0.5, 1.5)), ego_speed * float(rng.uniform(*_BRAKE_TO[difficulty]))),)
    cutter = VehicleSpec(
        ("a", "b", side),
        s_m=cutter_s,
        speed_mps=ego_speed * 0.98,
        target_speed_mps=ego_speed * 0.98,
        destination="b",
        lane_change=False,
        forced_lane_change=(cut_time, ego_lane),
        speed_schedule=brake,
        length_m=4.8,
        width_m=1.9,
    )
    traffic = _stream(
        rng,
        [("a", "b", k) for k in range(3)],
        s_range_m=(80.0, 520.0),
        gap_range_m=(35.0, 70.0),
        speed_range_mps=(15.0, 22.0),
        density=_DENSITY[difficulty],
        destination="b",
        lane_change=True,
        avoid=(ego_lane, ego_s),
    )
    traffic = [v for v in traffic if not (v.lane[2] == side and abs(v.s_m - cutter_s) < 20.0)]
    expert = ExpertSpec(
        ego_lane, s_m=ego_s, speed_mps=ego_speed, target_speed_mps=ego_speed * 1.05, destination="b", lane_change=False
    )
    return WorldSpec(
        "cut_in",
        difficulty=difficulty,
        network=net,
        edges={},
        expert=expert,
        vehicles=[cutter] + traffic,
        route_edges=[("a", "b")],
        tags=(f"cut_from_lane_{side}",),
    )


def blocked_lane(rng, difficulty, t0_s):
    """A 2-lane road whose ego lane is blocked 25-55 m ahead at the scored frame (a stopped vehicle, cones, a
    barrier or debris): the expert changes lanes around it."""
    net = RoadNetwork()
    _multilane(net, "a", "b", x0_m=0.0, x1_m=800.0, lanes=2, speed_limit_mps=15.0)
    ego_lane = ("a", "b", int(rng.integers(0, 2)))
    ego_s = 150.0
    speed = float(rng.uniform(9, 13))
    block_s = ego_s + speed * t0_s + float(rng.uniform(25.0, 55.0))
    lane = net.get_lane(ego_lane)
    kind = str(rng.choice(["stopped_vehicle", "cones", "barrier", "debris"]))
    statics, vehicles = [], []
    if kind == "stopped_vehicle":
        vehicles.append(
            VehicleSpec(
                ego_lane,
                s_m=block_s,
                speed_mps=0.0,
                target_speed_mps=0.0,
                destination=None,
                lane_change=False,
                stopped=True,
                length_m=4.8,
                width_m=2.0,
            )
        )
    elif kind == "cones":
        for i in range(4):
            p = lane.position(block_s + 3.0 * i, -1.2 + 0.8 * i)
            statics.append(
                StaticSpec(
                    AgentType.TRAFFIC_CONE, position=(float(p[0]), float(p[1])), heading=0.0, length_m=0.5, width_m=0.5
                )
            )
    elif kind == "barrier":
        p = lane.position(block_s, 0.0)
        statics.append(
            StaticSpec(
                AgentType.BARRIER,
                position=(float(p[0]), float(p[1])),
                heading=float(np.pi / 2),
                length_m=3.0,
                width_m=0.6,
            )
        )
    else:
        p = lane.position(block_s, float(rng.uniform(-0.8, 0.8)))
        statics.append(
            StaticSpec(
                AgentType.GENERIC_OBJECT,
                position=(float(p[0]), float(p[1])),
                heading=float(rng.uniform(0, np.pi)),
                length_m=1.2,
                width_m=0.8,
            )
        )
    other = ("a", "b", 1 - ego_lane[2])
    vehicles += _stream(
        rng,
        [other],
        s_range_m=(40.0, 600.0),
        gap_range_m=(30.0, 60.0),
        speed_range_mps=(9.0, 14.0),
        density=_DENSITY[difficulty],
        destination="b",
        lane_change=False,
    )
    vehicles += [
        v
        for v in _stream(
            rng,
            [ego_lane],
            s_range_m=(40.0, block_s - 20.0),
            gap_range_m=(30.0, 60.0),
            speed_range_mps=(9.0, 13.0),
            density=_DENSITY[difficulty],
            destination="b",
            lane_change=True,
            avoid=(ego_lane, ego_s),
        )
    ]
    expert = ExpertSpec(ego_lane, s_m=ego_s, speed_mps=speed, target_speed_mps=speed, destination="b", lane_change=True)
    return WorldSpec(
        "blocked_lane",
        difficulty=difficulty,
        network=net,
        edges={},
        expert=expert,
        vehicles=vehicles,
        statics=statics,
        route_edges=[("a", "b")],
        tags=(kind,),
    )


def on_ramp_merge(rng, difficulty, t0_s):
    """A 2-lane highway with an on-ramp and an acceleration lane that ends: the ego starts on the ramp (merging)
    or on the main line (letting merging traffic in)."""
    net = RoadNetwork()
    limit = 22.0
    _multilane(net, "a", "b", x0_m=0.0, x1_m=300.0, lanes=2, speed_limit_mps=limit)
    net.add_lane("b", "c", straight([300, 0], [420, 0], LANE_W, limit, (SOLID, DASHED)))
    net.add_lane("b", "c", straight([300, 4], [420, 4], LANE_W, limit, (NO_LINE, DASHED)))
    net.add_lane("b", "c", straight([300, 8], [420, 8], LANE_W, limit, (NO_LINE, SOLID)))
    _multilane(net, "c", "d", x0_m=420.0, x1_m=1200.0, lanes=2, speed_limit_mps=limit)
    net.add_lane("j", "b", straight([100, 8 + 20], [300, 8], LANE_W, 18.0, (SOLID, SOLID)))
    on_ramp = bool(rng.random() < 0.5)
    speed = float(rng.uniform(14, 19))
    if on_ramp:  # gen-6: at the scored frame the ego is near the ramp's end or in the acceleration lane, which ends
        lane, route = ("j", "b", 0), [("j", "b"), ("b", "c"), ("c", "d")]
        ramp = net.get_lane(lane).length
        s = float(np.clip(ramp + float(rng.uniform(-20.0, 70.0)) - speed * t0_s, 5.0, ramp - 5.0))
    else:
        lane, route = ("a", "b", 1), [("a", "b"), ("b", "c"), ("c", "d")]
        s = float(rng.uniform(120, 220))
    d = _DENSITY[difficulty]
    traffic = _stream(
        rng,
        [("a", "b", 0), ("a", "b", 1)],
        s_range_m=(20.0, 290.0),
        gap_range_m=(30.0, 55.0),
        speed_range_mps=(16.0, 21.0),
        density=d,
        destination="d",
        lane_change=True,
        avoid=(lane, s) if not on_ramp else None,
    )
    traffic += _stream(
        rng,
        [("j", "b", 0)],
        s_range_m=(0.0, 190.0),
        gap_range_m=(35.0, 70.0),
        speed_range_mps=(13.0, 17.0),
        density=d,
        destination="d",
        lane_change=True,
        avoid=(lane, s) if on_ramp else None,
    )
    traffic += _stream(
        rng,
        [("c", "d", 0), ("c", "d", 1)],
        s_range_m=(0.0, 400.0),
        gap_range_m=(30.0, 55.0),
        speed_range_mps=(16.0, 21.0),
        density=d,
        destination="d",
        lane_change=True,
    )
    expert = ExpertSpec(lane, s_m=s, speed_mps=speed, target_speed_mps=20.0, destination="d", lane_change=True)
    return WorldSpec(
        "on_ramp_merge",
        difficulty=difficulty,
        network=net,
        edges={},
        expert=expert,
        vehicles=traffic,
        route_edges=route,
        tags=("on_ramp" if on_ramp else "mainline",),
    )


def curved_road(rng, difficulty, t0_s):
    """A 2-lane road: a straight, a 60-90 degree curve of radius 45-110 m (left or right) at a speed limit the
    radius allows, and a straight; hard experts sometimes cut the corner."""
    net = RoadNetwork()
    radius = float(rng.uniform(45, 110))
    sweep = float(rng.uniform(np.pi / 3, np.pi / 2))
    right = bool(rng.random() < 0.5)
    limit = float(np.clip(np.sqrt(2.5 * radius), 10.0, 16.0))
    x_b = 120.0
    for k in range(2):
        y = LANE_W * k
        lines = (SOLID if k == 0 else DASHED, SOLID if k == 1 else NO_LINE)
        net.add_lane("a", "b", straight([0, y], [x_b, y], LANE_W, limit, lines))
        if right:  # centre below the road on screen; lane k is nearer the centre
            center, r, phi0 = np.array([x_b, radius]), radius - y, -np.pi / 2
            lane = arc(
                center,
                r,
                center + r * np.array([np.cos(phi0), np.sin(phi0)]),
                center + r * np.array([np.cos(phi0 + sweep), np.sin(phi0 + sweep)]),
                True,
                LANE_W,
                limit,
                lines,
            )
        else:
            center, r, phi0 = np.array([x_b, -radius]), radius + y, np.pi / 2
            lane = arc(
                center,
                r,
                center + r * np.array([np.cos(phi0), np.sin(phi0)]),
                center + r * np.array([np.cos(phi0 - sweep), np.sin(phi0 - sweep)]),
                False,
                LANE_W,
                limit,
                lines,
            )
        net.add_lane("b", "c", lane)
        end, heading = lane.position(lane.length, 0.0), lane.heading_at(lane.length)
        net.add_lane("c", "d", straight(end, end + 300.0 * unit(heading), LANE_W, limit, lines))
    ego_lane = ("a", "b", int(rng.integers(0, 2)))
    speed = float(limit * rng.uniform(0.8, 0.95))
    s = max(5.0, x_b - speed * (t0_s + rng.uniform(-1.0, 2.5)))
    traffic = _stream(
        rng,
        [("a", "b", k) for k in range(2)] + [("b", "c", k) for k in range(2)],
        s_range_m=(0.0, 110.0),
        gap_range_m=(30.0, 60.0),
        speed_range_mps=(speed * 0.8, speed),
        density=_DENSITY[difficulty],
        destination="d",
        lane_change=False,
        avoid=(ego_lane, s),
        net=net,
    )
    cut = float(rng.uniform(0.8, 1.6)) if (difficulty == "hard" or rng.random() < 0.2) else 0.0
    expert = ExpertSpec(
        ego_lane, s_m=s, speed_mps=speed, target_speed_mps=limit, destination="d", lane_change=False, corner_cut_m=cut
    )
    tags = ("right_curve" if right else "left_curve",) + (("corner_cut",) if cut else ())
    return WorldSpec(
        "curved_road",
        difficulty=difficulty,
        network=net,
        edges={},
        expert=expert,
        vehicles=traffic,
        route_edges=[("a", "b"), ("b", "c"), ("c", "d")],
        tags=tags,
    )


def _two_way(net: RoadNetwork, length: float, limit: float) -> None:
    net.add_lane("a", "b", straight([0, LANE_W / 2], [length, LANE_W / 2], LANE_W, limit, (DASHED, SOLID)))
    net.add_lane("b", "a", straight([length, -LANE_W / 2], [0, -LANE_W / 2], LANE_W, limit, (DASHED, SOLID)))


def two_way_road(rng, difficulty, t0_s):
    """One lane each way; sometimes a car park beside the road (drivable, off the route, so driving into it
    costs DDC, not DAC)."""
    net = RoadNetwork()
    limit = float(rng.uniform(11, 15))
    _two_way(net, 900.0, limit)
    s = 150.0
    speed = float(limit * rng.uniform(0.8, 1.0))
    d = _DENSITY[difficulty]
    traffic = _stream(
        rng,
        [("a", "b", 0)],
        s_range_m=(20.0, 700.0),
        gap_range_m=(35.0, 70.0),
        speed_range_mps=(speed * 0.9, limit),
        density=d,
        destination="b",
        lane_change=False,
        avoid=(("a", "b", 0), s),
    )
    traffic += _stream(
        rng,
        [("b", "a", 0)],
        s_range_m=(100.0, 880.0),
        gap_range_m=(25.0, 50.0),
        speed_range_mps=(limit * 0.8, limit),
        density=d * 1.3,
        destination="a",
        lane_change=False,
    )
    expert = ExpertSpec(("a", "b", 0), s_m=s, speed_mps=speed, target_speed_mps=limit, destination="b")
    carparks, statics, tags = [], [], ()
    if rng.random() < 0.5:  # a car park beside the road: drivable (DAC 1) but off the route (DDC counts)
        x0 = s + speed * t0_s + float(rng.uniform(5.0, 30.0))
        carparks.append(rectangle(x0 + 25.0, LANE_W + 9.0, 25.0, 9.0))
        for j in range(int(rng.integers(2, 6))):
            px = x0 + 4.0 + 9.0 * j
            statics.append(
                StaticSpec(
                    AgentType.VEHICLE, position=(px, LANE_W + 12.0), heading=float(np.pi / 2), length_m=4.6, width_m=1.9
                )
            )
        tags = ("car_park",)
    return WorldSpec(
        "two_way_road",
        difficulty=difficulty,
        network=net,
        edges={},
        expert=expert,
        vehicles=traffic,
        statics=statics,
        carparks=carparks,
        route_edges=[("a", "b")],
        tags=tags,
    )


def pedestrian_crossing(rng, difficulty, t0_s):
    """A two-way road with a crosswalk that 1-3 pedestrians (sometimes a parked bicycle) cross around
    the scored frame: the expert yields."""
    net = RoadNetwork()
    limit = 12.0
    _two_way(net, 600.0, limit)
    x_cw = 250.0
    speed = float(rng.uniform(8.0, 11.5))
    s = x_cw - speed * t0_s - float(rng.uniform(18.0, 40.0))
    walkers = []
    for i in range(int(rng.integers(1, 4))):
        v = float(rng.uniform(1.1, 1.6))
        sign = 1.0 if rng.random() < 0.5 else -1.0
        start = (x_cw + float(rng.uniform(-1.5, 1.5)), -sign * 7.0)
        t_start = float(t0_s + rng.uniform(-3.0, 1.0) + 0.8 * i)
        walkers.append(
            PedestrianSpec(
                start=start, velocity_mps=(0.0, sign * v), start_time_s=t_start, end_time_s=t_start + 14.0 / v
            )
        )
    if rng.random() < 0.3:
        walkers.append(
            PedestrianSpec(
                start=(x_cw - 3.0, -7.5),
                velocity_mps=(0.0, 0.0),
                start_time_s=0.0,
                end_time_s=0.0,
                kind=AgentType.BICYCLE,
                size_m=(1.8, 0.6),
            )
        )
    d = _DENSITY[difficulty]
    traffic = _stream(
        rng,
        [("a", "b", 0)],
        s_range_m=(20.0, 500.0),
        gap_range_m=(40.0, 80.0),
        speed_range_mps=(8.0, 11.0),
        density=d,
        destination="b",
        lane_change=False,
        avoid=(("a", "b", 0), s),
    )
    traffic += _stream(
        rng,
        [("b", "a", 0)],
        s_range_m=(50.0, 580.0),
        gap_range_m=(35.0, 70.0),
        speed_range_mps=(8.0, 11.0),
        density=d,
        destination="a",
        lane_change=False,
    )
    expert = ExpertSpec(("a", "b", 0), s_m=s, speed_mps=speed, target_speed_mps=limit, destination="b")
    crosswalk = rectangle(x_cw, 0.0, 2.0, LANE_W + 1.0)
    return WorldSpec(
        "pedestrian_crossing",
        difficulty=difficulty,
        network=net,
        edges={},
        expert=expert,
        vehicles=traffic,
        pedestrians=walkers,
        crosswalks=[crosswalk],
        route_edges=[("a", "b")],
    )


def signalized_intersection(rng, difficulty, t0_s):
    """Four arms, one lane each way, split phasing (each approach gets its own green), 90-degree turns."""
    net = RoadNetwork()
    h, arm, limit, w = 10.0, 150.0, 13.0, LANE_W
    edges: dict = {}
    lights = []
    slot, green, yellow = 9.0, 5.5, 2.5
    base = float(rng.uniform(0.0, 4 * slot))
    for i in range(4):
        u = unit(i * np.pi / 2)
        lat_in = right_of(-u)  # the incoming lane lies to the right of its travel direction (-u)
        p_far, p_in = arm * u + (w / 2) * lat_in, h * u + (w / 2) * lat_in
        net.add_lane(f"o{i}", f"i{i}", straight(p_far, p_in, w, limit, (DASHED, SOLID)))
        lat_out = right_of(u)
        net.add_lane(
            f"x{i}",
            f"e{i}",
            straight(h * u + (w / 2) * lat_out, arm * u + (w / 2) * lat_out, w, limit, (DASHED, SOLID)),
        )
    for i in range(4):
        u_i = unit(i * np.pi / 2)
        start = h * u_i + (w / 2) * right_of(-u_i)
        light_edges = []
        for j in range(4):
            if j == i:
                continue
            u_j = unit(j * np.pi / 2)
            end = h * u_j + (w / 2) * right_of(u_j)
            if (j - i) % 4 == 2:  # straight across
                lane = straight(start, end, w, limit, (NO_LINE, NO_LINE))
            else:
                d_in = -u_i
                right_turn = (
                    d_in[0] * u_j[1] - d_in[1] * u_j[0] > 0
                )  # y-down: heading angle grows = clockwise on screen = right
                side = right_of(d_in) if right_turn else -right_of(d_in)
                radius = float(abs(np.dot(end - start, d_in)))
                lane = arc(
                    start + radius * side,
                    radius,
                    start,
                    end,
                    right_turn,
                    w,
                    8.0 if right_turn else 9.0,
                    (NO_LINE, NO_LINE),
                )
            net.add_lane(f"i{i}", f"x{j}", lane)
            edges[(f"i{i}", f"x{j}")] = EdgeInfo(connector=True, drivable=False)
            light_edges.append((f"i{i}", f"x{j}"))
        lights.append(
            LightSpec(
                f"light{i}",
                edges=tuple(light_edges),
                cycle_s=4 * slot,
                offset_s=base + i * slot,
                green_s=green,
                yellow_s=yellow,
            )
        )
    ego_arm = int(rng.integers(0, 4))
    movement = str(rng.choice(["left", "straight", "right"]))
    exits = {}
    for j in range(4):
        if j == ego_arm:
            continue
        lane = net.get_lane((f"i{ego_arm}", f"x{j}", 0))
        if (j - ego_arm) % 4 == 2:
            exits["straight"] = j
        else:
            turning_right = getattr(lane, "direction", 1) > 0
            exits["right" if turning_right else "left"] = j
    dest = exits[movement]
    speed = float(rng.uniform(7.0, 12.0))
    approach = net.get_lane((f"o{ego_arm}", f"i{ego_arm}", 0))
    s = float(np.clip(approach.length - speed * (t0_s + rng.uniform(-1.5, 2.0)), 5.0, approach.length - 3.0))
    d = _DENSITY[difficulty]
    traffic = []
    for i in range(4):
        lanes = [(f"o{i}", f"i{i}", 0)]
        for v in _stream(
            rng,
            lanes,
            s_range_m=(5.0, arm - h - 8.0),
            gap_range_m=(14.0, 30.0),
            speed_range_mps=(3.0, 10.0),
            density=d,
            destination=None,
            lane_change=False,
            avoid=((f"o{ego_arm}", f"i{ego_arm}", 0), s),
        ):
            dest_j = int(rng.choice([j for j in range(4) if j != i]))
            traffic.append(
                VehicleSpec(
                    v.lane,
                    s_m=v.s_m,
                    speed_mps=v.speed_mps,
                    target_speed_mps=limit,
                    destination=f"e{dest_j}",
                    lane_change=False,
                    length_m=v.length_m,
                    width_m=v.width_m,
                )
            )
        for k in range(6):
            dest_j = int(rng.choice([j for j in range(4) if j != i]))
            traffic.append(
                VehicleSpec(
                    lanes[0],
                    s_m=2.0,
                    speed_mps=9.0,
                    target_speed_mps=limit,
                    destination=f"e{dest_j}",
                    lane_change=False,
                    spawn_time_s=float(3.0 + k * rng.uniform(3.0, 6.0) / d),
                )
            )
    expert = ExpertSpec(
        (f"o{ego_arm}", f"i{ego_arm}", 0),
        s_m=s,
        speed_mps=speed,
        target_speed_mps=limit,
        destination=f"e{dest}",
        runs_late_amber=bool(rng.random() < 0.35),
    )
    route = [(f"o{ego_arm}", f"i{ego_arm}"), (f"i{ego_arm}", f"x{dest}"), (f"x{dest}", f"e{dest}")]
    tags = (movement,) + (("late_amber_driver",) if expert.runs_late_amber else ())
    return WorldSpec(
        "signalized_intersection",
        difficulty=difficulty,
        network=net,
        edges=edges,
        expert=expert,
        vehicles=traffic,
        lights=lights,
        intersections=[rectangle(0.0, 0.0, h, h)],
        route_edges=route,
        tags=tags,
    )


def roundabout(rng, difficulty, t0_s):
    """A single-lane roundabout (radius 20 m), circulating counter-clockwise as seen from above."""
    net = RoadNetwork()
    radius, r_e, w, arm, limit = 20.0, 12.0, LANE_W, 140.0, 12.0
    t_c = float(np.sqrt((radius + r_e) ** 2 - (w / 2 + r_e) ** 2))
    edges: dict = {}
    ring_phase_in, ring_phase_out = {}, {}
    for k in range(4):
        u = unit(k * np.pi / 2)
        side_in = right_of(-u)
        c_e = t_c * u + (w / 2 + r_e) * side_in
        c_x = t_c * u - (w / 2 + r_e) * side_in
        tan_in, tan_out = t_c * u + (w / 2) * side_in, t_c * u - (w / 2) * side_in
        ring_in, ring_out = radius * c_e / np.linalg.norm(c_e), radius * c_x / np.linalg.norm(c_x)
        ring_phase_in[k], ring_phase_out[k] = ring_in, ring_out
        net.add_lane(f"o{k}", f"a{k}", straight(arm * u + (w / 2) * side_in, tan_in, w, limit, (DASHED, SOLID)))
        net.add_lane(f"a{k}", f"in{k}", arc(c_e, r_e, tan_in, ring_in, True, w, 9.0))
        net.add_lane(f"out{k}", f"b{k}", arc(c_x, r_e, ring_out, tan_out, True, w, 9.0))
        net.add_lane(f"b{k}", f"e{k}", straight(tan_out, arm * u - (w / 2) * side_in, w, limit, (DASHED, SOLID)))
        edges[(f"a{k}", f"in{k}")] = EdgeInfo(connector=True, drivable=False)
        edges[(f"out{k}", f"b{k}")] = EdgeInfo(connector=True, drivable=False)
    for k in range(4):
        prev = (k - 1) % 4  # counter-clockwise on screen = decreasing phase: next arm is k - 1
        net.add_lane(f"in{k}", f"out{prev}", arc([0, 0], radius, ring_phase_in[k], ring_phase_out[prev], False, w, 9.0))
        net.add_lane(
            f"out{prev}", f"in{prev}", arc([0, 0], radius, ring_phase_out[prev], ring_phase_in[prev], False, w, 9.0)
        )
        edges[(f"in{k}", f"out{prev}")] = EdgeInfo(connector=True, drivable=False)
        edges[(f"out{prev}", f"in{prev}")] = EdgeInfo(connector=True, drivable=False)
    ego_arm = int(rng.integers(0, 4))
    exit_rank = int(rng.integers(1, 4))  # 1: first exit (right), 2: straight on, 3: left
    dest = (ego_arm - exit_rank) % 4
    route, node = [(f"o{ego_arm}", f"a{ego_arm}"), (f"a{ego_arm}", f"in{ego_arm}")], ego_arm
    while True:
        nxt = (node - 1) % 4
        route.append((f"in{node}", f"out{nxt}"))
        if nxt == dest:
            break
        route.append((f"out{nxt}", f"in{nxt}"))
        node = nxt
    route += [(f"out{dest}", f"b{dest}"), (f"b{dest}", f"e{dest}")]
    speed = float(rng.uniform(7.0, 10.0))
    approach = net.get_lane((f"o{ego_arm}", f"a{ego_arm}", 0))
    s = float(np.clip(approach.length - speed * (t0_s + rng.uniform(-1.0, 2.0)), 5.0, approach.length - 2.0))
    d = _DENSITY[difficulty]
    traffic = []
    for k in range(4):
        for v in _stream(
            rng,
            [(f"o{k}", f"a{k}", 0)],
            s_range_m=(5.0, approach.length - 5.0),
            gap_range_m=(25.0, 50.0),
            speed_range_mps=(6.0, 9.0),
            density=d * 0.8,
            destination=None,
            lane_change=False,
            avoid=((f"o{ego_arm}", f"a{ego_arm}", 0), s),
        ):
            traffic.append(
                VehicleSpec(
                    v.lane,
                    s_m=v.s_m,
                    speed_mps=v.speed_mps,
                    target_speed_mps=9.0,
                    destination=f"e{(k - int(rng.integers(1, 4))) % 4}",
                    lane_change=False,
                    length_m=v.length_m,
                    width_m=v.width_m,
                )
            )
    names = {1: "first_exit", 2: "second_exit", 3: "third_exit"}
    expert = ExpertSpec(
        (f"o{ego_arm}", f"a{ego_arm}", 0), s_m=s, speed_mps=speed, target_speed_mps=limit, destination=f"e{dest}"
    )
    return WorldSpec(
        "roundabout",
        difficulty=difficulty,
        network=net,
        edges=edges,
        expert=expert,
        vehicles=traffic,
        intersections=[annulus_ring(radius - w / 2 - 0.5, t_c + 1.0)],
        route_edges=route,
        tags=(names[exit_rank],),
    )


FAMILIES: dict[str, Callable] = {
    "highway_cruise": highway_cruise,
    "stop_and_go": stop_and_go,
    "cut_in": cut_in,
    "blocked_lane": blocked_lane,
    "on_ramp_merge": on_ramp_merge,
    "curved_road": curved_road,
    "two_way_road": two_way_road,
    "signalized_intersection": signalized_intersection,
    "pedestrian_crossing": pedestrian_crossing,
    "roundabout": roundabout,
}
