# @package _global_
# The ablation on a SLURM cluster: `python train.py -m experiment=ablation_slurm regime=teacher,r,t,tr,t_tr`.
# All jobs start together, so the students wait for the teacher job to publish its weights.
defaults:
  - override /trainer: ddp
  - override /hydra/launcher: slurm
experiment_name: ablation
teacher:
  wait_min: 720 # students poll for the teacher file this long before giving up
