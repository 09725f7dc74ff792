# @package _global_
# experiment=ablation, regime=t_tr: 3 tensor-loss epochs (N1), then 2 depth epochs (N2), each with a fresh optimiser
regime:
  tensor_epochs: 3
  epochs: 2
