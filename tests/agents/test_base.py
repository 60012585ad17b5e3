"""How an agent is called (NAVSIM's rule): ``compute_trajectory(agent_input)`` for a plain agent,
``compute_trajectory(agent_input, scene)`` for a privileged one; evalkit's older two-argument forms keep working."""

import numpy as np
import pytest

from evalkit.agents.base import call_agent
from evalkit.core.types import Trajectory

PLAN = Trajectory(np.zeros((8, 3)))
INPUT, SCENE = object(), object()


class NavsimStyle:
    """As a NAVSIM user writes it: one argument."""

    def compute_trajectory(self, agent_input):
        self.got = (agent_input,)
        return PLAN


class WithDefault:
    """evalkit's own form: the scene optional."""

    def compute_trajectory(self, agent_input, scene=None):
        self.got = (agent_input, scene)
        return PLAN


class SceneRequired:
    """evalkit's form before 0.2, a plain agent whose signature requires the second argument."""

    def compute_trajectory(self, agent_input, scene):
        self.got = (agent_input, scene)
        return PLAN


class Privileged(WithDefault):
    requires_scene = True


class PrivilegedOneArgument(NavsimStyle):
    requires_scene = True


@pytest.mark.parametrize(
    "cls, expected",
    [
        (NavsimStyle, (INPUT,)),
        (WithDefault, (INPUT, None)),  # called with one argument: its default fills the scene
        (SceneRequired, (INPUT, None)),
        (Privileged, (INPUT, SCENE)),
    ],
)
def test_each_form_gets_what_navsim_would_give_it(cls, expected):
    agent = cls()
    assert call_agent(agent, INPUT, SCENE) is PLAN
    assert agent.got == expected


def test_a_plain_agent_never_sees_the_scene():
    agent = WithDefault()
    call_agent(agent, INPUT, SCENE)
    assert agent.got[1] is None


def test_a_privileged_agent_with_one_argument_fails_as_in_navsim():
    with pytest.raises(TypeError, match="positional argument"):
        call_agent(PrivilegedOneArgument(), INPUT, SCENE)
