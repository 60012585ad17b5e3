# The shipped checkpoint (agents/geowam/checkpoints/geowam-m64), on the curated 1,000-log navtrain (3,000 clips,
# moving vehicles added where a scene has few): `evalkit train geowam --config m64 --num-logs 1000 --out PATH`.
# Resumable: an interrupted training goes on from its last state (every 100 steps) when run again.
steps: 4000
batch: 4
geometry_warmup_steps: 400
object_weight: 4.0
moving_objects: true
checkpoint_every: 100
