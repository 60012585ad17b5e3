# How much do the environment and the metric options move the score of the same planners?
# `evalkit sweep sweeps/traffic_and_filter.yaml` (2 agents x 2 traffic modes x 2 human-filter settings, ~3 min).
name: traffic-and-filter
base:
  split: navhard-mini
  workers: 2
grid:
  agent: [constant-velocity, pdm-closed]
  traffic: [reactive, log]
  human_filter: [null, false]   # null: NAVSIM's (on for real frames); false: every scene scored raw
