import numpy as np
import pytest

from evalkit.core.sensors.camera import MAX_DEPTH_M, CameraRig, default_engine, render_scene_frame
from evalkit.core.sensors.world import ground_texture
from evalkit.core.types import AgentType
from tests.helpers import agents_from, constant_speed_track, make_scene, two_lane_map

ENGINES = ["numpy"] + (["embree"] if default_engine() == "embree" else [])


def scene_with(x, y, kind=AgentType.VEHICLE):
    return make_scene(
        scene_map=two_lane_map(), agents=agents_from([("obj", kind, 4.5, 2.0, constant_speed_track(x, 0.0, y=y))])
    )


@pytest.mark.parametrize("engine", ENGINES)
def test_shapes_and_validity(engine):
    rig = CameraRig()
    frame = render_scene_frame(make_scene(scene_map=two_lane_map()), rig, engine=engine)
    assert frame.rgb.shape == (4, 32, 64, 3) and frame.rgb.dtype == np.uint8
    assert frame.points.shape == (4, 32, 64, 3) and frame.valid.shape == (4, 32, 64)
    assert 0.3 < frame.valid.mean() < 0.9  # the ground below the horizon, not the sky
    assert np.all(frame.depth[frame.valid] <= MAX_DEPTH_M)
    assert np.allclose(frame.points[frame.valid][:, 2], 0.0, atol=1e-4)  # only ground here: z = 0 in the ego frame


@pytest.mark.parametrize("engine", ENGINES)
def test_an_object_on_the_left_is_seen_by_the_left_camera_at_its_true_position(engine):
    # world frame, ego at the origin facing +x: a car 8 m to the left (y = +8) must show in camera 1 (yaw +90 deg)
    frame = render_scene_frame(scene_with(1.0, 8.0), engine=engine)
    obj = frame.valid & (frame.points[..., 2] > 0.2)  # pixels above the ground: the car
    assert obj[1].sum() > 20 and obj[3].sum() == 0
    pts = frame.points[1][obj[1]]
    assert np.all(np.abs(pts[:, 1] - 8.0) <= 1.0 + 1e-4)  # on the car's near side, 7 ... 9 m to the left
    assert np.all(pts[:, 2] <= 1.6 + 1e-4)


def test_engines_agree():
    if "embree" not in ENGINES:
        pytest.skip("embreex is not installed here")
    scene = make_scene(
        scene_map=two_lane_map(),
        agents=agents_from(
            [
                ("a", AgentType.VEHICLE, 4.5, 2.0, constant_speed_track(12.0, 5.0, y=4.0)),
                ("b", AgentType.PEDESTRIAN, 0.7, 0.7, constant_speed_track(-6.0, 1.0, y=-3.0, heading=1.0)),
                ("c", AgentType.TRAFFIC_CONE, 0.5, 0.5, constant_speed_track(5.0, 0.0, y=-1.5)),
            ]
        ),
    )
    tex = ground_texture(scene)
    a = render_scene_frame(scene, texture=tex, engine="embree")
    b = render_scene_frame(scene, texture=tex, engine="numpy")
    assert np.mean(a.valid == b.valid) > 0.999
    both = a.valid & b.valid
    assert np.mean(np.all(np.abs(a.points[both] - b.points[both]) < 1e-4, axis=-1)) > 0.999
    assert np.mean(np.all(a.rgb == b.rgb, axis=-1)) > 0.999


def test_rendering_is_deterministic_and_follows_the_ego_pose():
    scene = scene_with(15.0, 0.0)
    a = render_scene_frame(scene)
    b = render_scene_frame(scene)
    assert np.array_equal(a.rgb, b.rgb) and np.array_equal(a.points, b.points)
    # the car 15 m ahead is straight ahead in the front camera ...
    car = a.valid[0] & (a.points[0][..., 2] > 0.2)
    assert car.any() and np.abs(a.points[0][car][:, 1]).max() < 1.2
    # ... and behind once the ego is turned around (heading pi), in the back camera
    turned = render_scene_frame(scene, ego_pose=np.array([0.0, 0.0, np.pi]))
    back = turned.valid[2] & (turned.points[2][..., 2] > 0.2)
    assert back.any() and not (turned.valid[0] & (turned.points[0][..., 2] > 0.2)).any()


def test_the_ground_texture_is_the_per_point_rasterisation_it_replaced():
    """The texture fills road polygons by scanlines; the pixels must be those of the point-by-point test it replaced
    (frames feed GeoWAM, so one pixel's difference would move its plans)."""
    from evalkit.core.geometry import points_in_polygon
    from evalkit.core.scene import PolygonKind
    from evalkit.core.sensors import world
    from tests.helpers import corridor_map

    for scene_map in (two_lane_map(), corridor_map()):
        scene = make_scene(scene_map=scene_map)
        n = int(2 * world.TEXTURE_HALF_EXTENT_M / world.TEXTURE_RESOLUTION_M)
        origin = scene.ego.current_pose[:2] - world.TEXTURE_HALF_EXTENT_M
        cells = (np.arange(n) + 0.5) * world.TEXTURE_RESOLUTION_M
        gx, gy = np.meshgrid(origin[0] + cells, origin[1] + cells)
        pts = np.column_stack([gx.ravel(), gy.ravel()])
        road = np.zeros(len(pts), bool)
        for pg in scene.map.polygons:
            if pg.kind in (PolygonKind.ROADBLOCK, PolygonKind.INTERSECTION, PolygonKind.CARPARK):
                near = np.all((pts >= pg.ring.min(axis=0)) & (pts <= pg.ring.max(axis=0)), axis=1)
                road[near] |= points_in_polygon(pts[near], pg.ring)
        texture = ground_texture(scene).rgb.reshape(-1, 3)
        assert road.any() and not road.all()
        # road pixels are grey (R == G == B) unless a lane marking (white) is stamped on them; grass is green
        grey = (texture[:, 0] == texture[:, 1]) & (texture[:, 1] == texture[:, 2])
        assert np.array_equal(grey, road | np.all(texture == 235, axis=1))
