"""A planner written with NAVSIM's one-argument ``compute_trajectory(self, agent_input)`` plays a whole run (it
failed every scene with ``TypeError: ... takes 2 positional arguments but 3 were given`` before 0.2), and scores
exactly what the same planner with evalkit's two-argument signature scores."""

from evalkit.agents.baselines import ConstantVelocityAgent
from evalkit.run.runner import RunConfig, run


class OneArgument:
    def name(self):
        return "one-argument"

    def compute_trajectory(self, agent_input):
        return ConstantVelocityAgent().compute_trajectory(agent_input)


class TwoArguments:
    def name(self):
        return "two-arguments"

    def compute_trajectory(self, agent_input, scene):
        assert scene is None  # not privileged: no scene, as in NAVSIM
        return ConstantVelocityAgent().compute_trajectory(agent_input)


def test_both_signatures_play_a_run_and_score_alike(tiny_navhard, tmp_path):
    summaries = [
        run(RunConfig(agent=f"tests.evalkit.run.test_agent_call:{cls}", split="navhard-mini", limit=1), tmp_path / cls)
        for cls in ("OneArgument", "TwoArguments")
    ]
    for summary in summaries:
        assert summary.invalid_scenes == 0, summary.invalid_reasons
    assert summaries[0].score == summaries[1].score and summaries[0].stage_one == summaries[1].stage_one
    assert summaries[0].stage_one["ep"] > 0.2  # it drives: not an equality of two failures
