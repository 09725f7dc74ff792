# @package _global_
# experiment=ablation_paper, regime=t: the paper's N1 = 20 tensor-loss epochs, then N2 = 5 depth epochs
regime:
  tensor_epochs: 20
  epochs: 5
