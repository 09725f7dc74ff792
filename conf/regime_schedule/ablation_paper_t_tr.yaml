# experiment=ablation_paper, regime=t_tr: the paper's N1 = 20 tensor-loss epochs, then N2 = 5 depth epochs
tensor_epochs: 20
epochs: 5
