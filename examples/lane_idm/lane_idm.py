"""An example third-party planner for evalkit, written the way a user would write one.

LaneIDMPlanner follows the lane the ego is in (and, at a junction, the successor that best matches the driving
command) at the speed the Intelligent Driver Model gives behind the nearest object on that path. It is privileged
(``requires_scene = True``): it reads the scene's map and the other objects' states at t = 0, which a sensor-based
planner would have to perceive. It ignores traffic lights, so expect TLC failures at signalised junctions.
"""

from __future__ import annotations

import numpy as np

from evalkit.core.scene import AGENT_T0_INDEX, Scene
from evalkit.core.types import Trajectory

HORIZON_S = 4.0
DT_S = 0.5
SEARCH_M = 80.0
PATH_HALF_WIDTH_M = 1.6


class LaneIDMPlanner:
    """Any class with ``name()`` and ``compute_trajectory(agent_input, scene)`` is an evalkit agent."""

    requires_scene = True

    def __init__(
        self, headway_s: float = 1.5, min_gap_m: float = 2.0, accel_mps2: float = 1.5, decel_mps2: float = 3.0
    ):
        self.headway_s, self.min_gap_m = float(headway_s), float(min_gap_m)
        self.accel_mps2, self.decel_mps2 = float(accel_mps2), float(decel_mps2)

    def name(self) -> str:
        return "lane-idm"

    def compute_trajectory(self, agent_input, scene: Scene | None = None) -> Trajectory:
        if scene is None:
            raise ValueError("lane-idm reads the map: it needs the scene (requires_scene = True)")
        x0, y0, h0 = scene.ego.current_pose
        path = self._path(scene, np.array([x0, y0]), h0, agent_input.current.driving_command)
        s_path = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(path, axis=0), axis=1))])
        limit = self._speed_limit(scene, np.array([x0, y0]))
        gap, lead_speed = self._leader(scene, path, s_path)
        v = float(np.hypot(*agent_input.current.velocity))
        s, poses = 0.0, []
        for _ in range(int(HORIZON_S / DT_S)):
            for _ in range(5):  # integrate at 0.1 s
                dv = v - lead_speed
                desired = self.min_gap_m + max(
                    0.0, v * self.headway_s + v * dv / (2 * np.sqrt(self.accel_mps2 * self.decel_mps2))
                )
                acc = self.accel_mps2 * (1 - (v / max(limit, 0.1)) ** 4 - (desired / max(gap, 0.1)) ** 2)
                acc = float(np.clip(acc, -self.decel_mps2 * 2, self.accel_mps2))
                v = max(0.0, v + acc * 0.1)
                s += v * 0.1
                gap += (lead_speed - v) * 0.1
            poses.append(self._pose_at(path, s_path, s))
        world = np.array(poses)
        c, si = np.cos(h0), np.sin(h0)  # world -> ego frame of the current pose
        dx, dy = world[:, 0] - x0, world[:, 1] - y0
        local = np.column_stack([c * dx + si * dy, -si * dx + c * dy, np.unwrap(world[:, 2]) - h0])
        return Trajectory(local)

    @staticmethod
    def _lane_at(scene: Scene, xy: np.ndarray, heading: float):
        best, best_cost = None, np.inf
        for lane in scene.map.lanes:
            d = np.linalg.norm(lane.centerline - xy, axis=1)
            i = int(np.argmin(d))
            seg = lane.centerline[min(i + 1, len(d) - 1)] - lane.centerline[max(i - 1, 0)]
            misalign = abs(np.angle(np.exp(1j * (np.arctan2(seg[1], seg[0]) - heading))))
            cost = d[i] + 5.0 * misalign
            if cost < best_cost:
                best, best_cost = lane, cost
        return best

    def _path(self, scene: Scene, xy: np.ndarray, heading: float, command: np.ndarray) -> np.ndarray:
        lanes = {lane.id: lane for lane in scene.map.lanes}
        lane = self._lane_at(scene, xy, heading)
        i = int(np.argmin(np.linalg.norm(lane.centerline - xy, axis=1)))
        points, length = [xy[None], lane.centerline[i + 1 :]], 0.0
        turn = {0: 1.0, 2: -1.0}.get(int(np.argmax(command)), 0.0)  # left, straight, right, unknown
        while length < SEARCH_M and lane.successors:
            options = [lanes[s] for s in lane.successors if s in lanes]
            if not options:
                break
            lane = max(
                options,
                key=lambda ln: turn * _turning(ln.centerline) - 0.1 * abs(_turning(ln.centerline)) * (turn == 0),
            )
            points.append(lane.centerline[1:])
            length += float(np.sum(np.linalg.norm(np.diff(lane.centerline, axis=0), axis=1)))
        path = np.concatenate([p for p in points if len(p)])
        keep = np.concatenate([[True], np.linalg.norm(np.diff(path, axis=0), axis=1) > 1e-3])
        return (
            path[keep] if keep.sum() >= 2 else np.vstack([xy, xy + 1e-3 * np.array([np.cos(heading), np.sin(heading)])])
        )

    @staticmethod
    def _speed_limit(scene: Scene, xy: np.ndarray) -> float:
        lane = min(scene.map.lanes, key=lambda ln: np.min(np.linalg.norm(ln.centerline - xy, axis=1)))
        return float(lane.speed_limit_mps)

    @staticmethod
    def _leader(scene: Scene, path: np.ndarray, s_path: np.ndarray) -> tuple[float, float]:
        """Distance [m] along the path to the nearest object on it (minus half lengths) and its speed [m/s]."""
        tracks, t0 = scene.agents, AGENT_T0_INDEX
        gap, speed = 1e3, 30.0
        for k in range(tracks.num_agents):
            if not tracks.valid[k, t0]:
                continue
            p = np.array([tracks.x[k, t0], tracks.y[k, t0]])
            d = np.linalg.norm(path - p, axis=1)
            i = int(np.argmin(d))
            if d[i] < PATH_HALF_WIDTH_M + tracks.width_m[k] / 2 and 0.0 < s_path[i] < gap:
                gap = s_path[i] - tracks.length_m[k] / 2 - 2.5  # 2.5 m: rear axle to the front bumper
                speed = float(tracks.speed[k, t0])
        return max(gap, 0.1), speed

    @staticmethod
    def _pose_at(path: np.ndarray, s_path: np.ndarray, s: float) -> np.ndarray:
        s = min(s, s_path[-1])
        i = int(np.clip(np.searchsorted(s_path, s) - 1, 0, len(path) - 2))
        f = (s - s_path[i]) / max(s_path[i + 1] - s_path[i], 1e-9)
        xy = path[i] + f * (path[i + 1] - path[i])
        d = path[i + 1] - path[i]
        return np.array([xy[0], xy[1], np.arctan2(d[1], d[0])])


def _turning(centerline: np.ndarray) -> float:
    """Signed heading change along a centreline [rad]: > 0 turns left."""
    d = np.diff(centerline, axis=0)
    h = np.unwrap(np.arctan2(d[:, 1], d[:, 0]))
    return float(h[-1] - h[0])
