"""Where a run's groups are played: in this process, in local worker processes, or on Ray actors.

Every backend yields finished groups (any order) to the driver, which alone writes files; a group's result depends
only on the configuration and the group (the worker seeds per group), so every backend gives the same files.

Ray: one actor per worker builds the environment and the agent once; groups are handed to idle actors one at a time
(``ActorPool``), so no more than ``workers`` results are in flight and each is dropped from the object store once
the driver has it. NAVSIM's Ray runs grow until they run out of memory because every scene's result is held as a
future until the end (its issues #83, #150); here nothing accumulates.
"""

from __future__ import annotations

from collections.abc import Iterator
from concurrent.futures import ProcessPoolExecutor

from evalkit.results.records import GroupResult
from evalkit.run.worker import Worker

BACKENDS = ("local", "ray")

_WORKER: Worker | None = None


_START_ERROR: Exception | None = None


def _init(cfg, split_dir: str, out: str) -> None:
    global _WORKER, _START_ERROR
    try:
        _WORKER = Worker(cfg, split_dir, out)
    except Exception as exc:  # reported with the first group, not as a broken pool that says nothing
        _START_ERROR = exc


def _run_group(group_id: str) -> GroupResult:
    if _START_ERROR is not None:
        raise _START_ERROR
    return _WORKER.run_group(group_id)


def local_groups(cfg, split_dir: str, out: str, pending: list[str], planner=None) -> Iterator[GroupResult]:
    if not pending:
        return
    if cfg.workers > 1:
        pool = ProcessPoolExecutor(max_workers=cfg.workers, initializer=_init, initargs=(cfg, split_dir, out))
        try:
            yield from pool.map(_run_group, pending)
        finally:  # a driver that stops early (fail fast, Ctrl-C) does not wait for the groups not yet started
            pool.shutdown(wait=True, cancel_futures=True)
    else:
        worker = Worker(cfg, split_dir, out, planner)
        try:
            for gid in pending:
                yield worker.run_group(gid)
        finally:
            if planner is None:
                worker.close()


class RayUnavailable(RuntimeError):
    pass


def ray_session(address: str | None, num_cpus: int | None):
    """Connect to the cluster at ``address`` or start a local one (``num_cpus`` cores), unless Ray is already up.
    Returns a function that shuts down what this call started (nothing when it joined a running session)."""
    try:
        import ray
    except ImportError:
        raise RayUnavailable("--backend ray needs Ray: pip install 'evalkit[ray]'") from None
    if ray.is_initialized():
        return lambda: None
    from evalkit.core.paths import cache_root

    kwargs = {"address": address} if address else {"num_cpus": num_cpus}
    # Workers find the scenario cache and the trained checkpoints where the driver does.
    ray.init(
        **kwargs,
        include_dashboard=False,
        log_to_driver=False,
        configure_logging=False,
        runtime_env={"env_vars": {"EVALKIT_CACHE": str(cache_root())}},
    )
    return ray.shutdown


def ray_groups(cfg, split_dir: str, out: str, pending: list[str], address: str | None = None) -> Iterator[GroupResult]:
    if not pending:
        return
    stop = ray_session(address, cfg.workers)
    import ray
    from ray.util import ActorPool

    try:
        actor = ray.remote(num_cpus=1)(_RayWorker)
        actors = [actor.remote(cfg, split_dir, out) for _ in range(min(cfg.workers, len(pending)))]
        pool = ActorPool(actors)
        yield from pool.map_unordered(lambda a, gid: a.run_group.remote(gid), pending)
        for a in actors:
            ray.get(a.close.remote())
            ray.kill(a)
    finally:
        stop()


class _RayWorker:
    """A :class:`Worker` in a Ray actor; falls back to generating the split where the driver's path is not there."""

    def __init__(self, cfg, split_dir: str, out: str):
        from pathlib import Path

        from evalkit.scenarios.splits import MANIFEST, ensure_split

        if not (Path(split_dir) / MANIFEST).is_file():  # a node of a remote cluster: same generator, same scenes
            split_dir = str(ensure_split(cfg.split))
        self.worker = Worker(cfg, split_dir, out)

    def run_group(self, group_id: str) -> GroupResult:
        return self.worker.run_group(group_id)

    def close(self) -> None:
        self.worker.close()


def map_groups(
    cfg, split_dir: str, out: str, pending: list[str], backend: str = "local", address: str | None = None, planner=None
) -> Iterator[GroupResult]:
    """``planner``: a started planner process for the one local worker to use (it stays the caller's to close)."""
    if backend == "ray":
        return ray_groups(cfg, split_dir, out, pending, address)
    return local_groups(cfg, split_dir, out, pending, planner)
