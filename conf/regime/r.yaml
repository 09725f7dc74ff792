# R: MSRA-initialised student trained with the depth loss alone (Eq. 1).
name: r
epochs: 6
tensor_epochs: 0
tensor_loss_weight: 1.0
