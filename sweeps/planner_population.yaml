# A planner population for the agreement study (issue 34): every planner pseudo-simulated (NAVSIM's two stages) and
# driven closed-loop on the full navhard, so that `evalkit agreement --sweep DIR` can report planner-level agreement
# over many planners, as NAVSIM v2 did, instead of 8.
#   evalkit sweep sweeps/planner_population.yaml --out runs/population
#   evalkit agreement --sweep runs/population --out runs/population/agreement
# 40 planners x 2 modes = 80 cells: several hours on a 2-core machine (a pseudo-simulated PDM-Closed variant takes
# about 4 min there, a closed-loop one 2-3 min, a GeoWAM run 10 min each way); `--limit` or `base.split:
# navhard-mid` makes a quicker study. Families (the leave-one-family-out R^2): pdm, simple, log, learned.
# PDM-Closed variants are agent parameters only: the scorer's own reference stays NAVSIM's PDM-Closed.
name: planner-population
# The cells' scores as run for docs/validity.md (`evalkit sweep ... --pack`): a cell of the same configuration is read
# back from here instead of played. Each archive holds the cell's configuration, summary and scores table only
# (`pack: tables`), which every table of the study reads; `--no-shipped` plays the cells again with their group files.
results: results/planner-population
pack: tables
base:
  split: navhard
  workers: 2
setup:
  - [train, ego-mlp, --steps, "100", --out, runs/population/ego-mlp-100, --if-missing]
  - [train, ego-mlp, --steps, "400", --out, runs/population/ego-mlp-400, --if-missing]
  - [train, ego-mlp, --steps, "1500", --out, runs/population/ego-mlp-1500, --if-missing]
grid:
  mode: [navsim, closed-loop]
cells:
  # first the eight planners of the earlier study (docs/validity.md), so a partial sweep already gives its table
  - {agent: pdm-closed}
  - {agent: ignore-lights}
  - {agent: constant-velocity}
  - {agent: stop}
  - {agent: never-brakes}
  - {agent: human}
  - {agent: ego-mlp}
  - {agent: geowam}
  # pdm: NAVSIM's PDM-Closed and variants (target speeds, proposal sets, IDM, lateral offsets, what it sees)
  - {agent: pdm-closed, agent_params.speed_fractions: [0.1, 0.2, 0.3, 0.4, 0.5]}
  - {agent: pdm-closed, agent_params.speed_fractions: [0.05, 0.1]}
  - {agent: pdm-closed, agent_params.speed_fractions: [1.0]}
  - {agent: pdm-closed, agent_params.speed_fractions: [0.6, 0.8, 1.0, 1.2, 1.4]}
  - {agent: pdm-closed, agent_params.lateral_offsets_m: [0.0]}
  - {agent: pdm-closed, agent_params.lateral_offsets_m: [-2.0, -1.0, 0.0, 1.0, 2.0]}
  - {agent: pdm-closed, agent_params.idm_headway_s: 0.5}
  - {agent: pdm-closed, agent_params.idm_headway_s: 3.0}
  - {agent: pdm-closed, agent_params.idm_decel_max_mps2: 1.0}
  - {agent: pdm-closed, agent_params.steering_from_history: false}
  - {agent: ignore-lights, agent_params.speed_fractions: [1.0]}
  # simple: no model of the scene
  - {agent: constant-velocity, agent_params.speed_scale: 0.5}
  - {agent: constant-velocity, agent_params.speed_scale: 0.8}
  - {agent: constant-velocity, agent_params.speed_scale: 1.2}
  # log: the logged human and documented perturbations of it
  - {agent: human, agent_params.lateral_offset_m: 0.5}
  - {agent: human, agent_params.lateral_offset_m: 1.0}
  - {agent: human, agent_params.lateral_offset_m: 1.5}
  - {agent: human, agent_params.lateral_noise_m: 0.3}
  - {agent: human, agent_params.lateral_noise_m: 1.0}
  - {agent: human, agent_params.brake_delay_s: 1.0}
  - {agent: human, agent_params.brake_delay_s: 2.0}
  - {agent: human, agent_params.speed_scale: 0.7}
  - {agent: human, agent_params.speed_scale: 1.3}
  # learned: ego-mlp at several training budgets (setup trains them) and the shipped one; GeoWAM shipped and one
  # seed of each ablation variant (agents/geowam/checkpoints/ablation, shipped)
  - {agent: ego-mlp, agent_params.checkpoint: runs/population/ego-mlp-100}
  - {agent: ego-mlp, agent_params.checkpoint: runs/population/ego-mlp-400}
  - {agent: ego-mlp, agent_params.checkpoint: runs/population/ego-mlp-1500}
  - {agent: geowam, agent_params.variant: full, agent_params.seed: 0}
  - {agent: geowam, agent_params.variant: no-future, agent_params.seed: 0}
  - {agent: geowam, agent_params.variant: no-stop-grad, agent_params.seed: 0}
  - {agent: geowam, agent_params.variant: rgb-forecast, agent_params.seed: 0}
  - {agent: geowam, agent_params.variant: absolute-forecast, agent_params.seed: 0}
  - {agent: geowam, agent_params.variant: no-ego-status, agent_params.seed: 0}
