# The paper's optimiser: Adam, learning rate halved every 2 epochs.
lr: 1.0e-4 # the paper's initial learning rate (batch 12)
weight_decay: 0.0
lr_step_epochs: 2 # StepLR period
lr_gamma: 0.5 # halve
