import pytest

torch = pytest.importorskip("torch")

from evalkit.agents.geowam.losses import (
    distillation_loss,
    normal_loss,
    point_loss,
    pose_loss,
    rgb_loss,
    trajectory_loss,
)  # noqa: E402
from evalkit.agents.geowam.model import EGO_STATUS_DIM, GeoWAM, GeoWAMConfig  # noqa: E402


def _status(b=1):
    return torch.rand(b, EGO_STATUS_DIM)


@pytest.fixture(autouse=True)
def _fast_cpu():
    from evalkit.agents.geowam.model import flush_denormals

    with flush_denormals():
        yield


@pytest.fixture(scope="module")
def model():
    torch.manual_seed(0)
    return GeoWAM(GeoWAMConfig()).eval()


def test_shapes(model):
    out = model(torch.rand(2, 3, 4, 3, 32, 64), _status(2))
    assert out["trajectory"].shape == (2, 8, 3)
    assert out["relative_pose"].shape == (2, 2, 3)
    assert out["points"].shape == (2, 3, 4, 3, 32, 64) and out["conf"].shape == (2, 3, 4, 32, 64)
    assert out["future_points"].shape == (2, 8, 4, 3, 32, 64)
    assert len(out["future_tokens"]) == 3 and out["future_tokens"][0].shape == (2, 8, 4, 32, 64)
    assert torch.all(out["conf"] > 1.0)
    assert 0.9e6 < sum(p.numel() for p in model.parameters()) < 1.3e6  # M-64: about 1.1 M parameters


def test_history_features_ignore_future_frames(model):
    images = torch.rand(1, 3, 4, 3, 32, 64)
    perturbed = images.clone()
    perturbed[:, 2] = torch.rand_like(perturbed[:, 2])  # change only the newest frame
    with torch.no_grad():
        a, b = model.encoder(images), model.encoder(perturbed)
    for la, lb in zip(a, b):
        assert torch.allclose(la[:, :2], lb[:, :2], atol=1e-6)  # frames 0 and 1 cannot see frame 2
        assert not torch.allclose(la[:, 2], lb[:, 2])


def test_distillation_target_is_the_current_frame_feature_of_its_window(model):
    clip = torch.rand(1, 5, 4, 3, 32, 64)
    windows = torch.stack([clip[:, 0:3], clip[:, 1:4], clip[:, 2:5]], dim=1)  # (B, F=3, K, V, ...)
    targets = model.encode_targets(windows)
    with torch.no_grad():
        direct = model.encoder(clip[:, 2:5])
    assert torch.allclose(targets[-1][:, 2], direct[-1][:, -1, :, 2:], atol=1e-6)
    assert not targets[0].requires_grad


def test_stop_gradient_keeps_planning_out_of_the_world_model():
    torch.manual_seed(0)
    for stop, expect_grad in ((True, False), (False, True)):
        m = GeoWAM(GeoWAMConfig(stop_gradient=stop))
        out = m(torch.rand(1, 3, 4, 3, 32, 64), _status(), decode_points=False)
        out["trajectory"].sum().backward()
        grads = [p.grad for p in m.decoder.parameters()]
        has = any(g is not None and g.abs().sum() > 0 for g in grads)
        assert has == expect_grad


def test_no_future_geometry_variant_plans_from_history_only():
    m = GeoWAM(GeoWAMConfig(use_future_geometry=False))
    out = m(torch.rand(1, 3, 4, 3, 32, 64), _status())
    assert "future_tokens" not in out and out["trajectory"].shape == (1, 8, 3)


def test_image_space_variant_forecasts_rgb_instead_of_points():
    m = GeoWAM(GeoWAMConfig(future_target="rgb"))
    out = m(torch.rand(1, 3, 4, 3, 32, 64), _status())
    assert "future_points" not in out and out["future_rgb"].shape == (1, 8, 4, 3, 32, 64)
    assert float(out["future_rgb"].detach().min()) >= 0.0 and float(out["future_rgb"].detach().max()) <= 1.0
    img = torch.rand(1, 8, 4, 3, 32, 64)
    assert float(rgb_loss(img, img)) == 0.0 and float(rgb_loss(img, 1 - img)) > 0.1


def test_fewer_frames_and_views_and_no_ego_status():
    m = GeoWAM(GeoWAMConfig(history=1, views=1, use_ego_status=False))
    out = m(torch.rand(2, 1, 1, 3, 32, 64))
    assert out["trajectory"].shape == (2, 8, 3) and out["relative_pose"].shape == (2, 0, 3)
    assert out["future_points"].shape == (2, 8, 1, 3, 32, 64)


def test_the_ego_status_changes_the_plan_and_is_required_when_configured(model):
    images = torch.rand(1, 3, 4, 3, 32, 64)
    with torch.no_grad():
        slow = model(images, torch.zeros(1, EGO_STATUS_DIM), decode_points=False)["trajectory"]
        fast = model(images, torch.ones(1, EGO_STATUS_DIM), decode_points=False)["trajectory"]
    assert not torch.allclose(slow, fast)
    with pytest.raises(ValueError, match="ego_status None, expected"):
        model(images)
    with pytest.raises(ValueError, match=r"expected \(B, 3, 4, 3, 32, 64\)"):
        model(torch.rand(1, 2, 4, 3, 32, 64), _status())


def test_bad_variant_settings_name_the_field():
    with pytest.raises(ValueError, match="future_target"):
        GeoWAMConfig(future_target="video")
    with pytest.raises(ValueError, match="history"):
        GeoWAMConfig(history=4)


def _smooth_points(n=2, h=32, w=64):
    ys, xs = torch.meshgrid(torch.linspace(-1, 1, h), torch.linspace(-2, 2, w), indexing="ij")
    z = 0.1 * xs**2 + 0.05 * ys
    pts = torch.stack([xs, ys, z]).expand(n, -1, -1, -1).clone()
    return pts, torch.ones(n, h, w, dtype=torch.bool)


def test_each_loss_term_is_zero_on_a_perfect_prediction_and_positive_otherwise():
    target, mask = _smooth_points()
    sure = torch.full(mask.shape, 1.0 + 1e-12)  # c -> 1: log c -> 0
    perfect = point_loss(target.clone(), sure, target, mask)
    for name in ("reg", "conf", "normal"):
        assert abs(float(perfect[name])) < 1e-6, name
    noisy = target + 0.05 * torch.randn_like(target)
    bad = point_loss(noisy, sure, target, mask)
    for name in ("reg", "conf", "normal"):
        assert float(bad[name]) > 1e-3, name
    traj = torch.randn(2, 8, 3)
    assert float(trajectory_loss(traj, traj)) == 0.0 and float(trajectory_loss(traj + 0.1, traj)) > 0
    assert float(pose_loss(traj[:, :2], traj[:, :2])) == 0.0
    # a yaw error of 2 pi is no error
    shifted = traj.clone()
    shifted[..., 2] += 2 * torch.pi
    assert float(trajectory_loss(shifted, traj)) < 1e-5
    tokens = [torch.randn(1, 8, 4, 32, 64)]
    assert float(distillation_loss(tokens, [tokens[0].clone()])) < 1e-6
    assert float(distillation_loss(tokens, [torch.randn_like(tokens[0])])) > 0.5
    assert float(normal_loss(noisy, target, mask)) > 0


def test_too_few_valid_pixels_skip_the_point_loss():
    target, mask = _smooth_points()
    few = torch.zeros_like(mask)
    few[0, :5, :5] = True
    out = point_loss(target + 1.0, torch.full(mask.shape, 2.0), target, few)
    assert float(out["total"]) == 0.0


def test_an_untrained_forecast_is_the_ego_motion_warp_of_its_current_prediction(model):
    from evalkit.agents.geowam.model import FutureResidualHead

    images, status = torch.rand(1, 3, 4, 3, 32, 64), _status()
    poses = torch.tensor([[[0.1 * (k + 1), 0.0, 0.0] for k in range(8)]])  # 1 m per step straight on, x0.1
    with torch.no_grad():
        out = model(images, status, future_poses=poses)
    warp, static = out["future_warp"], out["points"][:, -1:].expand_as(out["future_warp"])
    gate = torch.sigmoid(torch.tensor(FutureResidualHead.GATE_BIAS))
    assert float(gate) > 0.999
    # zero-initialised residual: the forecast is the warp, blended with the static copy by 1 - sigmoid(8) only
    from evalkit.agents.geowam.model import inv_log, log_compress

    expected = inv_log(gate * log_compress(warp) + (1 - gate) * log_compress(static))
    assert torch.allclose(out["future_points"], expected, atol=1e-6)
    assert float((out["future_points"] - warp).abs().max()) < 1e-3 * float(warp.abs().max().detach())
    # the motion given is the motion warped: another motion, another forecast
    still = model(images, status, future_poses=torch.zeros(1, 8, 3))
    assert not torch.allclose(out["future_points"], still["future_points"])
    # decoding again by other poses (geometry-eval's logged motion) equals a forward given them
    again = dict(still)
    with torch.no_grad():
        model.decode_future(again, future_poses=poses)
    assert torch.allclose(
        again["future_points"], out["future_points"], atol=1e-6
    )  # still's forward kept grad: 1e-8 apart
    assert not torch.allclose(again["future_points"], still["future_points"])
    # by default the warp follows the model's own plan
    own = model(images, status)
    from evalkit.agents.geowam.data import SCALE
    from evalkit.agents.geowam.warp import ego_warp

    plan = own["trajectory"].detach()
    metric = torch.cat([plan[..., :2] / SCALE, plan[..., 2:]], -1)
    mine, _ = ego_warp(
        own["points"][:, -1].permute(0, 1, 3, 4, 2) / SCALE,
        metric,
        model.cam_rotations,
        model.cam_origins,
        model.focal_px,
    )
    assert torch.allclose(own["future_warp"], (mine * SCALE).permute(0, 1, 2, 5, 3, 4), atol=1e-6)


def test_the_absolute_forecast_variant_decodes_future_points_outright():
    torch.manual_seed(0)
    m = GeoWAM(GeoWAMConfig(future_residual=False)).eval()
    out = m(torch.rand(1, 3, 4, 3, 32, 64), _status(), future_poses=torch.zeros(1, 8, 3))
    assert "future_warp" not in out and out["future_points"].shape == (1, 8, 4, 3, 32, 64)
    assert m.future_head is None and not any(k.startswith("future_head") for k in m.state_dict())


def test_object_pixels_weigh_more_in_the_point_loss():
    from evalkit.agents.geowam.losses import object_weights

    target = torch.zeros(1, 3, 10, 20)
    target[:, 2, :, :5] = 0.05  # a quarter of the pixels are 0.5 m up: objects (threshold 0.3 m = 0.03 x0.1)
    mask = torch.ones(1, 10, 20, dtype=torch.bool)
    pred = target.clone()
    pred[:, 0, :, :5] += 0.2  # error 0.2 on the objects only
    w = object_weights(target, mask, 4.0)
    assert float(w[0, 0, 0]) == 4.0 and float(w[0, 0, 10]) == 1.0
    assert object_weights(target, mask, 1.0) is None
    sure = torch.full(mask.shape, 1.0 + 1e-12)
    plain = point_loss(pred, sure, target, mask)["reg"]
    weighted = point_loss(pred, sure, target, mask, w)["reg"]
    # by hand: 50 of 200 pixels err by 0.2 -> plain mean 0.05; weighted (50 * 4 * 0.2) / (50 * 4 + 150) = 40 / 350
    assert float(plain) == pytest.approx(0.05, rel=1e-5)
    assert float(weighted) == pytest.approx(40 / 350, rel=1e-5)
