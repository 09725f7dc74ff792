# T: stage 1 matches the teacher's penultimate tensor (Eq. 2, solver frozen); stage 2 frees the solver
# and fine-tunes everything with the depth loss.
name: t
tensor_epochs: 4 # stage 1, tensor loss
epochs: 2 # stage 2, depth loss
tensor_loss_weight: 1.0
