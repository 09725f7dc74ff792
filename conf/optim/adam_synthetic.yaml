# Adam for the minutes-long synthetic default on a CPU: a 10x higher start than the paper, same halving.
lr: 1.0e-3
weight_decay: 0.0
lr_step_epochs: 2
lr_gamma: 0.5
