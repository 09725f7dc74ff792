# @package _global_
# experiment=ablation, regime=t_tr: 2 tensor-loss epochs (N1), then 1 depth epoch (N2), each stage with a fresh optimiser
regime:
  tensor_epochs: 2
  epochs: 1
