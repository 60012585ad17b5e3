"""Failure snapshots: a bird's-eye PNG of a scene at the first step where a multiplier metric (NC, DAC, DDC, TLC)
fails: the map, the objects at that step with the responsible one in red, the ego box (see-through) at that step,
and above them the plan, the simulated path, the human's path and a mark at the failing step; cropped to those,
with the metric, step and detail in the title. World frame, metres, x right, y up."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from evalkit.core import constants as C
from evalkit.core.geometry import box_corners
from evalkit.core.scene import PolygonKind, Scene
from evalkit.core.types import StateIndex as S
from evalkit.results.records import SceneRecord
from evalkit.viz.recording import replay

MARGIN_M = 6.0
MIN_HALF_VIEW_M = 12.0
FILL = {
    PolygonKind.ROADBLOCK: "#d9d9de",
    PolygonKind.INTERSECTION: "#e6dccb",
    PolygonKind.CARPARK: "#d3e0ec",
    PolygonKind.CROSSWALK: "#ffffff",
    PolygonKind.DRIVABLE_AREA: "#d9d9de",
}


def view_bounds(parts: list[np.ndarray], margin_m: float = MARGIN_M, min_half_m: float = MIN_HALF_VIEW_M):
    """A square window (lower-left, upper-right) around every point of ``parts`` (the rollout, the plan, the ego
    and the responsible object): cropped to the action, never smaller than ``2 min_half_m`` across."""
    pts = np.vstack([np.asarray(p, float).reshape(-1, 2) for p in parts])
    low, high = pts.min(axis=0) - margin_m, pts.max(axis=0) + margin_m
    centre, half = (low + high) / 2, max(float((high - low).max()) / 2, min_half_m)
    return centre - half, centre + half


def _human_path(scene: Scene, traffic: str) -> np.ndarray | None:
    """The logged human's simulated path (41, 2), None where the scene has no expert future."""
    from evalkit.metrics.api import human_rollout

    if scene.ego.future_poses is None:
        return None
    states, _ = human_rollout(scene, traffic)
    return states[:, :2]


def snapshot(path: Path | str, scene: Scene, record: SceneRecord, traffic: str = "reactive") -> Path | None:
    """Write the snapshot of ``record``'s first multiplier failure to ``path``; None when nothing failed."""
    failure = record.first_failure()
    if failure is None or record.plan is None:
        return None
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.patches import Polygon

    metric, step = failure
    states, frames, planned = replay(scene, record.plan, traffic)
    fig, ax = plt.subplots(figsize=(6, 6), dpi=100)
    for poly in scene.map.polygons:
        ax.add_patch(
            Polygon(poly.ring, closed=True, facecolor=FILL[poly.kind], edgecolor="#9a9aa5", linewidth=0.5, zorder=0)
        )
    for lane in scene.map.lanes:
        ax.plot(
            lane.centerline[:, 0],
            lane.centerline[:, 1],
            color="#b0b0b8" if lane.is_connector else "#8a8a95",
            linewidth=0.6,
            linestyle=":" if lane.is_connector else "-",
            zorder=1,
        )
    responsible, detail = record.evidence[metric].object_id, record.evidence[metric].detail
    corners = frames.corners()[:, step]
    for i, oid in enumerate(frames.ids):
        if frames.valid[i, step]:
            hit = oid == responsible
            ax.add_patch(
                Polygon(corners[i], closed=True, facecolor="#e03030" if hit else "#707078", alpha=0.9, zorder=3)
            )
            if hit:
                ax.annotate(oid, corners[i].mean(axis=0), color="#a00000", fontsize=8, zorder=5)
    s = states[step]
    off = C.EGO_REAR_AXLE_TO_CENTER_M
    ego = np.asarray(
        box_corners(
            np.array(s[S.X] + off * np.cos(s[S.HEADING])),
            np.array(s[S.Y] + off * np.sin(s[S.HEADING])),
            np.array(s[S.HEADING]),
            C.EGO_LENGTH_M,
            C.EGO_WIDTH_M,
        )
    ).reshape(4, 2)
    # the ego box is see-through and the paths are drawn above every box: they are what the snapshot is about
    ax.add_patch(
        Polygon(
            ego, closed=True, facecolor="#1f77ff", alpha=0.35, edgecolor="#1f5fcc", zorder=4, label="ego at the failure"
        )
    )
    human = _human_path(scene, traffic)
    if human is not None:
        ax.plot(human[:, 0], human[:, 1], color="#2ca02c", linewidth=1.2, zorder=6, label="human")
    ax.plot(states[:, S.X], states[:, S.Y], color="#ff8c00", linewidth=1.8, zorder=7, label="simulated")
    ax.plot(planned[:, 0], planned[:, 1], "o--", color="#00b4e6", markersize=3, linewidth=1, zorder=8, label="plan")
    ax.plot(
        [s[S.X]],
        [s[S.Y]],
        "X",
        color="#d00000",
        markersize=9,
        markeredgecolor="white",
        zorder=9,
        label=f"step {step} ({step * C.SIM_DT_S:.1f} s)",
    )
    hit = [corners[i] for i, oid in enumerate(frames.ids) if oid == responsible and frames.valid[i, step]]
    (x0, y0), (x1, y1) = view_bounds([states[:, :2], planned[:, :2], ego] + hit)
    ax.set_xlim(x0, x1)
    ax.set_ylim(y0, y1)
    ax.set_aspect("equal")
    ax.set_title(
        f"{metric.upper()} fails at step {step} ({step * C.SIM_DT_S:.1f} s)"
        + (f" with {responsible}" if responsible else "")
        + (f": {detail}" if detail else "")
        + f"\n{record.token} ({scene.identity.family}, {record.role})",
        fontsize=9,
    )
    ax.legend(loc="lower right", fontsize=7)
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    fig.tight_layout()
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    partial = path.with_name(path.stem + ".partial.png")
    fig.savefig(partial)
    plt.close(fig)
    partial.replace(path)
    return path
