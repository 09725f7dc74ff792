# @package _global_
# The ablation on a SLURM cluster: `python train.py -m experiment=ablation_slurm seed=0,1,2`.
# All jobs start together, so the students wait for the teacher job of their own sweep and seed.
defaults:
  - ablation
  - override /trainer: ddp
  - override /hydra/launcher: slurm
teacher:
  wait_min: 720 # students poll for the teacher file this long before giving up
