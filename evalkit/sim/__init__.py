"""Simulation: the protocols a planner is judged by.

Owns the two-stage pseudo-closed-loop protocol and its aggregation over a group (:mod:`~evalkit.sim.protocol`),
the gymnasium environment that plays it (:mod:`~evalkit.sim.env`, ``evalkit/PseudoSim-v0``), one closed-loop
drive (:mod:`~evalkit.sim.closed_loop`) and its environment (:mod:`~evalkit.sim.closed_loop_env`,
``evalkit/ClosedLoop-v0``). May import core, metrics, scenarios, agents, config, results and viz; never the run
loop, the analyses or the commands. Users import the environments from :mod:`evalkit.env` and
:mod:`evalkit.closed_loop_env`, which re-export them.
"""
