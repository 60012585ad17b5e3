"""Hand-built scenes for tests: a straight road along +x (world frame) with optional connector and agents."""

from __future__ import annotations

import numpy as np

from evalkit.core.scene import (
    AGENT_NUM_SAMPLES,
    AGENT_T0_INDEX,
    LIGHT_NUM_SAMPLES,
    AgentTracks,
    EgoLog,
    Lane,
    MapPolygon,
    PolygonKind,
    Scene,
    SceneIdentity,
    SceneMap,
    SceneRole,
    TrafficLight,
    agent_times_s,
)
from evalkit.core.types import AgentType, DrivingCommand, TrafficLightState


def corridor_map(connector_at=None) -> SceneMap:
    """Lane 'a' from x = -100 to 300 m at y = 0 (width 4 m, 15 m/s); with ``connector_at`` = (x0, x1) the road is
    split into lane 'a' [-100, x0], connector 'c' [x0, x1] inside an intersection, lane 'b' [x1, 300]."""
    if connector_at is None:
        lanes = (Lane("a", np.array([[-100.0, 0.0], [300.0, 0.0]]), 4.0, 15.0, False, "rb_a"),)
        polys = (
            MapPolygon(
                "rb_a", PolygonKind.ROADBLOCK, np.array([[-100.0, -2.0], [300.0, -2.0], [300.0, 2.0], [-100.0, 2.0]])
            ),
        )
        return SceneMap(lanes, polys, ("a",))
    x0, x1 = connector_at
    lanes = (
        Lane("a", np.array([[-100.0, 0.0], [x0, 0.0]]), 4.0, 15.0, False, "rb_a", successors=("c",)),
        Lane("c", np.array([[x0, 0.0], [x1, 0.0]]), 4.0, 15.0, True, "rbc", successors=("b",), predecessors=("a",)),
        Lane("b", np.array([[x1, 0.0], [300.0, 0.0]]), 4.0, 15.0, False, "rb_b", predecessors=("c",)),
    )
    polys = (
        MapPolygon("rb_a", PolygonKind.ROADBLOCK, np.array([[-100.0, -2.0], [x0, -2.0], [x0, 2.0], [-100.0, 2.0]])),
        MapPolygon("int", PolygonKind.INTERSECTION, np.array([[x0, -10.0], [x1, -10.0], [x1, 10.0], [x0, 10.0]])),
        MapPolygon("rb_b", PolygonKind.ROADBLOCK, np.array([[x1, -2.0], [300.0, -2.0], [300.0, 2.0], [x1, 2.0]])),
    )
    return SceneMap(lanes, polys, ("a", "c", "b"))


def constant_speed_track(x0: float, speed: float, y: float = 0.0, heading: float = 0.0):
    """(x, y, heading, speed) arrays (56,) of a box moving along ``heading`` at constant speed; x0 at t = 0."""
    t = agent_times_s()
    d = np.array([np.cos(heading), np.sin(heading)])
    return x0 + d[0] * speed * t, y + d[1] * speed * t, np.full_like(t, heading), np.full_like(t, speed)


def agents_from(tracks: list[tuple[str, AgentType, float, float, tuple]]) -> AgentTracks:
    """``tracks``: (id, type, length, width, (x, y, heading, speed))."""
    if not tracks:
        return AgentTracks.empty()
    arr = np.array([t[4] for t in tracks], dtype=np.float64)
    return AgentTracks(
        ids=tuple(t[0] for t in tracks),
        types=tuple(t[1] for t in tracks),
        length_m=np.array([t[2] for t in tracks], float),
        width_m=np.array([t[3] for t in tracks], float),
        x=arr[:, 0].copy(),
        y=arr[:, 1].copy(),
        heading=arr[:, 2].copy(),
        speed=arr[:, 3].copy(),
        valid=np.ones((len(tracks), AGENT_NUM_SAMPLES), bool),
    )


def ego_log(speed: float = 10.0, x0: float = 0.0) -> EgoLog:
    t = np.arange(-15, 1) * 0.1
    hist = np.column_stack([x0 + speed * t, np.zeros(16), np.zeros(16)])
    fut = np.column_stack([speed * 0.5 * np.arange(1, 9), np.zeros(8), np.zeros(8)])
    return EgoLog(
        hist, np.column_stack([np.full(16, speed), np.zeros(16)]), np.zeros((16, 2)), fut, DrivingCommand.STRAIGHT
    )


def make_scene(
    token="0123456789abcdef", scene_map=None, agents=None, lights=(), ego=None, role=SceneRole.SINGLE
) -> Scene:
    ident = SceneIdentity(token, "test-log", 4_000_000, "test", "easy", "test", role, previous_token=None)
    return Scene(
        ident,
        scene_map or corridor_map(),
        tuple(lights),
        agents or AgentTracks.empty(),
        ego or ego_log(),
        {"note": "hand-built"},
    )


def red_light(lane_ids=("c",), state=TrafficLightState.RED) -> TrafficLight:
    return TrafficLight("L0", tuple(lane_ids), np.full(LIGHT_NUM_SAMPLES, int(state), dtype=np.int8))


T0 = AGENT_T0_INDEX


# --- scoring helpers ------------------------------------------------------------------------------
def line_states(x0: float, speed: float, y: float = 0.0, heading: float = 0.0, accel: float = 0.0, steps: int = 41):
    """(41, 11) rear-axle states moving straight along ``heading`` from (x0, y): speed + accel * t."""
    from evalkit.core.types import StateIndex as S

    t = np.arange(steps) * 0.1
    v = np.maximum(speed + accel * t, 0.0)
    dist = np.concatenate([[0.0], np.cumsum(v[:-1] * 0.1)])
    out = np.zeros((steps, 11))
    out[:, S.X] = x0 + np.cos(heading) * dist
    out[:, S.Y] = y + np.sin(heading) * dist
    out[:, S.HEADING] = heading
    out[:, S.VELOCITY_X] = v
    out[:, S.ACCELERATION_X] = np.where(v > 0, accel, 0.0)
    return out


def observe(scene, states=None):
    """The scorer's observation of a hand-built scene under log replay (agents as logged from t = 0)."""
    from evalkit.core.traffic import TrafficInput, log_replay
    from evalkit.metrics.context import observation_from_traffic

    if states is None:
        states = line_states(0.0, 0.0)
    frames = log_replay(TrafficInput.from_scene(scene), states)
    return observation_from_traffic(frames, scene.traffic_lights, scene.map)


def score(scene, states, history=None):
    """ProposalScore of one (41, 11) rollout on a hand-built scene (log replay, layers from the rollout start)."""
    from evalkit.metrics.context import map_layers
    from evalkit.metrics.epdms import score_proposals

    layers = map_layers(scene.map, states[0, :3])
    return score_proposals(states[None], layers, observe(scene, states), history)[0]


def two_lane_map() -> SceneMap:
    """Two parallel lanes along +x: 'r' at y = 0 (on route) and 'l' at y = 4 (same direction, not on route)."""
    lanes = (
        Lane("r", np.array([[-100.0, 0.0], [300.0, 0.0]]), 4.0, 15.0, False, "rb", left_neighbor="l"),
        Lane("l", np.array([[-100.0, 4.0], [300.0, 4.0]]), 4.0, 15.0, False, "rb", right_neighbor="r"),
    )
    polys = (
        MapPolygon("rb", PolygonKind.ROADBLOCK, np.array([[-100.0, -2.0], [300.0, -2.0], [300.0, 6.0], [-100.0, 6.0]])),
    )
    return SceneMap(lanes, polys, ("r",))


def make_runs(tmp_path, agents, split="navhard-mini", **config) -> dict:
    """A finished run of each agent on ``split`` (in the tests' private cache), by agent name."""
    from evalkit.config import RunConfig
    from evalkit.run.runner import run

    out = {}
    for agent in agents:
        out[agent] = tmp_path / agent
        run(RunConfig(agent=agent, split=split, **config), out[agent])
    return out
