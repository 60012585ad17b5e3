"""``python commonroad_side.py DIR`` in a venv with ``commonroad-io``: every CommonRoad input of ``DIR/inputs.json``
read with commonroad-io's own reader, written to ``DIR/commonroad.json`` in the canonical form (standard library and
commonroad-io only). An input commonroad-io refuses is written as ``{"refused": reason}``."""

import json
import sys
from pathlib import Path

from commonroad.common.file_reader import CommonRoadFileReader


def _xy(points) -> list:
    return [[float(p[0]), float(p[1])] for p in points]


def _value(member) -> str:
    return str(getattr(member, "value", member))


def _states(obstacle) -> list:
    states = [obstacle.initial_state]
    prediction = getattr(obstacle, "prediction", None)
    if prediction is not None and getattr(prediction, "trajectory", None) is not None:
        states += list(prediction.trajectory.state_list)
    out = []
    for s in states:
        speed = getattr(s, "velocity", None)
        out.append(
            [
                float(s.time_step),
                float(s.position[0]),
                float(s.position[1]),
                float(s.orientation),
                None if speed is None else float(speed),
            ]
        )
    return sorted(out, key=lambda row: row[0])


def _size(shape) -> list:
    if hasattr(shape, "length"):
        return [float(shape.length), float(shape.width)]
    if hasattr(shape, "radius"):
        return [2 * float(shape.radius)] * 2
    xy = shape.vertices
    extent = xy.max(axis=0) - xy.min(axis=0)
    return [float(extent.max()), float(extent.min())]


def _adjacent(lanelet, side: str):
    ref = getattr(lanelet, f"adj_{side}")
    if ref is None:
        return None
    return [str(ref), "same" if getattr(lanelet, f"adj_{side}_same_direction") else "opposite"]


def _incoming_parts(incoming):
    lanelets = getattr(incoming, "incoming_lanelets", None) or set()
    successors = []
    for name in (
        "successors_right",
        "successors_straight",
        "successors_left",
        "outgoing_right",
        "outgoing_straight",
        "outgoing_left",
    ):
        successors += [str(i) for i in sorted(getattr(incoming, name, None) or ())]
    return [sorted(str(i) for i in lanelets), sorted(successors)]


def _cycle(light) -> dict:
    cycle = getattr(light, "traffic_light_cycle", None)
    elements = getattr(cycle, "cycle_elements", None) if cycle is not None else getattr(light, "cycle", [])
    offset = getattr(cycle, "time_offset", None) if cycle is not None else getattr(light, "time_offset", 0)
    return {"cycle": [[_value(e.state), int(e.duration)] for e in elements], "offset": int(offset or 0)}


def read(path: Path) -> dict:
    try:
        scenario, _ = CommonRoadFileReader(str(path)).open()
    except Exception as exc:  # noqa: BLE001 - any refusal is reported, the comparison says what it means
        return {"refused": f"{type(exc).__name__}: {exc}"}
    network = scenario.lanelet_network
    lanelets = {
        str(ll.lanelet_id): {
            "left": _xy(ll.left_vertices),
            "right": _xy(ll.right_vertices),
            "types": sorted(_value(t) for t in (ll.lanelet_type or ())),
            "successors": [str(i) for i in ll.successor],
            "predecessors": [str(i) for i in ll.predecessor],
            "adjacent_left": _adjacent(ll, "left"),
            "adjacent_right": _adjacent(ll, "right"),
        }
        for ll in network.lanelets
    }
    obstacles = {}
    for role, group in (("dynamic", scenario.dynamic_obstacles), ("static", scenario.static_obstacles)):
        for ob in group:
            obstacles[str(ob.obstacle_id)] = {
                "role": role,
                "type": _value(ob.obstacle_type),
                "size": _size(ob.obstacle_shape),
                "states": _states(ob),
            }
    lights = {str(light.traffic_light_id): _cycle(light) for light in network.traffic_lights}
    intersections = {
        str(i.intersection_id): sorted(_incoming_parts(inc) for inc in i.incomings) for i in network.intersections
    }
    return {
        "dt_s": float(scenario.dt),
        "lanelets": lanelets,
        "obstacles": obstacles,
        "lights": lights,
        "intersections": intersections,
    }


if __name__ == "__main__":
    out = Path(sys.argv[1])
    inputs = json.loads((out / "inputs.json").read_text())["commonroad"]
    (out / "commonroad.json").write_text(json.dumps({name: read(Path(p)) for name, p in inputs.items()}))
