"""Resolve an agent from the command line: a registry name or ``package.module:Class``, with ``key=value`` params."""

from __future__ import annotations

import importlib
import importlib.util
from typing import Any

BUILT_IN = {
    "geowam": "evalkit.agents.geowam.agent:GeoWAMAgent",
    "ego-mlp": "evalkit.agents.ego_mlp:EgoMLPAgent",
    "constant-velocity": "evalkit.agents.baselines:ConstantVelocityAgent",
    "human": "evalkit.agents.baselines:HumanAgent",
    "stop": "evalkit.agents.baselines:StopAgent",
    "pdm-closed": "evalkit.agents.baselines:PDMClosedAgent",
    "submission": "evalkit.agents.submission:SubmissionAgent",
    "ignore-lights": "evalkit.agents.baselines:IgnoreLightsAgent",
    "never-brakes": "evalkit.agents.baselines:NeverBrakesAgent",
}
"""Built-in agents by name, imported on first use: listing the names (``evalkit --help``) imports none of them, and
only the learned ones pull in torch."""
ENTRY_POINT_GROUP = "evalkit.agents"
"""Installed packages register planners here (``[project.entry-points."evalkit.agents"] my-planner = "pkg.mod:Class"``)."""
DEFAULT_AGENT = "geowam"
REQUIRED_METHODS = ("name", "compute_trajectory")


class AgentSpecError(ValueError):
    """An agent name, path or parameter could not be resolved; the message says what was expected."""


def _parse_value(text: str) -> Any:
    for cast in (int, float):
        try:
            return cast(text)
        except ValueError:
            pass
    return {"true": True, "false": False, "none": None}.get(text.lower(), text)


def parse_params(items: list[str]) -> dict[str, Any]:
    params = {}
    for item in items:
        if "=" not in item:
            raise AgentSpecError(f"agent parameter {item!r}: expected key=value")
        key, value = item.split("=", 1)
        params[key.strip()] = _parse_value(value.strip())
    return params


def plugin_agents() -> dict:
    """Entry points of the ``evalkit.agents`` group, by name (built-in names win over plug-ins)."""
    from importlib.metadata import entry_points

    return {ep.name: ep for ep in entry_points(group=ENTRY_POINT_GROUP) if ep.name not in BUILT_IN}


def agent_names() -> list[str]:
    """Every name ``--agent`` takes besides ``package.module:Class``: built-ins, then installed plug-ins."""
    return [DEFAULT_AGENT] + sorted(n for n in BUILT_IN if n != DEFAULT_AGENT) + sorted(plugin_agents())


MOVED_PACKAGES = ("agents", "metrics", "scenarios")
"""Installed as evalkit.agents, evalkit.metrics, evalkit.scenarios since 0.2 (never at top level)."""


def moved_spec(path: str) -> str | None:
    """``evalkit.X`` for an old-form ``agents.X`` / ``metrics.X`` / ``scenarios.X`` path (module or module:Class)
    that names one of evalkit's own modules, else None (a user's own package called ``agents`` keeps working)."""
    module_name = path.partition(":")[0]
    if module_name.split(".")[0] not in MOVED_PACKAGES:
        return None
    try:
        found = importlib.util.find_spec("evalkit." + module_name) is not None
    except (ImportError, ValueError):
        found = False
    return "evalkit." + path if found else None


def _refuse_old_form(spec: str, path: str) -> None:
    new = moved_spec(path)
    if new is not None:
        raise AgentSpecError(
            f"agent {spec!r}: {path!r} is the old form; evalkit's packages are installed as "
            f"evalkit.{path.split('.')[0]} since 0.2: use {new!r}"
        )


def resolve_agent(spec: str, params: dict[str, Any] | None = None):
    """An agent instance from a registry name or ``package.module:Class``."""
    params = params or {}
    plugins = plugin_agents()
    if spec not in BUILT_IN and ":" not in spec and spec in plugins:
        _refuse_old_form(spec, plugins[spec].value)
        try:
            cls = plugins[spec].load()
        except Exception as exc:  # a broken third-party package: name it, don't crash the CLI with its traceback
            raise AgentSpecError(
                f"agent {spec!r} (entry point {plugins[spec].value!r}): cannot load it ({exc})"
            ) from None
    elif spec in BUILT_IN or ":" in spec:
        _refuse_old_form(spec, BUILT_IN.get(spec, spec))
        module_name, _, attr = BUILT_IN.get(spec, spec).partition(":")
        try:
            cls = getattr(importlib.import_module(module_name), attr)
        except (ImportError, AttributeError) as exc:
            raise AgentSpecError(f"agent {spec!r}: cannot import {attr!r} from {module_name!r} ({exc})") from None
    else:
        raise AgentSpecError(
            f"agent {spec!r}: expected one of {', '.join([*BUILT_IN, *plugins])} or package.module:Class"
        )
    try:
        agent = cls(**params)
    except TypeError as exc:
        raise AgentSpecError(f"agent {spec!r}: bad parameters {params} ({exc})") from None
    except (OSError, RuntimeError, ValueError) as exc:  # a missing checkpoint, an unknown variant: say so, no traceback
        raise AgentSpecError(f"agent {spec!r}{f' with {params}' if params else ''}: {exc}") from None
    missing = [m for m in REQUIRED_METHODS if not callable(getattr(agent, m, None))]
    if missing:
        raise AgentSpecError(f"agent {spec!r}: missing method(s) {', '.join(missing)} of the agent interface")
    return agent
