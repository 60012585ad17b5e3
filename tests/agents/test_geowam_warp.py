"""The torch ego-motion warp GeoWAM's forecast corrects, against the geometry table's numpy baseline and by hand."""

import numpy as np
import pytest

torch = pytest.importorskip("torch")

from evalkit.agents.geowam.warp import ego_warp  # noqa: E402
from evalkit.core.sensors.camera import CameraRig  # noqa: E402
from evalkit.metrics.geometry_forecast import ego_warp_baseline  # noqa: E402


def _rig():
    rig = CameraRig()
    rots, origins = rig.extrinsics()
    return rig, torch.from_numpy(rots), torch.from_numpy(origins)


def test_the_torch_warp_equals_the_numpy_baseline_pixel_for_pixel():
    rig, rots, origins = _rig()
    rng = np.random.default_rng(3)
    points = np.stack(
        [rng.uniform(-30, 30, (4, 32, 64)), rng.uniform(-30, 30, (4, 32, 64)), rng.uniform(-0.5, 3, (4, 32, 64))], -1
    )
    poses = np.array([[2.0 * k, 0.3 * k, 0.05 * k] for k in range(1, 9)])  # forward, drifting left, turning left
    ref, covered = ego_warp_baseline(points, poses, rots.numpy(), origins.numpy(), rig.focal_px())
    out, cov = ego_warp(torch.from_numpy(points)[None], torch.from_numpy(poses)[None], rots, origins, rig.focal_px())
    assert np.array_equal(cov[0].numpy(), covered) and 0.1 < covered.mean() < 0.9
    assert np.array_equal(out[0].numpy(), ref)
    # batched: every sample is warped by its own poses
    two, _ = ego_warp(
        torch.from_numpy(np.stack([points, points])),
        torch.from_numpy(np.stack([poses, 0 * poses])),
        rots,
        origins,
        rig.focal_px(),
    )
    assert np.array_equal(two[0].numpy(), ref)
    assert not np.array_equal(two[1].numpy(), ref)


def test_a_point_ahead_comes_nearer_by_the_distance_driven_and_uncovered_pixels_keep_the_static_copy():
    rig, rots, origins = _rig()
    points = torch.zeros(1, 4, 32, 64, 3, dtype=torch.float64)
    points[..., 0] = -100.0  # every pixel far behind the ego: none reaches a front pixel
    points[0, 0, 20, 32] = torch.tensor([20.0, 0.0, 1.0], dtype=torch.float64)  # 20 m ahead, 1 m up
    poses = torch.tensor([[[5.0, 0.0, 0.0]]], dtype=torch.float64)  # 5 m straight on
    out, covered = ego_warp(points, poses, rots, origins, rig.focal_px())
    hit = torch.nonzero(covered[0, 0, 0])
    assert len(hit) >= 1
    assert torch.allclose(out[0, 0, 0][covered[0, 0, 0]][0], torch.tensor([15.0, 0.0, 1.0], dtype=torch.float64))
    # straight ahead (the centre column); 0.5 m below the camera at 13.5 m is 2.1 deg down, above the optical axis
    # pitched 8 deg down: above the image centre
    row, col = hit[0].tolist()
    assert len(hit) == 1 and col == 32 and row < 16
    assert torch.equal(out[0, 0, 0][~covered[0, 0, 0]], points[0, 0][~covered[0, 0, 0]])
