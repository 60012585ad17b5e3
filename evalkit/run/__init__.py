"""Running: a whole evaluation from a :class:`~evalkit.config.RunConfig` to a finished run directory.

Owns the runner (:mod:`~evalkit.run.runner`: the groups to play, resume, the results written once at the end), the
backends that spread groups over processes or a Ray cluster (:mod:`~evalkit.run.backends`), the worker that plays
one group (:mod:`~evalkit.run.worker`) and the planner's own process with its time limits
(:mod:`~evalkit.run.planner_process`). May import everything below it (core, metrics, scenarios, agents, config,
results, viz, sim); never the analyses or the commands.
"""
