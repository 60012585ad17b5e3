# The GeoWAM ablation table of the README in one command: `evalkit sweep sweeps/geowam_ablation.yaml`.
# Setup trains every variant that is not trained yet at the shared ablation budget (800 steps, batch 4; 7-34 min
# each on one core, two side by side: 103 min for all eight on 2026-12-17), then every cell plays the first 20
# navhard groups (564 scenes).
# Deltas are paired per group against the shipped checkpoint (`reference`); `full` is the same model retrained at
# the ablation budget, the like-for-like control of the variants. Cells share one camera-frame cache.
name: geowam-ablation
base:
  split: navhard
  limit: 20
  workers: 2
setup_workers: 2
setup:
  - [train, geowam, --variant, full, --config, ablation, --threads, "1", --if-missing]
  - [train, geowam, --variant, no-future, --config, ablation, --threads, "1", --if-missing]
  - [train, geowam, --variant, no-stop-grad, --config, ablation, --threads, "1", --if-missing]
  - [train, geowam, --variant, rgb-forecast, --config, ablation, --threads, "1", --if-missing]
  - [train, geowam, --variant, history-1, --config, ablation, --threads, "1", --if-missing]
  - [train, geowam, --variant, history-2, --config, ablation, --threads, "1", --if-missing]
  - [train, geowam, --variant, front-view, --config, ablation, --threads, "1", --if-missing]
  - [train, geowam, --variant, no-ego-status, --config, ablation, --threads, "1", --if-missing]
cells:
  - {agent: geowam, agent_params.variant: geowam}
  - {agent: geowam, agent_params.variant: full}
  - {agent: geowam, agent_params.variant: no-future}
  - {agent: geowam, agent_params.variant: no-stop-grad}
  - {agent: geowam, agent_params.variant: rgb-forecast}
  - {agent: geowam, agent_params.variant: history-1}
  - {agent: geowam, agent_params.variant: history-2}
  - {agent: geowam, agent_params.variant: front-view}
  - {agent: geowam, agent_params.variant: no-ego-status}
  - {agent: human}
  - {agent: pdm-closed}
  - {agent: ego-mlp}
  - {agent: constant-velocity}
  - {agent: stop}
reference: {agent_params.variant: geowam}
