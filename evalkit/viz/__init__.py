"""Visualisation: rerun recordings of a scored scene (:mod:`~evalkit.viz.recording`), the PNG snapshot of a
multiplier failure (:mod:`~evalkit.viz.snapshots`) and the dependency-free SVG charts the reports embed
(:mod:`~evalkit.viz.svgchart`). May import the layers below (core, metrics, scenarios, agents, config) and
:mod:`evalkit.results`; never the simulation, the run loop or the analyses.
"""
