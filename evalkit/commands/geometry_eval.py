"""``evalkit geometry-eval``: GeoWAM's future-geometry table on held-out scenes."""

from __future__ import annotations

import json
from pathlib import Path

from evalkit.commands.common import console, ensure_split, error, progress


def add_parser(sub) -> None:
    p = sub.add_parser(
        "geometry-eval", help="GeoWAM's future-geometry table (ray depth Abs Rel, delta1) on held-out scenes"
    )
    p.add_argument("--checkpoint", help="checkpoint path without extension (default: the shipped one)")
    p.add_argument("--variant", help="a trained variant (agents/geowam/variants.py)")
    p.add_argument("--seed", type=int, help="which retrained checkpoint of the variant")
    p.add_argument("--split", default="navtest-mini", help="held-out split (default navtest-mini)")
    p.add_argument("--limit", type=int, help="only the first N clips")
    p.add_argument("--out", help="also write the table as JSON")
    p.set_defaults(func=main)


def main(args) -> int:
    from evalkit.agents.checkpoint_io import CheckpointError
    from evalkit.agents.geowam.clips import build_dataset
    from evalkit.agents.geowam.data import clips_cache_name
    from evalkit.agents.geowam.geometry_eval import evaluate, format_geometry_table
    from evalkit.agents.geowam.train import load_checkpoint
    from evalkit.agents.geowam.variants import resolve_checkpoint
    from evalkit.scenarios.schema import load_scene
    from evalkit.scenarios.splits import read_manifest, scored_rows

    try:
        model = load_checkpoint(resolve_checkpoint(args.checkpoint, args.variant, args.seed))
    except (CheckpointError, ValueError) as exc:
        return error(str(exc))
    directory = ensure_split(args.split)
    paths = [directory / f"{r['token']}.json" for r in scored_rows(read_manifest(directory))]
    cache = directory / clips_cache_name()
    if args.limit and args.limit < len(paths) and not cache.is_file():  # render only the clips asked for
        paths = paths[: args.limit]
        cache = cache.with_name(cache.name.replace(".npz", f"-first{args.limit}.npz"))
    with progress("rendering clips", "scenes") as update:
        data = build_dataset(paths, load_scene, cache, progress=update)
    if args.limit:
        data = {k: v[: args.limit] for k, v in data.items()}
    result = evaluate(model, data)
    print(format_geometry_table(result, args.split), end="")
    if "geowam" not in result["rows"]:
        console.print("(this checkpoint forecasts images, not geometry: only the baselines have a row)")
    if args.out:
        Path(args.out).write_text(json.dumps(result, indent=1) + "\n")
    return 0
