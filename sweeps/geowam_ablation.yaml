# GeoWAM's ablation in one command: `evalkit sweep sweeps/geowam_ablation.yaml`.
# Six variants x three training seeds, every one trained alike (agents/geowam/configs/ablation.yaml: 1,200 steps,
# batch 4, on the curated 1,000-log navtrain), against the shipped model and the baselines, on the full navhard
# (225 groups, two stages, reactive traffic). The variant checkpoints are shipped
# (agents/geowam/checkpoints/ablation/NAME-seedK), so setup trains nothing unless one is missing; training them all
# again takes hours (the README's GeoWAM section has the measured cost).
# The variant axis's marginal in summary.md is the table: per variant the mean over its seeds, their spread (SD),
# and the paired difference against `full` (the like-for-like control) with a bootstrap interval over groups.
name: geowam-ablation
# The cells' results as run for the README's table (one archive per cell, `evalkit sweep ... --pack`): a cell of the
# same configuration is read back from here instead of played; `--no-shipped` plays every cell again.
results: results/geowam-ablation
base:
  split: navhard
  workers: 2
setup_workers: 2
setup:
  - [train, geowam, --variant, full, --seed, "0", --config, ablation, --num-logs, "1000", --threads, "1", --if-missing]
  - [train, geowam, --variant, full, --seed, "1", --config, ablation, --num-logs, "1000", --threads, "1", --if-missing]
  - [train, geowam, --variant, full, --seed, "2", --config, ablation, --num-logs, "1000", --threads, "1", --if-missing]
  - [train, geowam, --variant, no-future, --seed, "0", --config, ablation, --num-logs, "1000", --threads, "1", --if-missing]
  - [train, geowam, --variant, no-future, --seed, "1", --config, ablation, --num-logs, "1000", --threads, "1", --if-missing]
  - [train, geowam, --variant, no-future, --seed, "2", --config, ablation, --num-logs, "1000", --threads, "1", --if-missing]
  - [train, geowam, --variant, no-stop-grad, --seed, "0", --config, ablation, --num-logs, "1000", --threads, "1", --if-missing]
  - [train, geowam, --variant, no-stop-grad, --seed, "1", --config, ablation, --num-logs, "1000", --threads, "1", --if-missing]
  - [train, geowam, --variant, no-stop-grad, --seed, "2", --config, ablation, --num-logs, "1000", --threads, "1", --if-missing]
  - [train, geowam, --variant, rgb-forecast, --seed, "0", --config, ablation, --num-logs, "1000", --threads, "1", --if-missing]
  - [train, geowam, --variant, rgb-forecast, --seed, "1", --config, ablation, --num-logs, "1000", --threads, "1", --if-missing]
  - [train, geowam, --variant, rgb-forecast, --seed, "2", --config, ablation, --num-logs, "1000", --threads, "1", --if-missing]
  - [train, geowam, --variant, absolute-forecast, --seed, "0", --config, ablation, --num-logs, "1000", --threads, "1", --if-missing]
  - [train, geowam, --variant, absolute-forecast, --seed, "1", --config, ablation, --num-logs, "1000", --threads, "1", --if-missing]
  - [train, geowam, --variant, absolute-forecast, --seed, "2", --config, ablation, --num-logs, "1000", --threads, "1", --if-missing]
  - [train, geowam, --variant, no-ego-status, --seed, "0", --config, ablation, --num-logs, "1000", --threads, "1", --if-missing]
  - [train, geowam, --variant, no-ego-status, --seed, "1", --config, ablation, --num-logs, "1000", --threads, "1", --if-missing]
  - [train, geowam, --variant, no-ego-status, --seed, "2", --config, ablation, --num-logs, "1000", --threads, "1", --if-missing]
cells:
  - {agent: geowam, agent_params.variant: geowam}
  - {agent: geowam, agent_params.variant: full, agent_params.seed: 0}
  - {agent: geowam, agent_params.variant: full, agent_params.seed: 1}
  - {agent: geowam, agent_params.variant: full, agent_params.seed: 2}
  - {agent: geowam, agent_params.variant: no-future, agent_params.seed: 0}
  - {agent: geowam, agent_params.variant: no-future, agent_params.seed: 1}
  - {agent: geowam, agent_params.variant: no-future, agent_params.seed: 2}
  - {agent: geowam, agent_params.variant: no-stop-grad, agent_params.seed: 0}
  - {agent: geowam, agent_params.variant: no-stop-grad, agent_params.seed: 1}
  - {agent: geowam, agent_params.variant: no-stop-grad, agent_params.seed: 2}
  - {agent: geowam, agent_params.variant: rgb-forecast, agent_params.seed: 0}
  - {agent: geowam, agent_params.variant: rgb-forecast, agent_params.seed: 1}
  - {agent: geowam, agent_params.variant: rgb-forecast, agent_params.seed: 2}
  - {agent: geowam, agent_params.variant: absolute-forecast, agent_params.seed: 0}
  - {agent: geowam, agent_params.variant: absolute-forecast, agent_params.seed: 1}
  - {agent: geowam, agent_params.variant: absolute-forecast, agent_params.seed: 2}
  - {agent: geowam, agent_params.variant: no-ego-status, agent_params.seed: 0}
  - {agent: geowam, agent_params.variant: no-ego-status, agent_params.seed: 1}
  - {agent: geowam, agent_params.variant: no-ego-status, agent_params.seed: 2}
  - {agent: human}
  - {agent: pdm-closed}
  - {agent: ego-mlp}
  - {agent: constant-velocity}
  - {agent: stop}
reference: {agent_params.variant: full, agent_params.seed: 0}
