"""Precomputed trajectories as an agent, so ``evalkit score`` runs through exactly the same code as ``evalkit run``.

Submission format (JSON, version 1)::

    {"format": "evalkit.submission", "version": 1, "agent": "my-planner", "split": "navhard-mini",
     "trajectories": {"TOKEN": [[x, y, heading], ... 8 poses], ...}}

Poses are rear-axle poses in the ego frame of the scene's current pose (x forward [m], y left [m], heading [rad]) at
t = 0.5 ... 4.0 s. A parquet file with columns ``token`` (string) and ``poses`` (list of 8 [x, y, heading] lists) is
read as well. NAVSIM's ``submission.pkl`` is read only with ``trust_pickle=True``, since unpickling runs code.
"""

from __future__ import annotations

import json
import pickle
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from evalkit.agents.base import Agent, AgentInput
from evalkit.core.files import atomic_write
from evalkit.core.scene import Scene
from evalkit.core.types import Trajectory, TrajectoryError, plan_poses

FORMAT = "evalkit.submission"
VERSION = 1


class SubmissionError(ValueError):
    pass


class _NavsimTrajectory:
    """Stands in for ``navsim.common.dataclasses.Trajectory`` while unpickling: only ``poses`` is read."""

    def __setstate__(self, state):
        self.__dict__.update(state if isinstance(state, dict) else {})


class _NavsimUnpickler(pickle.Unpickler):
    def find_class(self, module, name):
        if name == "Trajectory":
            return _NavsimTrajectory
        if module.startswith(("navsim", "nuplan")):
            return _NavsimTrajectory
        return super().find_class(module, name)


@dataclass(frozen=True)
class Submission:
    """A read submission file: its trajectories (token -> (8, 3) poses) and, where the format has them, the split and
    the agent it names."""

    path: str
    trajectories: dict[str, np.ndarray]
    split: str | None = None
    agent: str | None = None


def _no_duplicate_keys(path: Path):
    def hook(pairs):
        seen = set()
        for key, _ in pairs:
            if key in seen:
                raise SubmissionError(
                    f"{path}: key {key!r} appears more than once in one object (a token planned twice?)"
                )
            seen.add(key)
        return dict(pairs)

    return hook


def read_submission(path: Path | str, trust_pickle: bool = False) -> Submission:
    """The submission in ``path``, validated: every error (:class:`SubmissionError`) names the file, and the token or
    field with what was expected. A token given twice is refused, not silently overwritten."""
    path = Path(path)
    if not path.is_file():
        raise SubmissionError(f"{path}: no such submission file")
    split = agent = None
    if path.suffix == ".pkl":
        if not trust_pickle:
            raise SubmissionError(
                f"{path}: a pickle can run arbitrary code when loaded; pass --trust-pickle if you trust its source"
            )
        try:
            with path.open("rb") as fh:
                doc = _NavsimUnpickler(fh).load()
        except Exception as exc:  # a damaged pickle raises anything
            raise SubmissionError(
                f"{path}: not a readable NAVSIM submission pickle ({type(exc).__name__}: {exc})"
            ) from None
        if not isinstance(doc, dict):
            raise SubmissionError(f"{path}: expected NAVSIM's submission dict, found {type(doc).__name__}")
        pairs = []
        for key in ("first_stage_predictions", "second_stage_predictions"):
            blocks = doc.get(key, [])
            if not isinstance(blocks, list) or not all(isinstance(b, dict) for b in blocks):
                raise SubmissionError(f"{path}: field {key!r}: expected a list of token -> trajectory dicts")
            pairs += [(token, traj) for block in blocks for token, traj in block.items()]  # sampling checked too
    elif path.suffix == ".parquet":
        import pyarrow.parquet as pq

        try:
            table = pq.read_table(path).to_pydict()
        except Exception as exc:
            raise SubmissionError(f"{path}: not a readable parquet file ({type(exc).__name__}: {exc})") from None
        if "token" not in table or "poses" not in table:
            raise SubmissionError(f"{path}: expected columns 'token' and 'poses', found {sorted(table)}")
        pairs = list(zip(table["token"], table["poses"]))
    else:
        try:
            doc = json.loads(path.read_bytes().decode("utf-8"), object_pairs_hook=_no_duplicate_keys(path))
        except UnicodeDecodeError as exc:
            raise SubmissionError(f"{path}: not UTF-8 text, so not a JSON submission ({exc})") from None
        except json.JSONDecodeError as exc:
            raise SubmissionError(f"{path}: not valid JSON ({exc})") from None
        except RecursionError:
            raise SubmissionError(f"{path}: JSON nested too deeply to be a submission") from None
        if not isinstance(doc, dict) or doc.get("format") != FORMAT:
            raise SubmissionError(
                f"{path}: field 'format': expected {FORMAT!r}, found {doc.get('format') if isinstance(doc, dict) else type(doc).__name__!r}"
            )
        if doc.get("version") != VERSION:
            raise SubmissionError(f"{path}: field 'version': expected {VERSION}, found {doc.get('version')!r}")
        raw = doc.get("trajectories")
        if not isinstance(raw, dict):
            raise SubmissionError(f"{path}: field 'trajectories': expected an object token -> 8 poses")
        for name in ("split", "agent"):
            if doc.get(name) is not None and not isinstance(doc[name], str):
                raise SubmissionError(f"{path}: field {name!r}: expected a string, found {doc[name]!r}")
        split, agent = doc.get("split"), doc.get("agent")
        pairs = list(raw.items())
    out = {}
    for token, poses in pairs:
        if not isinstance(token, str) or not token:
            raise SubmissionError(f"{path}: token {token!r}: expected a non-empty string")
        if token in out:
            raise SubmissionError(f"{path}: token {token!r} has more than one trajectory")
        try:
            out[token] = plan_poses(poses)
        except TrajectoryError as exc:
            raise SubmissionError(f"{path}: trajectories[{token!r}]: {exc}") from None
    return Submission(str(path), out, split, agent)


def load_submission(path: Path | str, trust_pickle: bool = False) -> dict[str, np.ndarray]:
    """token -> (8, 3) poses of :func:`read_submission`."""
    return read_submission(path, trust_pickle).trajectories


def coverage(submission: Submission, planned: list[str]) -> dict:
    """How a submission's tokens meet the scenes a run plans: ``matched``, ``missing`` (planned, no trajectory: they
    score as invalid) and ``unknown`` (a trajectory for no planned scene: ignored), with a few examples of each."""
    planned_set, given = set(planned), set(submission.trajectories)
    missing = [t for t in planned if t not in given]
    unknown = sorted(given - planned_set)
    return {
        "file": submission.path,
        "trajectories": len(given),
        "matched": len(planned_set & given),
        "missing": len(missing),
        "unknown": len(unknown),
        "missing_examples": missing[:5],
        "unknown_examples": unknown[:5],
    }


def write_submission(path: Path | str, trajectories: dict[str, np.ndarray], agent: str, split: str) -> None:
    doc = {
        "format": FORMAT,
        "version": VERSION,
        "agent": agent,
        "split": split,
        "trajectories": {t: np.asarray(p, dtype=float).tolist() for t, p in trajectories.items()},
    }
    atomic_write(Path(path), (json.dumps(doc) + "\n").encode())


class SubmissionAgent(Agent):
    """Replays a submission file; a scene without a trajectory is marked invalid with that reason."""

    requires_scene = True

    def __init__(self, path: str, trust_pickle: bool = False, label: str | None = None):
        self.path, self.trust_pickle, self.label = str(path), bool(trust_pickle), label
        self._trajectories: dict[str, np.ndarray] | None = None

    def name(self) -> str:
        return self.label or Path(self.path).stem

    def initialize(self) -> None:
        self._trajectories = load_submission(self.path, self.trust_pickle)

    def compute_trajectory(self, agent_input: AgentInput, scene: Scene | None = None) -> Trajectory:
        if self._trajectories is None:
            self.initialize()
        if scene is None or scene.token not in self._trajectories:
            raise TrajectoryError(f"the submission has no trajectory for scene {getattr(scene, 'token', None)}")
        return Trajectory(self._trajectories[scene.token])
