import json

import numpy as np
import pytest

torch = pytest.importorskip("torch")

from evalkit.agents.geowam.clips import build_dataset  # noqa: E402
from evalkit.agents.geowam.geometry_eval import evaluate, format_geometry_table  # noqa: E402
from evalkit.agents.geowam.model import GeoWAM, GeoWAMConfig  # noqa: E402
from evalkit.scenarios.schema import load_scene  # noqa: E402


@pytest.fixture(scope="module")
def clips(generated_dir, generated_rows):
    paths = [generated_dir / f"{r['token']}.json" for r in generated_rows if r["role"] == "single"][:2]
    return build_dataset(paths, load_scene)


def test_the_table_has_the_model_and_both_baselines_per_horizon(clips):
    torch.manual_seed(0)
    result = evaluate(GeoWAM(GeoWAMConfig()).eval(), clips)
    names = {"geowam", "geowam (own plan)", "static", "ego-warp"}
    assert result["samples"] == 2 and set(result["rows"]) == set(result["object_rows"]) == names
    # untrained, the forecast given the true motion is the ego-warp baseline (to the blend's 3e-4)
    rows = result["rows"]
    assert np.allclose(rows["geowam"]["abs_rel"], rows["ego-warp"]["abs_rel"], atol=2e-3)
    assert np.allclose(rows["geowam"]["delta1"], rows["ego-warp"]["delta1"], atol=2e-3)
    for row in result["rows"].values():
        assert len(row["abs_rel"]) == 8 and len(row["delta1"]) == 8
        assert all(0.0 <= d <= 1.0 for d in row["delta1"]) and all(a >= 0.0 for a in row["abs_rel"])
        assert row["abs_rel_mean"] == pytest.approx(np.mean(row["abs_rel"]))
    assert result["planning"]["fde_m"] == pytest.approx(result["planning"]["l2_4s_m"])
    paired = result["paired"]
    assert set(paired) == {f"{m} - {b}" for m in ("geowam", "geowam (own plan)") for b in ("static", "ego-warp")}
    d = paired["geowam - ego-warp"]["all"]["abs_rel"]
    assert d["delta"] == pytest.approx(np.subtract(rows["geowam"]["abs_rel"], rows["ego-warp"]["abs_rel"]), abs=1e-12)
    assert all(lo <= x <= hi for x, lo, hi in zip(d["delta"], d["low"], d["high"]))
    text = format_geometry_table(result, "tiny")
    assert "| geowam - static | objects | Abs Rel |" in text and "every step" in text
    assert (
        text.count("| ego-warp |") == 2 and text.count("| ego-warp (objects") == 2 and "4.0 s" in text and "ade" in text
    )


def test_an_image_space_model_has_no_geometry_row(clips):
    result = evaluate(GeoWAM(GeoWAMConfig(future_target="rgb", views=1, history=2)).eval(), clips)
    assert set(result["rows"]) == {"static", "ego-warp"}


def test_a_model_that_decodes_the_future_outright_has_one_row(clips):
    result = evaluate(GeoWAM(GeoWAMConfig(future_residual=False)).eval(), clips)
    assert set(result["rows"]) == {"geowam", "static", "ego-warp"}


def test_the_command_renders_only_the_clips_asked_for_and_writes_the_table(tiny_navhard, tmp_path, capsys):
    from evalkit.agents.geowam.train import TrainConfig, train
    from evalkit.cli import main
    from evalkit.scenarios.splits import ensure_split

    paths = [p for p in sorted(ensure_split("navtest-mini").glob("*.json")) if p.name != "manifest.json"][:2]
    train(build_dataset(paths, load_scene), TrainConfig(steps=1, batch=2), tmp_path / "ckpt")
    out = tmp_path / "table.json"
    assert main(["geometry-eval", "--checkpoint", str(tmp_path / "ckpt"), "--limit", "2", "--out", str(out)]) == 0
    text = capsys.readouterr().out
    assert "| geowam (own plan) | Abs Rel |" in text and "| ego-warp | Abs Rel |" in text
    assert json.loads(out.read_text())["samples"] == 2
    directory = ensure_split("navtest-mini")
    assert (directory / "geowam-clips-v2-first2.npz").is_file() and not (directory / "geowam-clips-v2.npz").exists()


def test_beating_a_baseline_at_every_step_is_read_off_the_intervals():
    from evalkit.agents.geowam.geometry_eval import beats_at_every_step

    assert beats_at_every_step({"low": [-0.3, -0.2], "high": [-0.1, -0.01]}, "abs_rel")
    assert not beats_at_every_step({"low": [-0.3, -0.2], "high": [-0.1, 0.01]}, "abs_rel")  # one step straddles 0
    assert beats_at_every_step({"low": [0.01, 0.02], "high": [0.1, 0.2]}, "delta1")
    assert not beats_at_every_step({"low": [0.01, -0.02], "high": [0.1, 0.2]}, "delta1")
