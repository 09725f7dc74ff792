# @package _global_
# The paper's schedule for real datasets on a GPU (Sec. III-D): Adam 1e-4 halved every 2 epochs, batch 12,
# T+TR with N1 = 20 tensor-loss epochs then N2 = 5 depth epochs, each stage with a fresh optimiser.
#   python train.py -m experiment=ablation_paper dataset=nyu dataset.root=/data/nyu seed=0,1,2
defaults:
  - ablation
  - override /trainer: gpu
  - override /teacher: resnet50
experiment_name: ablation_paper
optim: # the paper's recipe, over a dataset's own (conf/optim_dataset/)
  lr: 1.0e-4
  weight_decay: 0.0
  lr_step_epochs: 2
  lr_gamma: 0.5
dataset:
  batch_size: 12
# per-regime epochs: conf/regime_schedule/ablation_paper_<regime>.yaml (N1 = 20 and N2 = 5 for t and t_tr,
# 25 for the teacher, R and TR)
