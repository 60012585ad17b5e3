"""Reactive IDM speed per 4 s rollout: :func:`evalkit.core.traffic.reactive_idm` against the code as it was before
its projections were windowed (``bench/traffic_baseline.py``), on the same scenes and ego rollouts in the same run,
at the scenes' own traffic (about 14 objects on navhard-mini) and at 50 objects (each scene's tracks plus copies of
its vehicles shifted 12, 24, 36 ... m along their own heading, so the lanes fill up). Prints ms per rollout for
both, the ratio (``N.Nx``), and how many rollouts differ in any bit (0 expected).

Run: ``python bench/traffic.py [--split navhard-mini] [--limit 40]``.
"""

from __future__ import annotations

import os

for var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(var, "1")

import dataclasses
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import traffic_baseline  # noqa: E402
from common import bench_parser, best_ms, constant_velocity_states  # noqa: E402

from evalkit.core import traffic  # noqa: E402
from evalkit.core.types import AgentType  # noqa: E402
from evalkit.scenarios.schema import load_scene  # noqa: E402
from evalkit.scenarios.splits import ensure_split, scene_files  # noqa: E402

SHIFT_M = 12.0


def crowded(inp: traffic.TrafficInput, objects: int) -> traffic.TrafficInput:
    """``inp`` with copies of its vehicles shifted k * 12 m along their heading at t0 until it holds ``objects``."""
    vehicles = [i for i, t in enumerate(inp.types) if t == AgentType.VEHICLE]
    if not vehicles or inp.num_objects >= objects:
        return inp.subset(np.arange(min(objects, inp.num_objects)))
    fields = {
        f: [getattr(inp, f)[i] for i in range(inp.num_objects)]
        for f in ("length_m", "width_m", "x", "y", "heading", "speed", "valid")
    }
    ids, types, k = list(inp.ids), list(inp.types), 1
    while len(ids) < objects:
        for i in vehicles:
            if len(ids) == objects:
                break
            h = inp.heading[i, inp.t0_index]
            ids.append(f"{inp.ids[i]}+{k}")
            types.append(inp.types[i])
            for f in fields:
                value = getattr(inp, f)[i]
                value = value + k * SHIFT_M * (np.cos(h) if f == "x" else np.sin(h)) if f in ("x", "y") else value
                fields[f].append(value)
        k += 1
    return dataclasses.replace(inp, ids=tuple(ids), types=tuple(types), **{f: np.array(v) for f, v in fields.items()})


def main() -> None:
    parser = bench_parser(__doc__, "about 94 s")
    parser.add_argument("--split", default="navhard-mini")
    parser.add_argument("--limit", type=int, default=40)
    parser.add_argument("--repeats", type=int, default=2)
    args = parser.parse_args()
    scenes = [load_scene(p) for p in scene_files(ensure_split(args.split))[: args.limit]]
    base_inputs = []
    for scene in scenes:
        _, ego = constant_velocity_states(scene)
        base_inputs.append((traffic.TrafficInput.from_scene(scene), ego))
    for label, inputs in (
        ("scene traffic", base_inputs),
        ("50 objects", [(crowded(i, 50), e) for i, e in base_inputs]),
    ):
        differ = 0
        for inp, ego in inputs:
            a, b = traffic_baseline.reactive_idm(inp, ego), traffic.reactive_idm(inp, ego)
            differ += not all(
                np.array_equal(getattr(a, f), getattr(b, f)) for f in ("x", "y", "heading", "speed", "valid")
            )
        objects = np.mean([i.num_objects for i, _ in inputs])
        base = best_ms(traffic_baseline.reactive_idm, inputs, args.repeats)
        now = best_ms(traffic.reactive_idm, inputs, args.repeats)
        print(
            f"{label:>14} ({objects:4.1f} objects, {len(inputs)} rollouts of {args.split}): baseline {base:6.1f} ms, "
            f"now {now:5.1f} ms per rollout, {base / now:.1f}x; rollouts that differ: {differ}"
        )


if __name__ == "__main__":
    main()
