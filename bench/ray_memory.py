"""Memory over a long Ray run: evalkit's streaming ActorPool against the NAVSIM pattern (every scene submitted up
front, every result held as a future until the end; NAVSIM issues #83 and #150), measured in the same run on the
same work. The work is navhard-mini's groups played over and over (``--repeats``) with log-replay traffic, so it is
long in groups but short in time; results are dropped once counted, as a driver that writes them to disk would.

Resident memory (RSS) of the driver plus every Ray process (raylet, object store, workers) is sampled after every
finished group; the script prints it at 10 %, 50 % and 100 % of the run and the growth per 100 groups.

Run: ``python bench/ray_memory.py [--repeats 5] [--workers 2]`` (the docs quote ``--repeats 10``; needs psutil:
``pip install "ray[default]"``).
"""

from __future__ import annotations

import os
import time

import numpy as np
import psutil
import ray
from common import bench_parser  # the script's own folder (bench/) is on sys.path
from ray.util import ActorPool

from evalkit.run.backends import _RayWorker
from evalkit.run.runner import RunConfig
from evalkit.scenarios.splits import ensure_split
from evalkit.sim.env import PseudoSimEnv


def _rss_mb() -> float:
    procs = [psutil.Process(os.getpid())]
    for p in psutil.process_iter(["name", "cmdline"]):
        cmd = " ".join(p.info["cmdline"] or [])
        if p.pid != os.getpid() and ("ray::" in cmd or "raylet" in cmd or "gcs_server" in cmd or "ray/_private" in cmd):
            procs.append(p)
    total = 0
    for p in procs:
        try:
            total += p.memory_info().rss
        except psutil.Error:
            pass
    return total / 2**20


def _report(label: str, samples: list[float], wall: float) -> None:
    n = len(samples)
    at = lambda f: samples[max(0, int(f * n) - 1)]
    slope = np.polyfit(np.arange(n), samples, 1)[0] * 100 if n > 2 else float("nan")
    print(
        f"{label:34s} RSS at 10% {at(0.1):7.0f} MB, 50% {at(0.5):7.0f} MB, 100% {at(1.0):7.0f} MB; "
        f"growth {slope:+6.1f} MB per 100 groups; {n} groups in {wall:.0f} s"
    )


def main() -> None:
    parser = bench_parser(__doc__, "about 86 s")
    parser.add_argument("--repeats", type=int, default=5, help="navhard-mini played this many times (docs: 10)")
    parser.add_argument("--workers", type=int, default=2)
    args = parser.parse_args()
    cfg = RunConfig(agent="constant-velocity", split="navhard-mini", traffic="log", workers=args.workers)
    split_dir = str(ensure_split(cfg.split))
    ids = PseudoSimEnv(cfg.split, split_dir=split_dir).group_ids()
    work = ids * args.repeats
    ray.init(num_cpus=args.workers, include_dashboard=False, log_to_driver=False, configure_logging=False)
    actor = ray.remote(num_cpus=1)(_RayWorker)

    actors = [actor.remote(cfg, split_dir, "") for _ in range(args.workers)]
    samples, start = [], time.perf_counter()
    for group in ActorPool(actors).map_unordered(lambda a, gid: a.run_group.remote(gid), work):
        del group
        samples.append(_rss_mb())
    _report("evalkit (ActorPool, streamed)", samples, time.perf_counter() - start)
    for a in actors:
        ray.kill(a)

    actors = [actor.remote(cfg, split_dir, "") for _ in range(args.workers)]
    refs = [actors[i % len(actors)].run_group.remote(gid) for i, gid in enumerate(work)]
    samples, start, pending = [], time.perf_counter(), list(refs)
    while pending:  # the futures are all kept (``refs``) until the end, as NAVSIM keeps its results
        ready, pending = ray.wait(pending, num_returns=1)
        ray.get(ready[0])
        samples.append(_rss_mb())
    results = ray.get(refs)
    _report("all submitted, futures kept (peer)", samples, time.perf_counter() - start)
    del results, refs
    ray.shutdown()


if __name__ == "__main__":
    main()
