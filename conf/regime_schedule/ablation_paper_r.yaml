# @package _global_
# experiment=ablation_paper, regime=r: 25 depth epochs (as long as T+TR's N1 + N2)
regime:
  epochs: 25
