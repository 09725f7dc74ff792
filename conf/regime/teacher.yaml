# Train the large teacher with the depth loss; it is published to teacher.checkpoint for the students.
name: teacher
epochs: 6 # depth-loss epochs
tensor_epochs: 0
tensor_loss_weight: 1.0
