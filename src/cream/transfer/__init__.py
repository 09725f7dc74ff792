"""Knowledge transfer: the solver transplant and teacher files (the tensor loss: cream.losses)."""
