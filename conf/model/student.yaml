# The condensed student of Table I (ERFNet-style encoder-decoder, 3x3 64->1 solver).
arch: student
name: student
nd_kernels: [5, 5, 7] # the three Non-bottleneck-ND blocks at 1/8 resolution (3x5, 3x5, 3x7)
dropout: 0.0
widths: null # inner widths of the 9 non-bottleneck blocks ([64]*4 + [128]*3 + [64]*2 in Table I), optionally then
  # the decoder's 2 trunk widths at 1/4 and 1/2 (64, 64); a pruned student's; null: Table I
