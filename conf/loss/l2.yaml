# Masked L2 over valid pixels: the paper's Eq. 1.
name: l2
