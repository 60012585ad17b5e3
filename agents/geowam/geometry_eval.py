"""``evalkit geometry-eval``: GeoWAM's future-geometry table on held-out scenes.

For every clip (3 history frames, 8 future frames at 2 Hz; see :mod:`evalkit.agents.geowam.data`) the model forecasts the
point maps of the 8 future frames, each in the ego frame of its own time; ray depth Abs Rel and delta1 per step
(``evalkit.metrics.geometry_forecast``) are set beside two baselines built from the model's own current-frame prediction:
*static* (the current points reused for every step) and *ego-warp* (the current points moved by the true future
ego motion and re-projected into the future cameras). A model that forecasts the correction to the ego-motion warp
(``future_residual``) is shown given the true future ego motion, as the ego-warp baseline is (``geowam``: an
action-conditioned forecast), and given its own plan (``geowam (own plan)``: what the agent itself would foresee).
Planning errors (ADE, FDE, L2 at 1 / 2 / 3 / 4 s) against the logged expert come with it.

This is evalkit's own table on its own rendered scenes; the GeoWAM paper's Table 1 is nuScenes at 1-4 s against
other world models, not comparable number for number.
"""

from __future__ import annotations

import numpy as np

from evalkit.agents.geowam.data import HISTORY_STEPS, OBJECT_MIN_HEIGHT_M, SCALE
from evalkit.core.sensors.camera import CameraRig
from evalkit.metrics.geometry_forecast import (
    depth_errors,
    ego_warp_baseline,
    paired_step_difference,
    step_errors,
    summarize,
)

L2_STEPS = {"1s": 1, "2s": 3, "3s": 5, "4s": 7}
"""Future indices of the L2 errors at 1 .. 4 s (0.5 s steps), as DVGT reports them."""


def _to_hw3(points) -> np.ndarray:
    """torch (..., 3, H, W) in x0.1 units -> numpy (..., H, W, 3) metres."""
    return np.moveaxis(points.numpy(), -3, -1).astype(np.float64) / SCALE


def evaluate(model, data: dict, rig: CameraRig = CameraRig(), batch: int = 4) -> dict:
    """The table for ``model`` (a :class:`evalkit.agents.geowam.model.GeoWAM`) on clips ``data``. Returns
    ``{"samples", "rows": {name: {"abs_rel": [F], "delta1": [F], "abs_rel_mean", "delta1_mean"}},
    "current": {"abs_rel", "delta1"}, "planning": {...}}``; the model's row is missing for a model that forecasts
    images (the ``rgb-forecast`` variant)."""
    import torch

    from evalkit.agents.geowam.model import flush_denormals

    cfg = model.cfg
    h = len(HISTORY_STEPS)
    rots, origins = rig.extrinsics()
    rots, origins = rots[: cfg.views], origins[: cfg.views]
    conditioned = cfg.future_residual and cfg.use_future_geometry and cfg.future_target == "geometry"
    errors = {"geowam": [], "static": [], "ego-warp": []}
    if conditioned:
        errors["geowam (own plan)"] = []
    object_errors = {name: [] for name in errors}
    current, plan_err = [], []
    n = len(data["images"])
    for start in range(0, n, batch):
        idx = np.arange(start, min(n, start + batch))
        images = (
            torch.from_numpy(data["images"][idx][:, h - cfg.history : h, : cfg.views])
            .float()
            .div_(255.0)
            .permute(0, 1, 2, 5, 3, 4)
        )
        status = torch.from_numpy(data["ego_status"][idx])
        status = status if cfg.use_ego_status else None
        with torch.no_grad(), flush_denormals():
            out = model(images, status)
            given = out
            if conditioned:
                given = dict(out)
                model.decode_future(given, future_poses=torch.from_numpy(data["trajectory"][idx]))
        now = _to_hw3(out["points"][:, -1])  # (B, V, H, W, 3)
        future_pred = _to_hw3(given["future_points"]) if "future_points" in given else None
        own_plan = _to_hw3(out["future_points"]) if conditioned else None
        for j, i in enumerate(idx):
            true = data["points"][i, h:, : cfg.views].astype(np.float64) / SCALE
            valid = data["valid"][i, h:, : cfg.views]
            true_now = data["points"][i, h - 1, : cfg.views].astype(np.float64) / SCALE
            current.append(depth_errors(now[j], true_now, data["valid"][i, h - 1, : cfg.views]))
            poses = data["trajectory"][i].astype(np.float64).copy()
            poses[:, :2] /= SCALE
            objects = valid & (true[..., 2] > OBJECT_MIN_HEIGHT_M)
            warped, _ = ego_warp_baseline(now[j], poses, rots, origins, rig.focal_px())
            forecasts = {"static": np.repeat(now[j][None], len(poses), axis=0), "ego-warp": warped}
            if future_pred is not None:
                forecasts["geowam"] = future_pred[j]
            if own_plan is not None:
                forecasts["geowam (own plan)"] = own_plan[j]
            for name, forecast in forecasts.items():
                errors[name].append(step_errors(forecast, true, valid))
                object_errors[name].append(step_errors(forecast, true, objects))
            plan = out["trajectory"][j].numpy().astype(np.float64)
            plan_err.append(np.linalg.norm(plan[:, :2] / SCALE - poses[:, :2], axis=-1))
    rows, object_rows = _tables(errors), _tables(object_errors)
    paired = _paired(errors, object_errors)
    cur = np.array(current, dtype=float)
    l2 = np.array(plan_err)
    planning = {
        "ade_m": float(l2.mean()),
        "fde_m": float(l2[:, -1].mean()),
        **{f"l2_{k}_m": float(l2[:, i].mean()) for k, i in L2_STEPS.items()},
    }
    return {
        "samples": n,
        "rows": rows,
        "object_rows": object_rows,
        "paired": paired,
        "current": {"abs_rel": float(np.nanmean(cur[:, 0])), "delta1": float(np.nanmean(cur[:, 1]))},
        "planning": planning,
    }


def _tables(errors: dict) -> dict:
    out = {}
    for name, rows in errors.items():
        if rows:
            table = summarize(np.array([a for a, _ in rows]), np.array([d for _, d in rows]))
            out[name] = {k: (v.tolist() if isinstance(v, np.ndarray) else v) for k, v in table.items()}
    return out


BASELINES = ("static", "ego-warp")
METRIC_LABELS = (("abs_rel", "Abs Rel"), ("delta1", "delta<1.25"))  # the table's metrics, in its order


def _paired(errors: dict, object_errors: dict) -> dict:
    """Each model row against each baseline on the same clips: ``{"MODEL - BASELINE": {"all" | "objects": {"abs_rel" |
    "delta1": paired_step_difference}}}`` (lists), so "beats the static copy" is read off an interval, not two means."""
    out = {}
    for k, name in enumerate(n for n in errors if n not in BASELINES and errors[n]):
        for j, base in enumerate(BASELINES):
            entry = {}
            for pixels, table in (("all", errors), ("objects", object_errors)):
                entry[pixels] = {}
                for m, metric in enumerate(("abs_rel", "delta1")):
                    a = np.array([pair[m] for pair in table[name]])
                    b = np.array([pair[m] for pair in table[base]])
                    diff = paired_step_difference(a, b, seed=100 * k + 10 * j + 2 * (pixels == "objects") + m)
                    entry[pixels][metric] = {
                        key: (v.tolist() if isinstance(v, np.ndarray) else v) for key, v in diff.items()
                    }
            out[f"{name} - {base}"] = entry
    return out


def beats_at_every_step(diff: dict, metric: str) -> bool:
    """Whether the interval of a paired difference excludes 0 in the model's favour at every step."""
    return all(h < 0 for h in diff["high"]) if metric == "abs_rel" else all(low > 0 for low in diff["low"])


def format_geometry_table(result: dict, split: str) -> str:
    """The table as Markdown: one row per method and metric, one column per horizon [s], then the mean."""
    steps = len(next(iter(result["rows"].values()))["abs_rel"])
    cur = result["current"]
    lines = [
        f"Future ray depth on {split}, {result['samples']} held-out clips (current frame: Abs Rel "
        f"{cur['abs_rel']:.3f}, delta1 {cur['delta1']:.3f})",
        "",
        "| method | metric | " + " | ".join(f"{0.5 * (k + 1):.1f} s" for k in range(steps)) + " | mean |",
        "|---|---|" + "---:|" * (steps + 1),
    ]
    for table, suffix in (
        (result["rows"], ""),
        (result.get("object_rows", {}), f" (objects, z > {OBJECT_MIN_HEIGHT_M} m)"),
    ):
        for name, row in table.items():
            for key, label in METRIC_LABELS:
                lines.append(
                    f"| {name}{suffix} | {label} | "
                    + " | ".join(f"{x:.3f}" for x in row[key])
                    + f" | {row[key + '_mean']:.3f} |"
                )
    if result.get("paired"):
        lines += [
            "",
            "Paired per clip against the baselines: mean difference (model - baseline) and 95% bootstrap "
            "interval over clips; 'every step' says whether the interval excludes 0 in the model's favour at "
            "every horizon",
            "",
            "| comparison | pixels | metric | "
            + " | ".join(f"{0.5 * (k + 1):.1f} s" for k in range(steps))
            + " | mean | every step |",
            "|---|---|---|" + "---:|" * (steps + 1) + "---|",
        ]
        for comparison, entry in result["paired"].items():
            for pixels, metrics in entry.items():
                for key, label in METRIC_LABELS:
                    d = metrics[key]
                    cells = [f"{x:+.4f} ({lo:+.4f}..{hi:+.4f})" for x, lo, hi in zip(d["delta"], d["low"], d["high"])]
                    lines.append(
                        f"| {comparison} | {pixels} | {label} | "
                        + " | ".join(cells)
                        + f" | {d['delta_mean']:+.4f} ({d['low_mean']:+.4f}..{d['high_mean']:+.4f}) | "
                        f"{'yes' if beats_at_every_step(d, key) else 'no'} |"
                    )
    p = result["planning"]
    lines += [
        "",
        "Planning vs the logged expert: "
        + ", ".join(f"{k.removesuffix('_m').replace('_', ' ')} {v:.2f} m" for k, v in p.items()),
    ]
    return "\n".join(lines) + "\n"
