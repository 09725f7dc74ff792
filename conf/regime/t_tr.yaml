# T+TR: tensor loss for N1 epochs (paper: ~20), then transplant and freeze the solver and fine-tune with
# the depth loss for N2 epochs (paper: 5).
name: t_tr
tensor_epochs: 4 # N1
epochs: 2 # N2
tensor_loss_weight: 1.0
