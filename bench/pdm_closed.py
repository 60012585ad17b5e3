"""PDM-Closed speed per scene: :func:`evalkit.metrics.pdm_closed.pdm_closed` against the code as it was before its 15 IDM
rollouts were batched and its projections windowed (``bench/pdm_closed_baseline.py``, with the old tracker), on the
same scenes and observations in the same run. Prints ms per scene for both, the ratio (``N.Nx``), and how many
scenes' plans differ in any bit (0 expected).

Run: ``python bench/pdm_closed.py [--split navhard-mini] [--limit 80]``.
"""

from __future__ import annotations

import os

for var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(var, "1")

import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import pdm_closed_baseline  # noqa: E402
from common import bench_parser, best_ms, constant_velocity_states  # noqa: E402

from evalkit.core.traffic import TrafficInput, reactive_idm  # noqa: E402
from evalkit.metrics import pdm_closed  # noqa: E402
from evalkit.metrics.context import map_layers, observation_from_traffic  # noqa: E402
from evalkit.scenarios.schema import load_scene  # noqa: E402
from evalkit.scenarios.splits import ensure_split, scene_files  # noqa: E402


def _inputs(scene):
    """PDM-Closed's inputs for a scene whose traffic reacts to a constant-velocity ego."""
    state0, agent = constant_velocity_states(scene)
    obs = observation_from_traffic(reactive_idm(TrafficInput.from_scene(scene), agent), scene.traffic_lights, scene.map)
    return state0, map_layers(scene.map, scene.ego.current_pose), obs


def main() -> None:
    parser = bench_parser(__doc__, "about 42 s")
    parser.add_argument("--split", default="navhard-mini")
    parser.add_argument("--limit", type=int, default=80)
    parser.add_argument("--repeats", type=int, default=2)
    args = parser.parse_args()
    inputs = [_inputs(load_scene(p)) for p in scene_files(ensure_split(args.split))[: args.limit]]
    differ = 0
    for i in inputs:
        a, b = pdm_closed_baseline.pdm_closed(*i), pdm_closed.pdm_closed(*i)
        differ += not (
            np.array_equal(a.proposals, b.proposals)
            and a.index == b.index
            and np.abs(a.states - b.states).max() <= 1e-9
        )
    base = best_ms(pdm_closed_baseline.pdm_closed, inputs, args.repeats)
    now = best_ms(pdm_closed.pdm_closed, inputs, args.repeats)
    print(
        f"{len(inputs)} scenes of {args.split}: baseline {base:.1f} ms/scene, now {now:.1f} ms/scene, "
        f"{base / now:.1f}x; scenes whose plan differs: {differ}"
    )


if __name__ == "__main__":
    main()
