# The ablation budget: every variant (and the full model) trained alike, e.g.
# `evalkit train geowam --config agents/geowam/configs/ablation.yaml --variant no-future --out runs/ablation/no-future`
steps: 800
batch: 4
geometry_warmup_steps: 115
