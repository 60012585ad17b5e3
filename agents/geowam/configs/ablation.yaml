# The ablation budget: every variant (and the full model) trained alike, three seeds each, e.g.
# `evalkit train geowam --config ablation --num-logs 1000 --variant no-future --seed 1`
steps: 1200
batch: 4
geometry_warmup_steps: 150
object_weight: 4.0
moving_objects: true
checkpoint_every: 100
