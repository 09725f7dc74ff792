# The condensed student of Table I (ERFNet-style encoder-decoder, 3x3 64->1 solver).
arch: student
name: student
nd_kernels: [5, 5, 7] # the three Non-bottleneck-ND blocks at 1/8 resolution (3x5, 3x5, 3x7)
dropout: 0.0
