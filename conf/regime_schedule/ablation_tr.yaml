# @package _global_
# experiment=ablation, regime=tr: 3 depth epochs, as long as T's and T+TR's two stages together
regime:
  epochs: 3
