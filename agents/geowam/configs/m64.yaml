# The shipped checkpoint (agents/geowam/checkpoints/geowam-m64): `evalkit train geowam --config agents/geowam/configs/m64.yaml`
steps: 2400
batch: 4
geometry_warmup_steps: 340
