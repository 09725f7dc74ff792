# Masked L1 over valid pixels.
name: l1
