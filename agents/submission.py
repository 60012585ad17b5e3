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
from pathlib import Path

import numpy as np

from agents.base import Agent, AgentInput
from evalkit.core.files import atomic_write
from evalkit.core.scene import Scene
from evalkit.core.types import Trajectory, TrajectoryError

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


def load_submission(path: Path | str, trust_pickle: bool = False) -> dict[str, np.ndarray]:
    """token -> (8, 3) poses, validated; errors name the file, the token and what was expected."""
    path = Path(path)
    if not path.is_file():
        raise SubmissionError(f"{path}: no such submission file")
    if path.suffix == ".pkl":
        if not trust_pickle:
            raise SubmissionError(f"{path}: a pickle can run arbitrary code when loaded; pass --trust-pickle if you trust its source")
        with path.open("rb") as fh:
            doc = _NavsimUnpickler(fh).load()
        raw = {}
        for key in ("first_stage_predictions", "second_stage_predictions"):
            for block in doc.get(key, []):
                for token, traj in block.items():
                    raw[token] = getattr(traj, "poses", traj)
    elif path.suffix == ".parquet":
        import pyarrow.parquet as pq

        table = pq.read_table(path).to_pydict()
        if "token" not in table or "poses" not in table:
            raise SubmissionError(f"{path}: expected columns 'token' and 'poses', found {sorted(table)}")
        raw = dict(zip(table["token"], table["poses"]))
    else:
        try:
            doc = json.loads(path.read_text())
        except json.JSONDecodeError as exc:
            raise SubmissionError(f"{path}: not valid JSON ({exc})") from None
        if not isinstance(doc, dict) or doc.get("format") != FORMAT:
            raise SubmissionError(f"{path}: field 'format': expected {FORMAT!r}, found {doc.get('format') if isinstance(doc, dict) else type(doc).__name__!r}")
        if doc.get("version") != VERSION:
            raise SubmissionError(f"{path}: field 'version': expected {VERSION}, found {doc.get('version')!r}")
        raw = doc.get("trajectories")
        if not isinstance(raw, dict):
            raise SubmissionError(f"{path}: field 'trajectories': expected an object token -> 8 poses")
    out = {}
    for token, poses in raw.items():
        try:
            out[str(token)] = Trajectory(np.asarray(poses, dtype=np.float64)).poses
        except (TrajectoryError, TypeError, ValueError) as exc:
            raise SubmissionError(f"{path}: trajectories[{token!r}]: {exc}") from None
    return out


def write_submission(path: Path | str, trajectories: dict[str, np.ndarray], agent: str, split: str) -> None:
    doc = {"format": FORMAT, "version": VERSION, "agent": agent, "split": split,
           "trajectories": {t: np.asarray(p, dtype=float).tolist() for t, p in trajectories.items()}}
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
