"""The planner helper API on a hand-built scene: an approach lane into a junction connector with a red light, a car
waiting at the line, and a parked car in the other lane (which is not the lead)."""

import numpy as np
import pytest

from evalkit.agents.planning import PATH_HALF_WIDTH_M, ego_lane, lead_vehicle, light_ahead, route_ahead
from evalkit.core import constants as C
from evalkit.core.scene import Lane, MapPolygon, PolygonKind, TrafficLight
from evalkit.core.types import AgentType, TrafficLightState
from evalkit.metrics.api import build_scene, object_tracks


def _scene(car_y=0.0, light_states=TrafficLightState.RED, ego_x=0.0):
    lanes = [
        Lane(
            "approach",
            np.array([[-50.0, 0.0], [20.0, 0.0]]),
            width_m=3.5,
            speed_limit_mps=13.9,
            is_connector=False,
            roadblock_id="rb",
            successors=("through",),
        ),
        Lane(
            "through",
            np.array([[20.0, 0.0], [45.0, 0.0]]),
            width_m=3.5,
            speed_limit_mps=13.9,
            is_connector=True,
            roadblock_id="junction",
            predecessors=("approach",),
        ),
        Lane(
            "other",
            np.array([[-50.0, 3.5], [20.0, 3.5]]),
            width_m=3.5,
            speed_limit_mps=13.9,
            is_connector=False,
            roadblock_id="rb",
        ),
    ]
    polygons = [
        MapPolygon("rb", PolygonKind.ROADBLOCK, np.array([[-50.0, -1.75], [20.0, -1.75], [20.0, 5.25], [-50.0, 5.25]])),
        MapPolygon(
            "junction", PolygonKind.INTERSECTION, np.array([[20.0, -8.0], [45.0, -8.0], [45.0, 8.0], [20.0, 8.0]])
        ),
    ]
    light = TrafficLight("light", ("through",), np.full(12, light_states, dtype=np.int8))
    cars = object_tracks(
        ["lead", "parked"],
        [AgentType.VEHICLE, AgentType.VEHICLE],
        [4.5, 4.0],
        [2.0, 2.0],
        x=np.array([np.full(41, 16.0), np.full(41, 8.0)]),
        y=np.array([np.full(41, car_y), np.full(41, 3.5)]),
        heading=np.zeros((2, 41)),
        speed=np.array([np.full(41, 1.5), np.zeros(41)]),
    )
    return build_scene(
        lanes=lanes,
        polygons=polygons,
        route_lane_ids=["approach", "through"],
        ego_pose=[ego_x, 0.0, 0.0],
        ego_velocity=[8.0, 0.0],
        objects=cars,
        traffic_lights=[light],
    )


def test_the_ego_lane_and_the_route_ahead():
    scene = _scene()
    assert ego_lane(scene).id == "approach"
    path = route_ahead(scene)
    assert [lane.id for lane in path.lanes] == ["approach", "through"]
    assert path.ego_s_m == pytest.approx(50.0)  # the approach lane starts 50 m behind the ego
    assert path.pose_at(10.0) == pytest.approx([10.0, 0.0, 0.0])
    assert path.pose_at(1e3)[0] == pytest.approx(45.0)  # clamped to the path's end


def test_the_lead_vehicle_is_the_car_on_the_path_not_the_one_beside_it():
    lead = lead_vehicle(_scene())
    # 16 m ahead (box centre) - 2.25 m (its half length) - the ego's rear axle to front bumper (1.461 + 2.588 m)
    assert lead.object_id == "lead" and lead.speed_mps == 1.5
    assert lead.gap_m == pytest.approx(16.0 - 2.25 - (C.EGO_REAR_AXLE_TO_CENTER_M + C.EGO_LENGTH_M / 2))
    # moved off the path (beyond the corridor plus half its width), the lead is gone: the parked car never counts
    assert lead_vehicle(_scene(car_y=-(PATH_HALF_WIDTH_M + 1.0 + 0.1))) is None
    assert lead_vehicle(_scene(), max_distance_m=10.0) is None


def test_the_light_ahead_and_its_state():
    light = light_ahead(_scene())
    assert (light.light_id, light.lane_id, light.state) == ("light", "through", TrafficLightState.RED)
    assert light.distance_m == pytest.approx(20.0)  # the connector starts 20 m ahead of the rear axle
    assert light_ahead(_scene(light_states=TrafficLightState.GREEN)).state is TrafficLightState.GREEN
    assert light_ahead(_scene(ego_x=30.0)).distance_m == 0.0  # already on the governed connector
