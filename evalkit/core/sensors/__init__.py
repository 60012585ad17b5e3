"""Multiview pinhole cameras on the ego, rendered by ray casting (RGB, per-pixel 3-D points, validity)."""

from evalkit.core.sensors.camera import CameraRig, MultiViewFrame, render_scene_frame

__all__ = ["CameraRig", "MultiViewFrame", "render_scene_frame"]
