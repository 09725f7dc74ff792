"""Knowledge transfer: tensor loss, solver transplant, teacher files."""
