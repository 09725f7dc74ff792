# TR: the teacher's solver is transplanted into the student and frozen; the depth loss trains the rest.
name: tr
epochs: 6
tensor_epochs: 0
tensor_loss_weight: 1.0
